//! Hyperparameters with the paper's defaults and their sources, checked when
//! built (`SvpgParams::check() -> Result<ValidSvpgParams>`).
//!
//! Source: Liu, Ramachandran, Liu & Peng 2017, "Stein Variational Policy
//! Gradient" (UAI 2017, arXiv 1704.02399), section 5: alpha = 10,
//! n = 16 agents, m = 10,000 samples per agent per iteration, Adam, a Gaussian
//! MLP policy 100-50-25 tanh with a state-independent log-std, the RBF kernel on
//! the flattened policy parameters with `h = med / log(n + 1)`. Where the paper
//! is silent (learning rates, the critic's architecture) the values are ours and
//! say so.

use stein_kernels::{Bandwidth, MedianHeuristic};
use stein_nn::{Activation, AdamParams};
use stein_ops::Schedule;
use stein_pg::AgentSpec;

use crate::error::{Result, SvpgError};

fn bad<T>(name: &'static str, reason: impl Into<String>) -> Result<T> {
    Err(SvpgError::InvalidParam {
        name,
        reason: reason.into(),
    })
}

/// Which of the paper's three methods to run; all share one code path.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// `n` particles moved by the SVGD direction (the paper's method).
    #[default]
    Svpg,
    /// `n` agents with no interaction: `phi_i = grad J(theta_i)`, ordinary
    /// gradient ascent (the paper's "Independent" baseline).
    Independent,
    /// One agent with `n * m` samples per iteration (the paper's "Joint").
    Joint,
}

impl Method {
    /// Short name for reports (`"svpg"`, `"independent"`, `"joint"`).
    pub fn name(self) -> &'static str {
        match self {
            Method::Svpg => "svpg",
            Method::Independent => "independent",
            Method::Joint => "joint",
        }
    }

    /// The paper's name for plots and prose (`"SVPG"`, `"Independent"`,
    /// `"Joint"`).
    pub fn label(self) -> &'static str {
        match self {
            Method::Svpg => "SVPG",
            Method::Independent => "Independent",
            Method::Joint => "Joint",
        }
    }
}

/// The prior `q0` over policy parameters.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Prior {
    /// `grad log q0 = 0` (the paper's default).
    #[default]
    Flat,
    /// `q0 = N(0, std^2 I)`: `grad log q0(theta) = -theta / std^2`.
    Gaussian { std: f64 },
}

/// How each iteration's samples are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sampling {
    /// Every iteration resets all env copies (seeds drawn from the run's RNG)
    /// and runs `num_steps` steps: rllab's batch sampler, which the paper used,
    /// with `num_steps` the task's horizon. Between iterations the run's state
    /// is the particles, the optimizers and the RNG, so a checkpoint holds all
    /// of it and a resumed run is bit-identical to an uninterrupted one.
    #[default]
    FreshEpisodes,
    /// As `FreshEpisodes`, but only each copy's first episode enters the
    /// estimate (`Rollout::keep_first_episodes`): every path is whole, run to
    /// its end or to the horizon, as rllab's batch sampler collects them
    /// (`whole_paths`, its default). `FreshEpisodes` restarts a copy whose
    /// episode ended and the iteration's end cuts the restarted one, so its
    /// last returns miss what follows (without a critic, a penalty for leaving
    /// the track that comes after the cut). rllab tops the batch up with more
    /// whole paths (`WholePaths`); here a batch with early ends is smaller
    /// instead. Checkpoints as `FreshEpisodes`.
    CompletePaths,
    /// As `CompletePaths`, but each particle keeps its copies' first episodes
    /// in copy order only until they hold `min_samples` samples
    /// (`Rollout::keep_first_episodes_until`): rllab's batch sampler, whole
    /// paths one after another until the batch is full. Give it more copies
    /// (`num_envs`) than `min_samples` needs when no episode ends early, so
    /// that an agent whose episodes end early still fills its batch.
    /// `min_samples` is per particle, like `num_envs`: Joint's one agent fills
    /// `num_particles` times as many ([`ValidSvpgParams::budget`]).
    WholePaths { min_samples: usize },
    /// Env copies run on across iterations (A2C-style n-step rollouts of
    /// `num_steps` steps). Episodes in progress live inside the envs, which do
    /// not snapshot, so such a run cannot be checkpointed.
    Continuing,
}

/// Which objective's gradient `grad J` the temperature divides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Objective {
    /// The paper's `J`: the expected return of a trajectory of `num_steps`
    /// steps. The estimators' surrogates are means over samples, so their
    /// gradient is scaled by `num_steps` (`grad J = T * grad mean`), which
    /// puts `alpha` on the paper's scale.
    #[default]
    Return,
    /// The estimator's per-sample surrogate as it is (`alpha` then sits
    /// `num_steps` times lower than the paper's).
    PerSample,
}

/// SVPG's settings (see the module docs for the sources).
#[derive(Debug, Clone, PartialEq)]
pub struct SvpgParams {
    pub method: Method,
    /// Particles (agents) `n`; Joint runs one agent with all their samples.
    pub num_particles: usize,
    /// Env copies per particle `E`.
    pub num_envs: usize,
    /// Steps per copy per iteration `T`; `m = E * T` samples per particle.
    pub num_steps: usize,
    /// Fresh episodes each iteration, or continuing env copies.
    pub sampling: Sampling,
    /// Temperature `alpha` of the driving term `grad J / alpha` over
    /// iterations (paper: 10; annealing suggested, the authors' code has linear
    /// and log-linear schedules, off by default).
    pub alpha: Schedule,
    /// The scale of `grad J` that `alpha` divides.
    pub objective: Objective,
    /// Bandwidth of the RBF kernel on the flattened policy parameters (default
    /// the paper's `med / log(n + 1)`; the authors' code uses scale 0.5).
    pub bandwidth: Bandwidth,
    pub prior: Prior,
    /// Adam on the SVGD direction (ascent). Paper: Adam; lr not stated, ours.
    pub policy_adam: AdamParams,
    /// Adam on the critic's own loss (ours).
    pub critic_adam: AdamParams,
    /// Per-particle L2 clip of the policy gradient (before the kernel) and,
    /// separately, of the critic gradient. Paper: none.
    pub max_grad_norm: Option<f64>,
    /// Actor and critic architecture.
    pub agent: AgentSpec,
}

impl Default for SvpgParams {
    /// The paper's settings (16 agents x 10,000 samples, alpha 10, 100-50-25
    /// tanh Gaussian policy); `num_envs` x `num_steps` = 20 x 500 is our split
    /// of the 10,000 samples (500 is the paper's maximum trajectory length).
    fn default() -> Self {
        Self {
            method: Method::Svpg,
            num_particles: 16,
            num_envs: 20,
            num_steps: 500,
            sampling: Sampling::FreshEpisodes,
            alpha: Schedule::Constant(10.0),
            objective: Objective::Return,
            bandwidth: Bandwidth::default(),
            prior: Prior::Flat,
            policy_adam: AdamParams::with_lr(1e-3),
            critic_adam: AdamParams::with_lr(1e-3),
            max_grad_norm: None,
            agent: AgentSpec {
                actor_hidden: vec![100, 50, 25],
                critic_hidden: vec![100, 50, 25],
                activation: Activation::Tanh,
                critic: false,
                log_std_init: 0.0,
                actor_output_gain: 0.01,
                actor_output_activation: Activation::Identity,
                mean_bound: None,
                weight_init: stein_pg::WeightInit::Orthogonal,
            },
        }
    }
}

impl SvpgParams {
    /// The paper's settings at the scale the SVPG authors' released code runs
    /// them (`largelymfs/svpg_REINFORCE` on GitHub, `vpg_multi_stein.py`):
    /// `grad J` is the estimator's surrogate gradient as it is, a mean over
    /// samples ([`Objective::PerSample`]; rllab's surrogate is
    /// `-mean(log pi * A)`), so `alpha = 10` divides the per-sample gradient,
    /// and the bandwidth is `med / (2 log(n + 1))` (median scale 0.5). Under
    /// [`Objective::Return`] the driving term is `num_steps` (500) times
    /// larger and the repulsion barely acts; docs/stein-svpg.md has the
    /// measurements.
    pub fn code() -> Self {
        Self {
            objective: Objective::PerSample,
            bandwidth: Bandwidth::Median(MedianHeuristic {
                scale: 0.5,
                ..MedianHeuristic::default()
            }),
            ..Self::default()
        }
    }

    /// rllab's batch sampler on these settings: whole paths until each
    /// particle has `num_envs x num_steps` samples ([`Sampling::WholePaths`]),
    /// drawn from twice as many env copies, so that the batch can be topped
    /// up with whole paths as rllab's sampler does.
    pub fn with_whole_paths(mut self) -> Self {
        self.sampling = Sampling::WholePaths {
            min_samples: self.num_envs * self.num_steps,
        };
        self.num_envs *= 2;
        self
    }

    /// Small settings for cartpole balancing (ours, for tests and examples):
    /// 4 particles x 8 copies x 5 continuing steps, 64-64 tanh, Adam 7e-4
    /// (SB3's A2C rate), gradient clip 0.5 as SB3's A2C.
    pub fn small() -> Self {
        Self {
            num_particles: 4,
            num_envs: 8,
            num_steps: 5,
            sampling: Sampling::Continuing,
            policy_adam: AdamParams {
                lr: 7e-4,
                eps: 1e-5,
                ..AdamParams::default()
            },
            critic_adam: AdamParams {
                lr: 7e-4,
                eps: 1e-5,
                ..AdamParams::default()
            },
            max_grad_norm: Some(0.5),
            agent: AgentSpec::default(),
            ..Self::default()
        }
    }

    /// Checks every setting.
    pub fn check(&self) -> Result<ValidSvpgParams> {
        if self.num_particles == 0 || self.num_envs == 0 || self.num_steps == 0 {
            return bad("num_particles/num_envs/num_steps", "must be positive");
        }
        if self.method == Method::Svpg && self.num_particles < 2 {
            return bad("num_particles", "SVPG needs at least 2 particles");
        }
        self.alpha.validate("alpha", true)?;
        self.bandwidth.validate()?;
        if let Prior::Gaussian { std } = self.prior {
            if !(std.is_finite() && std > 0.0) {
                return bad("prior", format!("Gaussian std must be positive, got {std}"));
            }
        }
        self.policy_adam.check()?;
        self.critic_adam.check()?;
        if let Some(m) = self.max_grad_norm {
            if !(m.is_finite() && m > 0.0) {
                return bad("max_grad_norm", format!("must be positive, got {m}"));
            }
        }
        if !self.agent.log_std_init.is_finite() || !self.agent.actor_output_gain.is_finite() {
            return bad("agent", "log_std_init and actor_output_gain must be finite");
        }
        Ok(ValidSvpgParams(self.clone()))
    }
}

/// Validated [`SvpgParams`].
#[derive(Debug, Clone, PartialEq)]
pub struct ValidSvpgParams(SvpgParams);

impl ValidSvpgParams {
    pub fn get(&self) -> &SvpgParams {
        &self.0
    }

    /// What each agent of the ensemble samples per iteration: the one rule
    /// for a method's sample budget. The per-particle settings (`num_envs`,
    /// `WholePaths`' `min_samples`) describe one of the paper's `n` agents;
    /// Joint's one agent stands for all `n`, so each of its per-agent
    /// figures is `n` times one particle's (the SVPG authors' Joint is one
    /// policy on `batch_size * num_of_agents` samples). So under every
    /// sampler the samples that carry weight in Joint's loss equal the sum
    /// over Independent's and SVPG's agents (up to where whole paths end).
    pub fn budget(&self) -> SampleBudget {
        let p = &self.0;
        // (agents in the ensemble, particles each agent stands for)
        let (agents, stands_for) = match p.method {
            Method::Joint => (1, p.num_particles),
            Method::Svpg | Method::Independent => (p.num_particles, 1),
        };
        SampleBudget {
            agents,
            envs_per_agent: p.num_envs * stands_for,
            steps: p.num_steps,
            whole_path_samples: match p.sampling {
                Sampling::WholePaths { min_samples } => Some(min_samples * stands_for),
                _ => None,
            },
        }
    }

    /// Agents in the ensemble: 1 for Joint, else `num_particles`.
    pub fn agents(&self) -> usize {
        self.budget().agents
    }

    /// Env copies per agent: Joint's one agent gets every particle's copies.
    pub fn envs_per_agent(&self) -> usize {
        self.budget().envs_per_agent
    }

    /// Env steps per iteration (the same for all three methods).
    pub fn steps_per_iteration(&self) -> usize {
        self.0.num_particles * self.0.num_envs * self.0.num_steps
    }
}

/// Each ensemble agent's samples per iteration ([`ValidSvpgParams::budget`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct SampleBudget {
    /// Agents in the ensemble: 1 for Joint, else `num_particles`.
    pub agents: usize,
    /// Env copies per agent, each run for `steps` steps.
    pub envs_per_agent: usize,
    pub steps: usize,
    /// Under [`Sampling::WholePaths`], the samples each agent's whole paths
    /// fill before the batch is closed (the last path runs to its end);
    /// `None` under the other samplers, where every kept path counts.
    pub whole_path_samples: Option<usize>,
}
