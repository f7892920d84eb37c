//! Policy-gradient sanity checks (stein-pg): A2C and REINFORCE on CartPole-v1,
//! PPO on Pendulum-v1, each a single agent trained from a fixed seed, with
//! Stable-Baselines3's A2C and PPO at the same settings beside them (a
//! committed fixture, `crates/stein-pg/scripts/sb3_reference.py`).

use crate::{
    binned_returns, evaluate, train_a2c, train_ppo, train_reinforce, A2cParams, PpoParams,
    ReinforceParams, TrainReport,
};
use serde::{Deserialize, Serialize};
use stein_envs::OWN_STARTS_STRIDE;
use stein_sweep::plot::{curve_panels, Curve};
use stein_sweep::{mean_std, RunCtx};
use stein_sweep::{Experiment, Metric, Outcome, Table};
use stein_sweep::{Result, SweepError};

/// The experiments of this family.
pub fn experiments() -> Vec<Experiment> {
    vec![Experiment {
        name: "pg-sanity",
        description: "A2C (200k steps) and REINFORCE (300k) on CartPole-v1, PPO (rl-zoo Pendulum settings) on Pendulum-v1, beside Stable-Baselines3's A2C and PPO at the same settings",
        paper: "Solved thresholds: CartPole-v1 475 (Gymnasium), Pendulum-v1 about -200 for tuned PPO (rl-zoo); Stable-Baselines3 2.9.2 at the same settings, seeds 0-9",
        run: pg_sanity,
    }]
}

fn pg_err(e: crate::PgError) -> SweepError {
    SweepError::Library(format!("stein-pg: {e}"))
}

/// Points of a learning curve (bins of the run's env steps).
const CURVE_BINS: usize = 30;
const A2C_STEPS: usize = 200_000;
const REINFORCE_STEPS: usize = 300_000;

/// Stable-Baselines3's runs at pg-sanity's settings, budgets, seeds 0-9 and
/// evaluation (`crates/stein-pg/scripts/sb3_reference.py`, which says how it
/// was made).
const SB3_FIXTURE: &str = include_str!("../../../crates/stein-pg/fixtures/sb3_pg_sanity.json");

#[derive(Debug, Deserialize)]
struct Sb3Fixture {
    meta: Sb3Meta,
    ppo_pendulum: Sb3Runs,
    #[serde(default)]
    a2c_cartpole: Sb3Runs,
}

#[derive(Debug, Deserialize)]
struct Sb3Meta {
    stable_baselines3: String,
    torch: String,
    evaluation: Sb3Evaluation,
}

/// How the fixture's policies were scored: from the start states of
/// `crates/stein-pg/fixtures/evaluation_starts.json`, which must be
/// [`final_eval`]'s.
#[derive(Debug, Deserialize)]
struct Sb3Evaluation {
    episodes: usize,
    stride: u64,
}

#[derive(Debug, Default, Deserialize)]
struct Sb3Runs {
    runs: Vec<Sb3Run>,
}

#[derive(Debug, Deserialize)]
struct Sb3Run {
    seed: u64,
    eval_mean: f64,
    curve: Sb3Curve,
}

#[derive(Debug, Deserialize)]
struct Sb3Curve {
    global_step: Vec<usize>,
    episodic_return: Vec<f64>,
}

impl Sb3Runs {
    fn returns(&self) -> Vec<f64> {
        self.runs.iter().map(|r| r.eval_mean).collect()
    }

    fn of_seed(&self, seed: u64) -> f64 {
        self.runs
            .iter()
            .find(|r| r.seed == seed)
            .map_or(f64::NAN, |r| r.eval_mean)
    }

    fn curves(&self, total_steps: usize) -> Vec<Vec<f64>> {
        self.runs
            .iter()
            .map(|r| {
                let episodes = r.curve.global_step.iter().copied();
                binned_returns(
                    episodes.zip(r.curve.episodic_return.iter().copied()),
                    total_steps,
                    CURVE_BINS,
                )
                .into_iter()
                .map(|p| p.1)
                .collect()
            })
            .collect()
    }
}

/// One seed: each learner's mean evaluation return and training curve.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Cell {
    a2c: f64,
    reinforce: f64,
    ppo: f64,
    a2c_curve: Vec<f64>,
    ppo_curve: Vec<f64>,
}

/// Episodes that score a trained policy, each from a start of its own.
const EVAL_EPISODES: usize = 100;

/// Mean deterministic evaluation return over [`EVAL_EPISODES`] episodes, seeded
/// apart from training and from every other seed's evaluation (a stride of
/// [`OWN_STARTS_STRIDE`]): with 10 starts and a stride of 1, neighbouring seeds
/// shared 9 of their starts, and a start moves a good Pendulum policy's return
/// by a hundred or more (docs/stein-pg.md).
fn final_eval(r: &TrainReport, env: &str) -> Result<f64> {
    let v = evaluate(
        &r.agent,
        env,
        EVAL_EPISODES,
        stein_envs::evaluation_seed(r.seed, OWN_STARTS_STRIDE),
        true,
    )
    .map_err(pg_err)?;
    Ok(v.iter().sum::<f64>() / v.len().max(1) as f64)
}

fn curve_of(r: &TrainReport, total_steps: usize) -> Vec<f64> {
    let episodes = r.episodes.iter().map(|e| (e.global_step, e.ret));
    binned_returns(episodes, total_steps, CURVE_BINS)
        .into_iter()
        .map(|p| p.1)
        .collect()
}

fn worst(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}

/// CartPole-v1's solved return (Gymnasium's `reward_threshold`).
const CARTPOLE_SOLVED: f64 = 475.0;

/// The share of runs whose evaluation return reaches [`CARTPOLE_SOLVED`].
fn solved_share(returns: &[f64]) -> f64 {
    let solved = returns.iter().filter(|&&r| r >= CARTPOLE_SOLVED).count();
    solved as f64 / returns.len().max(1) as f64
}

fn pg_sanity(ctx: &RunCtx) -> Result<Outcome> {
    let ppo_steps = ctx.profile.pick(300_000usize, 500_000);
    let a2c = A2cParams::default().check().map_err(pg_err)?;
    let reinforce = ReinforceParams::default().check().map_err(pg_err)?;
    let ppo = PpoParams::pendulum().check().map_err(pg_err)?;
    let sb3: Sb3Fixture = serde_json::from_str(SB3_FIXTURE)?;
    let scored = &sb3.meta.evaluation;
    if (scored.episodes, scored.stride) != (EVAL_EPISODES, OWN_STARTS_STRIDE) {
        return Err(SweepError::Sweep(format!(
            "pg-sanity: the Stable-Baselines3 fixture was scored on {} episodes at stride {}, pg-sanity scores {EVAL_EPISODES} at stride {OWN_STARTS_STRIDE}; run crates/stein-pg/scripts/sb3_reference.py again",
            scored.episodes, scored.stride
        )));
    }
    // Ten seeds by default: at three, one lucky or unlucky seed decides the
    // mean (docs/stein-pg.md); --seeds other than the default is taken as given.
    let seeds = if ctx.seeds == ctx.profile.default_seeds() {
        ctx.seeds.at_least(10)
    } else {
        ctx.seeds.clone()
    };
    ctx.progress.set_length((seeds.len() * 3) as u64);
    // Steps per second depend on the machine, so they stay out of the cells and
    // the report (timing.json has each cell's seconds).
    // Everything a cell depends on besides its seed. The estimators' params
    // have no serde form, so they enter as their `Debug` text.
    let config = serde_json::json!({
        "a2c": format!("{a2c:?}"), "a2c_steps": A2C_STEPS,
        "reinforce": format!("{reinforce:?}"), "reinforce_steps": REINFORCE_STEPS,
        "ppo": format!("{ppo:?}"), "ppo_steps": ppo_steps,
        "eval_episodes": EVAL_EPISODES, "eval_starts_stride": OWN_STARTS_STRIDE,
    });
    let cells = ctx.over_seeds_in(&seeds, &config, |seed, _rng| {
        let r = train_a2c("CartPole-v1", &a2c, seed, A2C_STEPS, None).map_err(pg_err)?;
        let (a2c, a2c_curve) = (final_eval(&r, "CartPole-v1")?, curve_of(&r, A2C_STEPS));
        ctx.progress.inc(1);
        let r = train_reinforce("CartPole-v1", &reinforce, seed, REINFORCE_STEPS, None)
            .map_err(pg_err)?;
        let reinforce = final_eval(&r, "CartPole-v1")?;
        ctx.progress.inc(1);
        let r = train_ppo("Pendulum-v1", &ppo, seed, ppo_steps, None).map_err(pg_err)?;
        let (ppo, ppo_curve) = (final_eval(&r, "Pendulum-v1")?, curve_of(&r, ppo_steps));
        ctx.progress.inc(1);
        Ok(Cell {
            a2c,
            reinforce,
            ppo,
            a2c_curve,
            ppo_curve,
        })
    })?;

    let mut out = Outcome {
        table: Table::new(&[
            "seed",
            "a2c_cartpole",
            "sb3_a2c_cartpole",
            "reinforce_cartpole",
            "ppo_pendulum",
            "sb3_ppo_pendulum",
        ]),
        ..Default::default()
    };
    let mut per_seed = Vec::new();
    for (seed, c) in seeds.iter().zip(&cells) {
        let (sb3_a2c, sb3_ppo) = (
            sb3.a2c_cartpole.of_seed(seed),
            sb3.ppo_pendulum.of_seed(seed),
        );
        out.table.push(vec![
            seed as f64,
            c.a2c,
            sb3_a2c,
            c.reinforce,
            c.ppo,
            sb3_ppo,
        ]);
        per_seed.push(format!(
            "{seed}: {:.1} ({sb3_a2c:.1}), {:.1}, {:.1} ({sb3_ppo:.1})",
            c.a2c, c.reinforce, c.ppo
        ));
    }
    let col = |f: fn(&Cell) -> f64| cells.iter().map(f).collect::<Vec<f64>>();
    let (ours_a2c, ours_ppo) = (col(|c| c.a2c), col(|c| c.ppo));
    let (sb3_a2c, sb3_ppo) = (sb3.a2c_cartpole.returns(), sb3.ppo_pendulum.returns());

    out.metrics.push(Metric::over_seeds("a2c_cartpole", &ours_a2c, "A2C, CartPole-v1, 200k steps: mean deterministic evaluation return (100 episodes, starts of its own), mean over seeds"));
    // Held per seed, not on the mean: A2C at these settings collapses on a rare
    // seed in both libraries (ours on 1 of 60 seeds, SB3's on 1 of its 10), and
    // one collapse takes a 10-seed mean below 475 whatever the implementation.
    out.metrics.push(
        Metric::new(
            "a2c_cartpole_solved_share",
            solved_share(&ours_a2c),
            "A2C, CartPole-v1: the share of seeds whose evaluation return reaches 475",
        )
        .at_least(0.8, "Gymnasium: CartPole-v1 is solved at 475; ours: on 8 seeds in 10, as A2C collapses on a rare seed (docs/stein-pg.md)"),
    );
    out.metrics.push(
        Metric::over_seeds(
            "reinforce_cartpole",
            &col(|c| c.reinforce),
            "REINFORCE, CartPole-v1, 300k steps: mean evaluation return, mean over seeds",
        )
        .at_least(
            195.0,
            "ours: CartPole-v0's solved level (195), for plain REINFORCE",
        ),
    );
    out.metrics.push(
        Metric::over_seeds("ppo_pendulum", &ours_ppo, "PPO (rl-zoo Pendulum settings, gamma 0.9), Pendulum-v1: mean evaluation return, mean over seeds")
            .at_least(-300.0, "ours: near rl-zoo's tuned PPO on Pendulum-v1 (about -200)"),
    );
    out.metrics.push(Metric::new(
        "a2c_cartpole_worst",
        worst(&ours_a2c),
        "A2C, CartPole-v1: the lowest seed's evaluation return",
    ));
    out.metrics.push(Metric::new(
        "ppo_pendulum_worst",
        worst(&ours_ppo),
        "PPO, Pendulum-v1: the lowest seed's evaluation return",
    ));
    out.metrics.push(Metric::over_seeds("sb3_a2c_cartpole", &sb3_a2c, "Stable-Baselines3's A2C at the same settings (RMSprop), seeds of the fixture: mean evaluation return, mean over seeds"));
    out.metrics.push(Metric::new(
        "sb3_a2c_cartpole_solved_share",
        solved_share(&sb3_a2c),
        "Stable-Baselines3's A2C: the share of seeds whose evaluation return reaches 475",
    ));
    out.metrics.push(Metric::new(
        "sb3_a2c_cartpole_worst",
        worst(&sb3_a2c),
        "Stable-Baselines3's A2C: the lowest seed's evaluation return",
    ));
    out.metrics.push(Metric::over_seeds("sb3_ppo_pendulum", &sb3_ppo, "Stable-Baselines3's PPO at the same settings, seeds of the fixture: mean evaluation return, mean over seeds"));
    out.metrics.push(Metric::new(
        "sb3_ppo_pendulum_worst",
        worst(&sb3_ppo),
        "Stable-Baselines3's PPO: the lowest seed's evaluation return",
    ));
    // Parity with the standard implementation: our seed mean no lower than
    // SB3's less one standard error of its seed mean, and no seed more than 50
    // below SB3's worst.
    let (sb3_mean, sb3_sd) = mean_std(&sb3_ppo);
    let sb3_se = sb3_sd / (sb3_ppo.len() as f64).sqrt();
    out.metrics.push(
        Metric::new(
            "ppo_pendulum_minus_sb3_floor",
            mean_std(&ours_ppo).0 - (sb3_mean - sb3_se),
            "ppo_pendulum - (sb3_ppo_pendulum - its standard error over seeds): >= 0 when our PPO's seed mean is within one standard error below Stable-Baselines3's or above it",
        )
        .at_least(0.0, "ours: parity with Stable-Baselines3's PPO at the same settings, budget and evaluation"),
    );
    out.metrics.push(
        Metric::new(
            "ppo_pendulum_worst_minus_sb3_floor",
            worst(&ours_ppo) - (worst(&sb3_ppo) - 50.0),
            "ppo_pendulum_worst - (sb3_ppo_pendulum_worst - 50): >= 0 when no seed of ours is more than 50 below Stable-Baselines3's worst seed",
        )
        .at_least(0.0, "ours: no seed of our PPO far below Stable-Baselines3's worst at the same settings"),
    );

    let file = "curves.png";
    let x: Vec<f64> = (1..=CURVE_BINS)
        .map(|b| b as f64 / CURVE_BINS as f64)
        .collect();
    let panel = |title: &str, ours: Vec<Vec<f64>>, theirs: Vec<Vec<f64>>, steps: usize| {
        let x: Vec<f64> = x.iter().map(|f| f * steps as f64).collect();
        (
            title.to_string(),
            vec![
                Curve::over_seeds("stein-pg", &x, &ours),
                Curve::over_seeds("Stable-Baselines3", &x, &theirs),
            ],
        )
    };
    let panels = [
        panel(
            "PPO, Pendulum-v1",
            cells.iter().map(|c| c.ppo_curve.clone()).collect(),
            sb3.ppo_pendulum.curves(ppo_steps),
            ppo_steps,
        ),
        panel(
            "A2C, CartPole-v1",
            cells.iter().map(|c| c.a2c_curve.clone()).collect(),
            sb3.a2c_cartpole.curves(A2C_STEPS),
            A2C_STEPS,
        ),
    ];
    if !curve_panels(&ctx.path(file), &panels, "env steps", "training return")? {
        out.notes
            .push(format!("No usable font: {file} has no labels."));
    }
    out.files.push(file.to_string());

    out.config("a2c_steps", A2C_STEPS);
    out.config("reinforce_steps", REINFORCE_STEPS);
    out.config("ppo_steps", ppo_steps);
    out.notes.push(
        "A2C is held to CartPole-v1's solved level (475) seed by seed, on at least 8 seeds in 10: at these settings A2C \
         collapses on a rare seed, ours on 1 of 60 seeds run and Stable-Baselines3's on 1 of its 10, and one collapse \
         takes a 10-seed mean below 475 whatever the implementation. A2C takes Stable-Baselines3's settings, \
         RMSprop included; PPO uses rl-zoo's tuned Pendulum settings (gamma 0.9) with Stable-Baselines3's value loss, \
         as stein-pg's PpoParams::pendulum documents; docs/stein-pg.md compares both with Stable-Baselines3."
            .into(),
    );
    out.notes.push(format!(
        "Stable-Baselines3 {} (torch {}) ran at the same settings and budgets on seeds {:?} \
         (crates/stein-pg/fixtures/sb3_pg_sanity.json, made by crates/stein-pg/scripts/sb3_reference.py), and its \
         policies were scored from the same start states as ours: each seed's {EVAL_EPISODES} evaluation starts, \
         which no other seed shares, are read from stein-envs (crates/stein-pg/fixtures/evaluation_starts.json) and \
         set into Gymnasium's envs. Training streams are not shared: a seed of ours and the same seed of SB3's \
         only share a number. curves.png: training return per bin of env steps, mean over seeds (band: min to max).",
        sb3.meta.stable_baselines3,
        sb3.meta.torch,
        sb3.ppo_pendulum.runs.iter().map(|r| r.seed).collect::<Vec<_>>()
    ));
    out.notes.push(format!(
        "Per seed, evaluation returns of A2C CartPole-v1 (SB3's), REINFORCE CartPole-v1 and PPO Pendulum-v1 (SB3's): {}.",
        per_seed.join("; ")
    ));
    Ok(out)
}
