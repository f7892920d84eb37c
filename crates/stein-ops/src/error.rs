//! The error type of stein-ops.

/// Everything that can go wrong in a Stein operator or a target.
#[derive(Debug, thiserror::Error)]
pub enum OpsError {
    /// An error raised inside candle.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// An error of the kernel.
    #[error("kernel: {0}")]
    Kernel(#[from] stein_kernels::KernelError),
    /// A tensor of the wrong shape.
    #[error("{what}: expected shape {expected}, got {got:?}")]
    Shape {
        what: &'static str,
        expected: String,
        got: Vec<usize>,
    },
    /// A NaN or infinity, with where it arose.
    #[error("non-finite value in {what} (flat index {index})")]
    NonFinite { what: &'static str, index: usize },
    /// A parameter outside its range.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParam { name: &'static str, reason: String },
    /// A data set that cannot be used as asked.
    #[error("data: {0}")]
    Data(String),
}

/// Result alias of stein-ops.
pub type Result<T> = std::result::Result<T, OpsError>;

/// Fails with [`OpsError::NonFinite`] naming `what` if `t` holds a NaN or infinity.
pub fn check_finite(t: &candle_core::Tensor, what: &'static str) -> Result<()> {
    let v = t
        .flatten_all()?
        .to_dtype(candle_core::DType::F64)?
        .to_vec1::<f64>()?;
    match v.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(OpsError::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// Fails with [`OpsError::InvalidParam`] unless `v` is positive and finite.
pub fn check_positive(v: f64, name: &'static str) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(OpsError::InvalidParam {
            name,
            reason: format!("must be positive and finite, got {v}"),
        })
    }
}
