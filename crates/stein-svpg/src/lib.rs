//! Stein variational policy gradient (Liu, Ramachandran, Liu & Peng 2017,
//! arXiv 1704.02399) over any [`stein_pg::PolicyGradient`] and any particle
//! [`Repulsion`].
//!
//! * [`params`]: [`SvpgParams`] with the paper's defaults and their sources,
//!   checked into [`ValidSvpgParams`]; the [`Method`] (SVPG, or the paper's
//!   Independent and Joint baselines, all from the same code path), the
//!   temperature schedule, the bandwidth strategy, the [`Prior`].
//! * [`algorithm`]: [`Svpg`], the training step readable top to bottom, and the
//!   pure [`svpg_direction`].
//! * [`repulsion`]: the [`Repulsion`] trait (kernel matrix and repulsive term of
//!   the flat policy parameters), [`KernelRepulsion`] over a stein-kernels
//!   kernel (RBF by default), [`NoInteraction`].
//! * [`presets`]: the paper's recipes whole, [`presets::stated`] and
//!   [`presets::released`], for any task of the env registry.
//! * [`checkpoint`]: save a run, resume it bit for bit
//!   ([`Svpg::run_resumable`]).
//! * [`metrics`]: one CSV row per iteration.
//!
//! Only the policy parameters get the Stein update; critics train on their own
//! losses and never enter the kernel.

pub mod algorithm;
pub mod checkpoint;
pub mod error;
#[cfg(feature = "experiments")]
pub mod experiments;
pub mod metrics;
pub mod offpolicy;
pub mod params;
pub mod presets;
pub mod repulsion;

pub use algorithm::{
    prior_score, stein_step, svpg_direction, IterationStats, KernelFacts, StepTimes, Svpg,
};
pub use error::{Result, SvpgError};
pub use metrics::IterationCsv;
pub use offpolicy::{
    Exploration, OffPolicyParams, OffPolicySvpg, RoundStats, ValidOffPolicyParams,
};
pub use params::{Method, Objective, Prior, SampleBudget, Sampling, SvpgParams, ValidSvpgParams};
pub use presets::{AnyEstimator, Estimator, Preset, Recipe};
pub use repulsion::{KernelRepulsion, NoInteraction, Repulsion, RepulsionInput, RepulsionTerms};

/// The README's example, compiled (and run) as a doctest.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
