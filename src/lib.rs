//! steinrl: Stein variational methods and the reinforcement learning built on them.
//!
//! This facade re-exports the workspace's crates; depend on a single crate to take
//! only what you need.
//!
//! * [`kernels`] (`stein-kernels`): RBF and IMQ kernels, median-heuristic bandwidths,
//!   Stein kernels.
//! * [`ops`] (`stein-ops`): SVGD, KSD, amortized SVGD, targets.
//! * [`envs`] (`stein-envs`): Gymnasium-faithful environments and the papers' tasks.

pub use stein_envs as envs;
pub use stein_kernels as kernels;
pub use stein_ops as ops;
