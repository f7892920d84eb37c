//! The command line of a reproduction program (`cargo xtask`, or a user's
//! own binary): `list`, `reproduce` (sweeps that resume, shard and record
//! their settings), `merge` and `results-page`, over the experiments of a
//! [`Registry`]. Usage errors exit 2 before anything is written.

use crate::error::{Result, SweepError};
use crate::experiment::{Finished, Profile};
use crate::manifest::{list_paths, read_manifest, union_paths, write_manifest, Manifest};
use crate::numeric::NumericPath;
use crate::report;
use crate::seeds::SeedSet;
use crate::store;
use crate::sweep::{Experiment, Policy, Shard, Sweep};
use clap::Subcommand;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum Command {
    /// The registered experiments, each with the paper result it reproduces.
    List,
    /// Runs experiments as a sweep of cells (experiment x config x seed) into DIR:
    /// DIR/cells/KEY-PATH.json, DIR/NAME/{cells.json, summary.json, metrics.csv, report.md, plots},
    /// DIR/report.md and DIR/report.html (docs/reproduce.md).
    Reproduce {
        /// Experiments to run (default: every registered experiment).
        names: Vec<String>,
        /// quick: minutes on a laptop; paper: the published scale.
        #[arg(long, value_enum)]
        profile: Option<Profile>,
        /// Seeds: a count N (seeds 0..N), a range A..B (A to B - 1) or a list
        /// such as 3,7,11; default 3 (0..3) for quick, 10 for paper.
        #[arg(long, value_name = "N|A..B|LIST")]
        seeds: Option<SeedSet>,
        /// Output folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// A JSON file with any of "experiments" (names), "profile" and "seeds";
        /// the command line overrides it.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Continue the sweep in --out: finished cells are reused, the others run.
        #[arg(long, conflicts_with = "fresh")]
        resume: bool,
        /// Discard the chosen experiments' stored cells in --out and start over.
        #[arg(long)]
        fresh: bool,
        /// Run only shard K of N (1 <= K <= N) of the cells and write cells only;
        /// join the shards' folders with `cargo xtask merge`.
        #[arg(long, value_name = "K/N")]
        shard: Option<String>,
        /// Exit with code 1 when a threshold fails.
        #[arg(long)]
        strict: bool,
    },
    /// Joins the cells of shard folders (from `reproduce --shard K/N`) into --out
    /// and writes the reports; fails, listing them, when cells are missing.
    Merge {
        /// The shards' output folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "results")]
        out: PathBuf,
        /// Exit with code 1 when a threshold fails.
        #[arg(long)]
        strict: bool,
    },
    /// Moves a sweep stored before cells were keyed by content (DIR/NAME/cells/
    /// c{call}-{config}-s{seed}.json) to today's layout (DIR/cells/KEY-PATH.json),
    /// recomputing nothing, and writes its reports again from the moved cells.
    Migrate {
        /// The sweep's output folder.
        dir: PathBuf,
    },
    /// Writes the guide's results page from a finished report: DIR/report.md
    /// as TO, its plots copied beside it (docs/results/NAME/*.png).
    ResultsPage {
        /// The sweep's output folder (holding report.md).
        #[arg(long, default_value = "results")]
        from: PathBuf,
        /// A paper-profile sweep's folder (e.g. docs/results/paper), shown after
        /// the first report as a section of its own with its cells' wall times.
        #[arg(long)]
        paper: Option<PathBuf>,
        /// The page to write.
        #[arg(long, default_value = "docs/results.md")]
        to: PathBuf,
    },
}

/// The experiments a program runs, and how it is invoked.
pub struct Registry {
    /// Every experiment, in the order `list` and a default `reproduce` use.
    pub experiments: Vec<Experiment>,
    /// The command that runs this program (`cargo xtask`), for the canonical
    /// command written into every report.
    pub program: String,
    /// Experiments registered only under an environment setting, with that
    /// setting (`("selftest-sweep", "STEINRL_SELFTEST=1")`): a sweep that runs
    /// one records the setting before its command.
    pub requires_env: Vec<(&'static str, &'static str)>,
}

impl Registry {
    /// A program's experiments, run as `program`.
    pub fn new(program: &str, experiments: Vec<Experiment>) -> Self {
        Registry {
            experiments,
            program: program.to_string(),
            requires_env: Vec::new(),
        }
    }

    /// Looks experiments up by name (all of them for none); unknown names are
    /// a usage error that lists the known ones.
    pub fn select(&self, names: &[String]) -> Result<Vec<Experiment>> {
        if names.is_empty() {
            return Ok(self.experiments.clone());
        }
        let mut chosen: Vec<Experiment> = Vec::new();
        let mut unknown = Vec::new();
        for n in names {
            match self.experiments.iter().find(|e| e.name == n) {
                Some(e) if !chosen.iter().any(|c| c.name == e.name) => chosen.push(*e),
                Some(_) => {}
                None => unknown.push(format!("`{n}`")),
            }
        }
        if unknown.is_empty() {
            return Ok(chosen);
        }
        let known: Vec<&str> = self.experiments.iter().map(|e| e.name).collect();
        Err(SweepError::Usage(format!(
            "unknown experiment{} {} (known: {})",
            if unknown.len() > 1 { "s" } else { "" },
            unknown.join(", "),
            known.join(", ")
        )))
    }

    /// Prints the experiments, each with the paper result it reproduces.
    pub fn list(&self) {
        for e in &self.experiments {
            println!(
                "{:<20} {}\n{:<20} reproduces: {}",
                e.name, e.description, "", e.paper
            );
        }
    }
}

/// The optional `--config FILE`.
#[derive(serde::Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ConfigFile {
    experiments: Option<Vec<String>>,
    profile: Option<Profile>,
    /// A count, a list of seeds, or a string in `--seeds` syntax.
    seeds: Option<SeedSet>,
}

fn read_config(path: &Path) -> Result<ConfigFile> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| SweepError::Usage(format!("config {}: {e}", path.display())))?;
    serde_json::from_str(&text)
        .map_err(|e| SweepError::Usage(format!("config {}: {e}", path.display())))
}

/// `git rev-parse HEAD`, or "unknown".
fn git_commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// The command that reproduces a sweep, built from its settings (not argv), so a
/// sharded, resumed or merged sweep records the same command as a plain one. The
/// output folder is left out: it does not change the results.
fn canonical_command(
    registry: &Registry,
    chosen: &[Experiment],
    profile: Profile,
    seeds: &SeedSet,
) -> String {
    let all: Vec<&str> = registry.experiments.iter().map(|e| e.name).collect();
    let names: Vec<&str> = chosen.iter().map(|e| e.name).collect();
    let mut s = String::new();
    let mut settings: Vec<&str> = registry
        .requires_env
        .iter()
        .filter(|(n, _)| names.contains(n))
        .map(|(_, setting)| *setting)
        .collect();
    settings.dedup();
    for setting in settings {
        s.push_str(setting);
        s.push(' ');
    }
    s.push_str(&registry.program);
    s.push_str(" reproduce");
    if names != all {
        for n in &names {
            s.push(' ');
            s.push_str(n);
        }
    }
    s.push_str(&format!(
        " --profile {} --seeds {}",
        profile.name(),
        seeds.spec()
    ));
    s
}

/// Checks the folder `out` against the run before anything is written:
/// returns whether the chosen experiments have cells there already. A sweep
/// of another profile, or one stored before cells were keyed by content
/// (`migrate` moves it), is a usage error.
fn check_stored(out: &Path, chosen: &[Experiment], profile: Profile) -> Result<bool> {
    let names: Vec<&str> = chosen.iter().map(|e| e.name).collect();
    if crate::migrate::has_old_cells(out, &names) {
        return Err(SweepError::Usage(format!(
            "{} holds cells stored before cells were keyed by content; move them with \
             `migrate {}` first",
            out.display(),
            out.display()
        )));
    }
    if let Ok(m) = read_manifest(out) {
        if m.profile != profile && !store::stored_cells(out)?.is_empty() {
            return Err(SweepError::Usage(format!(
                "{} holds a sweep with profile {}, but this sweep runs profile {}; use another \
                 --out or --fresh",
                out.display(),
                m.profile.name(),
                profile.name()
            )));
        }
    }
    let mut any = false;
    for e in chosen {
        any |= !store::experiment_keys(out, e.name)?.is_empty();
    }
    Ok(any)
}

/// Reports the outcome of a finished sweep; thresholds fail with `--strict` only.
fn conclude(done: &[Finished], out: &Path, strict: bool) -> Result<()> {
    let unasked = store::unasked_cells(out)?;
    if !unasked.is_empty() {
        eprintln!(
            "note: {} stored cells are asked for by no experiment of {} (computed under other \
             settings; kept)",
            unasked.len(),
            out.display()
        );
    }
    let failed: Vec<&str> = done
        .iter()
        .filter(|f| {
            let (p, t) = report::pass_count(f);
            p < t
        })
        .map(|f| f.name)
        .collect();
    eprintln!(
        "wrote {} and {}",
        out.join("report.md").display(),
        out.join("report.html").display()
    );
    if !failed.is_empty() {
        eprintln!("thresholds failed in: {}", failed.join(", "));
        if strict {
            return Err(SweepError::ThresholdsFailed(failed.join(", ")));
        }
    }
    Ok(())
}

pub struct ReproduceArgs<'a> {
    pub registry: &'a Registry,
    pub names: &'a [String],
    pub profile: Option<Profile>,
    pub seeds: Option<&'a SeedSet>,
    pub out: &'a Path,
    pub config: Option<&'a Path>,
    pub resume: bool,
    pub fresh: bool,
    pub shard: Option<&'a str>,
    pub strict: bool,
}

pub fn reproduce(a: ReproduceArgs) -> Result<()> {
    // Everything is validated before anything is written.
    let file = match a.config {
        Some(p) => read_config(p)?,
        None => ConfigFile::default(),
    };
    let names = if a.names.is_empty() {
        file.experiments.unwrap_or_default()
    } else {
        a.names.to_vec()
    };
    let chosen = a.registry.select(&names)?;
    let profile = a.profile.or(file.profile).unwrap_or(Profile::Quick);
    let seeds = a
        .seeds
        .cloned()
        .or(file.seeds)
        .unwrap_or_else(|| profile.default_seeds());
    let shard = a
        .shard
        .map(|s| s.parse::<Shard>().map_err(SweepError::Usage))
        .transpose()?;
    if a.out.exists() && !a.out.is_dir() {
        return Err(SweepError::Usage(format!(
            "--out {} is not a folder",
            a.out.display()
        )));
    }
    let stored = check_stored(a.out, &chosen, profile)?;
    if stored && !a.resume && !a.fresh {
        return Err(SweepError::Usage(format!(
            "{} already holds cells of this sweep: pass --resume to continue it (finished cells are \
             reused) or --fresh to discard them",
            a.out.display()
        )));
    }
    let commit = git_commit();
    let command = canonical_command(a.registry, &chosen, profile, &seeds);
    let here = NumericPath::here();
    let mut numeric_paths = vec![here.clone()];
    if a.resume {
        if let Ok(m) = read_manifest(a.out) {
            if m.commit != commit {
                eprintln!(
                    "note: {} was started at commit {}, this is {commit}; reused cells come from the earlier code",
                    a.out.display(),
                    m.commit
                );
            }
            if !m.numeric_paths.is_empty() && !m.numeric_paths.contains(&here) {
                eprintln!(
                    "warning: {}'s cells were computed on {}, this machine runs {here}; cells computed here may differ from them in their last bits",
                    a.out.display(),
                    list_paths(&m.numeric_paths)
                );
            }
            numeric_paths = union_paths([m.numeric_paths, numeric_paths]);
        }
    }

    std::fs::create_dir_all(a.out).map_err(SweepError::io(a.out))?;
    if a.fresh {
        for e in &chosen {
            discard_cells(a.out, e.name)?;
        }
    }
    write_manifest(
        a.out,
        &Manifest {
            experiments: chosen.iter().map(|e| e.name.to_string()).collect(),
            profile,
            seeds: seeds.clone(),
            shard: shard.map(|s| s.to_string()),
            commit: commit.clone(),
            command: command.clone(),
            numeric_paths,
        },
    )?;
    let done = crate::sweep::run(&Sweep {
        experiments: chosen,
        profile,
        seeds,
        out: a.out.to_path_buf(),
        policy: shard.map_or(Policy::All, Policy::Shard),
        provenance: report::Provenance { commit, command },
    })?;
    if let Some(s) = shard {
        eprintln!(
            "shard {s}: cells written under {}; join the shards with `cargo xtask merge DIR... --out OUT`",
            a.out.display()
        );
        return Ok(());
    }
    conclude(&done, a.out, a.strict)
}

/// Removes the cells experiment `name` asked for in `out`, with its index
/// and the cells' scratch folders (`--fresh`). A cell another experiment
/// shares goes too, and is computed again when that one runs.
fn discard_cells(out: &Path, name: &str) -> Result<()> {
    let keys = store::experiment_keys(out, name)?;
    for path in store::stored_cells(out)? {
        if store::key_of(&path).is_some_and(|k| keys.iter().any(|mine| mine == k)) {
            std::fs::remove_file(&path).map_err(SweepError::io(&path))?;
        }
    }
    for k in &keys {
        let work = out.join(store::WORK_DIR).join(k);
        if work.exists() {
            std::fs::remove_dir_all(&work).map_err(SweepError::io(&work))?;
        }
    }
    let index = out.join(name).join(store::INDEX_FILE);
    if index.exists() {
        std::fs::remove_file(&index).map_err(SweepError::io(&index))?;
    }
    Ok(())
}

/// Moves the sweep in `dir` from the layout of cells named by call order to
/// content keys ([`crate::migrate`]), then writes its reports from the moved
/// cells, as `merge` writes them from a shard's.
pub fn migrate(registry: &Registry, dir: &Path) -> Result<()> {
    let m = read_manifest(dir)?;
    let chosen = registry.select(&m.experiments)?;
    let names: Vec<&str> = chosen.iter().map(|e| e.name).collect();
    if !crate::migrate::has_old_cells(dir, &names) {
        return Err(SweepError::Usage(format!(
            "{} holds no cells of the old layout (DIR/NAME/cells/c*.json)",
            dir.display()
        )));
    }
    let done = crate::sweep::run(&Sweep {
        experiments: chosen,
        profile: m.profile,
        seeds: m.seeds.clone(),
        out: dir.to_path_buf(),
        policy: Policy::Migrate,
        provenance: report::Provenance {
            commit: m.commit.clone(),
            command: m.command.clone(),
        },
    })?;
    eprintln!(
        "migrate: {} experiments moved to content-keyed cells",
        done.len()
    );
    conclude(&done, dir, false)
}

pub fn merge(registry: &Registry, dirs: &[PathBuf], out: &Path, strict: bool) -> Result<()> {
    let manifests = dirs
        .iter()
        .map(|d| read_manifest(d))
        .collect::<Result<Vec<_>>>()?;
    let first = &manifests[0];
    for (d, m) in dirs.iter().zip(&manifests).skip(1) {
        if (&m.experiments, m.profile, &m.seeds)
            != (&first.experiments, first.profile, &first.seeds)
        {
            return Err(SweepError::Usage(format!(
                "{} ran `{}`, but {} ran `{}`: shards of different sweeps cannot be merged",
                d.display(),
                m.command,
                dirs[0].display(),
                first.command
            )));
        }
    }
    let chosen = registry.select(&first.experiments)?;
    let mut commits: Vec<&str> = manifests.iter().map(|m| m.commit.as_str()).collect();
    commits.sort();
    commits.dedup();
    // Every copy is checked before any is made.
    let mut copies: Vec<(PathBuf, PathBuf)> = Vec::new();
    let mut cell_paths: Vec<NumericPath> = Vec::new();
    for d in dirs {
        check_stored(d, &chosen, first.profile)?;
        for src in store::stored_cells(d)? {
            let Some(file) = src.file_name() else {
                continue;
            };
            let Some(header) = store::read_header(&src)? else {
                eprintln!(
                    "warning: {}: not a readable cell (truncated or garbled); left out of the merge",
                    src.display()
                );
                continue;
            };
            cell_paths.extend(header.numeric_path);
            let dst = out.join(store::CELLS_DIR).join(file);
            let same_file = dst.canonicalize().ok() == src.canonicalize().ok();
            if same_file || copies.iter().any(|(s, t)| t == &dst && s == &src) {
                continue;
            }
            let clash = |other: &Path| -> Result<bool> {
                let a = std::fs::read(&src).map_err(SweepError::io(&src))?;
                let b = std::fs::read(other).map_err(SweepError::io(other))?;
                Ok(a != b)
            };
            let dst_readable = dst.exists() && store::read_header(&dst)?.is_some();
            if dst_readable && clash(&dst)? {
                return Err(SweepError::Usage(format!(
                    "{} and {} hold different results for the same cell",
                    src.display(),
                    dst.display()
                )));
            }
            if let Some((s, _)) = copies.iter().find(|(_, t)| t == &dst) {
                if clash(s)? {
                    return Err(SweepError::Usage(format!(
                        "{} and {} hold different results for the same cell",
                        src.display(),
                        s.display()
                    )));
                }
                continue;
            }
            copies.push((src, dst));
        }
    }
    for (src, dst) in &copies {
        if let Some(parent) = dst.parent() {
            std::fs::create_dir_all(parent).map_err(SweepError::io(parent))?;
        }
        if dst.exists() && store::read_header(dst)?.is_none() {
            let aside = store::move_aside(dst)?;
            eprintln!(
                "warning: {}: not a readable cell; moved it to {} and copied the shard's cell",
                dst.display(),
                aside.display()
            );
        }
        let bytes = std::fs::read(src).map_err(SweepError::io(src))?;
        store::write_atomic(dst, &bytes)?;
    }
    store::merge_cell_seconds(out, dirs)?;
    let commit = commits.join(", ");
    let merged_paths = union_paths(
        manifests
            .iter()
            .map(|m| m.numeric_paths.clone())
            .chain([cell_paths]),
    );
    if merged_paths.len() > 1 {
        eprintln!(
            "warning: the merged cells were computed on {} numeric paths ({}); the same cell computed on another path may differ in its last bits",
            merged_paths.len(),
            list_paths(&merged_paths)
        );
    }
    write_manifest(
        out,
        &Manifest {
            experiments: first.experiments.clone(),
            profile: first.profile,
            seeds: first.seeds.clone(),
            shard: None,
            commit: commit.clone(),
            command: first.command.clone(),
            numeric_paths: merged_paths,
        },
    )?;
    eprintln!(
        "merge: {} cells copied from {} folders into {}",
        copies.len(),
        dirs.len(),
        out.display()
    );
    let done = crate::sweep::run(&Sweep {
        experiments: chosen,
        profile: first.profile,
        seeds: first.seeds.clone(),
        out: out.to_path_buf(),
        policy: Policy::LoadOnly,
        provenance: report::Provenance {
            commit,
            command: first.command.clone(),
        },
    })?;
    conclude(&done, out, strict)
}

/// Threads: the global rayon pool (which the kernels and environments use for
/// work big enough to split) gets `STEINRL_THREADS` threads (default: every
/// core), while candle's matmuls run on `STEINRL_CANDLE_THREADS` (default: one). candle reads
/// `RAYON_NUM_THREADS` at every matmul and hands gemm to rayon unless it is 1;
/// for the small networks here that hand-off costs more than the product
/// (crates/stein-nn/README.md, "Threads"; a BNN SVGD step measured 13.2 ms with the hand-off and
/// 4.0 ms without on 2 cores). The pool is built first because rayon reads the
/// variable only once, when the global pool starts.
pub fn configure_threads() -> std::result::Result<(), String> {
    let cores = match thread_count("STEINRL_THREADS")? {
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    // An error means the pool already exists, which is fine.
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(cores)
        .build_global();
    // `STEINRL_CANDLE_THREADS` overrides candle's one thread (large matmuls, e.g.
    // SVGD on thousands of particles, can gain from more).
    let candle = thread_count("STEINRL_CANDLE_THREADS")?.unwrap_or(1);
    std::env::set_var("RAYON_NUM_THREADS", candle.to_string());
    Ok(())
}

/// A thread count from the environment variable `name`: `None` when unset, an
/// error unless it is a whole number of at least 1.
fn thread_count(name: &str) -> std::result::Result<Option<usize>, String> {
    match std::env::var(name) {
        Err(std::env::VarError::NotPresent) => Ok(None),
        Ok(v) => match v.trim().parse::<usize>() {
            Ok(n) if n > 0 => Ok(Some(n)),
            _ => Err(format!(
                "{name} must be a whole number of threads, at least 1; got {v:?}"
            )),
        },
        Err(std::env::VarError::NotUnicode(v)) => Err(format!(
            "{name} must be a whole number of threads, at least 1; got {v:?}"
        )),
    }
}

/// Runs one command of the engine over `registry`'s experiments.
pub fn execute(registry: &Registry, command: &Command) -> Result<()> {
    match command {
        Command::List => {
            registry.list();
            Ok(())
        }
        Command::Reproduce {
            names,
            profile,
            seeds,
            out,
            config,
            resume,
            fresh,
            shard,
            strict,
        } => reproduce(ReproduceArgs {
            registry,
            names,
            profile: *profile,
            seeds: seeds.as_ref(),
            out,
            config: config.as_deref(),
            resume: *resume,
            fresh: *fresh,
            shard: shard.as_deref(),
            strict: *strict,
        }),
        Command::Merge { dirs, out, strict } => merge(registry, dirs, out, *strict),
        Command::Migrate { dir } => migrate(registry, dir),
        Command::ResultsPage { from, paper, to } => {
            report::results_page(from, paper.as_deref(), to)
        }
    }
}

/// A whole reproduction program over `registry`: configures the threads,
/// parses the command line, runs it and returns the exit code (0, 1 for a
/// failure, 2 for bad input).
pub fn main(registry: &Registry) -> std::process::ExitCode {
    #[derive(clap::Parser)]
    struct Cli {
        #[command(subcommand)]
        command: Command,
    }
    if let Err(e) = configure_threads() {
        eprintln!("error: {e}");
        return std::process::ExitCode::from(2);
    }
    let cli = <Cli as clap::Parser>::parse();
    exit(execute(registry, &cli.command))
}

/// The exit code of a command's result, with its error printed.
pub fn exit(result: Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::from(e.exit_code() as u8)
        }
    }
}
