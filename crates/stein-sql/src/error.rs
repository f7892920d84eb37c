//! The crate's error type.

/// Errors of stein-sql.
#[derive(Debug, thiserror::Error)]
pub enum SqlError {
    #[error(transparent)]
    Nn(#[from] stein_nn::NnError),
    #[error("kernel: {0}")]
    Kernel(#[from] stein_kernels::KernelError),
    #[error("ops: {0}")]
    Ops(#[from] stein_ops::OpsError),
    #[error(transparent)]
    Env(#[from] stein_envs::EnvError),
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// A hyperparameter outside its domain.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParam { name: &'static str, reason: String },
    /// Inputs of inconsistent shapes.
    #[error("shape mismatch in {context}: expected {expected}, got {got}")]
    Shape {
        context: &'static str,
        expected: String,
        got: String,
    },
    /// An environment this crate cannot train on (e.g. a discrete action space).
    #[error("environment {env}: {reason}")]
    UnsupportedEnv { env: String, reason: String },
    /// A NaN or infinity, with where it arose.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// A run folder's saved state that cannot be resumed from.
    #[error("resume from {path}: {reason}")]
    Resume { path: String, reason: String },
    /// Reading or writing a file failed.
    #[error("io error on {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// `Result` with [`SqlError`].
pub type Result<T, E = SqlError> = std::result::Result<T, E>;

/// Fails with [`SqlError::NonFinite`] naming `what` if any value is not finite.
pub(crate) fn check_finite(values: &[f32], what: &str) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(SqlError::NonFinite(format!("{what} (entry {i})"))),
    }
}
