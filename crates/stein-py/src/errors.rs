//! Rust errors as Python exceptions.
//!
//! Bad input from the caller becomes `ValueError` (a value: shape, range, NaN,
//! unknown name, a setting out of range) or `TypeError` (a kind: dtype, a
//! discrete action given to a continuous env); a step that needs a reset first
//! raises `ResetNeeded`; a file that cannot be read or written is an `OSError`;
//! a training run whose losses turned non-finite, and what can only be a bug of
//! this library (a candle error, a buffer of the wrong length), is a
//! `RuntimeError`.

use pyo3::exceptions::{PyOSError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::{create_exception, PyErr};
use stein_envs::EnvError;
use stein_kernels::KernelError;
use stein_nn::NnError;
use stein_ops::OpsError;
use stein_pg::PgError;
use stein_sidp::SidpError;
use stein_sql::SqlError;
use stein_svpg::SvpgError;

create_exception!(
    _steinrl,
    ResetNeeded,
    PyRuntimeError,
    "A step before the first reset, or after the episode ended (call reset)."
);

pub fn kernel_error(e: KernelError) -> PyErr {
    let msg = e.to_string();
    match e {
        KernelError::DType { .. } | KernelError::DTypeMismatch { .. } => PyTypeError::new_err(msg),
        KernelError::Candle(_) => PyRuntimeError::new_err(msg),
        KernelError::Shape { .. }
        | KernelError::NonFinite { .. }
        | KernelError::TooFewParticles { .. }
        | KernelError::NonPositiveBandwidth { .. }
        | KernelError::InvalidParam { .. } => PyValueError::new_err(msg),
    }
}

pub fn ops_error(e: OpsError) -> PyErr {
    match e {
        OpsError::Kernel(k) => kernel_error(k),
        OpsError::Candle(c) => PyRuntimeError::new_err(format!("candle: {c}")),
        e @ (OpsError::Shape { .. }
        | OpsError::NonFinite { .. }
        | OpsError::InvalidParam { .. }
        | OpsError::Data(_)) => PyValueError::new_err(e.to_string()),
    }
}

pub fn env_error(e: EnvError) -> PyErr {
    let msg = e.to_string();
    // A vector env's error carries the failing copy's; its kind decides the type.
    let mut kind = &e;
    while let EnvError::VecCopy { source, .. } = kind {
        kind = source;
    }
    match kind {
        EnvError::ActionKind { .. } => PyTypeError::new_err(msg),
        EnvError::NeedsReset { .. } => ResetNeeded::new_err(msg),
        EnvError::BufferShape { .. } => PyRuntimeError::new_err(msg),
        _ => PyValueError::new_err(msg),
    }
}

/// A value the caller chose (a setting, a shape, a name) is a `ValueError`; a
/// file that cannot be read or written an `OSError`; a run that diverged
/// (non-finite losses) or a candle error a `RuntimeError`.
fn learner_error(msg: String, kind: LearnerErrorKind) -> PyErr {
    match kind {
        LearnerErrorKind::Value => PyValueError::new_err(msg),
        LearnerErrorKind::Io => PyOSError::new_err(msg),
        LearnerErrorKind::Runtime => PyRuntimeError::new_err(msg),
    }
}

enum LearnerErrorKind {
    Value,
    Io,
    Runtime,
}

pub fn nn_error(e: NnError) -> PyErr {
    use LearnerErrorKind::*;
    let kind = match &e {
        NnError::Io { .. } => Io,
        NnError::Candle(_) | NnError::NonFinite { .. } => Runtime,
        NnError::InvalidParam { .. }
        | NnError::Shape { .. }
        | NnError::Index { .. }
        | NnError::CheckpointMissing { .. }
        | NnError::CheckpointShape { .. } => Value,
    };
    learner_error(e.to_string(), kind)
}

pub fn pg_error(e: PgError) -> PyErr {
    use LearnerErrorKind::*;
    let kind = match e {
        PgError::Nn(e) => return nn_error(e),
        PgError::Env(e) => return env_error(e),
        PgError::Io { .. } => Io,
        PgError::Candle(_) | PgError::NonFinite(_) => Runtime,
        PgError::InvalidParam { .. } | PgError::Shape { .. } | PgError::NoCritic(_) => Value,
    };
    learner_error(e.to_string(), kind)
}

pub fn svpg_error(e: SvpgError) -> PyErr {
    use LearnerErrorKind::*;
    let kind = match e {
        SvpgError::Pg(e) => return pg_error(e),
        SvpgError::Nn(e) => return nn_error(e),
        SvpgError::Kernel(e) => return kernel_error(e),
        SvpgError::Ops(e) => return ops_error(e),
        SvpgError::Env(e) => return env_error(e),
        SvpgError::Sql(e) => return sql_error(e),
        SvpgError::Io { .. } => Io,
        SvpgError::Candle(_) | SvpgError::NonFinite(_) => Runtime,
        SvpgError::InvalidParam { .. } | SvpgError::Shape { .. } => Value,
    };
    learner_error(e.to_string(), kind)
}

pub fn sql_error(e: SqlError) -> PyErr {
    use LearnerErrorKind::*;
    let kind = match e {
        SqlError::Nn(e) => return nn_error(e),
        SqlError::Kernel(e) => return kernel_error(e),
        SqlError::Ops(e) => return ops_error(e),
        SqlError::Env(e) => return env_error(e),
        SqlError::Io { .. } => Io,
        SqlError::Candle(_) | SqlError::NonFinite(_) => Runtime,
        SqlError::InvalidParam { .. }
        | SqlError::Shape { .. }
        | SqlError::UnsupportedEnv { .. }
        | SqlError::Resume { .. } => Value,
    };
    learner_error(e.to_string(), kind)
}

pub fn sidp_error(e: SidpError) -> PyErr {
    use LearnerErrorKind::*;
    let kind = match e {
        SidpError::Pg(e) => return pg_error(e),
        SidpError::Nn(e) => return nn_error(e),
        SidpError::Kernel(e) => return kernel_error(e),
        SidpError::Env(e) => return env_error(e),
        SidpError::Svpg(e) => return svpg_error(e),
        SidpError::Candle(_) | SidpError::NonFinite(_) | SidpError::NoEstimate => Runtime,
        SidpError::InvalidParam { .. } | SidpError::Shape { .. } => Value,
    };
    learner_error(e.to_string(), kind)
}
