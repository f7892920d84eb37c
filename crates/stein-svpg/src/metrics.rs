//! One CSV row per iteration (wide: every particle's return in its own column),
//! flushed after each row so a killed run keeps what it reported.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::algorithm::IterationStats;
use crate::error::{Result, SvpgError};

/// Columns before the per-particle returns `return_0 .. return_{n-1}`.
pub const COLUMNS: &str = "iteration,global_step,alpha,best_return,mean_return,episodes,\
bandwidth,mean_kernel,policy_loss,value_loss,entropy,grad_norm,phi_norm,SPS";

/// A CSV sink for [`IterationStats`].
#[derive(Debug)]
pub struct IterationCsv {
    path: PathBuf,
    w: BufWriter<File>,
    n: usize,
}

impl IterationCsv {
    /// Creates (truncates) `path` for `n` agents and writes the header.
    pub fn create(path: impl AsRef<Path>, n: usize) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let f = File::create(&path).map_err(|source| SvpgError::Io {
            path: path.display().to_string(),
            source,
        })?;
        let mut s = Self {
            path,
            w: BufWriter::new(f),
            n,
        };
        let mut header = COLUMNS.to_string();
        for i in 0..n {
            header.push_str(&format!(",return_{i}"));
        }
        s.line(&header)?;
        Ok(s)
    }

    fn line(&mut self, line: &str) -> Result<()> {
        let io = |source| SvpgError::Io {
            path: self.path.display().to_string(),
            source,
        };
        writeln!(self.w, "{line}").map_err(io)?;
        self.w.flush().map_err(io)
    }

    /// Appends one iteration.
    pub fn write(&mut self, s: &IterationStats) -> Result<()> {
        if s.returns.len() != self.n {
            return Err(SvpgError::Shape {
                context: "IterationCsv::write",
                expected: format!("{} returns", self.n),
                got: s.returns.len().to_string(),
            });
        }
        let mut row = format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            s.iteration,
            s.global_step,
            s.alpha,
            s.best_return,
            s.mean_return,
            s.episodes,
            s.bandwidth,
            s.mean_kernel,
            s.policy_loss,
            s.value_loss,
            s.entropy,
            s.grad_norm,
            s.phi_norm,
            s.sps
        );
        for r in &s.returns {
            row.push_str(&format!(",{r}"));
        }
        self.line(&row)
    }
}
