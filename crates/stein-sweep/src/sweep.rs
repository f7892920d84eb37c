//! Sweeps: experiment x config x seed cells, stored one JSON file per finished
//! cell, run in parallel, resumed, sharded and merged.
//!
//! Every cell draws from its own `ChaCha8Rng`: the key is a hash of the
//! experiment's name (and, for [`RunCtx::over_grid`], of the config) and the
//! stream is the seed, so a cell's numbers do not depend on which other cells
//! run, in which order, nor on the thread count.
//!
//! A finished cell is written atomically to `DIR/NAME/cells/<cell>.json` and the
//! value the experiment aggregates is always the one read back from that JSON, so
//! a sweep that computed every cell, one that reused stored cells (`--resume`) and
//! one that joins shards (`merge`) aggregate the same numbers bit for bit.
//!
//! A stored cell that cannot be read back (truncated, garbled, or written by
//! another version of the experiment) is not done: it is moved aside to
//! `<cell>.json.corrupt` (never deleted), the move is reported on stderr, and the
//! cell is computed again.
//!
//! Experiments run side by side, each on a thread of its own, and hand their
//! cells to the global rayon pool. A cell that computes exactly what a cell of
//! another experiment computes ([`SameAs`], for instance svpg-alpha's alpha = 10
//! and svpg-stated's A2C SVPG on swing-up) is taken from that experiment when
//! both run in one sweep: the borrowing experiment waits, on its own thread, for
//! the other's cell to be stored and stores a copy under its own name. Its cell
//! file holds the same bytes as if it had computed the cell itself, so the
//! report is the same either way.

use crate::error::{Result, SweepError};
use crate::experiment::{Finished, Outcome, Profile};
use crate::numeric::{NumericPath, PathCounts};
use crate::report;
use crate::seeds::SeedSet;
use crate::store::{
    move_aside, move_aside_as, record_cell_seconds, remove_temp_files, write_atomic,
};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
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
}

impl Policy {
    /// Whether cell number `index` of call `call` of `experiment` is computed here.
    fn computes(self, experiment: &str, call: usize, index: usize) -> bool {
        match self {
            Policy::All => true,
            Policy::LoadOnly => false,
            Policy::Shard(s) => shard_of(experiment, call, index, s.count) + 1 == s.index,
        }
    }
}

/// The 0-based shard of a cell: round-robin over the cells of one call in their
/// order (configs, then seeds), offset by a hash of the experiment's name so that
/// experiments with fewer cells than shards do not all land on the first shard.
pub fn shard_of(experiment: &str, call: usize, index: usize, count: usize) -> usize {
    let offset = (name_key(experiment) % count as u64) as usize;
    (offset + call + index) % count
}

/// The stored form of a finished cell.
#[derive(Serialize, Deserialize)]
struct CellFile<T> {
    experiment: String,
    profile: Profile,
    call: usize,
    config: String,
    seed: u64,
    /// The settings the cell was computed with, as the experiment describes
    /// them ([`GridOptions::settings`]); absent when it gave none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    settings: Option<String>,
    /// The CPU paths the value was computed on; absent in cells stored before
    /// cells recorded them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    numeric_path: Option<NumericPath>,
    value: T,
}

/// The book-keeping of one experiment's cells in one run.
struct Cells {
    /// `DIR/NAME/cells`.
    dir: PathBuf,
    /// `DIR/NAME/work`: per-cell scratch folders (checkpoints).
    work: PathBuf,
    policy: Policy,
    /// [`Sweep::record_settings`].
    record_settings: bool,
    /// The number of `over_*` calls begun so far.
    calls: AtomicUsize,
    computed: AtomicUsize,
    reused: AtomicUsize,
    /// Cells taken from another experiment of the sweep ([`SameAs`]).
    shared: AtomicUsize,
    /// Cells that are neither stored nor computed here (shards, merge).
    missing: Mutex<Vec<String>>,
    /// Seconds spent on each computed cell (timing.json only).
    seconds: Mutex<BTreeMap<String, f64>>,
    /// Every seed an `over_*` call ran (an experiment may run more than the
    /// sweep's `--seeds`, e.g. the 5 an issue's threshold averages over).
    seeds_used: Mutex<BTreeSet<u64>>,
    /// The numeric paths of the cells aggregated, stored and computed.
    paths: Mutex<PathCounts>,
}

/// A cell of another experiment that computes the same value: cell (`config`,
/// seed) of call number `call` of `experiment` (`config` is `""` for
/// `over_seeds`). The other experiment must come earlier in the registry, so
/// that no two experiments wait for each other.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SameAs {
    pub experiment: &'static str,
    pub call: usize,
    pub config: &'static str,
}

/// What [`RunCtx::over_grid_with`] takes beside the configs.
#[derive(Debug, Clone, Copy, Default)]
pub struct GridOptions<'a> {
    /// Configs whose cells compute what a cell of another experiment computes.
    pub same: &'a [(&'a str, SameAs)],
    /// Each config's settings as text, in the order of the configs (or empty:
    /// none recorded). They are stored in the config's cells, and a stored cell
    /// whose settings differ from these is stale: it is moved aside to
    /// `<cell>.json.stale` and computed again, so that changing an experiment's
    /// settings never reuses cells computed under the old ones. A cell stored
    /// without settings (before they were recorded) is reused, with a warning.
    pub settings: &'a [String],
}

/// The identity of a cell within a sweep.
type CellKey = (&'static str, usize, String, u64);

/// What the experiments of one sweep tell each other about their cells, so
/// that an experiment can take a [`SameAs`] cell from another instead of
/// computing it again.
pub struct Board {
    /// The experiments of the sweep.
    names: Vec<&'static str>,
    state: Mutex<BoardState>,
    changed: Condvar,
}

#[derive(Default)]
struct BoardState {
    /// `(experiment, call)`: calls whose cells are all announced.
    announced: HashSet<(&'static str, usize)>,
    /// Experiments whose run has ended.
    ended: HashSet<&'static str>,
    /// Announced cells: `Some(true)` stored (its file can be read), `Some(false)`
    /// failed, `None` being computed.
    cells: HashMap<CellKey, Option<bool>>,
}

impl Board {
    pub fn new(experiments: &[Experiment]) -> Self {
        Board {
            names: experiments.iter().map(|e| e.name).collect(),
            state: Mutex::new(BoardState::default()),
            changed: Condvar::new(),
        }
    }

    fn update(&self, f: impl FnOnce(&mut BoardState)) {
        if let Ok(mut s) = self.state.lock() {
            f(&mut s);
        }
        self.changed.notify_all();
    }

    /// The cells call `call` of `experiment` will have: `Some(true)` for those
    /// already stored, `None` for those it computes.
    fn announce(&self, experiment: &'static str, call: usize, cells: Vec<(String, u64, bool)>) {
        self.update(|s| {
            for (config, seed, stored) in cells {
                s.cells
                    .insert((experiment, call, config, seed), stored.then_some(true));
            }
            s.announced.insert((experiment, call));
        });
    }

    fn settle(&self, key: CellKey, stored: bool) {
        self.update(|s| {
            s.cells.insert(key, Some(stored));
        });
    }

    fn end(&self, experiment: &'static str) {
        self.update(|s| {
            s.ended.insert(experiment);
        });
    }

    /// Waits until cell `key` is stored (true) or will not be (false: it failed,
    /// its experiment ended without it, or its call does not provide it).
    fn wait_for(&self, key: &CellKey) -> bool {
        let Ok(mut s) = self.state.lock() else {
            return false;
        };
        loop {
            match s.cells.get(key) {
                Some(Some(stored)) => return *stored,
                Some(None) if s.ended.contains(key.0) => return false,
                Some(None) => {}
                None if s.announced.contains(&(key.0, key.1)) || s.ended.contains(key.0) => {
                    return false
                }
                None => {}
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

/// A file-name-safe form of a config string: ASCII letters, digits, `.` and `_`
/// are kept, anything else becomes `_`, and when anything changed (or the name is
/// long) a hash of the original keeps distinct configs apart.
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
        format!("{kept}~{:08x}", name_key(config) as u32)
    }
}

/// The file stem of a cell: `c{call}-s{seed}` for `over_seeds`,
/// `c{call}-{config}-s{seed}` for `over_grid`.
fn cell_stem(call: usize, config: &str, seed: u64) -> String {
    if config.is_empty() {
        format!("c{call}-s{seed}")
    } else {
        format!("c{call}-{}-s{seed}", safe_name(config))
    }
}

/// How one cell of a call is obtained.
enum Source {
    /// Read back from its stored file.
    Stored,
    /// Computed here.
    Compute,
    /// Taken from another experiment of the sweep.
    Borrow(SameAs),
    /// Left to another shard (or missing in a merge).
    Missing,
}

impl RunCtx {
    /// The path of a file in the experiment's folder.
    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.join(file)
    }

    /// A per-cell scratch folder (created) for checkpoints of the cell
    /// (`config`, `seed`) of the `over_*` call now running; `config` is `""` for
    /// `over_seeds`. It survives a kill, so an interrupted cell rerun by
    /// `--resume` finds what it saved there; it is removed once the cell is stored.
    pub fn cell_dir(&self, config: &str, seed: u64) -> Result<PathBuf> {
        let call = self.cells.calls.load(Ordering::SeqCst).saturating_sub(1);
        let dir = self.cells.work.join(cell_stem(call, config, seed));
        std::fs::create_dir_all(&dir).map_err(SweepError::io(&dir))?;
        Ok(dir)
    }

    /// Runs `f(seed, rng)` for every seed of the sweep (in parallel) and returns
    /// the results in seed order. Seed `s` gets `seeded_rng(name, s)`.
    pub fn over_seeds<T, F>(&self, f: F) -> Result<Vec<T>>
    where
        T: Serialize + DeserializeOwned + Send,
        F: Fn(u64, &mut ChaCha8Rng) -> Result<T> + Sync,
    {
        let seeds = self.seeds.clone();
        self.over_seeds_in(&seeds, f)
    }

    /// [`RunCtx::over_seeds`] over `seeds` instead of the sweep's seeds (for
    /// instance `ctx.seeds.at_least(5)`).
    pub fn over_seeds_in<T, F>(&self, seeds: &SeedSet, f: F) -> Result<Vec<T>>
    where
        T: Serialize + DeserializeOwned + Send,
        F: Fn(u64, &mut ChaCha8Rng) -> Result<T> + Sync,
    {
        self.seed_cells(seeds, None, f)
    }

    /// [`RunCtx::over_seeds_in`] with the cells' settings recorded as text, as
    /// [`GridOptions::settings`] records a grid's: a stored cell computed under
    /// other settings is stale and computed again.
    pub fn over_seeds_with<T, F>(&self, seeds: &SeedSet, settings: &str, f: F) -> Result<Vec<T>>
    where
        T: Serialize + DeserializeOwned + Send,
        F: Fn(u64, &mut ChaCha8Rng) -> Result<T> + Sync,
    {
        self.seed_cells(seeds, Some(settings), f)
    }

    fn seed_cells<T, F>(&self, seeds: &SeedSet, settings: Option<&str>, f: F) -> Result<Vec<T>>
    where
        T: Serialize + DeserializeOwned + Send,
        F: Fn(u64, &mut ChaCha8Rng) -> Result<T> + Sync,
    {
        self.note_seeds(seeds);
        let keys: Vec<(String, u64)> = seeds.iter().map(|s| (String::new(), s)).collect();
        self.run_cells(
            keys,
            &[],
            &|_| settings.map(str::to_string),
            |_, seed| seeded_rng(self.name, seed),
            |_, seed, rng| f(seed, rng),
        )
    }

    /// Runs `f(config, seed, rng)` for every config and every seed of the sweep
    /// (in parallel) and returns the results indexed `[config][seed]` (seeds in
    /// the order of `ctx.seeds`). The cell's RNG is keyed by the experiment's name
    /// and the config, its stream is the seed.
    pub fn over_grid<T, F>(&self, configs: &[String], f: F) -> Result<Vec<Vec<T>>>
    where
        T: Serialize + DeserializeOwned + Send,
        F: Fn(&str, u64, &mut ChaCha8Rng) -> Result<T> + Sync,
    {
        self.over_grid_with(configs, GridOptions::default(), f)
    }

    /// [`RunCtx::over_grid`] with [`GridOptions`]: the configs' settings, kept
    /// with their cells, and the configs whose cells compute what cells of
    /// another experiment compute (`same` pairs a config with the other's cell,
    /// [`SameAs`]). When that experiment runs in the same sweep, those cells are
    /// taken from it (stored under this experiment's name too) instead of being
    /// computed twice; otherwise they are computed here as usual. The closure
    /// must return for such a config exactly what the other's does, and when
    /// both record settings they must be the same text, or the cell is
    /// computed here.
    pub fn over_grid_with<T, F>(
        &self,
        configs: &[String],
        options: GridOptions<'_>,
        f: F,
    ) -> Result<Vec<Vec<T>>>
    where
        T: Serialize + DeserializeOwned + Send,
        F: Fn(&str, u64, &mut ChaCha8Rng) -> Result<T> + Sync,
    {
        for (i, c) in configs.iter().enumerate() {
            if c.is_empty() || configs[..i].contains(c) {
                return Err(SweepError::Sweep(format!(
                    "{}: over_grid needs distinct, non-empty config names (got `{c}`)",
                    self.name
                )));
            }
        }
        let order = &self.board.names;
        if !options.settings.is_empty() && options.settings.len() != configs.len() {
            return Err(SweepError::Sweep(format!(
                "{}: {} settings for {} configs",
                self.name,
                options.settings.len(),
                configs.len()
            )));
        }
        // The other experiment must run earlier in the sweep, if it runs in
        // it at all, so that no two experiments wait for each other.
        let pos = |n: &str| order.iter().position(|&m| m == n);
        for (c, s) in options.same {
            let later = matches!((pos(s.experiment), pos(self.name)), (Some(a), Some(b)) if a >= b);
            if !configs.iter().any(|x| x == c) || later {
                return Err(SweepError::Sweep(format!(
                    "{}: config `{c}` is declared the same as a cell of {}, which must be a \
                     config of this call and an experiment that runs before this one",
                    self.name, s.experiment
                )));
            }
        }
        let seeds = self.seeds.clone();
        self.note_seeds(&seeds);
        let keys: Vec<(String, u64)> = configs
            .iter()
            .flat_map(|c| seeds.iter().map(move |s| (c.clone(), s)))
            .collect();
        let settings_of = |config: &str| {
            let i = configs.iter().position(|c| c == config)?;
            options.settings.get(i).cloned()
        };
        let flat = self.run_cells(
            keys,
            options.same,
            &settings_of,
            |config, seed| seeded_rng(&format!("{}/{config}", self.name), seed),
            f,
        )?;
        let mut it = flat.into_iter();
        Ok(configs
            .iter()
            .map(|_| it.by_ref().take(seeds.len()).collect())
            .collect())
    }

    fn note_seeds(&self, seeds: &SeedSet) {
        if let Ok(mut u) = self.cells.seeds_used.lock() {
            u.extend(seeds.iter());
        }
    }

    /// The file of cell (`config`, `seed`) of call `call`.
    fn cell_path(&self, call: usize, config: &str, seed: u64) -> PathBuf {
        self.cells
            .dir
            .join(format!("{}.json", cell_stem(call, config, seed)))
    }

    /// Loads the stored cells among `keys`, takes those declared the same as
    /// another experiment's from it when it runs in this sweep, computes this
    /// run's share of the others in parallel, and returns every value in the order
    /// of `keys`, or [`SweepError::CellsMissing`] when some are neither stored nor
    /// computed here.
    fn run_cells<T, R, F>(
        &self,
        keys: Vec<(String, u64)>,
        same: &[(&str, SameAs)],
        settings_of: &(dyn Fn(&str) -> Option<String> + Sync),
        rng_of: R,
        f: F,
    ) -> Result<Vec<T>>
    where
        T: Serialize + DeserializeOwned + Send,
        R: Fn(&str, u64) -> ChaCha8Rng + Sync,
        F: Fn(&str, u64, &mut ChaCha8Rng) -> Result<T> + Sync,
    {
        let cells = &self.cells;
        let call = cells.calls.fetch_add(1, Ordering::SeqCst);
        // Waiting for another experiment's cell is done on this experiment's own
        // thread, never on a pool thread, whose work the other may need.
        let may_wait = rayon::current_thread_index().is_none();
        let mut slots: Vec<Option<T>> = Vec::with_capacity(keys.len());
        let mut sources = Vec::with_capacity(keys.len());
        let (mut unrecorded, mut recorded, mut other_paths) = (0, 0, 0);
        for (i, (config, seed)) in keys.iter().enumerate() {
            let stem = cell_stem(call, config, *seed);
            let path = self.cell_path(call, config, *seed);
            if path.exists() {
                let bytes = std::fs::read(&path).map_err(SweepError::io(&path))?;
                let settings = settings_of(config);
                let settings = settings.as_deref();
                match self.decode(&path, &bytes, (self.name, call, config, *seed)) {
                    Ok((stored, _, _)) if settings_differ(settings, stored.as_deref()) => {
                        let aside = move_aside_as(&path, "stale")?;
                        eprintln!(
                            "warning: {}: computed with other settings than `{config}` has now; moved it to {}; {}",
                            path.display(),
                            aside.display(),
                            if cells.policy.computes(self.name, call, i) {
                                "the cell is computed again"
                            } else {
                                "the cell is not done"
                            }
                        );
                    }
                    Ok((stored, numeric_path, v)) => {
                        let v = match (settings, stored) {
                            (Some(s), None) if cells.record_settings => {
                                recorded += 1;
                                self.store(call, config, *seed, Some(s), numeric_path.clone(), v)?
                            }
                            (Some(_), None) => {
                                unrecorded += 1;
                                v
                            }
                            _ => v,
                        };
                        if numeric_path
                            .as_ref()
                            .is_some_and(|p| *p != self.numeric_path)
                        {
                            other_paths += 1;
                        }
                        self.count_path(numeric_path);
                        slots.push(Some(v));
                        sources.push(Source::Stored);
                        cells.reused.fetch_add(1, Ordering::SeqCst);
                        // A scratch folder left by a kill between storing and cleaning.
                        let _ = std::fs::remove_dir_all(cells.work.join(&stem));
                        continue;
                    }
                    Err(e) => {
                        let aside = move_aside(&path)?;
                        eprintln!(
                            "warning: {e}; moved it to {}; {}",
                            aside.display(),
                            if cells.policy.computes(self.name, call, i) {
                                "the cell is computed again"
                            } else {
                                "the cell is not done"
                            }
                        );
                    }
                }
            }
            slots.push(None);
            let borrow = same
                .iter()
                .find(|(c, _)| c == config)
                .map(|(_, s)| *s)
                .filter(|s| may_wait && self.board.names.contains(&s.experiment));
            sources.push(match (cells.policy.computes(self.name, call, i), borrow) {
                (false, _) => Source::Missing,
                (true, Some(s)) => Source::Borrow(s),
                (true, None) => Source::Compute,
            });
        }
        if unrecorded > 0 {
            eprintln!(
                "warning: {}: {unrecorded} stored cells of call {call} were written before cells kept their settings; they are reused as they are",
                self.name
            );
        }
        if other_paths > 0 {
            eprintln!(
                "warning: {}: {other_paths} stored cells of call {call} were computed on other numeric paths than this run's ({}); a cell computed here may differ from them in its last bits",
                self.name, self.numeric_path
            );
        }
        if recorded > 0 {
            eprintln!(
                "{}: today's settings written into {recorded} stored cells of call {call} that had none (--record-settings)",
                self.name
            );
        }
        self.board.announce(
            self.name,
            call,
            keys.iter()
                .zip(&sources)
                .filter(|(_, s)| matches!(s, Source::Stored | Source::Compute))
                .map(|((c, seed), s)| (c.clone(), *seed, matches!(s, Source::Stored)))
                .collect(),
        );
        self.progress_message();
        let compute = |i: usize| -> Result<T> {
            let (config, seed) = &keys[i];
            let start = Instant::now();
            let mut rng = rng_of(config, *seed);
            let value = f(config, *seed, &mut rng)?;
            let stem = cell_stem(call, config, *seed);
            let here = Some(self.numeric_path.clone());
            let stored = self.store(
                call,
                config,
                *seed,
                settings_of(config).as_deref(),
                here.clone(),
                value,
            )?;
            self.count_path(here);
            let work = cells.work.join(&stem);
            if work.exists() {
                std::fs::remove_dir_all(&work).map_err(SweepError::io(&work))?;
            }
            cells.computed.fetch_add(1, Ordering::SeqCst);
            if let Ok(mut s) = cells.seconds.lock() {
                let seconds = start.elapsed().as_secs_f64();
                // Under the lock, so that cells finishing together do not
                // overwrite each other's entries.
                record_cell_seconds(&cells.dir, &stem, seconds)?;
                s.insert(stem, seconds);
            }
            self.progress_message();
            Ok(stored)
        };
        let todo: Vec<usize> = (0..keys.len())
            .filter(|&i| matches!(sources[i], Source::Compute))
            .collect();
        let results = in_order(&todo, |&i| {
            let r = compute(i);
            let (config, seed) = &keys[i];
            self.board
                .settle((self.name, call, config.clone(), *seed), r.is_ok());
            r
        });
        self.place(&mut slots, &todo, results)?;
        // Cells of another experiment: wait for each, else compute it here.
        let mut fallback = Vec::new();
        for (i, src) in sources.iter().enumerate() {
            let Source::Borrow(s) = src else { continue };
            let (config, seed) = &keys[i];
            match self.borrow(call, config, *seed, settings_of(config).as_deref(), s)? {
                Some(v) => {
                    slots[i] = Some(v);
                    cells.shared.fetch_add(1, Ordering::SeqCst);
                    self.progress_message();
                }
                None => fallback.push(i),
            }
        }
        let results = in_order(&fallback, |&i| compute(i));
        self.place(&mut slots, &fallback, results)?;
        let missing: Vec<String> = keys
            .iter()
            .zip(&sources)
            .filter(|(_, s)| matches!(s, Source::Missing))
            .map(|((c, seed), _)| format!("{}/cells/{}.json", self.name, cell_stem(call, c, *seed)))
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

    /// Writes a computed value as cell (`config`, `seed`) of call `call` and
    /// returns it as read back (the value aggregated is the one read back, as on
    /// resume).
    fn store<T: Serialize + DeserializeOwned>(
        &self,
        call: usize,
        config: &str,
        seed: u64,
        settings: Option<&str>,
        numeric_path: Option<NumericPath>,
        value: T,
    ) -> Result<T> {
        let path = self.cell_path(call, config, seed);
        let file = CellFile {
            experiment: self.name.to_string(),
            profile: self.profile,
            call,
            config: config.to_string(),
            seed,
            settings: settings.map(str::to_string),
            numeric_path,
            value,
        };
        let bytes = serde_json::to_vec_pretty(&file)?;
        let (_, _, stored) = self.decode(&path, &bytes, (self.name, call, config, seed))?;
        write_atomic(&path, &bytes)?;
        Ok(stored)
    }

    /// Cell (`config`, `seed`) of call `call` taken from the experiment of `s`
    /// once it is stored there, or None when that experiment will not store it
    /// in this run, it cannot be read back, or both record settings and they
    /// differ.
    fn borrow<T: Serialize + DeserializeOwned>(
        &self,
        call: usize,
        config: &str,
        seed: u64,
        settings: Option<&str>,
        s: &SameAs,
    ) -> Result<Option<T>> {
        let key: CellKey = (s.experiment, s.call, s.config.to_string(), seed);
        if !self.board.wait_for(&key) {
            return Ok(None);
        }
        let path = self
            .out
            .join(s.experiment)
            .join("cells")
            .join(format!("{}.json", cell_stem(s.call, s.config, seed)));
        let Ok(bytes) = std::fs::read(&path) else {
            return Ok(None);
        };
        let Ok((theirs, numeric_path, value)) =
            self.decode::<T>(&path, &bytes, (s.experiment, s.call, s.config, seed))
        else {
            return Ok(None);
        };
        if settings_differ(settings, theirs.as_deref()) {
            eprintln!(
                "warning: {}: `{config}` is declared the same as {}'s `{}`, but their settings differ; computing it here",
                self.name, s.experiment, s.config
            );
            return Ok(None);
        }
        self.count_path(numeric_path.clone());
        Ok(Some(self.store(
            call,
            config,
            seed,
            settings,
            numeric_path,
            value,
        )?))
    }

    /// Parses a stored cell and checks that it is cell `(experiment, call,
    /// config, seed)` of this profile; returns its settings, numeric path and
    /// value.
    fn decode<T: DeserializeOwned>(
        &self,
        path: &Path,
        bytes: &[u8],
        (experiment, call, config, seed): (&str, usize, &str, u64),
    ) -> Result<(Option<String>, Option<NumericPath>, T)> {
        let cell: CellFile<T> = crate::cell_json::from_slice(bytes).map_err(|e| {
            SweepError::Sweep(format!("{}: cannot read the cell ({e})", path.display()))
        })?;
        if cell.experiment != experiment
            || cell.profile != self.profile
            || cell.call != call
            || cell.config != config
            || cell.seed != seed
        {
            return Err(SweepError::Sweep(format!(
                "{}: holds cell {}/{}/call {}/`{}`/seed {}, not {experiment}/{}/call {call}/`{config}`/seed {seed}",
                path.display(),
                cell.experiment,
                cell.profile.name(),
                cell.call,
                cell.config,
                cell.seed,
                self.profile.name(),
            )));
        }
        Ok((cell.settings, cell.numeric_path, cell.value))
    }

    fn count_path(&self, path: Option<NumericPath>) {
        if let Ok(mut counts) = self.cells.paths.lock() {
            *counts.entry(path).or_default() += 1;
        }
    }

    fn progress_message(&self) {
        let c = &self.cells;
        self.progress.set_message(counts_text(c));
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

/// Whether a stored cell's settings (`stored`) say it was computed under
/// other settings than the experiment gives now (`ours`). Either side
/// recording none (an experiment that gives none, a cell stored before
/// settings were kept) is not a difference.
fn settings_differ(ours: Option<&str>, stored: Option<&str>) -> bool {
    matches!((ours, stored), (Some(a), Some(b)) if a != b)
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

/// FNV-1a of a name: the experiment's RNG key.
pub fn name_key(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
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
    /// Write the settings experiments record now into stored cells that were
    /// written before cells kept settings (`reproduce --record-settings`).
    pub record_settings: bool,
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
    std::fs::create_dir_all(out).map_err(SweepError::io(out))?;
    remove_temp_files(out)?;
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
        },
        rayon::current_num_threads(),
        out.display()
    );
    let shard_mode = matches!(sweep.policy, Policy::Shard(_));
    let board = Arc::new(Board::new(&sweep.experiments));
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
        dir: base.join("cells"),
        work: base.join("work"),
        policy: sweep.policy,
        record_settings: sweep.record_settings,
        calls: AtomicUsize::new(0),
        computed: AtomicUsize::new(0),
        reused: AtomicUsize::new(0),
        shared: AtomicUsize::new(0),
        missing: Mutex::new(Vec::new()),
        seconds: Mutex::new(BTreeMap::new()),
        seeds_used: Mutex::new(BTreeSet::new()),
        paths: Mutex::new(BTreeMap::new()),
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
        for d in [&dir, &ctx.cells.dir] {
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
        let work = &ctx.cells.work;
        if work.exists() {
            std::fs::remove_dir_all(work).map_err(SweepError::io(work))?;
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
    fn shards_split_every_call_evenly() {
        for count in 1..5 {
            let mut per = vec![0usize; count];
            for i in 0..12 {
                per[shard_of("svgd-mvn", 1, i, count)] += 1;
            }
            assert!(per.iter().all(|&p| p == 12 / count || p == 12 / count + 1));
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
    fn cell_names_are_safe_and_distinct() {
        assert_eq!(cell_stem(0, "", 3), "c0-s3");
        assert_eq!(cell_stem(1, "alpha_0.5", 2), "c1-alpha_0.5-s2");
        let a = cell_stem(0, "a b", 0);
        let b = cell_stem(0, "a/b", 0);
        assert_ne!(a, b);
        assert!(a
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._~-".contains(c)));
    }
}
