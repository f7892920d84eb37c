//! The files of a sweep's cell store: atomic writes, cells moved aside, the
//! stored cells of an experiment and the wall time each computed cell took.

use crate::error::{Result, SweepError};
use crate::experiment::Profile;
use crate::numeric::NumericPath;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The header of a stored cell, read without its value (validation, merge).
#[derive(Deserialize)]
pub struct CellHeader {
    pub experiment: String,
    pub profile: Profile,
    #[serde(default)]
    pub numeric_path: Option<NumericPath>,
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

/// The file beside an experiment's `cells/` folder that keeps the seconds each
/// computed cell took, across runs: `timing.json` holds one run only, and a
/// sweep at the paper's scale runs over many sessions.
pub const CELL_SECONDS_FILE: &str = "cell_seconds.json";

/// Adds (or replaces) `stem`'s entry in `<cells_dir>/../cell_seconds.json`.
/// An unreadable file is started afresh rather than failing the cell: these
/// are timings, never results.
pub fn record_cell_seconds(cells_dir: &Path, stem: &str, seconds: f64) -> Result<()> {
    let Some(dir) = cells_dir.parent() else {
        return Ok(());
    };
    let path = dir.join(CELL_SECONDS_FILE);
    let mut map = read_cell_seconds(&path);
    map.insert(stem.to_string(), seconds);
    write_atomic(&path, serde_json::to_string_pretty(&map)?.as_bytes())
}

/// The cells' seconds kept in `path` (empty if absent or unreadable).
fn read_cell_seconds(path: &Path) -> BTreeMap<String, f64> {
    std::fs::read(path)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or_default()
}

/// Joins the cells' seconds of experiment `name` in the shard folders `dirs`
/// into `out`'s, so that a merged sweep keeps every computed cell's time.
pub fn merge_cell_seconds(out: &Path, dirs: &[PathBuf], name: &str) -> Result<()> {
    let path = out.join(name).join(CELL_SECONDS_FILE);
    let mut map = read_cell_seconds(&path);
    let before = map.clone();
    for d in dirs {
        map.extend(read_cell_seconds(&d.join(name).join(CELL_SECONDS_FILE)));
    }
    if map.is_empty() || map == before {
        return Ok(());
    }
    write_atomic(&path, serde_json::to_string_pretty(&map)?.as_bytes())
}

/// The header of the stored cell at `path`, or None when the file does not
/// parse as a cell (truncated or garbled): such a cell is not done.
pub fn read_header(path: &Path) -> Result<Option<CellHeader>> {
    let bytes = std::fs::read(path).map_err(SweepError::io(path))?;
    Ok(serde_json::from_slice(&bytes).ok())
}

/// The stored cells of experiment `name` under `out` (file paths, sorted).
pub fn stored_cells(out: &Path, name: &str) -> Result<Vec<PathBuf>> {
    let dir = out.join(name).join("cells");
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

#[cfg(test)]
mod tests {
    use super::*;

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
