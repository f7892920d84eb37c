//! Targets for SVGD: Gaussians and mixtures, Bayesian logistic regression and a
//! Bayesian neural network on real data.

pub mod bnn;
pub mod data;
pub mod gaussian;
pub mod logreg;

pub use bnn::{bnn_evaluate, Bnn, BnnBatch};
pub use data::{Dataset, Standardizer};
pub use gaussian::{Gaussian, GaussianMixture};
pub use logreg::{BayesLogReg, LogRegBatch};
