//! The files of a sweep's cell store: atomic writes, cells moved aside, the
//! stored cells of an experiment and the wall time each computed cell took.

use crate::error::{Result, SweepError};
use crate::numeric::NumericPath;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One entry of an experiment's `cells.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IndexEntry {
    /// The experiment's name for the config (`""` for `over_seeds`).
    pub label: String,
    pub seed: u64,
    pub key: String,
}

/// Moves an unreadable file aside to `<name>.corrupt` (or `<name>.corrupt-2`,
/// `-3`, ... if taken) and returns where it went.
pub fn move_aside(path: &Path) -> Result<PathBuf> {
    move_aside_as(path, "corrupt")
}

/// Moves a file aside to `<name>.<why>` (or `<name>.<why>-2`, ... if taken).
pub fn move_aside_as(path: &Path, why: &str) -> Result<PathBuf> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "cell".into());
    let mut k = 1;
    loop {
        let aside = path.with_file_name(if k == 1 {
            format!("{name}.{why}")
        } else {
            format!("{name}.{why}-{k}")
        });
        if !aside.exists() {
            std::fs::rename(path, &aside).map_err(SweepError::io(path))?;
            return Ok(aside);
        }
        k += 1;
    }
}

/// Writes `bytes` to `path` whole or not at all (`stein_nn::atomic`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    stein_nn::write_atomic(path, bytes).map_err(SweepError::io(path))
}

/// Removes the temporary files a killed run left in `dir` (not below it).
pub fn remove_temp_files(dir: &Path) -> Result<()> {
    for e in std::fs::read_dir(dir).map_err(SweepError::io(dir))? {
        let p = e.map_err(SweepError::io(dir))?.path();
        if p.is_file()
            && p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(stein_nn::atomic::TEMP_PREFIX))
        {
            std::fs::remove_file(&p).map_err(SweepError::io(&p))?;
        }
    }
    Ok(())
}

/// The file-name tag of a numeric path: 8 hex digits of its hash, or
/// `unrecorded` for cells stored before cells recorded their path.
pub fn path_tag(path: Option<&NumericPath>) -> String {
    match path {
        Some(p) => format!("{:08x}", crate::hash::name_key(&p.to_string()) as u32),
        None => "unrecorded".into(),
    }
}

/// The file name of cell `key` computed on `path`.
pub fn cell_file_name(key: &str, path: Option<&NumericPath>) -> String {
    format!("{key}-{}.json", path_tag(path))
}

/// The key of the stored cell file at `path` (its name up to the numeric
/// path's tag), or None for a file not named as a cell.
pub fn key_of(path: &Path) -> Option<&str> {
    let name = path.file_name()?.to_str()?.strip_suffix(".json")?;
    name.split_once('-').map(|(key, _)| key)
}

/// The folder of a sweep's cells, shared by its experiments: `DIR/cells`.
pub const CELLS_DIR: &str = "cells";

/// The folder of the cells' scratch folders (checkpoints): `DIR/work/<key>`.
pub const WORK_DIR: &str = "work";

/// An experiment's index of the cells it asked for: `DIR/NAME/cells.json`.
pub const INDEX_FILE: &str = "cells.json";

/// The file beside `DIR/cells` that keeps the seconds each computed cell
/// took, by key, across runs: `timing.json` holds one run only, and a sweep at
/// the paper's scale runs over many sessions.
pub const CELL_SECONDS_FILE: &str = "cell_seconds.json";

/// Adds (or replaces) `key`'s entry in `DIR/cell_seconds.json`. An
/// unreadable file is started afresh rather than failing the cell: these are
/// timings, never results.
pub fn record_cell_seconds(out: &Path, key: &str, seconds: f64) -> Result<()> {
    let path = out.join(CELL_SECONDS_FILE);
    let mut map = read_cell_seconds(&path);
    map.insert(key.to_string(), seconds);
    write_atomic(&path, serde_json::to_string_pretty(&map)?.as_bytes())
}

/// The cells' seconds kept in `path` (empty if absent or unreadable).
pub fn read_cell_seconds(path: &Path) -> BTreeMap<String, f64> {
    std::fs::read(path)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or_default()
}

/// Joins the cells' seconds of the shard folders `dirs` into `out`'s, so that
/// a merged sweep keeps every computed cell's time.
pub fn merge_cell_seconds(out: &Path, dirs: &[PathBuf]) -> Result<()> {
    let path = out.join(CELL_SECONDS_FILE);
    let mut map = read_cell_seconds(&path);
    let before = map.clone();
    for d in dirs {
        map.extend(read_cell_seconds(&d.join(CELL_SECONDS_FILE)));
    }
    if map.is_empty() || map == before {
        return Ok(());
    }
    write_atomic(&path, serde_json::to_string_pretty(&map)?.as_bytes())
}

/// The header of a stored cell, read without its value (merge).
#[derive(Deserialize)]
pub struct CellHeader {
    pub key: String,
    pub seed: u64,
    #[serde(default)]
    pub numeric_path: Option<crate::numeric::NumericPath>,
}

/// The header of the stored cell at `path`, or None when the file does not
/// parse as a cell (truncated or garbled): such a cell is not done.
pub fn read_header(path: &Path) -> Result<Option<CellHeader>> {
    let bytes = std::fs::read(path).map_err(SweepError::io(path))?;
    Ok(serde_json::from_slice(&bytes).ok())
}

/// The stored cell files under `out` (paths, sorted).
pub fn stored_cells(out: &Path) -> Result<Vec<PathBuf>> {
    let dir = out.join(CELLS_DIR);
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(SweepError::io(&dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "json")
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| !n.starts_with(stein_nn::atomic::TEMP_PREFIX))
        })
        .collect();
    v.sort();
    Ok(v)
}

/// The stored cells under `out` that no experiment's index names: cells
/// computed under settings no experiment asks for now (kept, never deleted).
pub fn unasked_cells(out: &Path) -> Result<Vec<PathBuf>> {
    let mut asked = std::collections::BTreeSet::new();
    for e in std::fs::read_dir(out).map_err(SweepError::io(out))? {
        let dir = e.map_err(SweepError::io(out))?.path();
        if dir.join(INDEX_FILE).is_file() {
            if let Some(name) = dir.file_name().and_then(|n| n.to_str()) {
                asked.extend(experiment_keys(out, name)?);
            }
        }
    }
    Ok(stored_cells(out)?
        .into_iter()
        .filter(|p| !key_of(p).is_some_and(|k| asked.contains(k)))
        .collect())
}

/// The keys of the cells experiment `name` asked for in `out` (its
/// `cells.json`; empty if it has none).
pub fn experiment_keys(out: &Path, name: &str) -> Result<Vec<String>> {
    let path = out.join(name).join(INDEX_FILE);
    if !path.is_file() {
        return Ok(Vec::new());
    }
    let bytes = std::fs::read(&path).map_err(SweepError::io(&path))?;
    let index: Vec<IndexEntry> = serde_json::from_slice(&bytes)
        .map_err(|e| SweepError::Sweep(format!("{}: {e}", path.display())))?;
    Ok(index.into_iter().map(|e| e.key).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_file_name_gives_its_key_back() {
        let key = "0123456789abcdef0123456789abcdef";
        let path = NumericPath {
            tanh: "fma".into(),
            gemm: "avx2".into(),
            tiled: "avx2".into(),
        };
        for p in [Some(&path), None] {
            let file = Path::new("cells").join(cell_file_name(key, p));
            assert_eq!(key_of(&file), Some(key));
        }
        assert_eq!(key_of(Path::new("cells/notes.txt")), None);
        assert_eq!(key_of(Path::new("cells/cells.json")), None);
    }

    #[test]
    fn atomic_write_leaves_no_temp_file() {
        let dir = std::env::temp_dir().join(format!("xtask-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.json");
        write_atomic(&p, b"{}").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"{}");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
