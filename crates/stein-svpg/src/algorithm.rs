//! The SVPG training step, readable top to bottom.
//!
//! Liu, Ramachandran, Liu & Peng 2017 (arXiv 1704.02399), Algorithm 1 and the
//! update of section 3: for `n` policy particles `theta_1..theta_n`,
//!
//! `phi(theta_i) = (1/n) sum_j [ k(theta_j, theta_i) (grad J(theta_j) / alpha
//!                 + grad log q0(theta_j)) + grad_{theta_j} k(theta_j, theta_i) ]`,
//!
//! then `theta_i <- theta_i + eps phi(theta_i)` (Adam on `phi` as an ascent
//! direction, per particle row). One iteration:
//! 1. the temperature `alpha_t` from its schedule;
//! 2. roll out all particles together (one forward per step for all of them);
//! 3. the estimator's advantages and value targets;
//! 4. for each epoch and minibatch (one of each for A2C and REINFORCE): every
//!    particle's `grad J(theta_j)` as a row of `[n, P]` over the policy
//!    parameters only, and the critic's gradient of its own loss, from one
//!    backward;
//! 5. the direction: SVPG's `phi` above with the kernel on the policy
//!    parameters (the critic never enters it) and `grad J` of the return over
//!    `T` steps (`T` times the estimator's per-sample gradient, see
//!    [`Objective`]); Independent's `phi_i = grad J(theta_i)`; Joint's the
//!    same with one agent;
//! 6. Adam ascent on `phi`, Adam descent on the critic loss;
//! 7. metrics: every particle's return, best and mean agent, the samples
//!    that carried weight in the loss, bandwidth, mean off-diagonal kernel
//!    value, SPS.

use std::path::Path;
use std::time::Instant;

use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stein_envs::VecEnv;
use stein_kernels::Rbf;
use stein_nn::{clip_grad_norm_rows, row_norms, Adam, Optimizer};
use stein_pg::{
    for_each_minibatch, rollout_tensors, Agent, AgentOptim, Collector, EpisodeEnd, Losses,
    PolicyGradient, RolloutTimes,
};

use crate::error::{Result, SvpgError};
use crate::metrics::IterationCsv;
use crate::params::{Method, Objective, Prior, Sampling, ValidSvpgParams};
use crate::repulsion::{KernelRepulsion, Repulsion, RepulsionInput, RepulsionTerms};

/// `grad log q0(theta)` for every particle, `[n, P]`.
pub fn prior_score(theta: &Tensor, prior: Prior) -> Result<Tensor> {
    Ok(match prior {
        Prior::Flat => theta.zeros_like()?,
        Prior::Gaussian { std } => theta.affine(-1.0 / (std * std), 0.0)?,
    })
}

/// SVPG's direction for particles `theta` `[n, P]` with policy gradients
/// `grad_j` `[n, P]` (ascent directions of `J`) and the kernel `terms`:
/// `phi = (1/n) [ K (G / alpha + grad log q0(theta)) + R ]` where
/// `K[i][j] = k(theta_j, theta_i)` and `R[i] = sum_j grad_{theta_j} k(theta_j,
/// theta_i)` (the update of section 3; the product with `K` is a matrix
/// product over particles, element-wise in the parameters).
pub fn svpg_direction(
    theta: &Tensor,
    grads: &Tensor,
    terms: &RepulsionTerms,
    alpha: f64,
    prior: Prior,
) -> Result<Tensor> {
    let (n, p) = theta.dims2()?;
    let shape_ok =
        grads.dims() == [n, p] && terms.gram.dims() == [n, n] && terms.repulsion.dims() == [n, p];
    if !shape_ok {
        return Err(SvpgError::Shape {
            context: "svpg_direction",
            expected: format!("theta/grads/repulsion [{n}, {p}], gram [{n}, {n}]"),
            got: format!(
                "grads {:?}, gram {:?}, repulsion {:?}",
                grads.dims(),
                terms.gram.dims(),
                terms.repulsion.dims()
            ),
        });
    }
    if !(alpha.is_finite() && alpha > 0.0) {
        return Err(SvpgError::InvalidParam {
            name: "alpha",
            reason: format!("must be positive and finite, got {alpha}"),
        });
    }
    let scores = (grads.affine(1.0 / alpha, 0.0)? + prior_score(theta, prior)?)?;
    let driving = terms.gram.matmul(&scores.to_dtype(terms.gram.dtype())?)?;
    let phi = (driving + &terms.repulsion)?.affine(1.0 / n as f64, 0.0)?;
    Ok(phi.to_dtype(theta.dtype())?)
}

/// The kernel's facts behind one direction (NaN and 0 without a kernel).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KernelFacts {
    pub bandwidth: f64,
    pub mean_kernel: f64,
}

/// The particles' direction for `method`: the one Stein step of every SVPG
/// here, over on-policy estimators ([`Svpg`]) and off-policy learners alike.
/// `grad_j` `[n, P]` holds each particle's ascent direction of its objective.
/// SVPG's direction is [`svpg_direction`] with the repulsion's terms on the
/// policy parameters `theta` and `grad J` times `scale` (the paper's `J` as the
/// return over `T` steps is `T` times a per-sample estimate; 1 keeps it);
/// Independent's and Joint's is `grad J` itself.
#[allow(clippy::too_many_arguments)]
pub fn stein_step<R: Repulsion + ?Sized>(
    method: Method,
    theta: &Tensor,
    grad_j: Tensor,
    scale: f64,
    repulsion: &mut R,
    rollout: Option<&stein_pg::Rollout>,
    alpha: f64,
    prior: Prior,
) -> Result<(Tensor, KernelFacts)> {
    match method {
        Method::Svpg => {
            let terms = repulsion.terms(&RepulsionInput {
                policy_params: theta,
                rollout,
            })?;
            let grad_j = if scale == 1.0 {
                grad_j
            } else {
                grad_j.affine(scale, 0.0)?
            };
            let phi = svpg_direction(theta, &grad_j, &terms, alpha, prior)?;
            let facts = KernelFacts {
                bandwidth: terms.bandwidth,
                mean_kernel: terms.mean_kernel,
            };
            Ok((phi, facts))
        }
        Method::Independent | Method::Joint => Ok((
            grad_j,
            KernelFacts {
                bandwidth: f64::NAN,
                mean_kernel: 0.0,
            },
        )),
    }
}

/// What one iteration reports.
#[derive(Debug, Clone, PartialEq)]
pub struct IterationStats {
    /// 0-based iteration.
    pub iteration: usize,
    /// Env steps so far (all copies).
    pub global_step: usize,
    pub alpha: f64,
    /// Each agent's return: the mean of its episodes that ended this iteration,
    /// else its previous value (NaN before its first episode).
    pub returns: Vec<f64>,
    /// Best and mean over the agents with a return (NaN if none).
    pub best_return: f64,
    pub mean_return: f64,
    /// Episodes that ended this iteration.
    pub episodes: usize,
    /// Samples that carry weight in this iteration's loss, summed over the
    /// agents (what a baseline's budget is measured by: the env steps of
    /// samples weighted out by the sampler are not counted).
    pub samples: usize,
    /// Kernel bandwidth and mean off-diagonal kernel value (NaN and 0 without a
    /// kernel: Independent, Joint).
    pub bandwidth: f64,
    pub mean_kernel: f64,
    /// Means over minibatches and particles.
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    /// Mean per-particle norm of `grad J` (before clipping) and of `phi`.
    pub grad_norm: f64,
    pub phi_norm: f64,
    /// Env steps per second of this iteration.
    pub sps: f64,
}

/// SVPG (or one of its baselines) over estimator `E` with repulsion `R`.
#[derive(Debug)]
pub struct Svpg<E: PolicyGradient, R: Repulsion = KernelRepulsion<Rbf>> {
    pub(crate) params: ValidSvpgParams,
    pub(crate) est: E,
    pub(crate) repulsion: R,
    pub(crate) agent: Agent,
    pub(crate) opt: AgentOptim,
    pub(crate) collector: Collector,
    pub(crate) rng: ChaCha8Rng,
    /// Every iteration's stats so far (`history.len()` iterations done).
    pub(crate) history: Vec<IterationStats>,
    /// Each agent's latest return (NaN before its first episode).
    pub(crate) returns: Vec<f64>,
    pub(crate) last_times: StepTimes,
    /// The episodes that ended in the last iteration (not part of the run's
    /// state: a resumed run starts with none).
    pub(crate) last_episodes: Vec<EpisodeEnd>,
}

/// Seconds one iteration spent in each of its parts (wall time; not part of
/// the run's state, so not in [`IterationStats`] or checkpoints).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTimes {
    /// Step 2: env steps, actor forwards and draws, critic forwards.
    pub rollout: RolloutTimes,
    /// Step 3: advantages, value targets and their tensors.
    pub targets_s: f64,
    /// Step 4: the forward and backward of policy and critic.
    pub update_s: f64,
    /// Step 5: the kernel and the direction.
    pub direction_s: f64,
    /// Step 6: the Adam steps.
    pub optimizer_s: f64,
    /// The whole iteration (metrics included).
    pub total_s: f64,
}

impl<E: PolicyGradient> Svpg<E> {
    /// SVPG with the RBF kernel of `params.bandwidth` on the registered env
    /// `env_name`, everything drawn from `seed`.
    pub fn new(env_name: &str, params: &ValidSvpgParams, est: E, seed: u64) -> Result<Self> {
        let rbf = Rbf::new(params.get().bandwidth)?;
        Self::with_repulsion(env_name, params, est, KernelRepulsion::new(rbf), seed)
    }
}

impl<E: PolicyGradient, R: Repulsion> Svpg<E, R> {
    /// As [`Svpg::new`] with another repulsion.
    pub fn with_repulsion(
        env_name: &str,
        params: &ValidSvpgParams,
        est: E,
        repulsion: R,
        seed: u64,
    ) -> Result<Self> {
        let venv = VecEnv::make(env_name, params.agents() * params.envs_per_agent())?;
        Self::on_vec_env(venv, params, est, repulsion, seed)
    }

    /// On a vector env the caller built (wrappers, a rayon pool); it must hold
    /// `params.agents() * params.envs_per_agent()` copies.
    pub fn on_vec_env(
        venv: VecEnv,
        params: &ValidSvpgParams,
        est: E,
        repulsion: R,
        seed: u64,
    ) -> Result<Self> {
        let p = params.get();
        let dev = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut spec = p.agent.clone();
        spec.critic = spec.critic || est.needs_critic();
        let (obs_dim, space) = (venv.obs_dim(), venv.action_space().clone());
        let n = params.agents();
        let agent = Agent::new(&spec, obs_dim, &space, n, &mut rng, &dev)?;
        let opt = AgentOptim {
            actor: Optimizer::Adam(Adam::new(agent.actor.var(), p.policy_adam.check()?)?),
            critic: match &agent.critic {
                Some(c) => Some(Optimizer::Adam(Adam::new(c.var(), p.critic_adam.check()?)?)),
                None => None,
            },
        };
        let collector = Collector::from_vec_env(venv, n, params.envs_per_agent(), seed, &dev)?;
        Ok(Self {
            params: params.clone(),
            est,
            repulsion,
            agent,
            opt,
            collector,
            rng,
            history: Vec::new(),
            returns: vec![f64::NAN; n],
            last_times: StepTimes::default(),
            last_episodes: Vec::new(),
        })
    }

    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    pub fn optimizer(&self) -> &AgentOptim {
        &self.opt
    }

    pub fn params(&self) -> &ValidSvpgParams {
        &self.params
    }

    /// Where the last iteration's time went.
    pub fn last_times(&self) -> StepTimes {
        self.last_times
    }

    /// The episodes that ended in the last iteration, in the order they
    /// ended (each with its particle, env copy, length and whether it
    /// terminated).
    pub fn last_episodes(&self) -> &[EpisodeEnd] {
        &self.last_episodes
    }

    /// Iterations done.
    pub fn iteration(&self) -> usize {
        self.history.len()
    }

    /// The stats of every iteration done (a resumed run's include those before
    /// its checkpoint).
    pub fn history(&self) -> &[IterationStats] {
        &self.history
    }

    /// Env steps so far.
    pub fn global_step(&self) -> usize {
        self.collector.global_step()
    }

    /// The repulsion's terms on the current policy parameters (only the actor's
    /// `[n, P]`: the critic never enters the kernel).
    pub fn kernel_terms(&mut self) -> Result<RepulsionTerms> {
        let theta = self.agent.actor.params().detach();
        self.repulsion.terms(&RepulsionInput {
            policy_params: &theta,
            rollout: None,
        })
    }

    /// One iteration (see the module docs).
    pub fn step(&mut self) -> Result<IterationStats> {
        let t0 = Instant::now();
        let step0 = self.collector.global_step();
        let p = self.params.get().clone();
        let n = self.agent.n();
        let iteration = self.iteration();

        // 1. The temperature.
        let alpha = p.alpha.at(iteration);

        // 2. Roll out all particles together, from fresh episodes unless the
        //    copies continue theirs.
        if p.sampling != Sampling::Continuing {
            let reset_seed: u64 = self.rng.random();
            self.collector.vec_env_mut().reset(Some(reset_seed))?;
        }
        let mut rollout = self
            .collector
            .collect(&self.agent, p.num_steps, &mut self.rng)?;
        if p.sampling == Sampling::CompletePaths {
            rollout.keep_first_episodes();
        } else if let Some(per_agent) = self.params.budget().whole_path_samples {
            // WholePaths: each agent's whole paths until its budget is filled.
            rollout.keep_first_episodes_until(per_agent);
        }
        let mut times = StepTimes {
            rollout: self.collector.last_times(),
            ..StepTimes::default()
        };

        // 3. Advantages and value targets.
        let clock = Instant::now();
        let full = rollout_tensors(&self.agent, &self.est, &rollout)?;
        times.targets_s = clock.elapsed().as_secs_f64();
        let mut acc = Accum::default();
        let (mut bandwidth, mut mean_kernel) = (f64::NAN, 0.0);
        // The epochs and minibatches of stein-pg's update (its early stop on
        // the KL included); the minibatch order is drawn from the run's
        // stream, which the steps below do not use.
        let mut order_rng = self.rng.clone();
        for_each_minibatch(
            &full,
            &self.est,
            &mut order_rng,
            |batch| -> Result<Option<f32>> {
                // 4. Every particle's grad J (policy parameters only) and the
                //    critic's own gradient, from one backward.
                let clock = Instant::now();
                let out = self.agent.evaluate(&batch.obs, &batch.actions)?;
                let losses = self.est.loss(&batch.batch, &out)?;
                acc.add(&losses)?;
                let (grad_j, critic_grad) =
                    gradients(&self.agent, self.est.name(), iteration, &losses)?;
                let grad_j = clip(p.max_grad_norm, iteration, grad_j, &mut acc)?;
                times.update_s += clock.elapsed().as_secs_f64();

                // 5. The direction.
                let clock = Instant::now();
                let theta = self.agent.actor.params().detach();
                // grad J of the paper's J, the return over T steps, from the
                // estimator's per-sample mean.
                let scale = match p.objective {
                    Objective::Return => p.num_steps as f64,
                    Objective::PerSample => 1.0,
                };
                let (phi, facts) = stein_step(
                    p.method,
                    &theta,
                    grad_j,
                    scale,
                    &mut self.repulsion,
                    Some(&rollout),
                    alpha,
                    p.prior,
                )?;
                if p.method == Method::Svpg {
                    (bandwidth, mean_kernel) = (facts.bandwidth, facts.mean_kernel);
                }
                let phi_norms = row_norms(&[&phi])?.to_vec1::<f32>()?;
                if let Some(i) = phi_norms.iter().position(|x| !x.is_finite()) {
                    return Err(SvpgError::NonFinite(format!(
                        "SVPG direction of particle {i} at iteration {iteration}"
                    )));
                }
                acc.phi_norm += mean(&phi_norms);
                times.direction_s += clock.elapsed().as_secs_f64();

                // 6. Adam ascent on phi; the critic descends its own loss.
                let clock = Instant::now();
                self.opt.actor.step(self.agent.actor.var(), &phi.neg()?)?;
                if let (Some(c), Some(adam), Some(g)) =
                    (&self.agent.critic, &mut self.opt.critic, critic_grad)
                {
                    let g = match p.max_grad_norm {
                        Some(mx) => clip_grad_norm_rows(&[&g], mx)?.0.remove(0),
                        None => g,
                    };
                    adam.step(c.var(), &g)?;
                }
                times.optimizer_s += clock.elapsed().as_secs_f64();
                acc.count += 1;
                Ok(losses.approx_kl)
            },
        )?;
        self.rng = order_rng;

        // 7. Metrics.
        let mut sums = vec![(0.0, 0usize); n];
        for e in &rollout.episodes {
            if let Some(s) = sums.get_mut(e.particle) {
                s.0 += e.ret;
                s.1 += 1;
            }
        }
        for (r, (s, c)) in self.returns.iter_mut().zip(&sums) {
            if *c > 0 {
                *r = s / *c as f64;
            }
        }
        let seen: Vec<f64> = self
            .returns
            .iter()
            .copied()
            .filter(|r| r.is_finite())
            .collect();
        let (best_return, mean_return) = if seen.is_empty() {
            (f64::NAN, f64::NAN)
        } else {
            (
                seen.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                seen.iter().sum::<f64>() / seen.len() as f64,
            )
        };
        let c = acc.count.max(1) as f64;
        let global_step = self.collector.global_step();
        let stats = IterationStats {
            iteration,
            global_step,
            alpha,
            returns: self.returns.clone(),
            best_return,
            mean_return,
            episodes: rollout.episodes.len(),
            samples: rollout.weighted_samples(),
            bandwidth,
            mean_kernel,
            policy_loss: acc.policy_loss / c,
            value_loss: acc.value_loss / c,
            entropy: acc.entropy / c,
            grad_norm: acc.grad_norm / c,
            phi_norm: acc.phi_norm / c,
            sps: (global_step - step0) as f64 / t0.elapsed().as_secs_f64().max(1e-9),
        };
        times.total_s = t0.elapsed().as_secs_f64();
        self.last_times = times;
        self.last_episodes = rollout.episodes;
        self.history.push(stats.clone());
        Ok(stats)
    }

    /// `iterations` iterations, each row written (and flushed) to `csv` if given.
    pub fn run(&mut self, iterations: usize, csv: Option<&Path>) -> Result<Vec<IterationStats>> {
        let mut sink = match csv {
            Some(path) => Some(IterationCsv::create(path, self.agent.n())?),
            None => None,
        };
        let mut out = Vec::with_capacity(iterations);
        for _ in 0..iterations {
            let s = self.step()?;
            if let Some(w) = &mut sink {
                w.write(&s)?;
            }
            out.push(s);
        }
        Ok(out)
    }

    /// Mean return of `episodes` test episodes per agent (see
    /// [`stein_pg::evaluate`]).
    pub fn evaluate(
        &self,
        env_name: &str,
        episodes: usize,
        seed: u64,
        deterministic: bool,
    ) -> Result<Vec<f64>> {
        Ok(stein_pg::evaluate(
            &self.agent,
            env_name,
            episodes,
            seed,
            deterministic,
        )?)
    }
}

/// The ascent direction of `J` for the actor `[n, P]` and the descent
/// gradient of the critic's loss `[n, P_v]`, from one backward of `losses`.
fn gradients(
    agent: &Agent,
    estimator: &str,
    iteration: usize,
    losses: &Losses,
) -> Result<(Tensor, Option<Tensor>)> {
    let tot = losses.total.to_scalar::<f32>()?;
    if !tot.is_finite() {
        return Err(SvpgError::NonFinite(format!(
            "{estimator} loss ({tot}) at iteration {iteration}"
        )));
    }
    let grads = losses.total.backward()?;
    let actor = agent.actor.params();
    let ga = match grads.get(actor) {
        Some(g) => g.neg()?,
        None => actor.zeros_like()?,
    };
    let gc = match &agent.critic {
        Some(c) => Some(match grads.get(c.params()) {
            Some(g) => g.clone(),
            None => c.params().zeros_like()?,
        }),
        None => None,
    };
    Ok((ga.detach(), gc.map(|g| g.detach())))
}

/// Each particle's `grad J` clipped to `max_grad_norm` (if set); its mean norm
/// before clipping goes to `acc`.
fn clip(
    max_grad_norm: Option<f64>,
    iteration: usize,
    g: Tensor,
    acc: &mut Accum,
) -> Result<Tensor> {
    let (g, norms) = match max_grad_norm {
        Some(mx) => {
            let (mut c, norms) = clip_grad_norm_rows(&[&g], mx)?;
            (c.remove(0), norms)
        }
        None => {
            let norms = row_norms(&[&g])?.to_vec1::<f32>()?;
            (g, norms)
        }
    };
    if let Some(i) = norms.iter().position(|x| !x.is_finite()) {
        return Err(SvpgError::NonFinite(format!(
            "policy gradient of particle {i} at iteration {iteration}"
        )));
    }
    acc.grad_norm += mean(&norms);
    Ok(g)
}

fn mean(x: &[f32]) -> f64 {
    x.iter().map(|v| *v as f64).sum::<f64>() / x.len().max(1) as f64
}

#[derive(Debug, Default)]
struct Accum {
    policy_loss: f64,
    value_loss: f64,
    entropy: f64,
    grad_norm: f64,
    phi_norm: f64,
    count: usize,
}

impl Accum {
    fn add(&mut self, l: &Losses) -> Result<()> {
        let m = |t: &Tensor| -> Result<f64> { Ok(t.mean_all()?.to_scalar::<f32>()? as f64) };
        self.policy_loss += m(&l.policy)?;
        self.entropy += m(&l.entropy)?;
        if let Some(v) = &l.value {
            self.value_loss += m(v)?;
        }
        Ok(())
    }
}
