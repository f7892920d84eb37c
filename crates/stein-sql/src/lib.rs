//! Soft Q-learning (Haarnoja, Tang, Abbeel & Levine 2017, arXiv 1702.08165)
//! with an amortized SVGD sampler, and DDPG and soft actor-critic (Haarnoja et
//! al. 2018, arXiv 1812.05905) on the same Q network, buffer and loop.
//!
//! * [`params`]: [`SqlParams`] with two named presets, [`SqlParams::paper`] and
//!   [`SqlParams::code`] (each value with its source), the multigoal settings,
//!   [`DdpgParams`], [`SacParams`] (the SAC paper's Table 1); [`QParams`] is
//!   what the learners share.
//! * [`presets`]: the experiments' recipes (multigoal, Pendulum-v1, the
//!   swimmer, and rl-zoo's SAC on Pendulum-v1), each defined once.
//! * [`algorithm`]: [`Sql`], the training step top to bottom: the soft value by
//!   importance sampling, the soft Bellman step, the sampler's amortized SVGD step
//!   ([`policy_direction`], [`sampler_step`]).
//! * [`value`]: [`soft_value`] (logsumexp, stable for large Q).
//! * [`nets`]: the Q network with its target ([`Critic`]), the sampler and the
//!   deterministic actor ([`Policy`]), SAC's tanh-Gaussian actor
//!   ([`TanhGaussianPolicy`]).
//! * [`ddpg`]: [`Ddpg`], the paper's unimodal baseline.
//! * [`sac`]: [`Sac`], soft actor-critic with twin critics and a learned
//!   temperature, its training step top to bottom.
//! * [`train`](mod@train): the off-policy loop: replay buffer, evaluation rollouts,
//!   metrics CSV, checkpoints and exact resume.
//!
//! Built on stein-kernels (the cross-form RBF kernel with the median bandwidth),
//! stein-ops (the SVGD direction and the amortized surrogate), stein-nn (MLPs,
//! Adam, the replay buffer, checkpoints) and stein-envs.

pub mod algorithm;
pub mod ddpg;
pub mod error;
#[cfg(feature = "experiments")]
pub mod experiments;
pub mod nets;
pub mod params;
pub mod presets;
pub mod sac;
pub mod train;
pub mod value;

pub use algorithm::{grad_log_p, policy_direction, sampler_step, sql_kernel, Sql, SqlStats};
pub use ddpg::{Ddpg, DdpgStats};
pub use error::{Result, SqlError};
pub use nets::{ActionValue, BellmanStats, Critic, Policy, TanhGaussianPolicy};
pub use params::{
    DdpgParams, QParams, SacParams, SqlParams, TargetUpdate, ValidDdpgParams, ValidSacParams,
    ValidSqlParams,
};
pub use sac::{temperature_loss, Sac, SacStats};
pub use train::{
    env_dims, episode_seed, evaluate, evaluate_in, to_env_action, train, train_observed,
    EpisodeProgress, EvalEpisode, EvalOptions, EvalPoint, Learner, RunConfig, TrainReport,
    EVAL_SEED_STRIDE,
};
pub use value::{logsumexp_last, soft_value, uniform_actions};

/// The README's example, compiled (and run) as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
