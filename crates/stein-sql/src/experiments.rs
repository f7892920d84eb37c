//! Soft Q-learning family (stein-sql): soft Q-learning (Haarnoja et al. 2017,
//! arXiv 1702.08165), soft actor-critic (Haarnoja et al. 2018, arXiv
//! 1812.05905) and DDPG (Lillicrap et al. 2016) on the same tasks, budgets and
//! seeds: the multigoal figure, Pendulum-v1 and the rapier swimmer.

use crate::presets::{self, Size};
use crate::{
    evaluate, train, Ddpg, DdpgParams, EvalOptions, Learner, RunConfig, Sac, SacParams, Sql,
    SqlParams, TrainReport,
};
use candle_core::Device;
use plotters::prelude::*;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use stein_envs::tasks::multigoal::{goal_at, goal_cost, GOALS};
use stein_sweep::plot::{curve_panels, draw_axes, png, Curve};
use stein_sweep::{Experiment, Metric, Outcome, Table};
use stein_sweep::{Profile, RunCtx};
use stein_sweep::{Result, SweepError};

/// The experiments of this family.
pub fn experiments() -> Vec<Experiment> {
    vec![
        Experiment {
            name: "sql-multigoal",
            description: "Soft Q-learning (amortized SVGD sampler), DDPG and SAC on the multigoal task; 10 evaluation rollouts from the origin",
            paper: "Haarnoja et al. 2017, Fig. 1: SQL's rollouts reach all four goals, DDPG commits to one",
            run: multigoal,
        },
        Experiment {
            name: "sql-pendulum",
            description: "Soft Q-learning, DDPG and SAC on Pendulum-v1, 30,000 environment steps each, beside Stable-Baselines3's SAC",
            paper: "Pendulum-v1 counts as solved around -200 (off-policy methods within tens of thousands of steps); the SQL paper has no Pendulum result",
            run: pendulum,
        },
        Experiment {
            name: "sql-swimmer",
            description: "Soft Q-learning, DDPG and SAC on the rapier swimmer (Swimmer2d-v0): forward progress per 1000-step episode",
            paper: "Haarnoja et al. 2017, swimmer: every SQL run swims forward, DDPG in 80% of runs (no table)",
            run: swimmer,
        },
    ]
}

fn sql_err(e: crate::SqlError) -> SweepError {
    SweepError::Library(format!("stein-sql: {e}"))
}

// ---------------------------------------------------------------- the learners

/// What the comparisons ask of a trained learner beyond [`Learner`].
trait Compared: Learner {
    /// The critic whose `Q` the multigoal panels draw (SAC: the first of two).
    fn panel_critic(&self) -> &crate::Critic;
    /// The actions the multigoal panels show at state `s`: [`Q_SAMPLES`]
    /// samples of a stochastic policy, DDPG's one `mu(s)`.
    fn panel_actions(&self, s: &[f32], rng: &mut ChaCha8Rng) -> crate::Result<Vec<f32>>;
}

impl Compared for Sql {
    fn panel_critic(&self) -> &crate::Critic {
        self.critic()
    }
    fn panel_actions(&self, s: &[f32], rng: &mut ChaCha8Rng) -> crate::Result<Vec<f32>> {
        self.sample_actions(s, Q_SAMPLES, rng)
    }
}

impl Compared for Ddpg {
    fn panel_critic(&self) -> &crate::Critic {
        self.critic()
    }
    fn panel_actions(&self, s: &[f32], rng: &mut ChaCha8Rng) -> crate::Result<Vec<f32>> {
        self.action(s, false, rng)
    }
}

impl Compared for Sac {
    fn panel_critic(&self) -> &crate::Critic {
        &self.critics()[0]
    }
    fn panel_actions(&self, s: &[f32], rng: &mut ChaCha8Rng) -> crate::Result<Vec<f32>> {
        let mut out = Vec::new();
        for _ in 0..Q_SAMPLES {
            out.extend(self.action(s, false, rng)?);
        }
        Ok(out)
    }
}

/// SAC whose evaluation rollouts sample its policy instead of acting with
/// `tanh(mu(s))`: on multigoal the question is which goals the
/// maximum-entropy policy itself reaches, as soft Q-learning's rollouts sample
/// its sampler.
struct SampledSac(Sac);

impl Learner for SampledSac {
    fn q_params(&self) -> &crate::QParams {
        self.0.q_params()
    }
    fn dims(&self) -> (usize, usize) {
        self.0.dims()
    }
    fn explore(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> crate::Result<Vec<f32>> {
        self.0.explore(obs, rng)
    }
    fn evaluation_action(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> crate::Result<Vec<f32>> {
        self.0.explore(obs, rng)
    }
    fn learn(
        &mut self,
        batch: &stein_nn::ReplaySample,
        rng: &mut ChaCha8Rng,
    ) -> crate::Result<Vec<(&'static str, f64)>> {
        self.0.learn(batch, rng)
    }
    fn save(&self, ck: &mut stein_nn::Checkpoint) -> crate::Result<()> {
        Learner::save(&self.0, ck)
    }
    fn restore(&mut self, ck: &stein_nn::Checkpoint) -> crate::Result<()> {
        Learner::restore(&mut self.0, ck)
    }
}

impl Compared for SampledSac {
    fn panel_critic(&self) -> &crate::Critic {
        self.0.panel_critic()
    }
    fn panel_actions(&self, s: &[f32], rng: &mut ChaCha8Rng) -> crate::Result<Vec<f32>> {
        self.0.panel_actions(s, rng)
    }
}

/// How SAC acts in evaluation rollouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SacEvaluation {
    /// `tanh(mu(s))`, as Stable-Baselines3's `deterministic=True`.
    Mean,
    /// Samples of the policy ([`SampledSac`]).
    Sampled,
}

/// One of the three learners with its settings for a task.
#[derive(Debug, Clone)]
enum Recipe {
    Sql(SqlParams),
    Ddpg(DdpgParams),
    Sac(SacParams, SacEvaluation),
}

impl Recipe {
    /// The name in cell configs and metric keys.
    fn key(&self) -> &'static str {
        match self {
            Recipe::Sql(_) => "sql",
            Recipe::Ddpg(_) => "ddpg",
            Recipe::Sac(..) => "sac",
        }
    }

    /// The name in notes and plots.
    fn label(&self) -> &'static str {
        match self {
            Recipe::Sql(_) => "SQL",
            Recipe::Ddpg(_) => "DDPG",
            Recipe::Sac(..) => "SAC",
        }
    }

    /// How it acts in evaluation rollouts, as the reports say it.
    fn evaluation(&self) -> &'static str {
        match self {
            Recipe::Sql(_) => "stochastic sampler",
            Recipe::Ddpg(_) | Recipe::Sac(_, SacEvaluation::Mean) => "deterministic actor",
            Recipe::Sac(_, SacEvaluation::Sampled) => "sampled policy",
        }
    }

    /// The settings as they enter a cell's config: the params have no serde
    /// form, so their `Debug` text.
    fn settings(&self) -> String {
        match self {
            Recipe::Sql(p) => format!("{p:?}"),
            Recipe::Ddpg(p) => format!("{p:?}"),
            Recipe::Sac(p, SacEvaluation::Mean) => format!("{p:?}"),
            Recipe::Sac(p, SacEvaluation::Sampled) => {
                format!("{p:?}, evaluation samples the policy")
            }
        }
    }

    /// A learner for `cfg.env` drawn from `rng`, trained on `cfg`.
    fn train(
        &self,
        cfg: &RunConfig,
        rng: &mut ChaCha8Rng,
    ) -> Result<(Box<dyn Compared>, TrainReport)> {
        let env = stein_envs::registry::make(&cfg.env).map_err(|e| sql_err(e.into()))?;
        let (obs, act) = crate::env_dims(env.as_ref()).map_err(sql_err)?;
        let device = &Device::Cpu;
        let mut learner: Box<dyn Compared> = match self {
            Recipe::Sql(p) => {
                let valid = p.check().map_err(sql_err)?;
                Box::new(Sql::new(obs, act, &valid, rng, device).map_err(sql_err)?)
            }
            Recipe::Ddpg(p) => {
                let valid = p.check().map_err(sql_err)?;
                Box::new(Ddpg::new(obs, act, &valid, rng, device).map_err(sql_err)?)
            }
            Recipe::Sac(p, evaluation) => {
                let valid = p.check().map_err(sql_err)?;
                let sac = Sac::new(obs, act, &valid, rng, device).map_err(sql_err)?;
                match evaluation {
                    SacEvaluation::Mean => Box::new(sac),
                    SacEvaluation::Sampled => Box::new(SampledSac(sac)),
                }
            }
        };
        let report = train(learner.as_mut(), cfg, rng).map_err(sql_err)?;
        Ok((learner, report))
    }
}

/// A metric key for `recipe`: soft Q-learning's keys predate the other
/// learners and stay bare, the others' carry the learner's name.
fn metric_key(recipe: &Recipe, name: &str) -> String {
    match recipe {
        Recipe::Sql(_) => name.to_string(),
        _ => format!("{}_{name}", recipe.key()),
    }
}

// ---------------------------------------------------------------- multigoal

/// The states of the paper's Q panels.
const Q_STATES: [[f32; 2]; 3] = [[-2.5, 0.0], [0.0, 0.0], [2.5, 2.5]];
/// Grid points per axis of the Q panels over `[-1, 1]^2`.
const Q_GRID: usize = 31;
/// Sampled actions shown per Q panel.
const Q_SAMPLES: usize = 50;

/// What one multigoal cell returns (everything the metrics and the plot need).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct GoalCell {
    /// Distinct goals reached by the 10 evaluation rollouts.
    goals_reached: usize,
    /// Rollouts ending at each goal.
    goal_counts: [usize; 4],
    mean_return: f64,
    /// Each rollout's positions, flat `(x, y)` pairs.
    paths: Vec<Vec<f32>>,
    /// `Q(s, a)` on the action grid at each of [`Q_STATES`], row-major (a_y outer).
    q_grids: Vec<Vec<f32>>,
    /// Sampled (SQL) or chosen (DDPG) actions at each of [`Q_STATES`].
    actions: Vec<Vec<f32>>,
    updates: u64,
    /// Shares of [`SHARE_ROLLOUTS`] further rollouts ending at each goal, then
    /// the share that timed out.
    goal_shares: [f64; 5],
}

/// The final evaluation's rollouts from the origin (the paper's diagnostic).
const EVAL_ROLLOUTS: usize = 10;

/// Rollouts behind [`GoalCell::goal_shares`].
const SHARE_ROLLOUTS: usize = 200;

/// The shares of `SHARE_ROLLOUTS` evaluation rollouts (the final evaluation's
/// protocol, on other reset seeds) that end at each goal, and the timeouts.
fn goal_shares<L: Learner + ?Sized>(
    learner: &L,
    seed: u64,
    rng: &mut ChaCha8Rng,
) -> Result<[f64; 5]> {
    let mut opts = multigoal_config(1, seed).eval;
    opts.episodes = SHARE_ROLLOUTS;
    // Resets of their own: the final evaluation's seeds moved two evaluation
    // ranges up.
    opts.seed = stein_envs::evaluation_seed(seed, crate::EVAL_SEED_STRIDE)
        + 2 * stein_envs::EVALUATION_SEEDS;
    opts.record_paths = false;
    let episodes = evaluate(learner, "MultiGoal-v0", &opts, rng).map_err(sql_err)?;
    let mut shares = [0.0; 5];
    for e in &episodes {
        shares[episode_goal(e).unwrap_or(4)] += 1.0 / SHARE_ROLLOUTS as f64;
    }
    Ok(shares)
}

/// The goal an evaluation episode ended at (None: it timed out).
fn episode_goal(e: &crate::EvalEpisode) -> Option<usize> {
    e.terminated
        .then(|| goal_at([e.final_state[0], e.final_state[1]]))
        .flatten()
}

/// The expected number of distinct goals reached by `draws` rollouts when each
/// ends at goal `g` with probability `shares[g]`: `sum_g 1 - (1 - p_g)^draws`.
fn expected_goals(shares: &[f64; 5], draws: usize) -> f64 {
    shares[..4]
        .iter()
        .map(|p| 1.0 - (1.0 - p).powi(draws as i32))
        .sum()
}

/// The cell of a trained learner: goals from the final evaluation, `Q` on the
/// action grid at [`Q_STATES`], and `actions_at(state)` there.
fn goal_cell(
    critic: &crate::Critic,
    report: &TrainReport,
    goal_shares: [f64; 5],
    mut actions_at: impl FnMut(&[f32]) -> Result<Vec<f32>>,
) -> Result<GoalCell> {
    let mut counts = [0usize; 4];
    for g in report.final_eval.iter().filter_map(episode_goal) {
        counts[g] += 1;
    }
    let grid: Vec<f32> = (0..Q_GRID)
        .map(|i| -1.0 + 2.0 * i as f32 / (Q_GRID - 1) as f32)
        .collect();
    let mut acts = Vec::with_capacity(Q_GRID * Q_GRID * 2);
    for ay in &grid {
        for ax in &grid {
            acts.extend_from_slice(&[*ax, *ay]);
        }
    }
    let mut q_grids = Vec::new();
    let mut actions = Vec::new();
    for s in Q_STATES {
        let obs: Vec<f32> = (0..Q_GRID * Q_GRID).flat_map(|_| s).collect();
        q_grids.push(critic.q_of(&obs, &acts).map_err(sql_err)?);
        actions.push(actions_at(&s)?);
    }
    Ok(GoalCell {
        goals_reached: counts.iter().filter(|c| **c > 0).count(),
        goal_counts: counts,
        mean_return: report.final_return(),
        paths: report.final_eval.iter().map(|e| e.path.clone()).collect(),
        q_grids,
        actions,
        updates: report.updates,
        goal_shares,
    })
}

fn multigoal_config(steps: usize, seed: u64) -> RunConfig {
    let mut cfg = RunConfig::new("MultiGoal-v0", steps, seed);
    cfg.eval = EvalOptions {
        episodes: EVAL_ROLLOUTS,
        seed: stein_envs::evaluation_seed(seed, crate::EVAL_SEED_STRIDE),
        // Rollouts from the origin as the env starts them, s0 ~ N(0, 0.1^2 I)
        // (as the authors' evaluation): a deterministic actor can still only
        // tell the ten starts apart by these small offsets.
        start_state: None,
        record_paths: true,
    };
    cfg
}

fn multigoal(ctx: &RunCtx) -> Result<Outcome> {
    // The thresholds are means over 5 seeds (ours: fewer make the goal counts
    // noise-dominated), so the quick profile runs 5
    // (0..5) unless --seeds asked for other seeds (0..3 is taken as the default).
    let seeds = match ctx.profile {
        Profile::Quick if ctx.seeds == Profile::Quick.default_seeds() => ctx.seeds.at_least(5),
        _ => ctx.seeds.clone(),
    };
    // Ours: the paper's figure gives no step count; 8000 and 20,000 steps are 80
    // and 200 of the code's 100-step epochs (`epoch_length=100` in
    // `examples/multigoal_sql.py`, which runs 1000 of them).
    let steps = ctx.profile.pick(8000usize, 20_000);
    let size = ctx.profile.pick(Size::Small, Size::Paper);
    let sql = presets::multigoal(size, steps);
    // metrics.csv's method column: the index in this list.
    let recipes = [
        Recipe::Sql(sql.clone()),
        Recipe::Ddpg(presets::ddpg_beside(&sql)),
        Recipe::Sac(presets::sac_beside(&sql), SacEvaluation::Sampled),
    ];
    ctx.progress
        .set_length((recipes.len() * seeds.len()) as u64);
    let mut all_cells = Vec::new();
    for recipe in &recipes {
        let config = serde_json::json!({
            "learner": recipe.key(), "params": recipe.settings(), "steps": steps,
        });
        all_cells.push(ctx.over_seeds_in(&seeds, &config, |seed, rng| {
            let cfg = multigoal_config(steps, seed);
            let (learner, report) = recipe.train(&cfg, rng)?;
            let shares = goal_shares(learner.as_ref(), seed, rng)?;
            let cell = goal_cell(learner.panel_critic(), &report, shares, |s| {
                learner.panel_actions(s, rng).map_err(sql_err)
            })?;
            ctx.progress.inc(1);
            Ok(cell)
        })?);
    }

    let mut table = Table::new(&[
        "method",
        "seed",
        "goals_reached",
        "goal_0",
        "goal_1",
        "goal_2",
        "goal_3",
        "mean_return",
        "share_0",
        "share_1",
        "share_2",
        "share_3",
        "share_timeout",
        "expected_goals",
    ]);
    for (m, cells) in all_cells.iter().enumerate() {
        for (seed, c) in seeds.iter().zip(cells.iter()) {
            let mut row = vec![m as f64, seed as f64, c.goals_reached as f64];
            row.extend(c.goal_counts.iter().map(|v| *v as f64));
            row.push(c.mean_return);
            row.extend(c.goal_shares);
            row.push(expected_goals(&c.goal_shares, EVAL_ROLLOUTS));
            table.push(row);
        }
    }
    let mut out = Outcome {
        table,
        ..Default::default()
    };
    let even = expected_goals(&[0.25, 0.25, 0.25, 0.25, 0.0], EVAL_ROLLOUTS);
    for (recipe, cells) in recipes.iter().zip(&all_cells) {
        let who = recipe.label();
        let of = |f: &dyn Fn(&GoalCell) -> f64| cells.iter().map(f).collect::<Vec<_>>();
        let goals = Metric::over_seeds(
            &metric_key(recipe, "goals_reached"),
            &of(&|c| c.goals_reached as f64),
            &format!(
                "{who}: distinct goals reached by {EVAL_ROLLOUTS} evaluation rollouts from the origin ({}), mean over seeds",
                recipe.evaluation()
            ),
        );
        out.metrics.push(match recipe {
            Recipe::Sql(_) => goals.paper(4.0).at_least(
                3.5,
                "Haarnoja et al. 2017, Fig. 1: soft Q-learning's rollouts reach all four goals",
            ),
            Recipe::Ddpg(_) => goals.paper(1.0).at_most(
                1.5,
                "Haarnoja et al. 2017, Fig. 1: DDPG commits to one goal",
            ),
            // Neither SAC paper runs this task: no claim to hold it to.
            Recipe::Sac(..) => goals,
        });
        out.metrics.push(Metric::over_seeds(
            &format!("{}_expected_goals", recipe.key()),
            &of(&|c| expected_goals(&c.goal_shares, EVAL_ROLLOUTS)),
            &format!(
                "{who}: the expected number of distinct goals {EVAL_ROLLOUTS} rollouts reach, sum_g 1 - (1 - p_g)^{EVAL_ROLLOUTS} \
                 with p_g the share of {SHARE_ROLLOUTS} further rollouts (same protocol, other reset seeds) ending at goal g; the \
                 goals_reached count without its draw-to-draw noise (a perfectly even split with no timeouts gives {even:.3}), \
                 mean over seeds"
            ),
        ));
        out.metrics.push(Metric::over_seeds(
            &format!("{}_eval_return", recipe.key()),
            &of(&|c| c.mean_return),
            &format!(
                "{who}: mean return of the {EVAL_ROLLOUTS} evaluation rollouts, mean over seeds"
            ),
        ));
    }
    for (recipe, cells) in recipes.iter().zip(&all_cells) {
        for (seed, c) in seeds.iter().zip(cells.iter()) {
            let pct: Vec<String> = c
                .goal_shares
                .iter()
                .map(|p| format!("{:.0}", 100.0 * p))
                .collect();
            out.notes.push(format!(
                "seed {seed}, {}: goals of the {EVAL_ROLLOUTS} rollouts {:?} ({} reached); % of {SHARE_ROLLOUTS} rollouts \
                 per goal (5, 0) (-5, 0) (0, 5) (0, -5) and timed out: {}; expected goals in {EVAL_ROLLOUTS}: {:.2}",
                recipe.label(),
                c.goal_counts,
                c.goals_reached,
                pct.join(" / "),
                expected_goals(&c.goal_shares, EVAL_ROLLOUTS)
            ));
        }
    }
    out.config("seeds", seeds.len());
    out.notes.push(format!(
        "{} seeds: the thresholds are means over 5, so the quick profile runs 5 (0 to 4) unless --seeds asks for seeds other than the default 0 to 2.",
        seeds.len()
    ));
    out.config("env_steps", steps);
    out.config("sql_hidden", format!("{:?}", sql.q.hidden));
    out.config("kernel_particles", sql.kernel_particles);
    out.config("value_particles", sql.value_particles);
    out.config("batch", sql.q.batch_size);
    out.config("reward_scale", sql.q.reward_scale);
    out.config("q_lr", sql.q.q_adam.lr);
    out.config("policy_lr", sql.policy_adam.lr);
    out.config("target_update", format!("{:?}", sql.q.target_update));
    if let Recipe::Ddpg(ddpg) = &recipes[1] {
        out.config("ddpg_exploration_std", ddpg.exploration_std);
        out.config("ddpg_target_update", format!("{:?}", ddpg.q.target_update));
    }
    if let Recipe::Sac(sac, _) = &recipes[2] {
        out.config("sac_lr", sac.q.q_adam.lr);
        out.config("sac_target_update", format!("{:?}", sac.q.target_update));
    }
    out.notes.push(format!(
        "Preset: SqlParams::paper().multigoal() (hidden {:?}, batch {}, reward scale {}, training from step {}){}; \
         DDPG shares the Q network, buffer, batch and update schedule (DdpgParams::sharing), with its own Polyak targets \
         (tau 0.001, Lillicrap et al.); SAC shares them too (presets::sac_beside) with its own rules: twin critics, \
         Polyak targets at tau 0.005, Adam at 3e-4, reward scale 1 and the temperature learned towards -|A| = -2 \
         (Haarnoja et al. 2018, Table 1); SAC's evaluation rollouts sample its policy, as SQL's sample its sampler. metrics.csv: method 0 = SQL, 1 = DDPG, 2 = SAC.",
        sql.q.hidden,
        sql.q.batch_size,
        sql.q.reward_scale,
        sql.q.learning_starts,
        if ctx.profile == Profile::Quick {
            format!(
                ", with the code's multigoal K = {} kernel and M = {} value particles in the quick profile; target: {:?}",
                sql.kernel_particles, sql.value_particles, sql.q.target_update
            )
        } else {
            String::new()
        }
    ));
    let first: Vec<(&GoalCell, &str)> = recipes
        .iter()
        .zip(&all_cells)
        .filter_map(|(r, cells)| cells.first().map(|c| (c, r.label())))
        .collect();
    if first.len() == recipes.len() {
        let file = "multigoal.png";
        let text = multigoal_plot(&ctx.path(file), &first)?;
        if !text {
            out.notes
                .push("No usable font: multigoal.png has no labels.".into());
        }
        out.files.push(file.into());
        out.notes.push(format!(
            "multigoal.png (seed {}): one row per learner (SQL, DDPG, SAC); left the 10 evaluation rollouts over the \
             contour bands of -min_g ||s - g||^2, then Q(s, .) over [-1, 1]^2 at (-2.5, 0), (0, 0), (2.5, 2.5) \
             (SAC: its first critic) with the policy's actions (white).",
            seeds.as_slice()[0]
        ));
    }
    Ok(out)
}

/// A colour for `t` in `[0, 1]`, quantised into bands (filled contours).
fn band_colour(t: f64) -> RGBColor {
    let bands = 12.0;
    let t = ((t.clamp(0.0, 1.0) * bands).floor() / bands).min(1.0);
    // viridis-like: dark blue -> teal -> yellow.
    let lerp = |a: f64, b: f64, u: f64| (a + (b - a) * u) as u8;
    if t < 0.5 {
        let u = t / 0.5;
        RGBColor(
            lerp(68.0, 33.0, u),
            lerp(1.0, 145.0, u),
            lerp(84.0, 140.0, u),
        )
    } else {
        let u = (t - 0.5) / 0.5;
        RGBColor(
            lerp(33.0, 253.0, u),
            lerp(145.0, 231.0, u),
            lerp(140.0, 37.0, u),
        )
    }
}

/// One row of panels per `(cell, learner)`.
fn multigoal_plot(path: &std::path::Path, learners: &[(&GoalCell, &str)]) -> Result<bool> {
    let n = learners.len().max(1);
    png(path, (1600, 400 * n as u32), |root, text| {
        let rows = root.split_evenly((n, 4));
        for (r, (cell, name)) in learners.iter().enumerate() {
            // Rollouts over the reward landscape.
            let area = &rows[4 * r];
            let mut b = ChartBuilder::on(area);
            b.margin(8);
            if text {
                b.caption(format!("{name}: 10 rollouts"), ("sans-serif", 16))
                    .x_label_area_size(20)
                    .y_label_area_size(28);
            }
            let mut chart = b
                .build_cartesian_2d(-7.0f64..7.0, -7.0f64..7.0)
                .map_err(|e| e.to_string())?;
            let n = 70;
            let cell_w = 14.0 / n as f64;
            let worst = goal_cost([7.0, 7.0]);
            chart
                .draw_series((0..n * n).map(|k| {
                    let (i, j) = (k % n, k / n);
                    let (x, y) = (-7.0 + i as f64 * cell_w, -7.0 + j as f64 * cell_w);
                    let c = -goal_cost([x + 0.5 * cell_w, y + 0.5 * cell_w]);
                    let t = 1.0 - (-c) / worst;
                    Rectangle::new([(x, y), (x + cell_w, y + cell_w)], band_colour(t).filled())
                }))
                .map_err(|e| e.to_string())?;
            draw_axes(&mut chart, text, 8, None)?;
            for p in &cell.paths {
                let pts: Vec<(f64, f64)> =
                    p.chunks(2).map(|c| (c[0] as f64, c[1] as f64)).collect();
                // One element per step: a thick polyline's miter joins spike far
                // out of the panel where a stochastic path turns back on itself.
                chart
                    .draw_series(
                        pts.windows(2)
                            .map(|w| PathElement::new(vec![w[0], w[1]], RED.stroke_width(2))),
                    )
                    .map_err(|e| e.to_string())?;
            }
            chart
                .draw_series(
                    GOALS
                        .iter()
                        .map(|g| Cross::new((g[0], g[1]), 6, WHITE.stroke_width(3))),
                )
                .map_err(|e| e.to_string())?;
            // Q panels.
            for (k, s) in Q_STATES.iter().enumerate() {
                let area = &rows[4 * r + 1 + k];
                let mut b = ChartBuilder::on(area);
                b.margin(8);
                if text {
                    b.caption(
                        format!("{name}: Q at ({}, {})", s[0], s[1]),
                        ("sans-serif", 16),
                    )
                    .x_label_area_size(20)
                    .y_label_area_size(28);
                }
                let mut chart = b
                    .build_cartesian_2d(-1.0f64..1.0, -1.0f64..1.0)
                    .map_err(|e| e.to_string())?;
                let q = &cell.q_grids[k];
                let (lo, hi) = q
                    .iter()
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| {
                        (a.min(*v), b.max(*v))
                    });
                let span = ((hi - lo) as f64).max(1e-9);
                let w = 2.0 / (Q_GRID - 1) as f64;
                chart
                    .draw_series((0..Q_GRID * Q_GRID).map(|idx| {
                        let (i, j) = (idx % Q_GRID, idx / Q_GRID);
                        let (x, y) = (-1.0 + i as f64 * w, -1.0 + j as f64 * w);
                        let t = (q[idx] - lo) as f64 / span;
                        Rectangle::new(
                            [(x - 0.5 * w, y - 0.5 * w), (x + 0.5 * w, y + 0.5 * w)],
                            band_colour(t).filled(),
                        )
                    }))
                    .map_err(|e| e.to_string())?;
                draw_axes(&mut chart, text, 6, None)?;
                chart
                    .draw_series(
                        cell.actions[k]
                            .chunks(2)
                            .map(|a| Circle::new((a[0] as f64, a[1] as f64), 3, WHITE.filled())),
                    )
                    .map_err(|e| e.to_string())?;
            }
        }
        Ok(())
    })
}

// ---------------------------------------------------------------- pendulum

/// One Pendulum or swimmer cell: the final evaluation and the learning curve.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct CurveCell {
    final_return: f64,
    /// Per final-evaluation episode: its return and (swimmer) forward progress.
    final_episodes: Vec<(f64, f64)>,
    /// `(global_step, mean evaluation return)` during training.
    evals: Vec<(usize, f64)>,
    updates: u64,
}

fn curve_cell(report: &TrainReport, progress: impl Fn(&crate::EvalEpisode) -> f64) -> CurveCell {
    CurveCell {
        final_return: report.final_return(),
        final_episodes: report
            .final_eval
            .iter()
            .map(|e| (e.ret, progress(e)))
            .collect(),
        evals: report
            .evals
            .iter()
            .map(|p| (p.global_step, p.mean_return))
            .collect(),
        updates: report.updates,
    }
}

/// Stable-Baselines3's SAC on Pendulum-v1 at rl-zoo's settings, seeds 0 to 9
/// (made by `scripts/sb3_sac_pendulum.py`; docs/stein-sql.md).
const SB3_SAC_PENDULUM: &str = include_str!("../fixtures/sb3_sac_pendulum.json");

#[derive(Deserialize)]
struct Sb3Fixture {
    runs: Vec<Sb3Run>,
}

#[derive(Deserialize)]
struct Sb3Run {
    seed: u64,
    curve: Sb3Curve,
}

/// The deterministic evaluation every 2,000 steps: 10 episodes from the
/// first 10 of the start states stein-envs' evaluation resets give the seed.
#[derive(Deserialize)]
struct Sb3Curve {
    global_step: Vec<usize>,
    eval_return: Vec<f64>,
}

impl Sb3Run {
    /// The curve as `(step, return)` pairs.
    fn series(&self) -> Vec<(usize, f64)> {
        let c = &self.curve;
        c.global_step
            .iter()
            .copied()
            .zip(c.eval_return.iter().copied())
            .collect()
    }
}

/// The step where the reference's runs end (rl-zoo's budget).
const SB3_STEPS: usize = 20_000;

/// A per-seed series of `(step, return)` read at `steps`.
fn at_steps(series: &[(usize, f64)], steps: &[usize]) -> Vec<f64> {
    steps
        .iter()
        .map(|s| {
            series
                .iter()
                .find(|(t, _)| t == s)
                .map_or(f64::NAN, |(_, r)| *r)
        })
        .collect()
}

fn pendulum(ctx: &RunCtx) -> Result<Outcome> {
    // One budget for the three learners: soft Q-learning's 30,000 steps
    // (ours). rl-zoo trains SAC and DDPG for 20,000, where the reference's
    // curve ends; the first 20,000 steps of a longer run are the same run.
    let steps = 30_000usize;
    // The reference's evaluation: every 2,000 steps, 10 episodes, each run
    // from the same start states (RunConfig's evaluation seeds are the ones
    // the reference's script replays).
    let eval_every = 2000;
    let episodes = 10;
    let size = ctx.profile.pick(Size::Small, Size::Paper);
    // metrics.csv's method column: the index in this list.
    let recipes = [
        Recipe::Sql(presets::pendulum(size, steps)),
        Recipe::Ddpg(presets::ddpg_pendulum(size, steps)),
        Recipe::Sac(presets::sac_pendulum(size, steps), SacEvaluation::Mean),
    ];
    let sb3: Sb3Fixture = serde_json::from_str(SB3_SAC_PENDULUM)?;
    ctx.progress
        .set_length((recipes.len() * ctx.seeds.len()) as u64);
    let mut all_cells = Vec::new();
    for recipe in &recipes {
        let config = serde_json::json!({
            "learner": recipe.key(), "params": recipe.settings(), "steps": steps,
            "eval_every": eval_every, "eval_episodes": episodes,
        });
        all_cells.push(ctx.over_seeds(&config, |seed, rng| {
            let mut cfg = RunConfig::new("Pendulum-v1", steps, seed);
            cfg.eval_every = eval_every;
            cfg.eval.episodes = episodes;
            // A killed sweep resumes the cell from its last checkpoint.
            cfg.dir = Some(ctx.cell_dir("", seed)?);
            cfg.checkpoint_every = 10_000;
            cfg.resume = true;
            let (_, report) = recipe.train(&cfg, rng)?;
            ctx.progress.inc(1);
            Ok(curve_cell(&report, |_| f64::NAN))
        })?);
    }
    // Each cell's curve: the evaluations during training, then the final one.
    let curve = |c: &CurveCell| {
        let mut v = c.evals.clone();
        v.push((steps, c.final_return));
        v
    };
    let mut table = Table::new(&["method", "seed", "global_step", "eval_return"]);
    for (m, cells) in all_cells.iter().enumerate() {
        for (seed, c) in ctx.seeds.iter().zip(cells) {
            for (step, r) in curve(c) {
                table.push(vec![m as f64, seed as f64, step as f64, r]);
            }
        }
    }
    let mut out = Outcome {
        table,
        ..Default::default()
    };
    for (recipe, cells) in recipes.iter().zip(&all_cells) {
        let finals: Vec<f64> = cells.iter().map(|c| c.final_return).collect();
        let metric = Metric::over_seeds(
            &metric_key(recipe, "final_return"),
            &finals,
            &format!(
                "{}: mean return of the {episodes} evaluation episodes ({}) after {steps} env steps, mean over seeds",
                recipe.label(),
                recipe.evaluation()
            ),
        );
        out.metrics.push(match recipe {
            Recipe::Sql(_) => metric.at_least(
                -200.0,
                "ours: Pendulum-v1 swung up and held (tuned learners reach about -150 to -200)",
            ),
            _ => metric,
        });
    }

    // SAC beside Stable-Baselines3's at the reference's last step.
    let sb3_at_end: Vec<(u64, f64)> = sb3
        .runs
        .iter()
        .map(|r| (r.seed, at_steps(&r.series(), &[SB3_STEPS])[0]))
        .collect();
    let sb3_values: Vec<f64> = sb3_at_end.iter().map(|(_, v)| *v).collect();
    let sb3_low = sb3_values.iter().copied().fold(f64::INFINITY, f64::min);
    let sb3_high = sb3_values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let sac_cells = &all_cells[2];
    let sac_at_end: Vec<f64> = sac_cells
        .iter()
        .map(|c| at_steps(&curve(c), &[SB3_STEPS])[0])
        .collect();
    out.metrics.push(Metric::over_seeds(
        "sb3_sac_return_at_20k",
        &sb3_values,
        &format!(
            "Stable-Baselines3 2.9.2's SAC at rl-zoo's Pendulum-v1 settings (fixture, seeds 0 to {}): its evaluation at \
             {SB3_STEPS} steps, {episodes} deterministic episodes from the same start states as ours, mean over seeds \
             (lowest {sb3_low:.1}, highest {sb3_high:.1})",
            sb3.runs.len().saturating_sub(1)
        ),
    ));
    out.metrics.push(
        Metric::over_seeds(
            "sac_return_at_20k",
            &sac_at_end,
            &format!(
                "SAC: its evaluation at {SB3_STEPS} steps (the reference's budget), {episodes} deterministic episodes, mean over seeds"
            ),
        )
        .at_least(
            sb3_low,
            "within Stable-Baselines3's seed spread: at least the lowest of its 10 seeds at 20,000 steps (fixtures/sb3_sac_pendulum.json)",
        ),
    );
    for (k, seed) in ctx.seeds.iter().enumerate() {
        let finals: Vec<String> = recipes
            .iter()
            .zip(&all_cells)
            .map(|(r, cells)| format!("{} {:.1}", r.label(), cells[k].final_return))
            .collect();
        let sb3_seed = sb3_at_end
            .iter()
            .find(|(s, _)| *s == seed)
            .map_or("no reference seed".to_string(), |(_, v)| format!("{v:.1}"));
        out.notes.push(format!(
            "seed {seed}: after {steps} steps {}; at {SB3_STEPS} steps SAC {:.1}, Stable-Baselines3's SAC {sb3_seed}.",
            finals.join(", "),
            sac_at_end[k]
        ));
    }

    let x: Vec<usize> = (1..=steps / eval_every).map(|i| i * eval_every).collect();
    let xf: Vec<f64> = x.iter().map(|v| *v as f64).collect();
    let mut curves: Vec<Curve> = recipes
        .iter()
        .zip(&all_cells)
        .map(|(r, cells)| {
            let runs: Vec<Vec<f64>> = cells.iter().map(|c| at_steps(&curve(c), &x)).collect();
            Curve::over_seeds(r.label(), &xf, &runs)
        })
        .collect();
    let sb3_runs: Vec<Vec<f64>> = sb3.runs.iter().map(|r| at_steps(&r.series(), &x)).collect();
    curves.push(Curve::over_seeds("SB3 SAC", &xf, &sb3_runs));
    let file = "pendulum.png";
    let text = curve_panels(
        &ctx.path(file),
        &[("Pendulum-v1".to_string(), curves)],
        "env steps",
        "evaluation return",
    )?;
    if !text {
        out.notes
            .push("No usable font: pendulum.png has no labels.".into());
    }
    out.files.push(file.into());

    if let Recipe::Sql(sql) = &recipes[0] {
        describe(&mut out, sql, steps);
    }
    out.config("eval_every", eval_every);
    out.config("eval_episodes", episodes);
    for recipe in &recipes[1..] {
        out.config(&format!("{}_settings", recipe.key()), recipe.settings());
    }
    out.notes.push(format!(
        "SQL: SqlParams::code() with reward scale 5, hidden 2 x 64 and Polyak targets (tau 0.005), all ours for this task{}. \
         DDPG: rl-zoo's Pendulum-v1 settings (presets::ddpg_pendulum). SAC: rl-zoo's (presets::sac_pendulum), the reference's own{}. \
         Every evaluation of a run starts from the same {episodes} states, the reference's for that seed. \
         pendulum.png: mean over seeds with the min-max band; SB3 SAC is the fixture's {} seeds. metrics.csv: method 0 = SQL, 1 = DDPG, 2 = SAC.",
        if ctx.profile == Profile::Quick {
            "; quick profile: batch 64, K = 8 kernel and M = 8 value particles (the code: 128, 16, 16)"
        } else {
            ""
        },
        if ctx.profile == Profile::Quick {
            "; quick profile: DDPG and SAC at 64-64 networks and batch 128 (rl-zoo: 400-300 and 256, 256-256 and 256), so the reference's settings are only matched by the paper profile"
        } else {
            ""
        },
        sb3.runs.len()
    ));
    Ok(out)
}

fn describe(out: &mut Outcome, p: &SqlParams, steps: usize) {
    out.config("env_steps", steps);
    out.config("hidden", format!("{:?}", p.q.hidden));
    out.config("batch", p.q.batch_size);
    out.config("kernel_particles", p.kernel_particles);
    out.config("value_particles", p.value_particles);
    out.config("reward_scale", p.q.reward_scale);
    out.config("q_lr", p.q.q_adam.lr);
    out.config("policy_lr", p.policy_adam.lr);
    out.config("learning_starts", p.q.learning_starts);
    out.config("target_update", format!("{:?}", p.q.target_update));
}

// ---------------------------------------------------------------- swimmer

fn swimmer(ctx: &RunCtx) -> Result<Outcome> {
    let steps = ctx.profile.pick(10_000usize, 500_000);
    let sql = presets::swimmer(ctx.profile.pick(Size::Small, Size::Paper), steps);
    let episodes = ctx.profile.pick(2usize, 10);
    // metrics.csv's method column: the index in this list.
    let recipes = [
        Recipe::Sql(sql.clone()),
        Recipe::Ddpg(presets::ddpg_beside(&sql)),
        Recipe::Sac(presets::sac_beside(&sql), SacEvaluation::Mean),
    ];
    ctx.progress
        .set_length((recipes.len() * ctx.seeds.len()) as u64);
    let mut all_cells = Vec::new();
    for recipe in &recipes {
        let mut config = serde_json::json!({
            "params": recipe.settings(), "steps": steps, "eval_episodes": episodes,
        });
        // Soft Q-learning's cells predate the other learners and name none, so
        // that its committed cells stay its own.
        if !matches!(recipe, Recipe::Sql(_)) {
            config["learner"] = recipe.key().into();
        }
        all_cells.push(ctx.over_seeds(&config, |seed, rng| {
            let mut cfg = RunConfig::new("Swimmer2d-v0", steps, seed);
            cfg.eval.episodes = episodes;
            cfg.dir = Some(ctx.cell_dir("", seed)?);
            cfg.checkpoint_every = ctx.profile.pick(5000, 50_000);
            cfg.resume = true;
            let (_, report) = recipe.train(&cfg, rng)?;
            ctx.progress.inc(1);
            // Forward progress: the torso's centre of mass along x over the episode
            // (the state holds each link's [x, y, angle, vx, vy, w], torso first).
            Ok(curve_cell(&report, |e| e.final_state[0] - e.start_state[0]))
        })?);
    }
    let mut table = Table::new(&["method", "seed", "episode", "return", "forward_progress"]);
    for (m, cells) in all_cells.iter().enumerate() {
        for (seed, c) in ctx.seeds.iter().zip(cells) {
            for (k, (r, p)) in c.final_episodes.iter().enumerate() {
                table.push(vec![m as f64, seed as f64, k as f64, *r, *p]);
            }
        }
    }
    let mut out = Outcome {
        table,
        ..Default::default()
    };
    for (recipe, cells) in recipes.iter().zip(&all_cells) {
        let who = recipe.label();
        let progress: Vec<f64> = cells
            .iter()
            .map(|c| {
                c.final_episodes.iter().map(|e| e.1).sum::<f64>()
                    / c.final_episodes.len().max(1) as f64
            })
            .collect();
        let forward =
            progress.iter().filter(|p| **p > 0.0).count() as f64 / progress.len().max(1) as f64;
        out.metrics.push(Metric::over_seeds(
            &metric_key(recipe, "forward_progress"),
            &progress,
            &format!(
                "{who}: torso displacement along x per 1000-step evaluation episode ({}), mean over seeds",
                recipe.evaluation()
            ),
        ));
        let share = Metric::new(
            &metric_key(recipe, "share_forward"),
            forward,
            &format!("{who}: share of seeds whose mean evaluation progress is positive"),
        );
        out.metrics.push(match recipe {
            Recipe::Sql(_) => share.paper(1.0),
            Recipe::Ddpg(_) => share.paper(0.8),
            Recipe::Sac(..) => share,
        });
        out.metrics.push(Metric::over_seeds(
            &metric_key(recipe, "final_return"),
            &cells.iter().map(|c| c.final_return).collect::<Vec<_>>(),
            &format!("{who}: mean evaluation return per episode, mean over seeds"),
        ));
        let per_seed: Vec<String> = ctx
            .seeds
            .iter()
            .zip(&progress)
            .map(|(s, p)| format!("{s}: {p:.2}"))
            .collect();
        out.notes.push(format!(
            "{who}: forward progress per seed {}.",
            per_seed.join(", ")
        ));
    }
    describe(&mut out, &sql, steps);
    out.notes.push(format!(
        "Preset: SqlParams::code() with the code's swimmer reward scale 30{}. DDPG and SAC share SQL's Q network, buffer, \
         batch and schedule (presets::ddpg_beside, presets::sac_beside), each with its own target rule, and SAC with its \
         learned temperature at reward scale 1. Forward progress is the torso's centre-of-mass displacement along x over an \
         evaluation episode (1000 steps, {episodes} episodes per seed; SQL samples its policy, DDPG and SAC act \
         deterministically). The paper's swimmer has a finish-line bonus; Swimmer2d-v0 is the dense MuJoCo-style reward. \
         metrics.csv: method 0 = SQL, 1 = DDPG, 2 = SAC.",
        if ctx.profile == Profile::Quick {
            format!("; quick profile: {steps} steps (10 episodes), hidden 2 x 64, batch 64, K = 8, M = 8")
        } else {
            String::new()
        }
    ));
    Ok(out)
}

// ---------------------------------------------------------------- bench

/// Updates per second of `f` over `batches` in turn, after 5 warm-up updates:
/// at least 20 updates, then until 3 s or 2000 updates; with the count timed.
fn updates_per_second(
    batches: &[stein_nn::ReplaySample],
    f: &mut dyn FnMut(&stein_nn::ReplaySample) -> Result<()>,
) -> Result<(f64, usize)> {
    for b in batches.iter().take(5) {
        f(b)?;
    }
    let start = std::time::Instant::now();
    let mut n = 0usize;
    while n < 20 || (n < 2000 && start.elapsed().as_secs_f64() < 3.0) {
        f(&batches[n % batches.len()])?;
        n += 1;
    }
    Ok((n as f64 / start.elapsed().as_secs_f64(), n))
}

/// `cargo xtask bench sac`: one SAC update (Haarnoja et al. 2018, Table 1's
/// batch 256 and 256-256 ReLU networks: twin critics, actor, temperature) on
/// Pendulum-v1's shapes (3 states, 1 action), from a buffer of 5000 random
/// transitions, beside this machine's one-thread GEMM rate measured in the same
/// run.
pub fn bench_sac() -> Result<()> {
    use rand::Rng;
    let p = crate::SacParams::paper();
    let mut rng = stein_sweep::seeded_rng("bench-sac", 0);
    let (obs_dim, act_dim) = (3, 1);
    let mut buffer =
        stein_nn::ReplayBuffer::new(obs_dim, act_dim, 5000).map_err(|e| sql_err(e.into()))?;
    for _ in 0..5000 {
        let s: Vec<f32> = (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a = [rng.random_range(-1.0f32..1.0)];
        let s2: Vec<f32> = (0..obs_dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let r = rng.random_range(-16.0f32..0.0);
        buffer
            .push(&s, &a, r, &s2, false)
            .map_err(|e| sql_err(e.into()))?;
    }
    let valid = p.check().map_err(sql_err)?;
    let mut sac =
        crate::Sac::new(obs_dim, act_dim, &valid, &mut rng, &Device::Cpu).map_err(sql_err)?;
    let batches: Vec<stein_nn::ReplaySample> = (0..50)
        .map(|_| buffer.sample(p.q.batch_size, &mut rng))
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| sql_err(e.into()))?;
    let gemm = stein_sweep::bench::gemm_rate(512, 1);
    let (ups, n) = updates_per_second(&batches, &mut |b| {
        sac.update(b, &mut rng).map_err(sql_err)?;
        Ok(())
    })?;
    let line = serde_json::json!({
        "bench": "sac_update",
        "shapes": "Pendulum-v1 (3 states, 1 action)",
        "batch": p.q.batch_size,
        "hidden": p.q.hidden,
        "updates_per_s": (ups * 10.0).round() / 10.0,
        "ms_per_update": (1e4 / ups).round() / 10.0,
        "updates_timed": n,
        "gemm_gflops_512_one_thread": (gemm * 10.0).round() / 10.0,
    });
    println!("{line}");
    Ok(())
}

/// `cargo xtask bench sql`: gradient updates per second of soft Q-learning on
/// multigoal at batch 128 and K = 32 (16 fixed, 16 updated), the paper's
/// multigoal network (2 x 100) and the code's M = 16 value particles, on
/// minibatches from a buffer of 5000 random-action transitions; DDPG's updates
/// on the same batches beside it. One JSON line each.
pub fn bench() -> Result<()> {
    use rand::Rng;
    use stein_envs::tasks::multigoal::{reward, transition};
    let mut p = SqlParams::paper().multigoal();
    p.q.batch_size = 128;
    p.kernel_particles = 32;
    p.value_particles = 16;
    let mut rng = stein_sweep::seeded_rng("bench-sql", 0);
    let mut buffer = stein_nn::ReplayBuffer::new(2, 2, 5000).map_err(|e| sql_err(e.into()))?;
    for _ in 0..5000 {
        let s = [rng.random_range(-6.0..6.0), rng.random_range(-6.0..6.0)];
        let a = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        let s2 = transition(s, a);
        let done = goal_at(s2).is_some();
        let f = |v: [f64; 2]| [v[0] as f32, v[1] as f32];
        buffer
            .push(&f(s), &f(a), reward(s, a) as f32, &f(s2), done)
            .map_err(|e| sql_err(e.into()))?;
    }
    let valid = p.check().map_err(sql_err)?;
    let mut sql = Sql::new(2, 2, &valid, &mut rng, &Device::Cpu).map_err(sql_err)?;
    let ddpg_valid = DdpgParams::sharing(&p).check().map_err(sql_err)?;
    let mut ddpg = Ddpg::new(2, 2, &ddpg_valid, &mut rng, &Device::Cpu).map_err(sql_err)?;
    let batches: Vec<stein_nn::ReplaySample> = (0..50)
        .map(|_| buffer.sample(128, &mut rng))
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| sql_err(e.into()))?;
    let time =
        |f: &mut dyn FnMut(&stein_nn::ReplaySample) -> Result<()>| updates_per_second(&batches, f);
    let mut srng = rng.clone();
    let gemm = stein_sweep::bench::gemm_rate(512, 1);
    let flop_before = stein_nn::gemm_flop_count();
    let (sql_ups, sql_n) = time(&mut |b| {
        sql.update(b, &mut srng).map_err(sql_err)?;
        Ok(())
    })?;
    // Per update, warm-up calls included in the count as in the timing.
    let sql_flop = (stein_nn::gemm_flop_count() - flop_before) as f64 / (sql_n + 5) as f64;
    let flop_before = stein_nn::gemm_flop_count();
    let (ddpg_ups, ddpg_n) = time(&mut |b| {
        ddpg.update(b, &mut rng).map_err(sql_err)?;
        Ok(())
    })?;
    let ddpg_flop = (stein_nn::gemm_flop_count() - flop_before) as f64 / (ddpg_n + 5) as f64;
    for (name, ups, n, flop) in [
        ("sql_update", sql_ups, sql_n, sql_flop),
        ("ddpg_update", ddpg_ups, ddpg_n, ddpg_flop),
    ] {
        let line = serde_json::json!({
            "bench": name,
            "env": "MultiGoal-v0",
            "batch": 128,
            "kernel_particles": if name == "sql_update" { 32 } else { 0 },
            "value_particles": if name == "sql_update" { 16 } else { 0 },
            "hidden": p.q.hidden,
            "updates_per_s": (ups * 10.0).round() / 10.0,
            "ms_per_update": (1e4 / ups).round() / 10.0,
            "updates_timed": n,
            "threads_candle": 1,
            // The matrix products of stein-nn's fused layers (the networks);
            // the kernel's and the optimizer's work is outside the count.
            "network_gflop_per_update": (flop / 1e6).round() / 1e3,
            "network_gflops_achieved": (flop * ups / 1e8).round() / 10.0,
            "gemm_gflops_512_one_thread": (gemm * 10.0).round() / 10.0,
        });
        println!("{line}");
    }
    Ok(())
}
