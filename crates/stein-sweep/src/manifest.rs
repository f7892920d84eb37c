//! A sweep's manifest, `DIR/sweep.json`: what a sweep (or one of its shards)
//! runs, at which commit, with the command that reproduces it and the numeric
//! paths of the machines that computed its cells.

use crate::error::{Result, SweepError};
use crate::experiment::Profile;
use crate::numeric::NumericPath;
use crate::seeds::SeedSet;
use std::path::Path;

/// The manifest `DIR/sweep.json`: what a sweep (or shard) runs.
#[derive(serde::Serialize, serde::Deserialize, PartialEq, Debug)]
pub struct Manifest {
    pub experiments: Vec<String>,
    pub profile: Profile,
    /// The sweep's seeds, listed (a count in files written before seed lists).
    pub seeds: SeedSet,
    pub shard: Option<String>,
    pub commit: String,
    pub command: String,
    /// The numeric paths of the machines that computed its cells (absent in
    /// sweeps written before they were recorded).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub numeric_paths: Vec<NumericPath>,
}

pub fn read_manifest(dir: &Path) -> Result<Manifest> {
    let path = dir.join("sweep.json");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        SweepError::Usage(format!(
            "{}: {e} (not the output of `cargo xtask reproduce`?)",
            path.display()
        ))
    })?;
    serde_json::from_str(&text)
        .map_err(|e| SweepError::Usage(format!("{}: malformed: {e}", path.display())))
}

pub fn write_manifest(dir: &Path, m: &Manifest) -> Result<()> {
    crate::store::write_atomic(
        &dir.join("sweep.json"),
        serde_json::to_string_pretty(m)?.as_bytes(),
    )
}

/// The distinct paths of `lists`, in order.
pub fn union_paths(lists: impl IntoIterator<Item = Vec<NumericPath>>) -> Vec<NumericPath> {
    let all: std::collections::BTreeSet<NumericPath> = lists.into_iter().flatten().collect();
    all.into_iter().collect()
}

pub fn list_paths(paths: &[NumericPath]) -> String {
    let texts: Vec<String> = paths.iter().map(ToString::to_string).collect();
    texts.join("; ")
}
