//! The sweep engine behind `cargo xtask reproduce`: experiments run as cells
//! (experiment x config x seed), each stored as one JSON file, in parallel,
//! resumed, sharded and merged, and turned into reports and plots.
//!
//! An experiment is a name, a description, the result it reproduces and a
//! `run` that asks the [`RunCtx`] for its cells and aggregates them into an
//! [`Outcome`]. A program registers its experiments in a [`Registry`] and
//! hands it to [`cli::main`]; `cargo xtask` is that program with the
//! library's experiments, and a user's binary can be the same with its own
//! beside them. The engine knows no experiment and no algorithm: it depends on
//! the foundation crates only for atomic writes (stein-nn), the seed bound
//! shared with evaluation seeds (stein-envs) and the numeric paths it records
//! (stein-nn, stein-kernels).

pub mod bench;
mod cell_json;
pub mod cli;
pub mod error;
pub mod experiment;
pub mod grid;
mod hash;
pub mod manifest;
pub mod migrate;
pub mod numeric;
pub mod plot;
pub mod report;
pub mod seeds;
pub mod store;
pub mod sweep;

pub use cli::{main, Registry};
pub use error::{Result, SweepError};
pub use experiment::{mean_std, Finished, Metric, Op, Outcome, Profile, Table, Threshold};
pub use grid::{run_grid, GridExperiment};
pub use numeric::NumericPath;
pub use seeds::SeedSet;
pub use sweep::{cell_key, name_key, seeded_rng, Experiment, Policy, RunCtx, Shard, Sweep};
