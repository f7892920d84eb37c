//! SVGD's and the Bayesian models' experiments for the sweep engine.

pub mod bayes;
pub mod svgd;

/// The experiments of this crate, in the order `list` shows them.
pub fn experiments() -> Vec<stein_sweep::Experiment> {
    let mut all = svgd::experiments();
    all.extend(bayes::experiments());
    all
}

impl From<crate::OpsError> for stein_sweep::SweepError {
    fn from(e: crate::OpsError) -> Self {
        stein_sweep::SweepError::Library(format!("stein-ops: {e}"))
    }
}
