//! Running experiments over seeds and writing their outputs atomically.
//!
//! Every seed of an experiment draws from its own `ChaCha8Rng`: the key is a hash
//! of the experiment's name and the stream is the seed, so a seed's numbers do not
//! depend on which other seeds or experiments run, nor on the thread count.

use crate::error::{Result, XtaskError};
use crate::experiments::{Experiment, Outcome};
use crate::report;
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The scale an experiment runs at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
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

    /// Seeds run when `--seeds` is not given.
    pub fn default_seeds(self) -> usize {
        match self {
            Profile::Quick => 3,
            Profile::Paper => 10,
        }
    }

    /// `quick` or `paper` depending on the profile.
    pub fn pick<T>(self, quick: T, paper: T) -> T {
        match self {
            Profile::Quick => quick,
            Profile::Paper => paper,
        }
    }
}

/// What an experiment's `run` gets.
pub struct RunCtx {
    pub name: &'static str,
    pub profile: Profile,
    /// Seeds `0..seeds` are run.
    pub seeds: usize,
    /// `DIR/NAME`, already created.
    pub dir: PathBuf,
    /// Progress of this experiment: set its length, then `inc` as work is done.
    pub progress: ProgressBar,
}

impl RunCtx {
    /// The RNG of one seed of this experiment.
    pub fn rng(&self, seed: u64) -> ChaCha8Rng {
        seeded_rng(self.name, seed)
    }

    /// The path of a file in the experiment's folder.
    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.join(file)
    }

    /// Runs `f(seed, rng)` for every seed in order, collecting the results.
    pub fn over_seeds<T>(
        &self,
        mut f: impl FnMut(u64, &mut ChaCha8Rng) -> Result<T>,
    ) -> Result<Vec<T>> {
        (0..self.seeds as u64)
            .map(|s| {
                let mut rng = self.rng(s);
                f(s, &mut rng)
            })
            .collect()
    }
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

/// A temporary path beside `path` that keeps its extension (image encoders pick
/// the format from it).
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    path.with_file_name(format!(".tmp-{}-{name}", std::process::id()))
}

/// Writes `bytes` to `path` through a temporary file and a rename, so a reader
/// never sees a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = temp_path(path);
    {
        let mut f = std::fs::File::create(&tmp).map_err(XtaskError::io(&tmp))?;
        f.write_all(bytes).map_err(XtaskError::io(&tmp))?;
        f.sync_all().map_err(XtaskError::io(&tmp))?;
    }
    std::fs::rename(&tmp, path).map_err(XtaskError::io(path))
}

/// Renames a finished temporary file into place.
pub fn commit(tmp: &Path, path: &Path) -> Result<()> {
    std::fs::rename(tmp, path).map_err(XtaskError::io(path))
}

/// One experiment's outcome with its run's facts.
pub struct Finished {
    pub experiment: Experiment,
    pub profile: Profile,
    pub seeds: usize,
    pub wall_s: f64,
    pub outcome: Outcome,
}

/// Runs the experiments one after another into `out`, writing each one's
/// summary.json, metrics.csv and report.md as soon as it ends, then `out/report.md`.
pub fn run_all(
    experiments: &[Experiment],
    profile: Profile,
    seeds: usize,
    out: &Path,
) -> Result<Vec<Finished>> {
    std::fs::create_dir_all(out).map_err(XtaskError::io(out))?;
    let style = ProgressStyle::with_template(
        "{prefix:>20} [{bar:30}] {pos}/{len} {elapsed_precise} eta {eta}",
    )
    .map_err(|e| XtaskError::Usage(format!("progress template: {e}")))?
    .progress_chars("=> ");
    let mut done = Vec::new();
    for (i, e) in experiments.iter().enumerate() {
        let dir = out.join(e.name);
        std::fs::create_dir_all(&dir).map_err(XtaskError::io(&dir))?;
        let progress = ProgressBar::new(1)
            .with_style(style.clone())
            .with_prefix(format!("{} ({}/{})", e.name, i + 1, experiments.len()));
        let ctx = RunCtx {
            name: e.name,
            profile,
            seeds,
            dir: dir.clone(),
            progress: progress.clone(),
        };
        let start = Instant::now();
        let outcome = (e.run)(&ctx);
        progress.finish_and_clear();
        let outcome = outcome?;
        let finished = Finished {
            experiment: *e,
            profile,
            seeds,
            wall_s: start.elapsed().as_secs_f64(),
            outcome,
        };
        report::write_experiment(&dir, &finished)?;
        eprintln!("{}", report::one_line(&finished));
        done.push(finished);
    }
    write_atomic(
        &out.join("report.md"),
        report::joint_markdown(&done).as_bytes(),
    )?;
    Ok(done)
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
    fn mean_std_of_small_sets() {
        assert_eq!(mean_std(&[2.0]), (2.0, 0.0));
        let (m, s) = mean_std(&[1.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((s - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn atomic_write_leaves_no_temp_file() {
        let dir = std::env::temp_dir().join(format!("xtask-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.json");
        write_atomic(&p, b"{}").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"{}");
        assert!(!temp_path(&p).exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
