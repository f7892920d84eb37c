//! An experiment as a trait: one grid of typed configs over the sweep's
//! seeds, a cell run from a config and a seed, and a report from the cells.
//!
//! This is the shape most experiments have, and the one a user with an
//! algorithm of their own starts from (`crates/stein-pg/examples/own_estimator.rs`).
//! [`run_grid`] runs it through [`RunCtx::over_grid`], so its cells are
//! stored, resumed, sharded and merged like any other; an experiment with
//! several grids writes its `run` against the [`RunCtx`] directly.

use crate::error::{Result, SweepError};
use crate::experiment::{Outcome, Profile};
use crate::sweep::RunCtx;
use rand_chacha::ChaCha8Rng;
use serde::de::DeserializeOwned;
use serde::Serialize;

/// One grid of configs x seeds (see the module docs).
pub trait GridExperiment: Sync {
    /// Everything a cell depends on besides its label and seed: its
    /// serialised form is part of the cell's key.
    type Config: Serialize + Sync;
    /// What one cell returns, stored as JSON and read back.
    type Cell: Serialize + DeserializeOwned + Send;
    /// The labelled configs of `profile`, in the order of the report.
    fn configs(&self, profile: Profile) -> Result<Vec<(String, Self::Config)>>;
    /// One cell: `config` at `seed`, drawing from `rng` (keyed by the
    /// experiment and the label, on stream `seed`).
    fn cell(&self, config: &Self::Config, seed: u64, rng: &mut ChaCha8Rng) -> Result<Self::Cell>;
    /// The outcome from `cells[config][seed]` (seeds in the order of `ctx.seeds`).
    fn report(
        &self,
        ctx: &RunCtx,
        configs: &[(String, Self::Config)],
        cells: &[Vec<Self::Cell>],
    ) -> Result<Outcome>;
}

/// Runs `experiment`'s grid over the sweep's seeds and reports it; an
/// [`Experiment`](crate::Experiment)'s `run` is `|ctx| run_grid(&MINE, ctx)`.
pub fn run_grid<E: GridExperiment>(experiment: &E, ctx: &RunCtx) -> Result<Outcome> {
    let configs = experiment.configs(ctx.profile)?;
    ctx.progress
        .set_length((configs.len() * ctx.seeds.len()) as u64);
    let cells = ctx.over_grid(&configs, |label, seed, rng| {
        let (_, config) = configs
            .iter()
            .find(|(l, _)| l == label)
            .ok_or_else(|| SweepError::Sweep(format!("{}: no config `{label}`", ctx.name)))?;
        let cell = experiment.cell(config, seed, rng)?;
        ctx.progress.inc(1);
        Ok(cell)
    })?;
    experiment.report(ctx, &configs, &cells)
}
