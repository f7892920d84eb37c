//! The crate's error type.

use stein_svpg::SvpgError;

/// Errors of stein-sidp.
#[derive(Debug, thiserror::Error)]
pub enum SidpError {
    #[error(transparent)]
    Pg(#[from] stein_pg::PgError),
    #[error(transparent)]
    Nn(#[from] stein_nn::NnError),
    #[error("kernel: {0}")]
    Kernel(#[from] stein_kernels::KernelError),
    #[error(transparent)]
    Env(#[from] stein_envs::EnvError),
    #[error(transparent)]
    Svpg(#[from] SvpgError),
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// A hyperparameter outside its domain.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParam { name: &'static str, reason: String },
    /// Slices or tensors of inconsistent shapes.
    #[error("shape mismatch in {context}: expected {expected}, got {got}")]
    Shape {
        context: &'static str,
        expected: String,
        got: String,
    },
    /// A NaN or infinity, with where it arose.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// The JS kernel was asked for outside training before any estimate.
    #[error("the JS kernel has no estimate yet (it is estimated from a rollout)")]
    NoEstimate,
}

/// `Result` with [`SidpError`].
pub type Result<T, E = SidpError> = std::result::Result<T, E>;

/// The JS kernel runs inside SVPG, whose [`stein_svpg::Repulsion`] trait
/// returns SVPG's error: the nested errors keep their kind.
impl From<SidpError> for SvpgError {
    fn from(e: SidpError) -> Self {
        match e {
            SidpError::Pg(e) => SvpgError::Pg(e),
            SidpError::Nn(e) => SvpgError::Nn(e),
            SidpError::Kernel(e) => SvpgError::Kernel(e),
            SidpError::Env(e) => SvpgError::Env(e),
            SidpError::Svpg(e) => e,
            SidpError::Candle(e) => SvpgError::Candle(e),
            SidpError::InvalidParam { name, reason } => SvpgError::InvalidParam { name, reason },
            SidpError::Shape {
                context,
                expected,
                got,
            } => SvpgError::Shape {
                context,
                expected,
                got,
            },
            SidpError::NonFinite(s) => SvpgError::NonFinite(s),
            SidpError::NoEstimate => SvpgError::InvalidParam {
                name: "JsRepulsion",
                reason: SidpError::NoEstimate.to_string(),
            },
        }
    }
}
