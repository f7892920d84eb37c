//! The registry of experiments and what an experiment returns.
//!
//! An experiment wires a crate's public API to a target or an environment and
//! records what it returns: metrics (averaged over seeds), the paper's figures under
//! the same keys, and the thresholds of the "Done when". To add a family,
//! write `experiments/<family>.rs` with a `pub fn experiments() -> Vec<Experiment>`
//! and append it in [`registry`].

pub mod bayes;
pub mod pg;
pub mod selftest;
pub mod sidp;
pub mod sql;
pub mod svgd;
pub mod svpg;

use crate::error::Result;
use crate::sweep::RunCtx;
use serde_json::Value;

/// A registered experiment.
#[derive(Clone, Copy)]
pub struct Experiment {
    /// The name on the command line (`cargo xtask reproduce NAME`).
    pub name: &'static str,
    /// One line: what it runs.
    pub description: &'static str,
    /// The published result it reproduces.
    pub paper: &'static str,
    /// Runs every seed of the context's profile and returns the aggregated outcome.
    pub run: fn(&RunCtx) -> Result<Outcome>,
}

/// Every experiment, in the order `list` and `reproduce` use.
pub fn registry() -> Vec<Experiment> {
    let mut all = Vec::new();
    all.extend(svgd::experiments());
    all.extend(bayes::experiments());
    all.extend(pg::experiments());
    all.extend(svpg::experiments());
    all.extend(sql::experiments());
    all.extend(sidp::experiments());
    if selftest::enabled() {
        all.extend(selftest::experiments());
    }
    all
}

/// Whether `name` is a test-only experiment (registered with `STEINRL_SELFTEST=1`).
pub fn is_hidden(name: &str) -> bool {
    selftest::experiments().iter().any(|e| e.name == name)
}

/// Looks experiments up by name; unknown names are returned as the error.
pub fn select(names: &[String]) -> std::result::Result<Vec<Experiment>, Vec<String>> {
    let all = registry();
    if names.is_empty() {
        return Ok(all);
    }
    let mut chosen = Vec::new();
    let mut unknown = Vec::new();
    for n in names {
        match all.iter().find(|e| e.name == n) {
            Some(e) if !chosen.iter().any(|c: &Experiment| c.name == e.name) => chosen.push(*e),
            Some(_) => {}
            None => unknown.push(n.clone()),
        }
    }
    if unknown.is_empty() {
        Ok(chosen)
    } else {
        Err(unknown)
    }
}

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
        let (m, s) = crate::sweep::mean_std(values);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_selectable() {
        let all = registry();
        let mut names: Vec<&str> = all.iter().map(|e| e.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), all.len());
        let picked = select(&["svgd-gmm1d".into(), "svgd-gmm1d".into()])
            .ok()
            .unwrap();
        assert_eq!(picked.len(), 1);
        assert_eq!(
            select(&["nope".into()]).err(),
            Some(vec!["nope".to_string()])
        );
        assert_eq!(select(&[]).ok().map(|v| v.len()), Some(all.len()));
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
