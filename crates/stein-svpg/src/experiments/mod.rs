//! SVPG (stein-svpg): the paper's Table 1, its temperature sweep (Fig. 4) and
//! the easy tasks (Liu, Ramachandran, Liu & Peng 2017, arXiv 1704.02399, section 5).
//!
//! Every cell is one run of [`Svpg`] (SVPG, or the Independent or Joint baseline
//! from the same code) with fresh episodes each iteration, the paper's sampling,
//! so that a cell checkpoints into its folder and a killed sweep resumes it bit
//! for bit. After training each agent's final policy is tested on
//! deterministic (mean-action) episodes seeded apart from training.

use crate::presets::{AnyEstimator, Estimator, Preset, Recipe};
use crate::{Method, SampleBudget, Svpg, ValidSvpgParams};
use serde::{Deserialize, Serialize};
use stein_sweep::plot::{curve_panels, Curve};
use stein_sweep::RunCtx;
mod ddpg;

use stein_sweep::{Experiment, Metric, Outcome, Table};
use stein_sweep::{Result, SweepError};

/// The experiments of this family.
pub fn experiments() -> Vec<Experiment> {
    vec![
        Experiment {
            name: "svpg-table1",
            description: "{A2C, REINFORCE} x {cartpole swing-up, double pendulum} x {Joint, Independent, SVPG} with the settings of the SVPG authors' released code: best agent's test return",
            paper: "Liu et al. 2017, Table 1 (best test return / iterations to within 5% of the maximum, 1000 iterations, 5 seeds); the authors' plotting notebook (largelymfs/svpg_REINFORCE) logs REINFORCE SVPG 405.17 and Independent 234.30 on swing-up, -341.07 and -910.60 on the double pendulum",
            run: table1,
        },
        Experiment {
            name: "svpg-stated",
            description: "Table 1 with the settings as the paper states them (10,000 samples, critic-based REINFORCE, this project's initialisation and sampler) instead of the released code's: best agent's test return",
            paper: "Liu et al. 2017, Table 1 (best test return / iterations to within 5% of the maximum, 1000 iterations, 5 seeds)",
            run: stated,
        },
        Experiment {
            name: "svpg-alpha",
            description: "SVPG-A2C on cartpole swing-up with alpha in {1, 10, 100} beside Independent",
            paper: "Liu et al. 2017, Fig. 4: alpha = 10 best, alpha = 100 over-repels, small alpha behaves like independent agents",
            run: alpha_sweep,
        },
        Experiment {
            name: "svpg-ddpg",
            description: "SVPG over DDPG particles against Independent DDPG particles on MountainCarContinuous-v0 and rllab cart-pole balancing: share of seeds reaching the goal",
            paper: "the SVPG authors' companion SVPG-DDPG (jsikyoon's svpg_ddpg: 3 particles, alpha 1, Adam 1e-4, 400-300 networks; MountainCarContinuous and InvertedPendulum)",
            run: |ctx| stein_sweep::run_grid(&ddpg::SvpgDdpg, ctx),
        },
        Experiment {
            name: "svpg-easy",
            description: "SVPG-A2C and Independent-A2C on rllab cartpole balancing and rllab mountain car: iterations to solve",
            paper: "Liu et al. 2017, section 5: the easy tasks are solved in about 20 iterations by nearly all methods",
            run: easy,
        },
    ]
}

fn svpg_err(e: crate::SvpgError) -> SweepError {
    SweepError::Library(format!("stein-svpg: {e}"))
}

/// A task: its key in metric names and the registered env.
#[derive(Debug, Clone, Copy)]
struct Task {
    key: &'static str,
    env: &'static str,
}

impl Task {
    /// The env's time limit, from stein-envs' registry.
    fn horizon(self) -> Result<usize> {
        let spec =
            stein_envs::registry::spec(self.env).map_err(SweepError::library("stein-envs"))?;
        spec.max_episode_steps.ok_or_else(|| {
            SweepError::Library(format!("{}: registered without a time limit", self.env))
        })
    }
}

/// A cell's config holds the task with its horizon.
impl Serialize for Task {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::{Error, SerializeStruct};
        let horizon = self.horizon().map_err(S::Error::custom)?;
        let mut t = s.serialize_struct("Task", 3)?;
        t.serialize_field("key", self.key)?;
        t.serialize_field("env", self.env)?;
        t.serialize_field("horizon", &horizon)?;
        t.end()
    }
}

/// The swing-up on stein-envs' reduced model (the quick profile).
const SWINGUP: Task = Task {
    key: "swingup",
    env: "RllabCartpoleSwingup-v0",
};
/// The swing-up stepped by Box2D's own solver, rllab's reset included (the
/// paper profile). Box2D's velocity-level joint solver loses the pole's energy
/// where the reduced model keeps it, and only on it have this project's agents
/// balanced at the paper's scale, with the authors' released REINFORCE
/// settings (docs/stein-svpg.md, "Box2D's solver against the reduced model").
const SWINGUP_BOX2D: Task = Task {
    key: "swingup",
    env: "RllabCartpoleSwingupBox2d-v0",
};

/// A task's name for plot titles.
fn task_title(task: Task) -> &'static str {
    match task.key {
        "swingup" => "cart-pole swing-up",
        "dpend" => "double pendulum",
        "balance" => "cart-pole balancing",
        "mountaincar" => "mountain car",
        other => other,
    }
}

/// The swing-up task of `profile`.
fn swingup(profile: stein_sweep::Profile) -> Task {
    profile.pick(SWINGUP, SWINGUP_BOX2D)
}
const DPEND: Task = Task {
    key: "dpend",
    env: "RllabDoublePendulum-v0",
};
const BALANCE: Task = Task {
    key: "balance",
    env: "RllabCartpole-v0",
};
const MOUNTAIN_CAR: Task = Task {
    key: "mountaincar",
    env: "RllabMountainCar-v0",
};

/// How large a run is.
#[derive(Debug, Clone, Copy, Serialize)]
struct Scale {
    agents: usize,
    /// Episodes of the task's horizon per agent per iteration.
    envs_per_agent: usize,
    iterations: usize,
    test_episodes: usize,
    /// Adam's step on the direction (the paper does not give it).
    policy_lr: f64,
}

impl Scale {
    fn config(&self, out: &mut Outcome) {
        out.config("agents", self.agents);
        out.config("episodes_per_agent_per_iteration", self.envs_per_agent);
        out.config("iterations", self.iterations);
        out.config("test_episodes_per_agent", self.test_episodes);
        out.config("policy_lr", self.policy_lr);
    }
}

impl Scale {
    /// A preset's own scale over the paper's 1000 iterations and 10 test
    /// episodes per agent.
    fn of(preset: &Preset) -> Scale {
        Scale {
            agents: preset.particles,
            envs_per_agent: preset.episodes_per_particle,
            iterations: 1000,
            test_episodes: 10,
            policy_lr: preset.policy_lr,
        }
    }

    /// The paper's scale as section 5 states it (`presets::stated`): 16
    /// agents, 10,000 samples per agent per iteration (20 episodes of 500
    /// steps), 1000 iterations.
    fn paper() -> Scale {
        Scale::of(&crate::presets::stated(DPEND.env, Estimator::A2c))
    }

    /// The released code's scale (`presets::released`): 16 agents x 5,000
    /// samples, Adam 5e-3, 1000 iterations.
    fn released() -> Scale {
        Scale::of(&crate::presets::released(DPEND.env, Estimator::A2c))
    }
}

/// The quick profile of Table 1 and the alpha sweep: 8 agents x one episode
/// (500 samples) each x 40 iterations, with a larger Adam step so that
/// swing-up learns something in 40 iterations.
const QUICK: Scale = Scale {
    agents: 8,
    envs_per_agent: 1,
    iterations: 40,
    test_episodes: 3,
    policy_lr: 5e-3,
};

/// What one cell keeps: the training curves and the final test returns.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Cell {
    /// Best and mean agent's training return per iteration (None before any
    /// episode ended).
    best: Vec<Option<f64>>,
    mean: Vec<Option<f64>>,
    /// Each agent's mean deterministic test return after training.
    test: Vec<f64>,
}

impl Cell {
    fn best_test(&self) -> f64 {
        self.test.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    }

    fn curve(v: &[Option<f64>]) -> Vec<f64> {
        v.iter().map(|x| x.unwrap_or(f64::NAN)).collect()
    }

    /// Iterations until the best agent's training return first comes within 5%
    /// of its maximum over the run (the paper's second figure).
    fn iterations_to_95(&self) -> f64 {
        peak(&Self::curve(&self.best)).1
    }

    /// Iterations until the best agent's training return reaches `target`.
    fn iterations_to(&self, target: f64) -> Option<usize> {
        self.best
            .iter()
            .position(|r| r.is_some_and(|r| r >= target))
            .map(|i| i + 1)
    }

    /// The mean over agents of their deterministic test returns (NaN if an
    /// agent's test never ended: every agent counts).
    fn mean_test(&self) -> f64 {
        self.test.iter().sum::<f64>() / self.test.len().max(1) as f64
    }

    /// Where the paper's learning curve (Fig. 2: the best agent's training
    /// return per iteration) ends: its mean over the last [`FINAL_WINDOW`]
    /// iterations, skipping those without a finished episode; NaN when none
    /// of them has one.
    fn final_return(&self) -> f64 {
        curve_end(&self.best)
    }

    /// The same for the mean agent's curve.
    fn mean_final_return(&self) -> f64 {
        curve_end(&self.mean)
    }
}

/// A training curve's mean over its last [`FINAL_WINDOW`] iterations with a
/// finished episode among them (NaN when none has one).
fn curve_end(curve: &[Option<f64>]) -> f64 {
    let tail: Vec<f64> = curve
        .iter()
        .rev()
        .take(FINAL_WINDOW)
        .flatten()
        .copied()
        .collect();
    finite_mean(&tail)
}

/// Iterations averaged by [`Cell::final_return`]: enough to average out one
/// iteration's sampling noise, few enough to stay at the curve's end.
const FINAL_WINDOW: usize = 10;

/// A per-cell figure by which two methods are ordered. Table 1 reads the
/// best agent, which favours 16 agents over Joint's one by the maximum of 16
/// draws; the mean agent's figures show how much of a gap that maximum makes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Statistic {
    /// Table 1's: the best of the agents' deterministic test returns after
    /// training.
    BestTest,
    /// The best agent's training return at the end of the run
    /// ([`Cell::final_return`]).
    FinalReturn,
    /// The mean over agents of their test returns.
    MeanTest,
    /// The mean agent's training return at the end of the run.
    MeanFinalReturn,
}

impl Statistic {
    const ALL: [Statistic; 4] = [
        Statistic::BestTest,
        Statistic::FinalReturn,
        Statistic::MeanTest,
        Statistic::MeanFinalReturn,
    ];

    fn of(self, cell: &Cell) -> f64 {
        match self {
            Statistic::BestTest => cell.best_test(),
            Statistic::FinalReturn => cell.final_return(),
            Statistic::MeanTest => cell.mean_test(),
            Statistic::MeanFinalReturn => cell.mean_final_return(),
        }
    }

    /// The infix of its ordering metrics' keys.
    fn key(self) -> &'static str {
        match self {
            Statistic::BestTest => "",
            Statistic::FinalReturn => "final_",
            Statistic::MeanTest => "mean_agent_",
            Statistic::MeanFinalReturn => "mean_agent_final_",
        }
    }

    fn about(self) -> String {
        let window = FINAL_WINDOW;
        match self {
            Statistic::BestTest => "best test return".into(),
            Statistic::FinalReturn => {
                format!("best agent's training return over the last {window} iterations")
            }
            Statistic::MeanTest => "mean agent's test return".into(),
            Statistic::MeanFinalReturn => {
                format!("mean agent's training return over the last {window} iterations")
            }
        }
    }
}

/// A curve's maximum (NaN points skipped) and the first iteration (1-based)
/// at which it comes within 5% of it; NaN for both when no point is finite.
fn peak(curve: &[f64]) -> (f64, f64) {
    let max = curve.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return (f64::NAN, f64::NAN);
    }
    let tol = 0.05 * max.abs();
    let first = curve
        .iter()
        .position(|&r| r >= max - tol)
        .map_or(f64::NAN, |i| (i + 1) as f64);
    (max, first)
}

/// The figure the SVPG authors' plotting notebook prints for each method
/// (`plot/performance_comparsion.ipynb` in their `svpg_REINFORCE` code): the
/// best agent's training return averaged over seeds at each iteration, then
/// that curve's [`peak`]. Iterations where a seed has no finished episode are
/// skipped.
fn seed_mean_peak(cells: &[Cell]) -> (f64, f64) {
    let len = cells.iter().map(|c| c.best.len()).min().unwrap_or(0);
    let mean: Vec<f64> = (0..len)
        .map(|i| {
            let v: Option<Vec<f64>> = cells.iter().map(|c| c.best[i]).collect();
            v.map_or(f64::NAN, |v| v.iter().sum::<f64>() / v.len() as f64)
        })
        .collect();
    peak(&mean)
}

/// Everything a cell's numbers depend on besides its seed: the task, the
/// preset that builds its params and estimator, the scale, and the sample
/// budget the library makes of the params. [`CellSetup::config`] is the cell's
/// config for the sweep engine, so that a change of any of it is another cell.
/// The budget is derived from the params and recorded beside them because it
/// is what the library makes of them: a change of that rule under the same
/// settings (Joint's whole-path budget once covered one particle's samples)
/// must not leave a cell looking current.
#[derive(Debug, Clone)]
struct CellSetup {
    task: Task,
    preset: Preset,
    estimator: AnyEstimator,
    params: ValidSvpgParams,
    budget: SampleBudget,
    scale: Scale,
}

impl CellSetup {
    fn new(
        task: Task,
        est: Estimator,
        method: Method,
        alpha: f64,
        scale: Scale,
        recipe: Recipe,
    ) -> Result<Self> {
        let preset = Preset {
            recipe,
            env: task.env.to_string(),
            estimator: est,
            method,
            particles: scale.agents,
            episodes_per_particle: scale.envs_per_agent,
            alpha,
            policy_lr: scale.policy_lr,
        };
        let (params, estimator) = preset.build().map_err(svpg_err)?;
        Ok(CellSetup {
            task,
            preset,
            estimator,
            budget: params.budget(),
            params,
            scale,
        })
    }

    fn config(&self) -> serde_json::Value {
        serde_json::json!({
            "task": self.task,
            "preset": self.preset,
            "scale": self.scale,
            "budget": self.budget,
        })
    }
}

/// One run of a cell's setup, checkpointed into the cell's folder every few
/// iterations.
fn run_cell(ctx: &RunCtx, config: &str, seed: u64, setup: &CellSetup) -> Result<Cell> {
    let checkpoint = ctx.cell_dir(config, seed)?.join("svpg.safetensors");
    let (task, params, scale) = (setup.task, &setup.params, setup.scale);
    train(
        task,
        params,
        setup.estimator.clone(),
        seed,
        scale,
        &checkpoint,
    )
}

/// Every cell of `configs` (whose setups are `setups`, in order) over the
/// sweep's seeds. A cell is its setup's config and its seed: the experiments
/// that run the same setup (svpg-alpha's alpha = 10 and Independent cells are
/// svpg-stated's A2C swing-up ones) share its cells, computed once in a sweep
/// that runs both.
fn run_grid(ctx: &RunCtx, configs: &[String], setups: &[CellSetup]) -> Result<Vec<Vec<Cell>>> {
    ctx.progress
        .set_length((configs.len() * ctx.seeds.len()) as u64);
    let grid: Vec<(String, serde_json::Value)> = configs
        .iter()
        .zip(setups)
        .map(|(c, s)| (c.clone(), s.config()))
        .collect();
    ctx.over_shared_grid(&grid, |config, seed| {
        let i = configs
            .iter()
            .position(|c| c == config)
            .ok_or_else(|| SweepError::Sweep(format!("unknown config `{config}`")))?;
        let cell = run_cell(ctx, config, seed, &setups[i])?;
        ctx.progress.inc(1);
        Ok(cell)
    })
}

fn train(
    task: Task,
    params: &ValidSvpgParams,
    est: AnyEstimator,
    seed: u64,
    scale: Scale,
    checkpoint: &std::path::Path,
) -> Result<Cell> {
    let mut run = Svpg::new(task.env, params, est, seed).map_err(svpg_err)?;
    let every = (scale.iterations / 10).max(1);
    let history = run
        .run_resumable(scale.iterations, checkpoint, every)
        .map_err(svpg_err)?;
    let finite = |v: f64| v.is_finite().then_some(v);
    let best = history.iter().map(|s| finite(s.best_return)).collect();
    let mean = history.iter().map(|s| finite(s.mean_return)).collect();
    let test = run
        .evaluate(
            task.env,
            scale.test_episodes,
            stein_envs::evaluation_seed(seed, 1),
            true,
        )
        .map_err(svpg_err)?;
    Ok(Cell { best, mean, test })
}

/// Mean of the finite values (a per-cell figure over seeds, or a curve's
/// points), skipping NaN (a seed that never got there, an iteration without a
/// finished episode); NaN if every value is NaN.
fn finite_mean(v: &[f64]) -> f64 {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if f.is_empty() {
        f64::NAN
    } else {
        f.iter().sum::<f64>() / f.len() as f64
    }
}

/// Per-iteration curves of every seed of a config: `(best, mean)`.
fn curves(cells: &[Cell], label: &str) -> (Curve, Curve) {
    let len = cells.iter().map(|c| c.best.len()).max().unwrap_or(0);
    let x: Vec<f64> = (1..=len).map(|i| i as f64).collect();
    let best: Vec<Vec<f64>> = cells.iter().map(|c| Cell::curve(&c.best)).collect();
    let mean: Vec<Vec<f64>> = cells.iter().map(|c| Cell::curve(&c.mean)).collect();
    (
        Curve::over_seeds(label, &x, &best),
        Curve::over_seeds(label, &x, &mean),
    )
}

const METHODS: [Method; 3] = [Method::Joint, Method::Independent, Method::Svpg];

/// Table 1's published best test returns and iterations to 95% (its REINFORCE
/// row for both REINFORCE estimators).
fn table1_paper(est: Estimator, task: &str, method: Method) -> (f64, f64) {
    let a2c = est == Estimator::A2c;
    match (a2c, task, method) {
        (true, "swingup", Method::Joint) => (308.71, 189.0),
        (true, "swingup", Method::Independent) => (419.62, 474.0),
        (true, "swingup", Method::Svpg) => (436.84, 171.0),
        (true, _, Method::Joint) => (-938.73, 46.0),
        (true, _, Method::Independent) => (-256.64, 638.0),
        (true, _, Method::Svpg) => (-244.85, 199.0),
        (false, "swingup", Method::Joint) => (232.96, 253.0),
        (false, "swingup", Method::Independent) => (391.46, 594.0),
        (false, "swingup", Method::Svpg) => (426.69, 238.0),
        (false, _, Method::Joint) => (-892.31, 446.0),
        (false, _, Method::Independent) => (-797.45, 443.0),
        (false, _, Method::Svpg) => (-319.66, 327.0),
    }
}

/// An (estimator, task, method) grid, its config names
/// (`{estimator}_{task}_{method}`) and cells run with `recipe` at `scale`.
struct MethodGrid {
    /// Agents of Independent and SVPG (Joint runs one).
    agents: usize,
    grid: Vec<(Estimator, Task, Method)>,
    configs: Vec<String>,
    cells: Vec<Vec<Cell>>,
}

impl MethodGrid {
    /// The three methods for each (estimator, task) pair, in the pairs'
    /// order (the order the sweep begins the cells in).
    fn run(
        ctx: &RunCtx,
        pairs: &[(Estimator, Task)],
        scale: Scale,
        recipe: Recipe,
    ) -> Result<Self> {
        let mut grid = Vec::new();
        for &(est, task) in pairs {
            for method in METHODS {
                grid.push((est, task, method));
            }
        }
        let configs: Vec<String> = grid
            .iter()
            .map(|(e, t, m)| format!("{}_{}_{}", e.key(), t.key, m.name()))
            .collect();
        let setups = grid
            .iter()
            .map(|&(est, task, method)| CellSetup::new(task, est, method, 10.0, scale, recipe))
            .collect::<Result<Vec<_>>>()?;
        let cells = run_grid(ctx, &configs, &setups)?;
        Ok(MethodGrid {
            agents: scale.agents,
            grid,
            configs,
            cells,
        })
    }

    /// The mean over seeds of `stat` of `est` x `task` x `method`.
    fn mean_of(&self, stat: Statistic, est: Estimator, task: Task, method: Method) -> f64 {
        self.grid
            .iter()
            .position(|&(e, t, m)| e == est && t.key == task.key && m == method)
            .map(|i| finite_mean(&self.cells[i].iter().map(|c| stat.of(c)).collect::<Vec<_>>()))
            .unwrap_or(f64::NAN)
    }

    /// Per config: the best test return, iterations to 95%, and the authors'
    /// seed-mean curve peak and its iteration, beside Table 1's best and
    /// iterations; the per-seed table; the curves of the best and the mean
    /// agent, one panel per estimator and task.
    fn report(&self, ctx: &RunCtx, out: &mut Outcome) -> Result<()> {
        let mut table = Table::new(&[
            "config",
            "seed",
            "best_test",
            "mean_test",
            "iterations_to_95",
        ]);
        let mut panels_best: Vec<(String, Vec<Curve>)> = Vec::new();
        let mut panels_mean: Vec<(String, Vec<Curve>)> = Vec::new();
        for (k, ((est, task, method), config)) in self.grid.iter().zip(&self.configs).enumerate() {
            let runs = &self.cells[k];
            let best: Vec<f64> = runs.iter().map(Cell::best_test).collect();
            let iters: Vec<f64> = runs.iter().map(Cell::iterations_to_95).collect();
            for (seed, (c, (b, it))) in ctx
                .seeds
                .iter()
                .zip(runs.iter().zip(best.iter().zip(&iters)))
            {
                table.push(vec![k as f64, seed as f64, *b, c.mean_test(), *it]);
            }
            let (paper_best, paper_iters) = table1_paper(*est, task.key, *method);
            out.metrics.push(
                Metric::over_seeds(
                    &format!("{config}_best"),
                    &best,
                    &format!(
                        "{} {} on {}: the best agent's mean deterministic test return after training, mean over seeds",
                        method.name(),
                        est.key(),
                        task.env
                    ),
                )
                .paper(paper_best),
            );
            let finite_iters: Vec<f64> = iters.iter().copied().filter(|v| v.is_finite()).collect();
            out.metrics.push(
                Metric::over_seeds(
                    &format!("{config}_iters95"),
                    &finite_iters,
                    "iterations until the best agent's training return is within 5% of its maximum, mean over seeds (the paper counts to its 1000-iteration maximum)",
                )
                .paper(paper_iters),
            );
            let finals: Vec<f64> = runs.iter().map(Cell::final_return).collect();
            out.metrics.push(Metric::over_seeds(
                &format!("{config}_final_return"),
                &finals,
                &format!(
                    "the best agent's training return averaged over the last {FINAL_WINDOW} iterations (the end of the learning curve), mean over seeds"
                ),
            ));
            for (stat, name) in [
                (Statistic::MeanTest, "mean_agent_test"),
                (Statistic::MeanFinalReturn, "mean_agent_final_return"),
            ] {
                let v: Vec<f64> = runs.iter().map(|c| stat.of(c)).collect();
                out.metrics.push(Metric::over_seeds(
                    &format!("{config}_{name}"),
                    &v,
                    &format!(
                        "the {}, mean over seeds (beside the best agent's: Joint has one agent, the others {})",
                        stat.about(),
                        self.agents
                    ),
                ));
            }
            let (curve_peak, curve_peak_iteration) = seed_mean_peak(runs);
            out.metrics.push(
                Metric::new(
                    &format!("{config}_curve_peak"),
                    curve_peak,
                    "the SVPG authors' reading (their plotting notebook): the best agent's training return averaged over seeds at each iteration, maximum over iterations",
                )
                .paper(paper_best),
            );
            out.metrics.push(
                Metric::new(
                    &format!("{config}_curve_peak_iteration"),
                    curve_peak_iteration,
                    "the first iteration at which that seed-mean curve is within 5% of its maximum",
                )
                .paper(paper_iters),
            );
            let title = format!("{}, {}", est.label(), task_title(*task));
            // Table 1's figure is the best agent's return (its curves' peak in
            // the authors' notebook), so it stands beside the best agent's curve.
            let (b, m) = curves(runs, method.label());
            let b = b.with_reference(paper_best);
            for (panels, curve) in [(&mut panels_best, b), (&mut panels_mean, m)] {
                match panels.iter_mut().find(|(t, _)| *t == title) {
                    Some((_, v)) => v.push(curve),
                    None => panels.push((title.clone(), vec![curve])),
                }
            }
        }
        curve_panels(
            &ctx.path("curves_best.png"),
            &panels_best,
            "iteration",
            "best agent's return",
        )?;
        curve_panels(
            &ctx.path("curves_mean.png"),
            &panels_mean,
            "iteration",
            "mean agent's return",
        )?;
        out.files.push("curves_best.png".into());
        out.files.push("curves_mean.png".into());
        out.table = table;
        out.notes.push(
            "metrics.csv's `config` column indexes summary.json's `config.configs`. Curves: the mean over \
             seeds with a min-max band. `_iters95` counts iterations of this run; Table 1's second figure \
             (its 'episodes') is read here as iterations of the paper's 1000."
                .into(),
        );
        out.config(
            "configs",
            serde_json::Value::from(self.configs.iter().map(|c| c.as_str()).collect::<Vec<_>>()),
        );
        Ok(())
    }

    /// Table 1's ordering for every (estimator, task) pair of the grid and
    /// both statistics, as metrics; thresholds (SVPG >= Independent >= Joint)
    /// where `thresholded` says so for the task and statistic.
    fn push_ordering(&self, out: &mut Outcome, thresholded: impl Fn(Task, Statistic) -> bool) {
        for stat in Statistic::ALL {
            for pair in self.grid.chunks(METHODS.len()) {
                let (est, task, _) = pair[0];
                let (above_independent, above_joint) = self.ordering(stat, est, task);
                if thresholded(task, stat) {
                    out.metrics.push(
                        above_independent
                            .at_least(0.0, "Liu et al. 2017, Table 1: SVPG at least Independent"),
                    );
                    out.metrics.push(
                        above_joint
                            .at_least(0.0, "Liu et al. 2017, Table 1: Independent at least Joint"),
                    );
                } else {
                    out.metrics.push(above_independent);
                    out.metrics.push(above_joint);
                }
            }
        }
    }

    /// Table 1's ordering as two differences of means over seeds of `stat`,
    /// SVPG - Independent and Independent - Joint.
    fn ordering(&self, stat: Statistic, est: Estimator, task: Task) -> (Metric, Metric) {
        let [svpg, independent, joint] = [Method::Svpg, Method::Independent, Method::Joint]
            .map(|m| self.mean_of(stat, est, task, m));
        let key = |pair: &str| format!("{}_{}_{}{pair}", est.key(), task.key, stat.key());
        let about = |a: &str, b: &str| {
            format!(
                "{a}'s {} minus {b}'s on {} (means over seeds)",
                stat.about(),
                task.env
            )
        };
        (
            Metric::new(
                &key("svpg_minus_independent"),
                svpg - independent,
                &about("SVPG", "Independent"),
            ),
            Metric::new(
                &key("independent_minus_joint"),
                independent - joint,
                &about("Independent", "Joint"),
            ),
        )
    }
}

/// svpg-stated: Table 1 with the settings as this project reads section 5 of
/// the paper ([`Recipe::Stated`], 10,000 samples per agent, Adam 1e-3,
/// stein-pg's REINFORCE with a critic baseline). Kept beside svpg-table1 because
/// it measures what the stated settings give: at the paper's scale Joint beats
/// Independent on every estimator and task, and nothing balances on swing-up
/// (docs/stein-svpg.md). The ordering is reported, not a threshold.
fn stated(ctx: &RunCtx) -> Result<Outcome> {
    let scale = ctx.profile.pick(QUICK, Scale::paper());
    let estimators = [Estimator::A2c, Estimator::Reinforce];
    let tasks = [swingup(ctx.profile), DPEND];
    let pairs: Vec<(Estimator, Task)> = estimators
        .iter()
        .flat_map(|&e| tasks.iter().map(move |&t| (e, t)))
        .collect();
    let grid = MethodGrid::run(ctx, &pairs, scale, Recipe::Stated)?;
    let mut out = Outcome::default();
    grid.report(ctx, &mut out)?;
    grid.push_ordering(&mut out, |_, _| false);
    scale.config(&mut out);
    out.config("alpha", 10.0);
    out.notes.push(format!(
        "The paper's settings as stated: stein-pg's A2C (GAE lambda 1, gamma 0.99) or REINFORCE with a critic \
         baseline, grad J at the trajectory return's scale, orthogonal initialisation with the actor's output gain \
         0.01, fresh {}-step episodes. The {} profile runs {} agents x {} samples per agent x {} iterations (paper: 16 x 10,000 x 1000) at \
         Adam {}.",
        DPEND.horizon()?,
        ctx.profile.name(),
        scale.agents,
        scale.envs_per_agent * DPEND.horizon()?,
        scale.iterations,
        scale.policy_lr
    ));
    Ok(out)
}

/// svpg-table1's quick profile: the released run with its 16 agents, networks,
/// step, sampler and 10 test episodes, at a fifth of its samples (1,000 per
/// agent) and 160 of its 1000 iterations. None of its agents balance by then;
/// what it keeps of Table 1 is the ordering of the learning curves in the
/// first iterations (docs/stein-svpg.md).
const RELEASED_QUICK: Scale = Scale {
    agents: 16,
    envs_per_agent: 2,
    iterations: 160,
    test_episodes: 10,
    policy_lr: 5e-3,
};

/// svpg-table1: Table 1 with every setting of the authors' released REINFORCE
/// code ([`Recipe::Released`], [`Scale::released`]), the code of the runs their
/// plotting notebook logs: their REINFORCE ([`Estimator::ReinforceReturns`]),
/// and the paper's A2C, whose code they did not release, under the same
/// settings. Thresholds: Table 1's ordering (SVPG at least Independent, and
/// Independent at least Joint) by best test return on both tasks in the paper
/// profile, and by the learning curves' end ([`Statistic::FinalReturn`]) on
/// swing-up in the quick profile.
fn table1(ctx: &RunCtx) -> Result<Outcome> {
    let scale = ctx.profile.pick(RELEASED_QUICK, Scale::released());
    // The released code runs rllab's Box2D cart-pole, in both profiles.
    // Swing-up first, so that an interrupted run has finished it.
    let pairs = [
        (Estimator::ReinforceReturns, SWINGUP_BOX2D),
        (Estimator::A2c, SWINGUP_BOX2D),
        (Estimator::ReinforceReturns, DPEND),
        (Estimator::A2c, DPEND),
    ];
    let grid = MethodGrid::run(ctx, &pairs, scale, Recipe::Released)?;
    let mut out = Outcome::default();
    grid.report(ctx, &mut out)?;
    // The paper profile is held to Table 1's statistic on both tasks. The
    // quick profile is held to the learning curves' ordering on swing-up, the
    // task its scale was chosen on: there the deterministic test of the final
    // policies is noise-dominated at 160 iterations, the curves are not
    // (docs/stein-svpg.md). The rest is reported.
    let paper = ctx.profile == stein_sweep::Profile::Paper;
    grid.push_ordering(&mut out, |task, stat| match stat {
        Statistic::BestTest => paper,
        Statistic::FinalReturn => !paper && task.key == SWINGUP_BOX2D.key,
        Statistic::MeanTest | Statistic::MeanFinalReturn => false,
    });
    scale.config(&mut out);
    out.config("alpha", 10.0);
    out.notes.push(
        "Thresholds: Table 1's ordering, SVPG >= Independent >= Joint, by best test return (`*_svpg_minus_independent`, \
         `*_independent_minus_joint`) on both tasks in the paper profile; by the end of the learning curve \
         (`*_final_svpg_minus_independent`, `*_final_independent_minus_joint`) on swing-up in the quick profile, where \
         the test of the final policies is noise-dominated (docs/stein-svpg.md). The other orderings are reported. \
         Where Independent >= Joint fails, it is Joint on the budget Table 1 defines (one policy on every agent's \
         samples, the released code's `batch_size * num_of_agents`): no setting is changed to restore the order, \
         and docs/stein-svpg.md gives the per-seed figures. `*_mean_agent_*` read the mean agent instead of the \
         best, where Joint's one agent is not set against the best of many."
            .into(),
    );
    out.notes.push(format!(
        "The released code's settings: its REINFORCE without a critic (discounted returns standardised over the \
         batch), or the paper's A2C (GAE lambda 1, gamma 0.99; the authors did not release it), Adam {}, grad J per \
         sample with the median-heuristic bandwidth at scale 0.5, Glorot-uniform initialisation at output gain 1, \
         rllab's whole-path sampler at {} samples per agent (Joint's one policy: every agent's, {} per iteration), \
         {} agents x {} iterations (the released run: 16 x 5,000 x 1000; the paper says 5,000 samples give results \
         similar to its 10,000). The paper figures are Table 1's \
         (its REINFORCE row for `reinforce_returns`); the authors' notebook logs the seed-mean curve peak \
         (`_curve_peak`) of its own runs of this code at 405.17 (SVPG) and 234.30 (Independent) on swing-up and \
         -341.07 and -910.60 on the double pendulum. svpg-stated runs the settings as the paper states them; docs/stein-svpg.md compares the two.",
        scale.policy_lr,
        scale.envs_per_agent * DPEND.horizon()?,
        scale.agents * scale.envs_per_agent * DPEND.horizon()?,
        scale.agents,
        scale.iterations
    ));
    Ok(out)
}

fn alpha_sweep(ctx: &RunCtx) -> Result<Outcome> {
    let scale = ctx.profile.pick(QUICK, Scale::paper());
    // (config, method, alpha); Independent ignores alpha.
    let grid: [(&str, Method, f64); 4] = [
        ("alpha1", Method::Svpg, 1.0),
        ("alpha10", Method::Svpg, 10.0),
        ("alpha100", Method::Svpg, 100.0),
        ("independent", Method::Independent, 10.0),
    ];
    let configs: Vec<String> = grid.iter().map(|g| g.0.to_string()).collect();
    // alpha = 10 and Independent are svpg-stated's A2C swing-up cells of the
    // same seed (the same setup, hence the same cells).
    let setups = grid
        .iter()
        .map(|&(_, method, alpha)| {
            CellSetup::new(
                swingup(ctx.profile),
                Estimator::A2c,
                method,
                alpha,
                scale,
                Recipe::Stated,
            )
        })
        .collect::<Result<Vec<_>>>()?;
    let cells = run_grid(ctx, &configs, &setups)?;
    let mut out = Outcome::default();
    let mut table = Table::new(&["config", "seed", "best_test"]);
    let mut best_curves = Vec::new();
    for (k, (name, method, alpha)) in grid.iter().enumerate() {
        let best: Vec<f64> = cells[k].iter().map(Cell::best_test).collect();
        for (seed, b) in ctx.seeds.iter().zip(&best) {
            table.push(vec![k as f64, seed as f64, *b]);
        }
        out.metrics.push(Metric::over_seeds(
            &format!("{name}_best"),
            &best,
            "SVPG-A2C on swing-up: the best agent's test return, mean over seeds",
        ));
        let label = match method {
            Method::Svpg => format!("SVPG, alpha = {alpha}"),
            other => other.label().to_string(),
        };
        best_curves.push(curves(&cells[k], &label).0);
    }
    curve_panels(
        &ctx.path("alpha_curves.png"),
        &[(
            "SVPG-A2C, cart-pole swing-up: the best agent".into(),
            best_curves,
        )],
        "iteration",
        "best agent's return",
    )?;
    out.files.push("alpha_curves.png".into());
    out.table = table;
    scale.config(&mut out);
    out.notes.push(
        "The paper's Fig. 4 is a plot without a table; compare the ordering (alpha = 10 best, \
         alpha = 100 over-repelling). metrics.csv's `config` column: 0 alpha1, 1 alpha10, 2 alpha100, 3 independent."
            .into(),
    );
    Ok(out)
}

/// Adam's step on the easy tasks: the SVPG authors' released code uses 5e-3
/// for cartpole balancing and mountain car (as for every rllab task it runs).
/// At 1e-3 balancing takes far longer than the paper's "about 20 iterations":
/// the best agent's training return was 650 of 5000 after 60 iterations at
/// the paper's scale (seed 100), against 4999 after 32 at 5e-3.
const EASY_LR: f64 = 5e-3;

fn easy(ctx: &RunCtx) -> Result<Outcome> {
    let scale = ctx.profile.pick(
        // A scale model of the paper's run: half its agents, a quarter of its
        // episodes per agent, 60 iterations.
        Scale {
            agents: 8,
            envs_per_agent: 5,
            iterations: 60,
            test_episodes: 3,
            policy_lr: EASY_LR,
        },
        // The paper's 16 agents x 10,000 samples; the authors' code runs the
        // easy tasks for 100 iterations.
        Scale {
            iterations: 100,
            policy_lr: EASY_LR,
            ..Scale::paper()
        },
    );
    // Solved: rllab balancing's 95% of its 10-per-step maximum over 500 steps;
    // -100 on rllab mountain car, where an episode that never reaches the goal
    // scores about -440 and pushing along the velocity reaches it for -32 to
    // -54 (stein-envs' tests), so a mean above -100 needs the goal in nearly
    // every episode.
    let tasks = [
        (BALANCE, 0.95 * 10.0 * BALANCE.horizon()? as f64),
        (MOUNTAIN_CAR, -100.0),
    ];
    let methods = [Method::Independent, Method::Svpg];
    let mut grid = Vec::new();
    for (task, target) in tasks {
        for method in methods {
            grid.push((task, target, method));
        }
    }
    let configs: Vec<String> = grid
        .iter()
        .map(|(t, _, m)| format!("{}_{}", t.key, m.name()))
        .collect();
    let setups = grid
        .iter()
        .map(|&(task, _, method)| {
            CellSetup::new(task, Estimator::A2c, method, 10.0, scale, Recipe::Stated)
        })
        .collect::<Result<Vec<_>>>()?;
    let cells = run_grid(ctx, &configs, &setups)?;
    let mut out = Outcome::default();
    let mut table = Table::new(&["config", "seed", "iterations_to_solve", "best_test"]);
    for (k, ((task, target, method), config)) in grid.iter().zip(&configs).enumerate() {
        let solved: Vec<Option<usize>> =
            cells[k].iter().map(|c| c.iterations_to(*target)).collect();
        for (seed, (s, c)) in ctx.seeds.iter().zip(solved.iter().zip(&cells[k])) {
            let it = s.map_or(f64::NAN, |v| v as f64);
            table.push(vec![k as f64, seed as f64, it, c.best_test()]);
        }
        let frac =
            solved.iter().filter(|s| s.is_some()).count() as f64 / solved.len().max(1) as f64;
        let iters: Vec<f64> = solved.iter().filter_map(|s| s.map(|v| v as f64)).collect();
        out.metrics.push(
            Metric::new(
                &format!("{config}_solved"),
                frac,
                &format!(
                    "{} A2C on {}: share of seeds whose best agent reached {target} within the run",
                    method.name(),
                    task.env
                ),
            )
            .at_least(
                1.0,
                "Liu et al. 2017, section 5: the easy tasks are solved by nearly all methods; ours: by every seed",
            ),
        );
        out.metrics.push(
            Metric::new(
                &format!("{config}_iterations"),
                finite_mean(&iters),
                "iterations until the best agent's training return reached the target, mean over the seeds that did (NaN: none did)",
            )
            .paper(20.0),
        );
    }
    out.table = table;
    scale.config(&mut out);
    out.notes.push(
        "Targets: 4750 on rllab balancing (95% of 10 per step over 500 steps), -100 on rllab mountain car \
         (an episode that never reaches the goal scores about -440). Adam's step is 5e-3, the authors' code's. \
         metrics.csv's `config` column indexes \
         balance_independent, balance_svpg, mountaincar_independent, mountaincar_svpg."
            .into(),
    );
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SvpgParams;
    use stein_pg::{ReinforceParams, WeightInit};

    fn cell(best: &[f64]) -> Cell {
        Cell {
            best: best.iter().map(|v| v.is_finite().then_some(*v)).collect(),
            mean: vec![None; best.len()],
            test: vec![1.0, 3.0, 2.0],
        }
    }

    #[test]
    fn iterations_to_within_five_percent_of_the_maximum() {
        // Max 100: the first value >= 95 is at iteration 3 (1-based).
        assert_eq!(
            cell(&[f64::NAN, 10.0, 96.0, 100.0, 50.0]).iterations_to_95(),
            3.0
        );
        // Negative returns: max -200, within 5% means >= -210.
        assert_eq!(cell(&[-900.0, -209.0, -200.0]).iterations_to_95(), 2.0);
        assert!(cell(&[f64::NAN, f64::NAN]).iterations_to_95().is_nan());
        assert_eq!(cell(&[1.0, 5.0, 9.0]).iterations_to(5.0), Some(2));
        assert_eq!(cell(&[1.0, 5.0, 9.0]).iterations_to(10.0), None);
        assert_eq!(cell(&[0.0]).best_test(), 3.0);
    }

    #[test]
    fn the_final_return_averages_the_last_iterations_with_an_episode() {
        // 12 iterations: the last 10 are 3..=12, of which iteration 5 has no
        // finished episode, so the mean is over the other 9.
        let mut best: Vec<f64> = (1..=12).map(f64::from).collect();
        best[4] = f64::NAN;
        let expected = (3..=12).filter(|&i| i != 5).sum::<i32>() as f64 / 9.0;
        assert_eq!(cell(&best).final_return(), expected);
        assert_eq!(cell(&[7.0, 9.0]).final_return(), 8.0);
        assert!(cell(&[f64::NAN]).final_return().is_nan());
        assert_eq!(Statistic::FinalReturn.of(&cell(&[7.0, 9.0])), 8.0);
        assert_eq!(Statistic::BestTest.of(&cell(&[7.0, 9.0])), 3.0);
        // The mean agent: the test returns' mean, the mean curve's end.
        let mut c = cell(&[7.0, 9.0]);
        assert_eq!(Statistic::MeanTest.of(&c), 2.0);
        assert!(Statistic::MeanFinalReturn.of(&c).is_nan());
        c.mean = vec![Some(1.0), None, Some(4.0)];
        assert_eq!(Statistic::MeanFinalReturn.of(&c), 2.5);
    }

    #[test]
    fn the_seed_mean_peak_averages_before_taking_the_maximum() {
        // Seed means per iteration: 15, 50, 45. Each seed peaks at 60, at
        // different iterations, so the mean's peak (50) is below both.
        let cells = [cell(&[10.0, 40.0, 60.0]), cell(&[20.0, 60.0, 30.0])];
        assert_eq!(seed_mean_peak(&cells), (50.0, 2.0));
        // An iteration where one seed has no finished episode is skipped.
        let cells = [cell(&[f64::NAN, 4.0]), cell(&[100.0, 2.0])];
        assert_eq!(seed_mean_peak(&cells), (3.0, 2.0));
    }

    #[test]
    fn table1_paper_figures_are_the_published_ones() {
        assert_eq!(
            table1_paper(Estimator::A2c, "swingup", Method::Svpg),
            (436.84, 171.0)
        );
        assert_eq!(
            table1_paper(Estimator::Reinforce, "dpend", Method::Independent),
            (-797.45, 443.0)
        );
        assert_eq!(
            table1_paper(Estimator::A2c, "dpend", Method::Joint),
            (-938.73, 46.0)
        );
    }

    #[test]
    fn a_cells_config_changes_with_anything_it_runs() {
        use stein_sweep::Profile;
        let setup = |task, est, method, alpha| {
            CellSetup::new(task, est, method, alpha, Scale::paper(), Recipe::Stated)
                .unwrap()
                .config()
        };
        let base = setup(SWINGUP_BOX2D, Estimator::A2c, Method::Svpg, 10.0);
        // svpg-alpha's alpha = 10 cell is svpg-stated's A2C SVPG swing-up
        // cell, so the two must have the same config.
        assert_eq!(
            base,
            setup(swingup(Profile::Paper), Estimator::A2c, Method::Svpg, 10.0)
        );
        for other in [
            setup(SWINGUP, Estimator::A2c, Method::Svpg, 10.0),
            setup(SWINGUP_BOX2D, Estimator::Reinforce, Method::Svpg, 10.0),
            setup(SWINGUP_BOX2D, Estimator::A2c, Method::Independent, 10.0),
            setup(SWINGUP_BOX2D, Estimator::A2c, Method::Svpg, 100.0),
            CellSetup::new(
                SWINGUP_BOX2D,
                Estimator::A2c,
                Method::Svpg,
                10.0,
                QUICK,
                Recipe::Stated,
            )
            .unwrap()
            .config(),
        ] {
            assert_ne!(base, other);
        }
        assert!(
            base.to_string().contains("RllabCartpoleSwingupBox2d-v0"),
            "{base}"
        );
    }

    #[test]
    fn task_horizons_are_the_registrys_time_limits() {
        // rllab's tasks run 500 steps (Duan et al. 2016's benchmark horizon).
        for t in [SWINGUP, SWINGUP_BOX2D, DPEND, BALANCE, MOUNTAIN_CAR] {
            assert_eq!(t.horizon().unwrap(), 500, "{}", t.env);
        }
        // A cell's config carries the horizon, as cells stored before the
        // horizon came from the registry did.
        let v = serde_json::to_value(DPEND).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"key": "dpend", "env": "RllabDoublePendulum-v0", "horizon": 500})
        );
    }

    #[test]
    fn the_released_recipe_is_the_released_codes_settings() {
        let setup = CellSetup::new(
            SWINGUP_BOX2D,
            Estimator::ReinforceReturns,
            Method::Svpg,
            10.0,
            Scale::released(),
            Recipe::Released,
        )
        .unwrap();
        let p = setup.params.get();
        // 5,000 samples per agent of whole paths, from 20 copies of the env.
        assert_eq!(p.num_envs, 20);
        assert_eq!(
            p.sampling,
            crate::Sampling::WholePaths { min_samples: 5000 }
        );
        assert_eq!(
            setup.budget.whole_path_samples,
            Some(5000),
            "one agent's whole paths"
        );
        // Joint's one policy fills every agent's share: 16 x 5,000 samples
        // (the released code's `batch_size * num_of_agents`), from all 16
        // agents' copies.
        let joint = CellSetup::new(
            SWINGUP_BOX2D,
            Estimator::ReinforceReturns,
            Method::Joint,
            10.0,
            Scale::released(),
            Recipe::Released,
        )
        .unwrap();
        assert_eq!(joint.budget.agents, 1);
        assert_eq!(joint.budget.envs_per_agent, 16 * 20);
        assert_eq!(joint.budget.whole_path_samples, Some(80_000));
        assert_ne!(joint.config(), setup.config());
        assert_eq!(p.agent.weight_init, WeightInit::GlorotUniform);
        assert_eq!(p.agent.actor_output_gain, 1.0);
        assert_eq!(p.policy_adam.lr, 5e-3);
        assert_eq!(p.objective, SvpgParams::code().objective);
        assert_eq!(p.bandwidth, SvpgParams::code().bandwidth);
        let AnyEstimator::Reinforce(r) = &setup.estimator else {
            panic!("not REINFORCE")
        };
        assert_eq!(
            r,
            &ReinforceParams {
                baseline: false,
                ..ReinforceParams::default()
            }
            .check()
            .unwrap()
        );
        // The paper's recipe keeps the defaults.
        let paper = CellSetup::new(
            SWINGUP_BOX2D,
            Estimator::Reinforce,
            Method::Svpg,
            10.0,
            Scale::paper(),
            Recipe::Stated,
        )
        .unwrap();
        let q = paper.params.get();
        assert_eq!(q.sampling, SvpgParams::default().sampling);
        assert_eq!(q.agent.weight_init, SvpgParams::default().agent.weight_init);
        assert_eq!(q.num_envs, 20);
    }
}
