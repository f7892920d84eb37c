//! The crate's error type.

/// Errors of stein-svpg.
#[derive(Debug, thiserror::Error)]
pub enum SvpgError {
    #[error(transparent)]
    Pg(#[from] stein_pg::PgError),
    #[error(transparent)]
    Nn(#[from] stein_nn::NnError),
    #[error("kernel: {0}")]
    Kernel(#[from] stein_kernels::KernelError),
    #[error("ops: {0}")]
    Ops(#[from] stein_ops::OpsError),
    #[error(transparent)]
    Env(#[from] stein_envs::EnvError),
    /// The DDPG particles' errors (SVPG over off-policy learners).
    #[error(transparent)]
    Sql(#[from] stein_sql::SqlError),
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// A hyperparameter outside its domain.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParam { name: &'static str, reason: String },
    /// Tensors of inconsistent shapes.
    #[error("shape mismatch in {context}: expected {expected}, got {got}")]
    Shape {
        context: &'static str,
        expected: String,
        got: String,
    },
    /// A NaN or infinity, with where it arose.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// Reading or writing a file failed.
    #[error("io error on {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// `Result` with [`SvpgError`].
pub type Result<T, E = SvpgError> = std::result::Result<T, E>;
