//! One CSV row per iteration (wide: every particle's return in its own column),
//! flushed after each row so a killed run keeps what it reported.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::algorithm::IterationStats;
use crate::error::{Result, SvpgError};

/// Columns before the per-particle returns `return_0 .. return_{n-1}`.
pub const COLUMNS: &str = "iteration,global_step,alpha,best_return,mean_return,episodes,\
samples,bandwidth,mean_kernel,policy_loss,value_loss,entropy,grad_norm,phi_norm,SPS";

/// Numbers of [`IterationStats`] before the returns, in [`COLUMNS`]' order.
const FIXED: usize = 15;

impl IterationStats {
    /// The stats as one row of numbers in [`COLUMNS`]' order followed by the
    /// returns (exact: counts stay below 2^53, NaN survives).
    pub fn to_row(&self) -> Vec<f64> {
        let mut row = vec![
            self.iteration as f64,
            self.global_step as f64,
            self.alpha,
            self.best_return,
            self.mean_return,
            self.episodes as f64,
            self.samples as f64,
            self.bandwidth,
            self.mean_kernel,
            self.policy_loss,
            self.value_loss,
            self.entropy,
            self.grad_norm,
            self.phi_norm,
            self.sps,
        ];
        debug_assert_eq!(row.len(), FIXED);
        row.extend_from_slice(&self.returns);
        row
    }

    /// The inverse of [`IterationStats::to_row`] for `n` agents.
    pub fn from_row(row: &[f64], n: usize) -> Result<Self> {
        if row.len() != FIXED + n {
            return Err(SvpgError::Shape {
                context: "IterationStats::from_row",
                expected: format!("{} numbers", FIXED + n),
                got: row.len().to_string(),
            });
        }
        let count = |v: f64, name: &'static str| -> Result<usize> {
            if v.is_finite() && v >= 0.0 && v.fract() == 0.0 {
                Ok(v as usize)
            } else {
                Err(SvpgError::InvalidParam {
                    name,
                    reason: format!("a count, got {v}"),
                })
            }
        };
        Ok(Self {
            iteration: count(row[0], "iteration")?,
            global_step: count(row[1], "global_step")?,
            alpha: row[2],
            best_return: row[3],
            mean_return: row[4],
            episodes: count(row[5], "episodes")?,
            samples: count(row[6], "samples")?,
            bandwidth: row[7],
            mean_kernel: row[8],
            policy_loss: row[9],
            value_loss: row[10],
            entropy: row[11],
            grad_norm: row[12],
            phi_norm: row[13],
            sps: row[14],
            returns: row[FIXED..].to_vec(),
        })
    }
}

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
        let row: Vec<String> = s.to_row().iter().map(|v| v.to_string()).collect();
        self.line(&row.join(","))
    }
}
