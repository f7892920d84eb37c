//! SVPG over off-policy particles: each particle a DDPG agent (Lillicrap et
//! al. 2016) with its own actor, critic, target networks and replay buffer,
//! moved by the same Stein step as SVPG over on-policy estimators
//! ([`stein_step`]), as in the SVPG-DDPG of the SVPG authors' companion
//! TensorFlow code (jsikyoon's `svpg_ddpg`).
//!
//! One environment step of [`OffPolicySvpg::step`]:
//! 1. every particle acts in its own copy of the env, exploring as
//!    [`Exploration`] says (uniform random actions until `learning_starts`,
//!    then `mu_i(s)` with Gaussian noise; or `mu_i(s)` with Ornstein-Uhlenbeck
//!    noise from the first step, as jsikyoon's agents), and stores the
//!    transition in its own buffer;
//! 2. from `learning_starts` on, every `train_every` steps, `gradient_steps`
//!    rounds: each particle's critic takes its Bellman step on a minibatch of
//!    its own buffer, and its deterministic policy gradient `grad J_i =
//!    grad_theta mean_b Q_i(s_b, mu_i(s_b))` (Silver et al. 2014) becomes row
//!    `i` of `[n, P]`;
//! 3. the one Stein step on the actors' flat parameters: SVPG's
//!    `phi = (1/n) [K (G / alpha + grad log q0) + R]`, Independent's and
//!    Joint's `phi_i = grad J_i`;
//! 4. each actor's Adam ascends `phi_i`, and its target follows.
//!
//! Joint is one agent on every copy's experience: the `n` envs feed its one
//! buffer, and it takes `n` updates per round, so that it has the samples and
//! the gradient steps of the `n` particles together.

use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use stein_envs::wrappers::UnitBoxObservation;
use stein_envs::{registry, Action, Env};
use stein_kernels::Rbf;
use stein_nn::ReplayBuffer;
use stein_sql::{
    env_dims, evaluate_in, to_env_action, Ddpg, DdpgParams, EvalOptions, ValidDdpgParams,
};

use crate::algorithm::{stein_step, KernelFacts};
use crate::error::{Result, SvpgError};
use crate::params::{Method, Prior};
use crate::repulsion::{KernelRepulsion, Repulsion};

/// How the particles explore while they collect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Exploration {
    /// Uniform random actions until `learning_starts`, then `mu(s)` plus
    /// independent Gaussian noise of `DdpgParams::exploration_std` at every
    /// step, clipped to `[-1, 1]` (Stable-Baselines3's DDPG; Fujimoto et al.
    /// 2018 found it as good as Ornstein-Uhlenbeck noise).
    Gaussian,
    /// `mu(s) + x_t` clipped to `[-1, 1]` from the first step on, with `x` an
    /// Ornstein-Uhlenbeck process per env copy, `x_{t+1} = x_t - theta x_t +
    /// sigma N(0, I)`, back at 0 when an episode starts (Lillicrap et al. 2016,
    /// section 7: theta 0.15, sigma 0.2; jsikyoon's agents act so before their
    /// learning starts too).
    OrnsteinUhlenbeck { theta: f64, sigma: f64 },
}

/// The settings of SVPG over DDPG particles.
#[derive(Debug, Clone, PartialEq)]
pub struct OffPolicyParams {
    pub method: Method,
    /// Particles (Independent and SVPG) or env copies feeding Joint's agent.
    pub particles: usize,
    /// The temperature: SVPG's driving term is `grad J / alpha`.
    pub alpha: f64,
    pub prior: Prior,
    /// Every particle's learner: networks, buffer, batch, discount, schedule.
    pub ddpg: DdpgParams,
    pub exploration: Exploration,
    /// The agents see every env, in training and in evaluation, through
    /// stein-envs' `UnitBoxObservation` (bounded dimensions mapped onto
    /// `[-1, 1]`), as jsikyoon's agents see theirs through the same filter.
    pub unit_box_observations: bool,
}

impl OffPolicyParams {
    /// Checks every setting.
    pub fn check(&self) -> Result<ValidOffPolicyParams> {
        if self.particles == 0 {
            return Err(SvpgError::InvalidParam {
                name: "particles",
                reason: "must be at least 1".into(),
            });
        }
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return Err(SvpgError::InvalidParam {
                name: "alpha",
                reason: format!("must be positive and finite, got {}", self.alpha),
            });
        }
        if let Prior::Gaussian { std } = self.prior {
            if !(std.is_finite() && std > 0.0) {
                return Err(SvpgError::InvalidParam {
                    name: "prior",
                    reason: format!("a Gaussian prior's std must be positive, got {std}"),
                });
            }
        }
        if let Exploration::OrnsteinUhlenbeck { theta, sigma } = self.exploration {
            let valid = (0.0..=1.0).contains(&theta) && sigma.is_finite() && sigma >= 0.0;
            if !valid {
                return Err(SvpgError::InvalidParam {
                    name: "exploration",
                    reason: format!(
                        "Ornstein-Uhlenbeck noise needs theta in [0, 1] and sigma >= 0, got theta {theta}, sigma {sigma}"
                    ),
                });
            }
        }
        let ddpg = self.ddpg.check()?;
        Ok(ValidOffPolicyParams(self.clone(), ddpg))
    }
}

/// Validated [`OffPolicyParams`].
#[derive(Debug, Clone, PartialEq)]
pub struct ValidOffPolicyParams(OffPolicyParams, ValidDdpgParams);

impl ValidOffPolicyParams {
    pub fn get(&self) -> &OffPolicyParams {
        &self.0
    }
}

/// What one round of updates did, averaged over its learners.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoundStats {
    pub q_loss: f64,
    /// `-mean Q(s, mu(s))`.
    pub actor_loss: f64,
    /// Mean norm of the particles' directions.
    pub phi_norm: f64,
    pub kernel: KernelFacts,
}

/// SVPG, Independent or Joint over DDPG particles (see the module docs).
pub struct OffPolicySvpg<R: Repulsion = KernelRepulsion<Rbf>> {
    params: ValidOffPolicyParams,
    /// One learner per particle (one for Joint).
    learners: Vec<Ddpg>,
    /// Each learner's buffer.
    buffers: Vec<ReplayBuffer>,
    /// One env copy per particle (Joint: all feed the one learner).
    envs: Vec<Box<dyn Env>>,
    obs: Vec<Vec<f32>>,
    repulsion: R,
    rng: ChaCha8Rng,
    global_step: usize,
    episode_returns: Vec<f64>,
    /// Each copy's finished episodes: `(global step, return)`.
    episodes: Vec<Vec<(usize, f64)>>,
    /// Each copy's Ornstein-Uhlenbeck state (unused under Gaussian noise).
    noise: Vec<Vec<f32>>,
    reset_seed: u64,
}

/// The registered env `name`, seen through [`UnitBoxObservation`] when `unit_box`.
fn make_env(name: &str, unit_box: bool) -> Result<Box<dyn Env>> {
    let env = registry::make(name)?;
    Ok(if unit_box {
        Box::new(UnitBoxObservation::new(env)?)
    } else {
        env
    })
}

impl OffPolicySvpg {
    /// The method of `params` on the registered env `env_name`, every draw from
    /// `seed`, SVPG's kernel the RBF with the median bandwidth.
    pub fn new(env_name: &str, params: &ValidOffPolicyParams, seed: u64) -> Result<Self> {
        Self::with_repulsion(env_name, params, seed, KernelRepulsion::new(Rbf::default()))
    }
}

impl<R: Repulsion> OffPolicySvpg<R> {
    /// [`OffPolicySvpg::new`] with another repulsion.
    pub fn with_repulsion(
        env_name: &str,
        params: &ValidOffPolicyParams,
        seed: u64,
        repulsion: R,
    ) -> Result<Self> {
        let p = params.get();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let envs = (0..p.particles)
            .map(|_| make_env(env_name, p.unit_box_observations))
            .collect::<Result<Vec<_>>>()?;
        let (obs_dim, act_dim) = env_dims(envs[0].as_ref())?;
        let agents = if p.method == Method::Joint {
            1
        } else {
            p.particles
        };
        let mut learners = Vec::with_capacity(agents);
        let mut buffers = Vec::with_capacity(agents);
        for _ in 0..agents {
            learners.push(Ddpg::new(
                obs_dim,
                act_dim,
                &params.1,
                &mut rng,
                &Device::Cpu,
            )?);
            buffers.push(ReplayBuffer::new(
                obs_dim,
                act_dim,
                p.ddpg.q.replay_capacity,
            )?);
        }
        let reset_seed = rng.random();
        let mut run = OffPolicySvpg {
            params: params.clone(),
            learners,
            buffers,
            obs: vec![vec![0.0; obs_dim]; p.particles],
            envs,
            repulsion,
            rng,
            global_step: 0,
            episode_returns: vec![0.0; p.particles],
            episodes: vec![Vec::new(); p.particles],
            noise: vec![vec![0.0; act_dim]; p.particles],
            reset_seed,
        };
        for c in 0..p.particles {
            run.reset(c)?;
        }
        Ok(run)
    }

    /// Resets copy `c` with the next seed of its own sequence.
    fn reset(&mut self, c: usize) -> Result<()> {
        let episode = self.episodes[c].len() as u64;
        let seed = self
            .reset_seed
            .wrapping_add(c as u64)
            .wrapping_add(episode.wrapping_mul(self.envs.len() as u64));
        self.envs[c].reset_into(Some(seed), &mut self.obs[c])?;
        self.episode_returns[c] = 0.0;
        self.noise[c].fill(0.0);
        Ok(())
    }

    /// The learner copy `c` acts and learns for.
    fn learner_of(&self, c: usize) -> usize {
        if self.learners.len() == 1 {
            0
        } else {
            c
        }
    }

    /// The learners: `n` particles, or Joint's one agent.
    pub fn learners(&self) -> &[Ddpg] {
        &self.learners
    }

    /// Each learner's replay buffer.
    pub fn buffers(&self) -> &[ReplayBuffer] {
        &self.buffers
    }

    /// Env steps taken by each copy so far.
    pub fn global_step(&self) -> usize {
        self.global_step
    }

    /// Each copy's finished training episodes: `(global step, return)`.
    pub fn episodes(&self) -> &[Vec<(usize, f64)>] {
        &self.episodes
    }

    /// Each env copy's Ornstein-Uhlenbeck noise state `x_t` (zeros under
    /// Gaussian exploration).
    pub fn exploration_noise(&self) -> &[Vec<f32>] {
        &self.noise
    }

    /// The actors' flat parameters `[agents, P]`.
    pub fn actor_params(&self) -> Result<Tensor> {
        let rows: Vec<Tensor> = self
            .learners
            .iter()
            .map(|l| l.actor().network().params().detach())
            .collect();
        Ok(Tensor::cat(&rows, 0)?)
    }

    /// The Stein step's direction for the actors' ascent directions `grad_j`
    /// `[agents, P]` at the actors' current parameters (module docs, step 3).
    pub fn direction(&mut self, grad_j: Tensor) -> Result<(Tensor, KernelFacts)> {
        let p = self.params.get();
        let theta = self.actor_params()?;
        stein_step(
            p.method,
            &theta,
            grad_j,
            1.0,
            &mut self.repulsion,
            None,
            p.alpha,
            p.prior,
        )
    }

    /// One env step of every copy and, when due, its rounds of updates (see
    /// the module docs); the last round's figures if one ran.
    pub fn step(&mut self) -> Result<Option<RoundStats>> {
        let q = &self.params.get().ddpg.q;
        let (learning_starts, train_every) = (q.learning_starts, q.train_every.max(1));
        let (gradient_steps, batch_size) = (q.gradient_steps, q.batch_size);
        let act_dim = self.learners[0].critic().act_dim();
        let mut env_a = Vec::with_capacity(act_dim);
        let mut next = vec![0.0f32; self.obs[0].len()];
        let exploration = self.params.get().exploration;
        for c in 0..self.envs.len() {
            // 1. Act and store.
            let l = self.learner_of(c);
            let a: Vec<f32> = match exploration {
                Exploration::Gaussian if self.global_step < learning_starts => (0..act_dim)
                    .map(|_| self.rng.random_range(-1.0f32..1.0))
                    .collect(),
                Exploration::Gaussian => {
                    self.learners[l].action(&self.obs[c], true, &mut self.rng)?
                }
                Exploration::OrnsteinUhlenbeck { theta, sigma } => {
                    let mu = self.learners[l].action(&self.obs[c], false, &mut self.rng)?;
                    let x = &mut self.noise[c];
                    for xd in x.iter_mut() {
                        let z: f32 = self.rng.sample(StandardNormal);
                        *xd += -(theta as f32) * *xd + sigma as f32 * z;
                    }
                    mu.iter()
                        .zip(x.iter())
                        .map(|(m, xd)| (m + xd).clamp(-1.0, 1.0))
                        .collect()
                }
            };
            to_env_action(self.envs[c].action_space(), &a, &mut env_a);
            let info = self.envs[c].step_into(Action::Continuous(&env_a), &mut next)?;
            self.buffers[l].push(&self.obs[c], &a, info.reward as f32, &next, info.terminated)?;
            self.episode_returns[c] += info.reward;
            std::mem::swap(&mut self.obs[c], &mut next);
            if info.done() {
                let ret = self.episode_returns[c];
                self.episodes[c].push((self.global_step + 1, ret));
                self.reset(c)?;
            }
        }
        self.global_step += 1;
        let due =
            self.global_step >= learning_starts && self.global_step.is_multiple_of(train_every);
        if !due {
            return Ok(None);
        }
        let mut last = None;
        for _ in 0..gradient_steps {
            last = Some(self.round(batch_size)?);
        }
        Ok(last)
    }

    /// One round of updates: steps 2 to 4 of the module docs, for every
    /// learner (Joint's one agent once per env copy).
    fn round(&mut self, batch: usize) -> Result<RoundStats> {
        let joint = self.learners.len() == 1 && self.envs.len() > 1;
        let repeats = if joint { self.envs.len() } else { 1 };
        let (mut q_loss, mut actor_loss, mut phi_norm, mut count) = (0.0, 0.0, 0.0, 0usize);
        let mut kernel = KernelFacts {
            bandwidth: f64::NAN,
            mean_kernel: 0.0,
        };
        for _ in 0..repeats {
            // 2. Each critic's Bellman step and each actor's ascent direction.
            let mut rows = Vec::with_capacity(self.learners.len());
            for (l, learner) in self.learners.iter_mut().enumerate() {
                let sample = self.buffers[l].sample(batch, &mut self.rng)?;
                let (stats, loss_grad) =
                    learner.critic_step_and_actor_gradient(&sample, &mut self.rng)?;
                q_loss += stats.q_loss;
                actor_loss += stats.actor_loss;
                rows.push(loss_grad.neg()?);
            }
            let grad_j = Tensor::cat(&rows, 0)?;
            // 3. The Stein step.
            let (phi, facts) = self.direction(grad_j)?;
            kernel = facts;
            // 4. Adam ascent on each particle's row of phi.
            for (i, learner) in self.learners.iter_mut().enumerate() {
                let row = phi.narrow(0, i, 1)?;
                let norm = row.sqr()?.sum_all()?.to_scalar::<f32>()?.sqrt() as f64;
                if !norm.is_finite() {
                    return Err(SvpgError::NonFinite(format!(
                        "the direction of particle {i} at step {}",
                        self.global_step
                    )));
                }
                phi_norm += norm;
                learner.step_actor(&row.neg()?)?;
                count += 1;
            }
        }
        let c = count.max(1) as f64;
        Ok(RoundStats {
            q_loss: q_loss / c,
            actor_loss: actor_loss / c,
            phi_norm: phi_norm / c,
            kernel,
        })
    }

    /// Each agent's mean return over `episodes` deterministic episodes (`mu(s)`
    /// without noise) on a fresh copy of the env (seen as in training),
    /// episode `k` reset with seed `seed + k` (stein-sql's `evaluate_in`).
    pub fn evaluate(&mut self, episodes: usize, seed: u64) -> Result<Vec<f64>> {
        let mut env = make_env(self.envs[0].name(), self.params.get().unit_box_observations)?;
        let opts = EvalOptions {
            episodes,
            seed,
            start_state: None,
            record_paths: false,
        };
        let mut out = Vec::with_capacity(self.learners.len());
        for learner in &self.learners {
            let eps = evaluate_in(learner, env.as_mut(), &opts, &mut self.rng)?;
            out.push(eps.iter().map(|e| e.ret).sum::<f64>() / episodes.max(1) as f64);
        }
        Ok(out)
    }
}
