//! `selftest-sweep`: a tiny experiment for the sweep machinery's own tests
//! (xtask/tests/sweep.rs), registered only when `STEINRL_SELFTEST=1`, so that
//! `list` and the default `reproduce` never show it.
//!
//! Each cell of its grid (configs `a` and `b` x seeds) runs a short AR(1) chain
//! `x_{t+1} = rho x_t + e_t`, `e_t ~ N(0, 1)` from the chain's RNG, sleeping
//! `STEINRL_SELFTEST_STEP_MS` milliseconds (default 20) per step so that a test
//! can kill it part way, and saves a checkpoint (step, state, RNG position) into
//! its `cell_dir` after every step. A rerun cell resumes from its checkpoint and
//! says so on stderr; the chain it finishes is the one an uninterrupted cell draws.
//! Config `b`'s `rho` (0.9) can be changed with `STEINRL_SELFTEST_RHO_B`; each
//! config's `rho` is part of its cells' config, so that a test can change it
//! and see other cells computed.

use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use stein_sweep::plot::scatter;
use stein_sweep::store::write_atomic;
use stein_sweep::{seeded_rng, RunCtx};
use stein_sweep::{Experiment, Metric, Outcome, Table};
use stein_sweep::{Result, SweepError};

/// Whether the test-only experiments are registered.
pub fn enabled() -> bool {
    std::env::var("STEINRL_SELFTEST").is_ok_and(|v| v == "1")
}

/// The experiments of this family.
pub fn experiments() -> Vec<Experiment> {
    vec![
        Experiment {
            name: "selftest-sweep",
            description: "test-only: AR(1) chains on a 2-config grid, checkpointed every step",
            paper: "none (exercises resume, shards and merge)",
            run: selftest,
        },
        Experiment {
            name: "selftest-share",
            description:
                "test-only: selftest-sweep's config a (shared with it) beside a config c of its own",
            paper: "none (exercises cells shared between experiments)",
            run: share,
        },
    ]
}

const STEPS: usize = 10;

/// A cell's checkpoint.
#[derive(Serialize, Deserialize)]
struct Checkpoint {
    step: usize,
    path: Vec<f64>,
    /// `ChaCha8Rng::get_word_pos`, as a decimal string (u128).
    word_pos: String,
}

/// What a cell returns.
#[derive(Serialize, Deserialize)]
struct Chain {
    path: Vec<f64>,
}

fn rho(config: &str) -> f64 {
    if config == "a" {
        0.5
    } else {
        std::env::var("STEINRL_SELFTEST_RHO_B")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(0.9)
    }
}

/// The configs of a grid: each chain's name and `rho`. The chain draws from
/// its own RNG, keyed by its name, so that two experiments that ask for the
/// same chain share its cells.
fn grid(labels: &[&str]) -> Vec<(String, serde_json::Value)> {
    labels
        .iter()
        .map(|l| {
            (
                l.to_string(),
                serde_json::json!({"chain": l, "rho": rho(l)}),
            )
        })
        .collect()
}

fn chain(ctx: &RunCtx, config: &str, seed: u64) -> Result<Chain> {
    let rng = &mut seeded_rng(&format!("selftest/{config}"), seed);
    let pause = std::env::var("STEINRL_SELFTEST_STEP_MS")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .unwrap_or(20);
    let ckpt = ctx.cell_dir(config, seed)?.join("checkpoint.json");
    let mut path = vec![0.0];
    if ckpt.exists() {
        let bytes = std::fs::read(&ckpt).map_err(SweepError::io(&ckpt))?;
        // Exact (the workspace's float_roundtrip): a resumed chain must
        // continue the same numbers.
        let c: Checkpoint = serde_json::from_slice(&bytes)?;
        let pos: u128 = c
            .word_pos
            .parse()
            .map_err(|_| SweepError::Sweep(format!("{}: bad word_pos", ckpt.display())))?;
        rng.set_word_pos(pos);
        path = c.path;
        eprintln!("{} {config}/{seed}: resumed from step {}", ctx.name, c.step);
    }
    let rho = rho(config);
    while path.len() <= STEPS {
        std::thread::sleep(std::time::Duration::from_millis(pause));
        let e: f64 = StandardNormal.sample(rng);
        let x = rho * path[path.len() - 1] + e;
        path.push(x);
        let c = Checkpoint {
            step: path.len() - 1,
            path: path.clone(),
            word_pos: rng.get_word_pos().to_string(),
        };
        write_atomic(&ckpt, serde_json::to_string(&c)?.as_bytes())?;
        ctx.progress.inc(1);
    }
    Ok(Chain { path })
}

fn selftest(ctx: &RunCtx) -> Result<Outcome> {
    let configs = grid(&["a", "b"]);
    ctx.progress
        .set_length((configs.len() * ctx.seeds.len() * STEPS) as u64);
    let grid = ctx.over_shared_grid(&configs, |config, seed| chain(ctx, config, seed))?;
    let mut out = Outcome {
        table: Table::new(&["config", "seed", "step", "x"]),
        ..Default::default()
    };
    let mut points = Vec::new();
    for (k, ((config, _), cells)) in configs.iter().zip(&grid).enumerate() {
        for (seed, c) in ctx.seeds.iter().zip(cells) {
            for (t, &x) in c.path.iter().enumerate() {
                out.table.push(vec![k as f64, seed as f64, t as f64, x]);
                points.push((t as f64 - 5.0, x));
            }
        }
        let finals: Vec<f64> = cells.iter().map(|c| c.path[STEPS]).collect();
        // The stationary variance of AR(1) is 1 / (1 - rho^2).
        let sd = (1.0 / (1.0 - rho(config).powi(2))).sqrt();
        out.metrics.push(
            Metric::over_seeds(
                &format!("final_{config}"),
                &finals,
                &format!("x_{STEPS} of config {config}, mean over seeds"),
            )
            .at_most(10.0 * sd, "selftest"),
        );
    }
    out.config("steps", STEPS);
    let text = scatter(
        &ctx.path("chains.png"),
        "selftest chains",
        &points,
        &[(0.0, 0.0)],
        8.0,
    )?;
    if !text {
        out.notes
            .push("No usable font: chains.png has no labels.".into());
    }
    out.files.push("chains.png".into());
    Ok(out)
}

/// `selftest-share`: config `a` is selftest-sweep's chain `a` (the same
/// config, hence the same cells), config `c` its own.
fn share(ctx: &RunCtx) -> Result<Outcome> {
    let configs = grid(&["a", "c"]);
    ctx.progress
        .set_length((configs.len() * ctx.seeds.len() * STEPS) as u64);
    let grid = ctx.over_shared_grid(&configs, |config, seed| chain(ctx, config, seed))?;
    let mut out = Outcome {
        table: Table::new(&["config", "seed", "x_final"]),
        ..Default::default()
    };
    for (k, ((config, _), cells)) in configs.iter().zip(&grid).enumerate() {
        for (seed, c) in ctx.seeds.iter().zip(cells) {
            out.table.push(vec![k as f64, seed as f64, c.path[STEPS]]);
        }
        let finals: Vec<f64> = cells.iter().map(|c| c.path[STEPS]).collect();
        out.metrics.push(Metric::over_seeds(
            &format!("final_{config}"),
            &finals,
            &format!("x_{STEPS} of config {config}, mean over seeds"),
        ));
    }
    Ok(out)
}
