//! Policy gradients for steinrl.
//!
//! * [`Collector`]: rollouts of an ensemble of `n` policies on a `VecEnv` of `n
//!   * E` copies, all stepping together with one forward per step.
//! * [`returns`]: discounted returns and GAE that bootstrap at truncation (from
//!   `final_obs`) and not at termination.
//! * [`PolicyGradient`]: from a rollout and the policy's outputs, the surrogate
//!   losses whose gradient is the estimator, and the critic's loss. Implemented
//!   by the validated parameters of REINFORCE, A2C and PPO ([`params`]).
//! * [`algorithm`]: the update, [`particle_policy_gradients`] (every particle's
//!   policy gradient as one `[n, P]` tensor, for SVPG), the training loop with
//!   CleanRL's metric names to CSV, one-call `train_a2c` / `train_ppo` /
//!   `train_reinforce`, and [`evaluate`].
//!
//! ```no_run
//! use stein_pg::{train_a2c, A2cParams};
//!
//! let params = A2cParams::default().check()?;
//! let report = train_a2c("CartPole-v1", &params, 0, 50_000, None)?;
//! println!("mean of the last 10 returns: {}", report.mean_last_returns(10));
//! # Ok::<(), stein_pg::PgError>(())
//! ```

pub mod agent;
pub mod algorithm;
pub mod error;
pub mod estimator;
#[cfg(feature = "experiments")]
pub mod experiments;
pub mod metrics;
pub mod params;
pub mod returns;
pub mod rollout;

pub use agent::{
    mean_bound_penalty, ActBuffers, ActionKind, Agent, AgentSpec, MeanBound, PolicyOutputs,
    WeightInit,
};
pub use algorithm::{
    agent_checkpoint, apply_gradients, evaluate, evaluation_starts, for_each_minibatch,
    load_agent_into, particle_policy_gradients, restore_agent, rollout_tensors, save_agent, train,
    train_a2c, train_on, train_ppo, train_reinforce, update, AgentOptim, ParticleGradients,
    RolloutTensors, TrainReport, UpdateStats,
};
pub use error::{PgError, Result};
pub use estimator::{
    normalize_rows, normalize_rows_weighted, Batch, Losses, PolicyGradient, Targets,
};
pub use metrics::{binned_returns, Metric, MetricsCsv};
pub use params::{
    A2cParams, PpoParams, ReinforceParams, RunParams, ValidA2cParams, ValidPpoParams,
    ValidReinforceParams,
};
pub use returns::{discounted_returns, gae};
pub use rollout::{Collector, EpisodeEnd, Rollout, RolloutTimes};

/// The README's example, compiled (and run) as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
