//! Stein operators.
//!
//! * [`Score`] and [`LogDensity`]: `grad log p` on a batch; any log density written
//!   with candle ops gets its score by autodiff.
//! * [`svgd_direction`] (pure) and [`SvgdSampler`] (optimizer, step size, temperature,
//!   annealing, switches for the driving and repulsive terms).
//! * [`ksd()`] and [`ksd_test`]: kernelized Stein discrepancy and its bootstrap test.
//! * [`AmortizedSvgd`]: train a network to sample by backpropagating `phi`.
//! * [`targets`]: Gaussians, mixtures, Bayesian logistic regression, a Bayesian
//!   neural network.
//!
//! ```
//! use candle_core::{DType, Device};
//! use rand::SeedableRng;
//! use stein_kernels::Rbf;
//! use stein_ops::{rng::normal, targets::Gaussian, Optimizer, Schedule, SvgdParams, SvgdSampler};
//! # fn main() -> Result<(), stein_ops::OpsError> {
//! let target = Gaussian::new(vec![1.0, -1.0], vec![vec![1.0, 0.3], vec![0.3, 0.5]])?;
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
//! let x0 = normal(&mut rng, &[50, 2], 0.0, 1.0, DType::F64, &Device::Cpu)?;
//! let params = SvgdParams { step_size: Schedule::Constant(0.05), ..Default::default() };
//! let mut svgd = SvgdSampler::new(params, Rbf::default())?;
//! let x = svgd.run(x0, &target, 500, |_, _| Ok(()))?;
//! let mean = x.mean(0)?.to_vec1::<f64>()?;
//! assert!((mean[0] - 1.0).abs() < 0.1 && (mean[1] + 1.0).abs() < 0.1);
//! # Ok(()) }
//! ```

pub mod amortized;
pub mod error;
#[cfg(feature = "experiments")]
pub mod experiments;
pub mod ksd;
pub mod optim;
pub mod rng;
pub mod schedule;
pub mod score;
pub mod svgd;
pub mod targets;

pub use amortized::{amortized_surrogate, AmortizedSvgd};
pub use error::{OpsError, Result};
pub use ksd::{ksd, ksd_test, KsdTest, Statistic};
pub use optim::{Ascent, Optimizer};
pub use schedule::Schedule;
pub use score::{autodiff_score, LogDensity, Score};
pub use svgd::{
    svgd_direction, svgd_direction_cross, Direction, StepStats, SvgdParams, SvgdSampler, Terms,
};
