//! The error type of stein-kernels.

use candle_core::DType;

/// Everything that can go wrong when evaluating a kernel.
#[derive(Debug, thiserror::Error)]
pub enum KernelError {
    /// An error raised inside candle.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// A tensor of the wrong rank or size.
    #[error("{what}: expected shape {expected}, got {got:?}")]
    Shape {
        what: &'static str,
        expected: String,
        got: Vec<usize>,
    },
    /// A dtype other than f32 and f64.
    #[error("{what}: dtype {dtype:?} is not supported (use f32 or f64)")]
    DType { what: &'static str, dtype: DType },
    /// Two tensors that must share a dtype do not.
    #[error("{what}: dtypes differ ({left:?} vs {right:?})")]
    DTypeMismatch {
        what: &'static str,
        left: DType,
        right: DType,
    },
    /// A NaN or infinity in an input.
    #[error("{what}: non-finite value at batch {batch}, particle {particle}")]
    NonFinite {
        what: &'static str,
        batch: usize,
        particle: usize,
    },
    /// The median heuristic needs at least two particles.
    #[error("median bandwidth needs at least {needed} particles, got {n}")]
    TooFewParticles { n: usize, needed: usize },
    /// The bandwidth came out non-positive or non-finite.
    #[error("bandwidth must be positive and finite, got {h} ({detail})")]
    NonPositiveBandwidth { h: f64, detail: String },
    /// A kernel or bandwidth parameter outside its range.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParam { name: &'static str, reason: String },
}

/// Result alias of stein-kernels.
pub type Result<T> = std::result::Result<T, KernelError>;
