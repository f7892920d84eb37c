//! The error type of the sweep engine.

use std::path::PathBuf;

/// Everything that can stop a command.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// Bad command-line input (unknown experiment, bad value): exit code 2.
    #[error("{0}")]
    Usage(String),
    /// A library crate's error while running (exit code 1), with the crate's name.
    #[error("{0}")]
    Library(String),
    #[error("stein-kernels: {0}")]
    Kernel(#[from] stein_kernels::KernelError),
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
    #[error("plot {path}: {reason}")]
    Plot { path: PathBuf, reason: String },
    /// `--strict` and some threshold failed.
    #[error("thresholds failed in: {0}")]
    ThresholdsFailed(String),
    /// A sweep that cannot go on (a stored cell that does not fit, a bad grid).
    #[error("{0}")]
    Sweep(String),
    /// Some cells of an experiment are neither stored nor run here (a shard's
    /// share is done; in a merge, a shard is missing).
    #[error("{experiment}: {count} cells are not stored here")]
    CellsMissing { experiment: String, count: usize },
    /// `merge` found cells that no shard stored.
    #[error("{} cells are missing (run their shards, then merge again):\n  {}", .0.len(), .0.join("\n  "))]
    MissingCells(Vec<String>),
    /// A number that came out NaN or infinite, with where.
    #[error("non-finite {what}")]
    NonFinite { what: String },
}

impl SweepError {
    /// A library crate's error as [`SweepError::Library`], prefixed with the
    /// crate's name: `.map_err(SweepError::library("stein-nn"))`.
    pub fn library<E: std::fmt::Display>(what: &'static str) -> impl Fn(E) -> SweepError + Copy {
        move |e| SweepError::Library(format!("{what}: {e}"))
    }

    /// The process exit code for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            SweepError::Usage(_) => 2,
            _ => 1,
        }
    }

    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> SweepError {
        let path = path.into();
        move |source| SweepError::Io { path, source }
    }
}

/// Result alias of the sweep engine.
pub type Result<T> = std::result::Result<T, SweepError>;
