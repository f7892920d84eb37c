//! What an experiment reports: metrics with the paper's figures and the
//! thresholds they are held to, a table of rows, notes and plots; the profile
//! it runs at; and a finished experiment's outcome with its run's facts.

use crate::numeric::PathCounts;
use crate::seeds::SeedSet;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// How a measured value is compared with a threshold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    Le,
    Ge,
    /// Strictly above.
    Gt,
}

impl Op {
    pub fn symbol(self) -> &'static str {
        match self {
            Op::Le => "<=",
            Op::Ge => ">=",
            Op::Gt => ">",
        }
    }

    pub fn holds(self, measured: f64, value: f64) -> bool {
        match self {
            Op::Le => measured <= value,
            Op::Ge => measured >= value,
            Op::Gt => measured > value,
        }
    }
}

/// A pass/fail bound on a metric.
#[derive(Debug, Clone, PartialEq)]
pub struct Threshold {
    pub op: Op,
    pub value: f64,
    /// Where the bound comes from: the paper and the claim it tests, or
    /// "ours: why" for the project's own.
    pub source: &'static str,
}

/// One reported figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Metric {
    pub key: String,
    /// The value (the mean over seeds unless the description says otherwise).
    pub value: f64,
    /// Standard deviation over seeds, where the value is a mean over several.
    pub spread: Option<f64>,
    /// The paper's figure under the same key.
    pub paper: Option<f64>,
    pub threshold: Option<Threshold>,
    /// What the figure is, for report.md.
    pub about: String,
}

impl Metric {
    pub fn new(key: &str, value: f64, about: &str) -> Self {
        Metric {
            key: key.to_string(),
            value,
            spread: None,
            paper: None,
            threshold: None,
            about: about.to_string(),
        }
    }

    /// The mean and standard deviation of per-seed values.
    pub fn over_seeds(key: &str, values: &[f64], about: &str) -> Self {
        let (m, s) = mean_std(values);
        Metric {
            spread: (values.len() > 1).then_some(s),
            ..Metric::new(key, m, about)
        }
    }

    pub fn paper(mut self, v: f64) -> Self {
        self.paper = Some(v);
        self
    }

    pub fn at_most(mut self, v: f64, source: &'static str) -> Self {
        self.threshold = Some(Threshold {
            op: Op::Le,
            value: v,
            source,
        });
        self
    }

    pub fn at_least(mut self, v: f64, source: &'static str) -> Self {
        self.threshold = Some(Threshold {
            op: Op::Ge,
            value: v,
            source,
        });
        self
    }

    /// A strict lower bound: the value must exceed `v` (`> 0` prints as `> 0`).
    pub fn above(mut self, v: f64, source: &'static str) -> Self {
        self.threshold = Some(Threshold {
            op: Op::Gt,
            value: v,
            source,
        });
        self
    }

    /// Whether the threshold holds (None without one; a NaN never passes).
    pub fn pass(&self) -> Option<bool> {
        self.threshold
            .as_ref()
            .map(|t| self.value.is_finite() && t.op.holds(self.value, t.value))
    }
}

/// Rows of numbers with a header (metrics.csv).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    pub fn new(header: &[&str]) -> Self {
        Table {
            header: header.iter().map(|s| s.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    pub fn push(&mut self, row: Vec<f64>) {
        debug_assert_eq!(row.len(), self.header.len());
        self.rows.push(row);
    }
}

/// What an experiment returns; `sweep` writes it out.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    pub metrics: Vec<Metric>,
    /// Per-seed or per-iteration rows, written as metrics.csv.
    pub table: Table,
    /// The settings the run used (written into summary.json as `config`).
    pub config: serde_json::Map<String, Value>,
    /// Lines for report.md (how figures are aggregated, what differs from the paper).
    pub notes: Vec<String>,
    /// Files the experiment wrote into its folder (plots), for report.md.
    pub files: Vec<String>,
}

impl Outcome {
    pub fn config(&mut self, key: &str, v: impl Into<Value>) {
        self.config.insert(key.to_string(), v.into());
    }
}

/// The scale an experiment runs at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// Minutes on a laptop: reduced iterations where the paper's scale is large.
    Quick,
    /// The published scale.
    Paper,
}

impl Profile {
    pub fn name(self) -> &'static str {
        match self {
            Profile::Quick => "quick",
            Profile::Paper => "paper",
        }
    }

    /// Seeds run when `--seeds` is not given: `0..3` (quick) or `0..10` (paper).
    pub fn default_seeds(self) -> SeedSet {
        let n = match self {
            Profile::Quick => 3,
            Profile::Paper => 10,
        };
        SeedSet::first(n)
    }

    /// `quick` or `paper` depending on the profile.
    pub fn pick<T>(self, quick: T, paper: T) -> T {
        match self {
            Profile::Quick => quick,
            Profile::Paper => paper,
        }
    }
}

/// Mean and (sample) standard deviation; the deviation of one value is 0.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (m, 0.0);
    }
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, var.sqrt())
}

/// One experiment's outcome with its run's facts.
pub struct Finished {
    /// The experiment's name, description and the result it reproduces.
    pub name: &'static str,
    pub description: &'static str,
    pub paper: &'static str,
    pub profile: Profile,
    /// The seeds its cells ran.
    pub seeds: SeedSet,
    /// How many of its cells each numeric path made.
    pub numeric_paths: PathCounts,
    pub outcome: Outcome,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_std_of_small_sets() {
        assert_eq!(mean_std(&[2.0]), (2.0, 0.0));
        let (m, s) = mean_std(&[1.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((s - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn thresholds_fail_on_nan() {
        let m = Metric::new("x", f64::NAN, "").at_most(1.0, "test");
        assert_eq!(m.pass(), Some(false));
        let m = Metric::new("x", 0.5, "").at_most(1.0, "test");
        assert_eq!(m.pass(), Some(true));
        let m = Metric::new("x", 0.5, "").at_least(1.0, "test");
        assert_eq!(m.pass(), Some(false));
        assert_eq!(Metric::new("x", 0.5, "").pass(), None);
        // Strict bounds: the bound itself fails, and a NaN never passes.
        assert_eq!(
            Metric::new("x", 0.0, "").above(0.0, "t").pass(),
            Some(false)
        );
        assert_eq!(
            Metric::new("x", 1e-300, "").above(0.0, "t").pass(),
            Some(true)
        );
        assert_eq!(
            Metric::new("x", f64::NAN, "").above(0.0, "t").pass(),
            Some(false)
        );
        assert_eq!(Op::Gt.symbol(), ">");
    }
}
