//! The crate's error type.

/// Errors of stein-nn.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    /// An error raised by candle.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// A hyperparameter or argument outside its domain.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParam { name: &'static str, reason: String },
    /// A tensor or slice of the wrong shape or length.
    #[error("shape mismatch in {context}: expected {expected}, got {got}")]
    Shape {
        context: &'static str,
        expected: String,
        got: String,
    },
    /// An index outside `0..len`.
    #[error("index {index} out of range in {context} (len {len})")]
    Index {
        context: &'static str,
        index: usize,
        len: usize,
    },
    /// A NaN or infinity where finite numbers are required.
    #[error("non-finite value in {context}")]
    NonFinite { context: String },
    /// A checkpoint entry is missing.
    #[error("checkpoint {path}: missing entry `{name}`")]
    CheckpointMissing { path: String, name: String },
    /// A checkpoint entry has another shape than the object it is loaded into.
    #[error("checkpoint {path}: entry `{name}` has shape {got:?}, expected {expected:?}")]
    CheckpointShape {
        path: String,
        name: String,
        expected: Vec<usize>,
        got: Vec<usize>,
    },
    /// Reading or writing a file failed.
    #[error("io error on {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// `Result` with [`NnError`].
pub type Result<T, E = NnError> = std::result::Result<T, E>;
