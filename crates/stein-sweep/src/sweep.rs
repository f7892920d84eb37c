//! Sweeps: experiment x config x seed cells, each stored as one JSON file under
//! its content key, run in parallel, resumed, sharded and merged.
//!
//! **A cell is its content.** Its key is a stable hash of what it computes:
//! the serialised config (everything the cell depends on besides the seed),
//! the seed, and the name of the RNG stream the engine gives it, if any
//! ([`cell_key`]). Its file is `DIR/cells/<key>-<path>.json`, where `<path>`
//! names the CPU paths it was computed on ([`NumericPath`]): the same
//! computation on another path may differ in its last bits, so it is another
//! file, found when no cell of this path is stored (with a warning). Two
//! experiments that ask for the same config and seed get the same cell: a
//! sweep that runs both computes it once, whichever asks first, while the
//! other waits for it on its own thread. No cell depends on the order of the
//! calls that ask for it, nor on the thread count.
//!
//! A changed setting is a changed config, hence a new key: a resumed sweep
//! computes the cell again and never reuses one computed under other settings.
//! The value an experiment aggregates is always the one read back from the
//! file, so a sweep that computed every cell, one that reused stored cells
//! (`--resume`) and one that joins shards (`merge`) aggregate the same numbers
//! bit for bit. A stored cell that cannot be read back (truncated, garbled, or
//! holding another key) is moved aside to `<file>.corrupt` (never deleted),
//! the move is reported on stderr, and the cell is computed again.
//!
//! Each experiment's folder keeps `cells.json`, the index of the cells it
//! asked for (label, seed, key, in the order asked), which `--fresh`, the
//! wall-time table and readers use to find an experiment's cells.

use crate::error::{Result, SweepError};
use crate::experiment::{Finished, Outcome, Profile};
use crate::hash::fnv128;
pub use crate::hash::name_key;
use crate::numeric::{NumericPath, PathCounts};
use crate::report;
use crate::seeds::SeedSet;
use crate::store::{
    cell_file_name, move_aside, record_cell_seconds, remove_temp_files, write_atomic, IndexEntry,
    CELLS_DIR, INDEX_FILE, WORK_DIR,
};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::de::{DeserializeOwned, IgnoredAny};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

/// Shard `index` (1-based) of `count`: `--shard K/N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let bad = || format!("malformed shard `{s}`: expected K/N with 1 <= K <= N, e.g. 2/4");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let k: usize = k.trim().parse().map_err(|_| bad())?;
        let n: usize = n.trim().parse().map_err(|_| bad())?;
        if k == 0 || n == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard { index: k, count: n })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Which cells a sweep computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Policy {
    /// Every cell that is not stored yet.
    All,
    /// Only this shard's share of the cells that are not stored yet.
    Shard(Shard),
    /// None: every cell must be stored already (`merge`).
    LoadOnly,
    /// None: every cell is read from where the sweep engine stored it before
    /// cells were keyed by content, and stored under its key (`migrate`).
    Migrate,
}

impl Policy {
    /// Whether the cell `key` is computed here.
    fn computes(self, key: &str) -> bool {
        match self {
            Policy::All => true,
            Policy::LoadOnly | Policy::Migrate => false,
            Policy::Shard(s) => shard_of(key, s.count) + 1 == s.index,
        }
    }
}

/// The 0-based shard of cell `key` among `count`: by its key, so that every
/// experiment that asks for a cell assigns it to the same shard.
pub fn shard_of(key: &str, count: usize) -> usize {
    (name_key(key) % count as u64) as usize
}

/// The content key of a cell: 32 hex digits of the 128-bit FNV-1a hash of the
/// canonical JSON (keys sorted, no spaces) of `{"config", "seed", "stream"}`.
pub fn cell_key(config: &Value, seed: u64, stream: Option<&str>) -> String {
    let mut text = String::new();
    let whole = serde_json::json!({"config": config, "seed": seed, "stream": stream});
    canonical_json(&whole, &mut text);
    format!("{:032x}", fnv128(text.as_bytes()))
}

/// `value` as JSON with every object's keys in sorted order, whatever order
/// the map keeps them in, and numbers as serde_json writes them.
fn canonical_json(value: &Value, out: &mut String) {
    match value {
        Value::Object(map) => {
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort();
            out.push('{');
            for (i, k) in keys.into_iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(&Value::String(k.clone()).to_string());
                out.push(':');
                canonical_json(&map[k], out);
            }
            out.push('}');
        }
        Value::Array(items) => {
            out.push('[');
            for (i, v) in items.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                canonical_json(v, out);
            }
            out.push(']');
        }
        other => out.push_str(&other.to_string()),
    }
}

/// The stored form of a finished cell.
#[derive(Serialize)]
struct CellFile<'a, T> {
    key: &'a str,
    /// The config as the experiment serialised it (for readers; the key
    /// covers it).
    config: &'a Value,
    seed: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    stream: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    numeric_path: Option<&'a NumericPath>,
    value: T,
}

/// A stored cell as read back: what is checked, and the value.
#[derive(Deserialize)]
struct StoredCell<T> {
    key: String,
    seed: u64,
    #[serde(default)]
    numeric_path: Option<NumericPath>,
    #[allow(dead_code)]
    config: IgnoredAny,
    value: T,
}

/// The book-keeping of one experiment's cells in one run.
struct Cells {
    /// `DIR/cells`.
    dir: PathBuf,
    /// `DIR/work`: per-cell scratch folders (checkpoints).
    work: PathBuf,
    /// `DIR/NAME/cells.json`.
    index_path: PathBuf,
    policy: Policy,
    /// The number of `over_*` calls begun so far (the old layout's call
    /// numbers, for `migrate`).
    calls: AtomicUsize,
    computed: AtomicUsize,
    reused: AtomicUsize,
    /// Cells another experiment of the sweep computed in this run.
    shared: AtomicUsize,
    /// Cells that are neither stored nor computed here (shards, merge).
    missing: Mutex<Vec<String>>,
    /// Seconds spent on each computed cell (timing.json only).
    seconds: Mutex<BTreeMap<String, f64>>,
    /// Every seed an `over_*` call ran.
    seeds_used: Mutex<BTreeSet<u64>>,
    /// The numeric paths of the cells aggregated, stored and computed.
    paths: Mutex<PathCounts>,
    /// The cells asked for so far, in order.
    index: Mutex<Vec<IndexEntry>>,
    /// `(old file stem, key)` of the cells `migrate` moved.
    migrated: Mutex<Vec<(String, String)>>,
    /// `(label, seed) -> key` of the call now running, for [`RunCtx::cell_dir`].
    current: Mutex<HashMap<(String, u64), String>>,
}

/// Who computes which cell in a sweep, so that a cell two experiments ask for
/// is computed once.
#[derive(Default)]
pub struct Board {
    /// Cells claimed: the claiming experiment and whether the cell is stored
    /// (`Some(true)`), failed (`Some(false)`) or being computed (`None`).
    state: Mutex<HashMap<String, (&'static str, Option<bool>)>>,
    changed: Condvar,
}

/// What [`Board::claim`] found.
enum Claimed {
    /// This experiment computes the cell.
    Mine,
    /// Another experiment computes it: wait for it.
    Theirs,
}

impl Board {
    /// Claims `key` for `experiment` unless another holds it (being computed
    /// or stored); a failed claim is taken over.
    fn claim(&self, key: &str, experiment: &'static str) -> Claimed {
        let Ok(mut s) = self.state.lock() else {
            return Claimed::Mine;
        };
        match s.get(key) {
            Some((owner, None | Some(true))) if *owner != experiment => Claimed::Theirs,
            _ => {
                s.insert(key.to_string(), (experiment, None));
                Claimed::Mine
            }
        }
    }

    fn settle(&self, key: &str, experiment: &'static str, stored: bool) {
        if let Ok(mut s) = self.state.lock() {
            s.insert(key.to_string(), (experiment, Some(stored)));
        }
        self.changed.notify_all();
    }

    /// Marks every cell `experiment` still computes as failed (it has ended).
    fn end(&self, experiment: &'static str) {
        if let Ok(mut s) = self.state.lock() {
            for v in s.values_mut() {
                if v.0 == experiment && v.1.is_none() {
                    v.1 = Some(false);
                }
            }
        }
        self.changed.notify_all();
    }

    /// Waits until `key` is settled: true when it is stored.
    fn wait_for(&self, key: &str) -> bool {
        let Ok(mut s) = self.state.lock() else {
            return false;
        };
        loop {
            match s.get(key) {
                Some((_, Some(stored))) => return *stored,
                Some((_, None)) => {}
                None => return false,
            }
            s = match self.changed.wait(s) {
                Ok(s) => s,
                Err(_) => return false,
            };
        }
    }
}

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

/// What an experiment's `run` gets.
pub struct RunCtx {
    pub name: &'static str,
    pub profile: Profile,
    /// The sweep's seeds (`--seeds`).
    pub seeds: SeedSet,
    /// `DIR/NAME`, already created: where plots go.
    pub dir: PathBuf,
    /// Progress of this experiment: set its length, then `inc` as work is done
    /// (from any cell: the bar is shared).
    pub progress: ProgressBar,
    cells: Cells,
    /// `DIR`.
    out: PathBuf,
    board: Arc<Board>,
    /// The numeric path of this process, recorded in every cell it computes.
    numeric_path: NumericPath,
}

/// One cell of a call: its label, seed, serialised config, stream and key.
struct CellSpec {
    label: String,
    seed: u64,
    config: Arc<Value>,
    stream: Option<String>,
    key: String,
}

/// How one cell of a call is obtained.
enum Source {
    /// Read back from this stored file.
    Stored,
    /// Computed here.
    Compute,
    /// Computed by another experiment of the sweep: wait for it.
    Wait,
    /// Read from the pre-content-key layout (`migrate`).
    Migrate,
    /// Left to another shard (or missing in a merge).
    Missing,
}

impl RunCtx {
    /// The path of a file in the experiment's folder.
    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.join(file)
    }

    /// A per-cell scratch folder (created) for checkpoints of the cell
    /// (`label`, `seed`) of the `over_*` call now running; `label` is `""` for
    /// `over_seeds`. It survives a kill, so an interrupted cell rerun by
    /// `--resume` finds what it saved there; it is removed once the cell is stored.
    pub fn cell_dir(&self, label: &str, seed: u64) -> Result<PathBuf> {
        let key = self
            .cells
            .current
            .lock()
            .ok()
            .and_then(|m| m.get(&(label.to_string(), seed)).cloned())
            .ok_or_else(|| {
                SweepError::Sweep(format!(
                    "{}: no cell `{label}`, seed {seed} in the call now running",
                    self.name
                ))
            })?;
        let dir = self.cells.work.join(key);
        std::fs::create_dir_all(&dir).map_err(SweepError::io(&dir))?;
        Ok(dir)
    }

    /// Runs `f(seed, rng)` for every seed of the sweep (in parallel) and
    /// returns the results in seed order. `config` is everything the cells
    /// depend on besides the seed; seed `s` gets `seeded_rng(NAME, s)`.
    pub fn over_seeds<C, T, F>(&self, config: &C, f: F) -> Result<Vec<T>>
    where
        C: Serialize,
        T: Serialize + DeserializeOwned + Send,
        F: Fn(u64, &mut ChaCha8Rng) -> Result<T> + Sync,
    {
        let seeds = self.seeds.clone();
        self.over_seeds_in(&seeds, config, f)
    }

    /// [`RunCtx::over_seeds`] over `seeds` instead of the sweep's seeds (for
    /// instance `ctx.seeds.at_least(5)`).
    pub fn over_seeds_in<C, T, F>(&self, seeds: &SeedSet, config: &C, f: F) -> Result<Vec<T>>
    where
        C: Serialize,
        T: Serialize + DeserializeOwned + Send,
        F: Fn(u64, &mut ChaCha8Rng) -> Result<T> + Sync,
    {
        let config = Arc::new(self.serialise(config)?);
        let specs = seeds
            .iter()
            .map(|seed| self.spec("", seed, config.clone(), Some(self.name.to_string())))
            .collect();
        self.note_seeds(seeds);
        self.run_cells(specs, |spec| {
            let mut rng = seeded_rng(self.name, spec.seed);
            f(spec.seed, &mut rng)
        })
    }

    /// Runs `f(label, seed, rng)` for every `(label, config)` of `configs` and
    /// every seed of the sweep (in parallel) and returns the results indexed
    /// `[config][seed]`. The cell's RNG is keyed by `NAME/label`, its stream
    /// is the seed; the key covers the stream, so these cells are this
    /// experiment's own.
    pub fn over_grid<C, T, F>(&self, configs: &[(String, C)], f: F) -> Result<Vec<Vec<T>>>
    where
        C: Serialize,
        T: Serialize + DeserializeOwned + Send,
        F: Fn(&str, u64, &mut ChaCha8Rng) -> Result<T> + Sync,
    {
        self.grid(configs, true, |spec| {
            let stream = spec.stream.as_deref().unwrap_or(self.name);
            let mut rng = seeded_rng(stream, spec.seed);
            f(&spec.label, spec.seed, &mut rng)
        })
    }

    /// [`RunCtx::over_grid`] for cells that draw no randomness from the
    /// engine: `f(label, seed)` depends on the config and the seed only (it
    /// seeds its own RNGs from them). The key is the config's and the seed's,
    /// so any experiment that asks for the same config gets the same cell,
    /// computed once in a sweep that runs both.
    pub fn over_shared_grid<C, T, F>(&self, configs: &[(String, C)], f: F) -> Result<Vec<Vec<T>>>
    where
        C: Serialize,
        T: Serialize + DeserializeOwned + Send,
        F: Fn(&str, u64) -> Result<T> + Sync,
    {
        self.grid(configs, false, |spec| f(&spec.label, spec.seed))
    }

    fn grid<C, T, F>(&self, configs: &[(String, C)], streams: bool, f: F) -> Result<Vec<Vec<T>>>
    where
        C: Serialize,
        T: Serialize + DeserializeOwned + Send,
        F: Fn(&CellSpec) -> Result<T> + Sync,
    {
        for (i, (label, _)) in configs.iter().enumerate() {
            if label.is_empty() || configs[..i].iter().any(|(l, _)| l == label) {
                return Err(SweepError::Sweep(format!(
                    "{}: a grid needs distinct, non-empty labels (got `{label}`)",
                    self.name
                )));
            }
        }
        let seeds = self.seeds.clone();
        self.note_seeds(&seeds);
        let mut specs = Vec::new();
        for (label, config) in configs {
            let config = Arc::new(self.serialise(config)?);
            let stream = streams.then(|| format!("{}/{label}", self.name));
            for seed in seeds.iter() {
                specs.push(self.spec(label, seed, config.clone(), stream.clone()));
            }
        }
        let flat = self.run_cells(specs, f)?;
        let mut it = flat.into_iter();
        Ok(configs
            .iter()
            .map(|_| it.by_ref().take(seeds.len()).collect())
            .collect())
    }

    fn serialise<C: Serialize>(&self, config: &C) -> Result<Value> {
        serde_json::to_value(config).map_err(|e| {
            SweepError::Sweep(format!("{}: cannot serialise a config: {e}", self.name))
        })
    }

    fn spec(&self, label: &str, seed: u64, config: Arc<Value>, stream: Option<String>) -> CellSpec {
        CellSpec {
            key: cell_key(&config, seed, stream.as_deref()),
            label: label.to_string(),
            seed,
            config,
            stream,
        }
    }

    fn note_seeds(&self, seeds: &SeedSet) {
        if let Ok(mut u) = self.cells.seeds_used.lock() {
            u.extend(seeds.iter());
        }
    }

    /// The stored file of cell `key`: the one of this run's numeric path, else
    /// one of another path (the first in name order), else None.
    fn find_stored(&self, key: &str, listing: &BTreeSet<String>) -> Option<PathBuf> {
        let mine = cell_file_name(key, Some(&self.numeric_path));
        if listing.contains(&mine) {
            return Some(self.cells.dir.join(mine));
        }
        let prefix = format!("{key}-");
        listing
            .range(prefix.clone()..)
            .take_while(|n| n.starts_with(&prefix))
            .find(|n| n.ends_with(".json"))
            .map(|n| self.cells.dir.join(n))
    }

    /// The names of the files in `DIR/cells`.
    fn listing(&self) -> Result<BTreeSet<String>> {
        let dir = &self.cells.dir;
        let mut names = BTreeSet::new();
        for e in std::fs::read_dir(dir).map_err(SweepError::io(dir))? {
            let e = e.map_err(SweepError::io(dir))?;
            names.insert(e.file_name().to_string_lossy().to_string());
        }
        Ok(names)
    }

    /// Loads the stored cells among `specs`, waits for those another
    /// experiment of the sweep computes, computes this run's share of the
    /// others in parallel, and returns every value in the order of `specs`, or
    /// [`SweepError::CellsMissing`] when some are neither stored nor computed here.
    fn run_cells<T, F>(&self, specs: Vec<CellSpec>, f: F) -> Result<Vec<T>>
    where
        T: Serialize + DeserializeOwned + Send,
        F: Fn(&CellSpec) -> Result<T> + Sync,
    {
        let cells = &self.cells;
        let call = cells.calls.fetch_add(1, Ordering::SeqCst);
        for (i, s) in specs.iter().enumerate() {
            if let Some(other) = specs[..i].iter().find(|o| o.key == s.key) {
                return Err(SweepError::Sweep(format!(
                    "{}: cells `{}` and `{}` (seed {}) have the same config: the same cell twice",
                    self.name, other.label, s.label, s.seed
                )));
            }
        }
        self.note_index(&specs)?;
        // Waiting for another experiment's cell is done on this experiment's own
        // thread, never on a pool thread, whose work the other may need.
        let may_wait = rayon::current_thread_index().is_none();
        let listing = self.listing()?;
        let mut slots: Vec<Option<T>> = Vec::with_capacity(specs.len());
        let mut sources = Vec::with_capacity(specs.len());
        let mut other_paths = 0;
        for spec in &specs {
            let stored = self.find_stored(&spec.key, &listing);
            if let Some(path) = stored {
                match self.load::<T>(&path, spec) {
                    Ok((numeric_path, v)) => {
                        if numeric_path.as_ref() != Some(&self.numeric_path) {
                            other_paths += 1;
                        }
                        self.count_path(numeric_path);
                        slots.push(Some(v));
                        sources.push(Source::Stored);
                        cells.reused.fetch_add(1, Ordering::SeqCst);
                        // A scratch folder left by a kill between storing and cleaning.
                        let _ = std::fs::remove_dir_all(cells.work.join(&spec.key));
                        continue;
                    }
                    Err(e) => {
                        let aside = move_aside(&path)?;
                        eprintln!(
                            "warning: {e}; moved it to {}; {}",
                            aside.display(),
                            if cells.policy.computes(&spec.key) {
                                "the cell is computed again"
                            } else {
                                "the cell is not done"
                            }
                        );
                    }
                }
            }
            slots.push(None);
            sources.push(if cells.policy == Policy::Migrate {
                Source::Migrate
            } else if !cells.policy.computes(&spec.key) {
                Source::Missing
            } else if !may_wait {
                Source::Compute
            } else {
                match self.board.claim(&spec.key, self.name) {
                    Claimed::Mine => Source::Compute,
                    Claimed::Theirs => Source::Wait,
                }
            });
        }
        if other_paths > 0 {
            eprintln!(
                "warning: {}: {other_paths} stored cells of its call {call} were computed on other numeric paths than this run's ({}) or did not record theirs; a cell computed here may differ from them in its last bits",
                self.name, self.numeric_path
            );
        }
        if let Ok(mut m) = cells.current.lock() {
            *m = specs
                .iter()
                .map(|s| ((s.label.clone(), s.seed), s.key.clone()))
                .collect();
        }
        self.progress_message();
        let compute = |i: usize| -> Result<T> {
            let spec = &specs[i];
            let start = Instant::now();
            let value = f(spec)?;
            let here = Some(self.numeric_path.clone());
            let stored = self.store(spec, here.clone(), value)?;
            self.count_path(here);
            let work = cells.work.join(&spec.key);
            if work.exists() {
                std::fs::remove_dir_all(&work).map_err(SweepError::io(&work))?;
            }
            cells.computed.fetch_add(1, Ordering::SeqCst);
            if let Ok(mut s) = cells.seconds.lock() {
                let seconds = start.elapsed().as_secs_f64();
                // Under the lock, so that cells finishing together do not
                // overwrite each other's entries.
                record_cell_seconds(&self.out, &spec.key, seconds)?;
                s.insert(spec.key.clone(), seconds);
            }
            self.progress_message();
            Ok(stored)
        };
        let todo: Vec<usize> = (0..specs.len())
            .filter(|&i| matches!(sources[i], Source::Compute))
            .collect();
        let results = in_order(&todo, |&i| {
            let r = compute(i);
            self.board.settle(&specs[i].key, self.name, r.is_ok());
            r
        });
        self.place(&mut slots, &todo, results)?;
        // Cells another experiment computes: wait for each, else compute it here.
        let mut fallback = Vec::new();
        for (i, src) in sources.iter().enumerate() {
            match src {
                Source::Wait if self.board.wait_for(&specs[i].key) => {
                    let path = self
                        .cells
                        .dir
                        .join(cell_file_name(&specs[i].key, Some(&self.numeric_path)));
                    match self.load::<T>(&path, &specs[i]) {
                        Ok((numeric_path, v)) => {
                            self.count_path(numeric_path);
                            slots[i] = Some(v);
                            cells.shared.fetch_add(1, Ordering::SeqCst);
                            self.progress_message();
                        }
                        Err(_) => fallback.push(i),
                    }
                }
                Source::Wait => fallback.push(i),
                Source::Migrate => {
                    let (stem, numeric_path, v) = crate::migrate::old_cell::<T>(
                        &self.out,
                        self.name,
                        self.profile,
                        call,
                        &specs[i].label,
                        specs[i].seed,
                    )?;
                    let stored = self.store(&specs[i], numeric_path.clone(), v)?;
                    self.count_path(numeric_path);
                    slots[i] = Some(stored);
                    cells.reused.fetch_add(1, Ordering::SeqCst);
                    if let Ok(mut m) = cells.migrated.lock() {
                        m.push((stem, specs[i].key.clone()));
                    }
                }
                _ => {}
            }
        }
        let results = in_order(&fallback, |&i| compute(i));
        self.place(&mut slots, &fallback, results)?;
        let missing: Vec<String> = specs
            .iter()
            .zip(&sources)
            .filter(|(_, s)| matches!(s, Source::Missing))
            .map(|(spec, _)| {
                format!(
                    "{CELLS_DIR}/{} ({} `{}`, seed {})",
                    cell_file_name(&spec.key, Some(&self.numeric_path)),
                    self.name,
                    spec.label,
                    spec.seed
                )
            })
            .collect();
        if !missing.is_empty() {
            let n = missing.len();
            if let Ok(mut m) = cells.missing.lock() {
                m.extend(missing);
            }
            return Err(SweepError::CellsMissing {
                experiment: self.name.to_string(),
                count: n,
            });
        }
        slots
            .into_iter()
            .collect::<Option<Vec<T>>>()
            .ok_or_else(|| SweepError::Sweep(format!("{}: a cell has no value", self.name)))
    }

    /// Adds a call's cells to the experiment's `cells.json`.
    fn note_index(&self, specs: &[CellSpec]) -> Result<()> {
        let Ok(mut index) = self.cells.index.lock() else {
            return Ok(());
        };
        index.extend(specs.iter().map(|s| IndexEntry {
            label: s.label.clone(),
            seed: s.seed,
            key: s.key.clone(),
        }));
        write_atomic(
            &self.cells.index_path,
            serde_json::to_string_pretty(&*index)?.as_bytes(),
        )
    }

    /// Puts the results of [`in_order`] over the cell indices `list` into
    /// their slots, or returns the first cell's error.
    fn place<T>(
        &self,
        slots: &mut [Option<T>],
        list: &[usize],
        results: Vec<Option<Result<T>>>,
    ) -> Result<()> {
        for (&i, r) in list.iter().zip(results) {
            let r =
                r.ok_or_else(|| SweepError::Sweep(format!("{}: a cell was never run", self.name)))?;
            slots[i] = Some(r?);
        }
        Ok(())
    }

    /// Writes a value as cell `spec` computed on `numeric_path` and returns it
    /// as read back (the value aggregated is the one read back, as on resume).
    fn store<T: Serialize + DeserializeOwned>(
        &self,
        spec: &CellSpec,
        numeric_path: Option<NumericPath>,
        value: T,
    ) -> Result<T> {
        let path = self
            .cells
            .dir
            .join(cell_file_name(&spec.key, numeric_path.as_ref()));
        let file = CellFile {
            key: &spec.key,
            config: &spec.config,
            seed: spec.seed,
            stream: spec.stream.as_deref(),
            numeric_path: numeric_path.as_ref(),
            value,
        };
        let bytes = serde_json::to_vec_pretty(&file)?;
        let (_, stored) = self.decode(&path, &bytes, spec)?;
        write_atomic(&path, &bytes)?;
        Ok(stored)
    }

    fn load<T: DeserializeOwned>(
        &self,
        path: &Path,
        spec: &CellSpec,
    ) -> Result<(Option<NumericPath>, T)> {
        let bytes = std::fs::read(path).map_err(SweepError::io(path))?;
        self.decode(path, &bytes, spec)
    }

    /// Parses a stored cell and checks that it is cell `spec`; returns its
    /// numeric path and value.
    fn decode<T: DeserializeOwned>(
        &self,
        path: &Path,
        bytes: &[u8],
        spec: &CellSpec,
    ) -> Result<(Option<NumericPath>, T)> {
        let cell: StoredCell<T> = crate::cell_json::from_slice(bytes).map_err(|e| {
            SweepError::Sweep(format!("{}: cannot read the cell ({e})", path.display()))
        })?;
        if cell.key != spec.key || cell.seed != spec.seed {
            return Err(SweepError::Sweep(format!(
                "{}: holds cell {} (seed {}), not {} (seed {})",
                path.display(),
                cell.key,
                cell.seed,
                spec.key,
                spec.seed
            )));
        }
        Ok((cell.numeric_path, cell.value))
    }

    fn count_path(&self, path: Option<NumericPath>) {
        if let Ok(mut counts) = self.cells.paths.lock() {
            *counts.entry(path).or_default() += 1;
        }
    }

    fn progress_message(&self) {
        self.progress.set_message(counts_text(&self.cells));
    }
}

/// "cells: 4 run, 2 reused, 2 shared".
fn counts_text(c: &Cells) -> String {
    let (computed, reused, shared) = (
        c.computed.load(Ordering::SeqCst),
        c.reused.load(Ordering::SeqCst),
        c.shared.load(Ordering::SeqCst),
    );
    let mut s = format!("cells: {computed} run, {reused} reused");
    if shared > 0 {
        s.push_str(&format!(", {shared} shared"));
    }
    s
}

/// `f` of every item on the rayon pool, begun in the items' order: each of
/// the pool's threads takes the next item not yet begun, so that a long sweep
/// interrupted part way has finished its first cells (its first configs)
/// rather than the first cells of each half, as a split `par_iter` would.
/// The results come back in the items' order (None only for an item that
/// was never run, which would be a bug here).
fn in_order<I: Sync, R: Send>(items: &[I], f: impl Fn(&I) -> R + Sync) -> Vec<Option<R>> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<R>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    let workers = rayon::current_num_threads().min(items.len());
    rayon::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|_| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(item) = items.get(i) else { break };
                let r = f(item);
                if let Ok(mut v) = results.lock() {
                    v[i] = Some(r);
                }
            });
        }
    });
    results.into_inner().unwrap_or_else(|e| e.into_inner())
}

/// The RNG of seed `seed` of the experiment `name`.
pub fn seeded_rng(name: &str, seed: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(name_key(name));
    rng.set_stream(seed);
    rng
}

/// What a sweep runs and how.
pub struct Sweep {
    pub experiments: Vec<Experiment>,
    pub profile: Profile,
    pub seeds: SeedSet,
    pub out: PathBuf,
    pub policy: Policy,
    /// The report's provenance lines.
    pub provenance: report::Provenance,
}

/// One experiment's run: what it came to, its wall time, its cells' seconds
/// and the cells it lacked.
type Report = (Result<Ran>, f64, BTreeMap<String, f64>, Vec<String>);

/// What one experiment's run came to.
enum Ran {
    Done(Box<Finished>),
    /// Some cells are not here (a shard's share, or missing in a merge).
    Partial,
}

/// Runs the experiments of `sweep` into `sweep.out`, side by side (each on a
/// thread of its own), their cells in parallel on the global rayon pool. With every cell present it
/// writes each experiment's summary.json, metrics.csv, report.md and plots and
/// then `out/report.md` and `out/report.html`; a shard writes cells only. Timings
/// go to `out/timing.json` and stderr, never into the reports. Returns the
/// finished experiments (empty for a shard).
pub fn run(sweep: &Sweep) -> Result<Vec<Finished>> {
    let out = &sweep.out;
    // The shared store's leftovers of a killed run are removed here, before
    // any experiment writes into it.
    let cells_dir = out.join(CELLS_DIR);
    for d in [out, &cells_dir] {
        std::fs::create_dir_all(d).map_err(SweepError::io(d))?;
        remove_temp_files(d)?;
    }
    let style = ProgressStyle::with_template(
        "{prefix:>24} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta} {msg}",
    )
    .map_err(|e| SweepError::Sweep(format!("progress template: {e}")))?
    .progress_chars("=> ");
    let multi = MultiProgress::with_draw_target(ProgressDrawTarget::stderr());
    let n = sweep.experiments.len();
    let start = Instant::now();
    eprintln!(
        "{n} experiment{}, profile {}, {}, {}, cells in parallel on {} threads, into {}",
        if n == 1 { "" } else { "s" },
        sweep.profile.name(),
        sweep.seeds.describe(),
        match sweep.policy {
            Policy::All => "every cell not stored yet".to_string(),
            Policy::Shard(s) => format!("shard {s} of the cells not stored yet"),
            Policy::LoadOnly => "stored cells only".to_string(),
            Policy::Migrate => "cells moved from the old layout".to_string(),
        },
        rayon::current_num_threads(),
        out.display()
    );
    let shard_mode = matches!(sweep.policy, Policy::Shard(_));
    let board = Arc::new(Board::default());
    let one = |i: usize, e: &Experiment| -> Report {
        let progress = multi.add(
            ProgressBar::new(1)
                .with_style(style.clone())
                .with_prefix(format!("{} ({}/{n})", e.name, i + 1)),
        );
        let t0 = Instant::now();
        let (ran, cells) = run_one(sweep, e, progress.clone(), shard_mode, board.clone());
        progress.finish_and_clear();
        multi.remove(&progress);
        let wall = t0.elapsed().as_secs_f64();
        let seconds = cells.seconds.lock().map(|s| s.clone()).unwrap_or_default();
        let missing = cells.missing.lock().map(|m| m.clone()).unwrap_or_default();
        let line = match &ran {
            Ok(Ran::Done(f)) => format!(
                "{} ({}; {wall:.1} s)",
                report::one_line(f),
                counts_text(&cells)
            ),
            Ok(Ran::Partial) => format!(
                "{}: {}, {} left to other shards ({wall:.1} s)",
                e.name,
                counts_text(&cells),
                missing.len()
            ),
            Err(err) => format!("{}: error: {err}", e.name),
        };
        multi.suspend(|| eprintln!("{line}"));
        (ran, wall, seconds, missing)
    };
    // One thread per experiment (not a pool thread: an experiment may wait for
    // another's cell, and the pool's threads must stay free to compute it).
    let results: Vec<Report> = std::thread::scope(|scope| {
        let handles: Vec<_> = sweep
            .experiments
            .iter()
            .enumerate()
            .map(|(i, e)| {
                std::thread::Builder::new()
                    .name(e.name.to_string())
                    .stack_size(8 << 20)
                    .spawn_scoped(scope, move || one(i, e))
            })
            .collect();
        handles
            .into_iter()
            .zip(&sweep.experiments)
            .map(|(h, e)| match h {
                Ok(h) => h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)),
                Err(err) => (
                    Err(SweepError::Sweep(format!(
                        "{}: cannot start a thread: {err}",
                        e.name
                    ))),
                    0.0,
                    BTreeMap::new(),
                    Vec::new(),
                ),
            })
            .collect()
    });

    let mut timing = serde_json::Map::new();
    let mut done = Vec::new();
    let mut missing_all = Vec::new();
    let mut first_err = None;
    for (e, (ran, wall, seconds, missing)) in sweep.experiments.iter().zip(results) {
        timing.insert(
            e.name.to_string(),
            serde_json::json!({"wall_s": wall, "cell_s": seconds}),
        );
        match ran {
            Ok(Ran::Done(f)) => done.push(*f),
            Ok(Ran::Partial) => missing_all.extend(missing),
            Err(err) => {
                first_err.get_or_insert(err);
            }
        }
    }
    timing.insert(
        "total_wall_s".into(),
        serde_json::json!(start.elapsed().as_secs_f64()),
    );
    write_atomic(
        &out.join("timing.json"),
        serde_json::to_string_pretty(&timing)?.as_bytes(),
    )?;
    // Every cell's scratch folder is removed once the cell is stored.
    let _ = std::fs::remove_dir(out.join(WORK_DIR));
    if let Some(err) = first_err {
        return Err(err);
    }
    if shard_mode {
        return Ok(Vec::new());
    }
    if !missing_all.is_empty() {
        return Err(SweepError::MissingCells(missing_all));
    }
    report::write_joint(out, &done, &sweep.provenance)?;
    Ok(done)
}

/// Runs one experiment; a shard's experiment aggregates into a scratch folder
/// that is removed (a shard writes cells only).
fn run_one(
    sweep: &Sweep,
    e: &Experiment,
    progress: ProgressBar,
    shard: bool,
    board: Arc<Board>,
) -> (Result<Ran>, Cells) {
    /// Tells the board the experiment has ended, however it ends (a panic too),
    /// so that no other experiment waits for its cells for ever.
    struct Ended<'a>(&'a Board, &'static str);
    impl Drop for Ended<'_> {
        fn drop(&mut self) {
            self.0.end(self.1);
        }
    }
    let _ended = Ended(&board, e.name);
    let base = sweep.out.join(e.name);
    let cells = Cells {
        dir: sweep.out.join(CELLS_DIR),
        work: sweep.out.join(WORK_DIR),
        index_path: base.join(INDEX_FILE),
        policy: sweep.policy,
        calls: AtomicUsize::new(0),
        computed: AtomicUsize::new(0),
        reused: AtomicUsize::new(0),
        shared: AtomicUsize::new(0),
        missing: Mutex::new(Vec::new()),
        seconds: Mutex::new(BTreeMap::new()),
        seeds_used: Mutex::new(BTreeSet::new()),
        paths: Mutex::new(BTreeMap::new()),
        index: Mutex::new(Vec::new()),
        migrated: Mutex::new(Vec::new()),
        current: Mutex::new(HashMap::new()),
    };
    let dir = if shard {
        sweep.out.join(".shard-scratch").join(e.name)
    } else {
        base.clone()
    };
    let ctx = RunCtx {
        name: e.name,
        profile: sweep.profile,
        seeds: sweep.seeds.clone(),
        dir: dir.clone(),
        progress,
        cells,
        out: sweep.out.clone(),
        board: board.clone(),
        numeric_path: NumericPath::here(),
    };
    let ran = (|| -> Result<Ran> {
        for d in [&dir, &base] {
            std::fs::create_dir_all(d).map_err(SweepError::io(d))?;
            remove_temp_files(d)?;
        }
        let outcome = match (e.run)(&ctx) {
            Ok(o) => o,
            Err(SweepError::CellsMissing { .. }) => return Ok(Ran::Partial),
            Err(err) => return Err(err),
        };
        if shard {
            return Ok(Ran::Partial);
        }
        if sweep.policy == Policy::Migrate {
            let stems = ctx
                .cells
                .migrated
                .lock()
                .map(|m| m.clone())
                .unwrap_or_default();
            crate::migrate::finish(&sweep.out, e.name, &stems)?;
        }
        let finished = Finished {
            name: e.name,
            description: e.description,
            paper: e.paper,
            profile: sweep.profile,
            seeds: ctx
                .cells
                .seeds_used
                .lock()
                .ok()
                .and_then(|u| SeedSet::new(u.iter().copied().collect()).ok())
                .unwrap_or_else(|| sweep.seeds.clone()),
            numeric_paths: ctx
                .cells
                .paths
                .lock()
                .map(|p| p.clone())
                .unwrap_or_default(),
            outcome,
        };
        report::write_experiment(&dir, &finished)?;
        Ok(Ran::Done(Box::new(finished)))
    })();
    if shard {
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir(sweep.out.join(".shard-scratch"));
    }
    let RunCtx { cells, .. } = ctx;
    (ran, cells)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn seeds_are_reproducible_and_distinct() {
        let a: u64 = seeded_rng("x", 0).random();
        let b: u64 = seeded_rng("x", 0).random();
        let c: u64 = seeded_rng("x", 1).random();
        let d: u64 = seeded_rng("y", 0).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }

    #[test]
    fn shard_specs_parse_and_reject() {
        assert_eq!("2/4".parse::<Shard>(), Ok(Shard { index: 2, count: 4 }));
        for bad in ["0/4", "5/4", "1/0", "a/2", "2", "1/2/3", "-1/2", ""] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn every_cell_lands_on_one_shard_and_shards_share_the_load() {
        for count in 1..5 {
            let mut per = vec![0usize; count];
            for seed in 0..400 {
                per[shard_of(&cell_key(&serde_json::json!({"n": 1}), seed, None), count)] += 1;
            }
            // 400 keys hashed into `count` shards: each gets a fair share.
            assert!(per.iter().all(|&p| p > 400 / count / 2), "{per:?}");
        }
    }

    #[test]
    fn in_order_begins_items_in_order_and_returns_them_in_order() {
        let items: Vec<usize> = (0..40).collect();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let begun = Mutex::new(Vec::new());
            let out = pool.install(|| {
                in_order(&items, |&i| {
                    begun.lock().unwrap().push(i);
                    std::thread::sleep(std::time::Duration::from_millis((i % 3) as u64));
                    i * i
                })
            });
            let want: Vec<Option<usize>> = items.iter().map(|i| Some(i * i)).collect();
            assert_eq!(out, want);
            let begun = begun.into_inner().unwrap();
            // Every item once; with one thread, exactly in order. With more,
            // no item begins before one that is `threads` places earlier.
            let mut sorted = begun.clone();
            sorted.sort();
            assert_eq!(sorted, items);
            for (pos, &i) in begun.iter().enumerate() {
                assert!(
                    i < pos + threads,
                    "item {i} began at {pos} on {threads} threads"
                );
            }
        }
        assert!(in_order(&[] as &[u8], |_| 1).is_empty());
    }

    #[test]
    fn cell_keys_are_the_content_and_only_the_content() {
        use serde_json::json;
        let a = json!({"steps": 10, "lr": 0.5, "task": {"env": "X", "horizon": 500}});
        // The same content in another key order is the same cell.
        let b: Value = serde_json::from_str(
            r#"{"task": {"horizon": 500, "env": "X"}, "lr": 0.5, "steps": 10}"#,
        )
        .unwrap();
        assert_eq!(cell_key(&a, 3, None), cell_key(&b, 3, None));
        let key = cell_key(&a, 3, None);
        assert_eq!(key.len(), 32);
        assert!(key.chars().all(|c| c.is_ascii_hexdigit()));
        // Anything else is another cell: a setting, the seed, the stream.
        assert_ne!(
            key,
            cell_key(
                &json!({"steps": 11, "lr": 0.5, "task": {"env": "X", "horizon": 500}}),
                3,
                None
            )
        );
        assert_ne!(
            key,
            cell_key(
                &json!({"steps": 10, "lr": 0.25, "task": {"env": "X", "horizon": 500}}),
                3,
                None
            )
        );
        assert_ne!(key, cell_key(&a, 4, None));
        assert_ne!(key, cell_key(&a, 3, Some("exp/a")));
        assert_ne!(
            cell_key(&a, 3, Some("exp/a")),
            cell_key(&a, 3, Some("exp/b"))
        );
        // The file name adds the numeric path, so a cell computed on another
        // path is another file.
        let here = NumericPath {
            tanh: "fma".into(),
            gemm: "avx2".into(),
            tiled: "avx2".into(),
        };
        let other = NumericPath {
            tanh: "sse2".into(),
            ..here.clone()
        };
        assert_ne!(
            cell_file_name(&key, Some(&here)),
            cell_file_name(&key, Some(&other))
        );
        assert_eq!(cell_file_name(&key, None), format!("{key}-unrecorded.json"));
    }

    #[test]
    fn canonical_json_sorts_keys_at_every_depth() {
        let v: Value = serde_json::from_str(r#"{"b": [1, {"z": 1, "a": 2}], "a": "x"}"#).unwrap();
        let mut s = String::new();
        canonical_json(&v, &mut s);
        assert_eq!(s, r#"{"a":"x","b":[1,{"a":2,"z":1}]}"#);
    }
}
