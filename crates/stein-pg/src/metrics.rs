//! Metrics as CSV with CleanRL's names (`charts/episodic_return`,
//! `charts/episodic_length`, `charts/SPS`, `charts/learning_rate`,
//! `losses/policy_loss`, `losses/value_loss`, `losses/entropy`,
//! `losses/approx_kl`, `losses/clipfrac`), one `global_step,metric,value` row per
//! record (TensorBoard's scalar events, flattened). Rows are flushed after every
//! update, so a killed run keeps what it reported.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{PgError, Result};

/// One recorded scalar.
#[derive(Debug, Clone, PartialEq)]
pub struct Metric {
    pub global_step: usize,
    pub name: &'static str,
    pub value: f64,
}

/// A CSV sink for metrics.
#[derive(Debug)]
pub struct MetricsCsv {
    path: PathBuf,
    w: BufWriter<File>,
}

impl MetricsCsv {
    /// Creates (truncates) `path` and writes the header.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let f = File::create(&path).map_err(|source| PgError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let mut s = Self {
            path,
            w: BufWriter::new(f),
        };
        s.write_line("global_step,metric,value")?;
        Ok(s)
    }

    fn write_line(&mut self, line: &str) -> Result<()> {
        writeln!(self.w, "{line}").map_err(|source| PgError::Io {
            path: self.path.display().to_string(),
            source,
        })
    }

    /// Appends rows.
    pub fn write(&mut self, rows: &[Metric]) -> Result<()> {
        for m in rows {
            self.write_line(&format!("{},{},{}", m.global_step, m.name, m.value))?;
        }
        Ok(())
    }

    /// Flushes to disk.
    pub fn flush(&mut self) -> Result<()> {
        self.w.flush().map_err(|source| PgError::Io {
            path: self.path.display().to_string(),
            source,
        })
    }
}
