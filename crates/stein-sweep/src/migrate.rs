//! `migrate`: moves a sweep stored before cells were keyed by content into
//! today's layout, recomputing nothing.
//!
//! The old layout kept experiment `NAME`'s cells in `DIR/NAME/cells/`, each
//! named by the number of the `over_*` call that asked for it, its config's
//! name and its seed (`c{call}-{config}-s{seed}.json`), with the seconds each
//! took in `DIR/NAME/cell_seconds.json` under the same names. A migration runs
//! every experiment of the sweep with [`Policy::Migrate`](crate::Policy): its
//! calls come in the same order as when the cells were computed, so each cell
//! it asks for is read from its old file (checked to be that experiment's,
//! profile's, call's, config's and seed's), stored under its content key with
//! the numeric path it recorded, and aggregated as a resumed sweep would. Once
//! an experiment has run, its old cells and their seconds move over and the
//! old folder is removed. Two experiments whose old cells are the same
//! computation (a cell one took from the other) store one cell; their values
//! must be identical.

use crate::error::{Result, SweepError};
use crate::experiment::Profile;
use crate::numeric::NumericPath;
use crate::store::{read_cell_seconds, write_atomic, CELL_SECONDS_FILE};
use serde::de::DeserializeOwned;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A cell as the old layout stored it.
#[derive(Deserialize)]
struct OldCell<T> {
    experiment: String,
    profile: Profile,
    call: usize,
    config: String,
    seed: u64,
    #[serde(default)]
    numeric_path: Option<NumericPath>,
    value: T,
}

/// The old layout's file-name-safe form of a config name.
fn safe_name(config: &str) -> String {
    let kept: String = config
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(64)
        .collect();
    if kept == config {
        kept
    } else {
        format!("{kept}~{:08x}", crate::hash::name_key(config) as u32)
    }
}

/// The old layout's file stem of a cell.
fn old_stem(call: usize, config: &str, seed: u64) -> String {
    if config.is_empty() {
        format!("c{call}-s{seed}")
    } else {
        format!("c{call}-{}-s{seed}", safe_name(config))
    }
}

/// The old folder of experiment `name`'s cells.
fn old_dir(out: &Path, name: &str) -> PathBuf {
    out.join(name).join("cells")
}

/// Whether `out` holds cells in the old layout.
pub fn has_old_cells(out: &Path, names: &[&str]) -> bool {
    names.iter().any(|n| old_dir(out, n).is_dir())
}

/// Reads cell (`label`, `seed`) of call `call` of experiment `name` from the
/// old layout; returns its numeric path and value.
pub(crate) fn old_cell<T: DeserializeOwned>(
    out: &Path,
    name: &str,
    profile: Profile,
    call: usize,
    label: &str,
    seed: u64,
) -> Result<(String, Option<NumericPath>, T)> {
    let stem = old_stem(call, label, seed);
    let path = old_dir(out, name).join(format!("{stem}.json"));
    let bytes = std::fs::read(&path).map_err(|e| {
        SweepError::Sweep(format!(
            "migrate: {}: {e} (the old sweep lacks this cell; nothing was migrated for {name})",
            path.display()
        ))
    })?;
    let cell: OldCell<T> = crate::cell_json::from_slice(&bytes)
        .map_err(|e| SweepError::Sweep(format!("migrate: {}: {e}", path.display())))?;
    if (
        cell.experiment.as_str(),
        cell.profile,
        cell.call,
        cell.config.as_str(),
        cell.seed,
    ) != (name, profile, call, label, seed)
    {
        return Err(SweepError::Sweep(format!(
            "migrate: {} holds {}/{}/call {}/`{}`/seed {}, not {name}/{}/call {call}/`{label}`/seed {seed}",
            path.display(),
            cell.experiment,
            cell.profile.name(),
            cell.call,
            cell.config,
            cell.seed,
            profile.name()
        )));
    }
    Ok((stem, cell.numeric_path, cell.value))
}

/// After experiment `name` migrated its cells `stems` (old stem, new key):
/// moves the old cells' seconds to their keys and removes the old folder.
pub(crate) fn finish(out: &Path, name: &str, stems: &[(String, String)]) -> Result<()> {
    let old_seconds = read_cell_seconds(&out.join(name).join(CELL_SECONDS_FILE));
    let seconds_path = out.join(CELL_SECONDS_FILE);
    let mut seconds = read_cell_seconds(&seconds_path);
    for (stem, key) in stems {
        if let Some(s) = old_seconds.get(stem) {
            seconds.entry(key.clone()).or_insert(*s);
        }
    }
    if !seconds.is_empty() {
        write_atomic(
            &seconds_path,
            serde_json::to_string_pretty(&seconds)?.as_bytes(),
        )?;
    }
    let dir = old_dir(out, name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(SweepError::io(&dir))?;
    }
    let old_seconds_file = out.join(name).join(CELL_SECONDS_FILE);
    if old_seconds_file.exists() {
        std::fs::remove_file(&old_seconds_file).map_err(SweepError::io(&old_seconds_file))?;
    }
    let old_work = out.join(name).join("work");
    if old_work.exists() {
        std::fs::remove_dir_all(&old_work).map_err(SweepError::io(&old_work))?;
    }
    Ok(())
}
