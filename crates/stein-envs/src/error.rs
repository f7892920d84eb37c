//! The error type of stein-envs.

/// Everything that can go wrong when building or stepping an environment.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum EnvError {
    /// `make` was given a name that is not registered.
    #[error("unknown environment `{name}`; known environments: {known}")]
    UnknownEnv { name: String, known: String },
    /// A continuous action of the wrong length.
    #[error("{env}: action has {got} entries, the action space has {expected}")]
    ActionShape {
        env: &'static str,
        expected: usize,
        got: usize,
    },
    /// A discrete action given to a continuous env or the other way round.
    #[error("{env}: expected a {expected} action")]
    ActionKind {
        env: &'static str,
        expected: &'static str,
    },
    /// An action outside the action space where the env does not clip.
    #[error("{env}: action {action} is outside the action space {space}")]
    InvalidAction {
        env: &'static str,
        action: String,
        space: String,
    },
    /// A non-finite number in an action or a state given by the caller.
    #[error("{env}: non-finite value in {what}")]
    NonFinite {
        env: &'static str,
        what: &'static str,
    },
    /// `set_state` with the wrong number of entries.
    #[error("{env}: state has {got} entries, expected {expected}")]
    StateShape {
        env: &'static str,
        expected: usize,
        got: usize,
    },
    /// `step` before the first `reset`, or after an episode ended without a reset.
    #[error("{env}: {what}; call reset first")]
    NeedsReset {
        env: &'static str,
        what: &'static str,
    },
    /// An output buffer of the wrong length.
    #[error("{what}: buffer has length {got}, expected {expected}")]
    BufferShape {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    /// A constructor or wrapper parameter out of its range.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParam { name: &'static str, reason: String },
    /// One copy of a `VecEnv` failed; `index` is the copy, `source` its error.
    #[error("copy {index} of the vector env: {source}")]
    VecCopy {
        index: usize,
        #[source]
        source: Box<EnvError>,
    },
}

/// Result alias of stein-envs.
pub type Result<T> = std::result::Result<T, EnvError>;
