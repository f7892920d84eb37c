//! The crate's error type.

use stein_envs::EnvError;
use stein_nn::NnError;

/// Errors of stein-pg.
#[derive(Debug, thiserror::Error)]
pub enum PgError {
    #[error(transparent)]
    Nn(#[from] NnError),
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// A hyperparameter outside its domain.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParam { name: &'static str, reason: String },
    /// Slices or tensors of inconsistent lengths.
    #[error("shape mismatch in {context}: expected {expected}, got {got}")]
    Shape {
        context: &'static str,
        expected: String,
        got: String,
    },
    /// The estimator needs a critic the agent does not have.
    #[error("{0} needs a critic, but the agent has none")]
    NoCritic(&'static str),
    /// A NaN or infinity, with where it arose.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// Writing metrics failed.
    #[error("io error on {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// `Result` with [`PgError`].
pub type Result<T, E = PgError> = std::result::Result<T, E>;
