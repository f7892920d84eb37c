//! Self-imitating diverse policies (stein-sidp; Gangwani, Liu & Peng 2019,
//! arXiv 1805.10309).
//!
//! * `sidp-episodic`: PPO, PPO + self-imitation (`nu = 0.8`) and A2C + SIL on
//!   episodic-reward tasks (reward 0 on every step, the episode's sum at its
//!   end): the rapier hopper and swimmer (`Hopper2dEpisodic-v0`,
//!   `Swimmer2dEpisodic-v0`) and Pendulum-v1 under stein-envs' `EpisodicReward`
//!   wrapper (no episodic MountainCarContinuous is registered, and its sparse
//!   goal is never reached by any of the three at this scale). Metric
//!   `{task}_{method}_return`, `task` in `hopper`, `swimmer`, `pendulum`,
//!   `method` in `ppo`, `ppo_si`, `a2c_sil`: the final policy's true dense
//!   return (the deterministic policy on the dense env, 5 episodes), mean over
//!   seeds. Learning curves `curves_{task}.png`.
//! * `sidp-maze`: Independent, SVPG-RBF and SVPG-JS particles (one
//!   `stein_svpg::Svpg` over PPO, the SIDP paper's base algorithm; three
//!   kernels) on the two-route maze (`TwoRouteMazeDense-v0`: the sparse goal
//!   plus potential shaping; start and goal below the block's middle, so the
//!   lower route is the shorter). Metric `{method}_routes`, `method` in
//!   `independent`, `svpg_rbf`, `svpg_js`: the number of distinct routes taken
//!   by the particles' final deterministic policies, a route being the side of
//!   the block a path got past (`route_past_block`: upper or lower) and taken
//!   when the path reaches the goal by it (`goal_route`), mean over seeds (at
//!   least 5). Also reported, without thresholds: `{method}_past_block_routes`
//!   (distinct routes past the block of all paths, whether or not they reach
//!   the goal) and `{method}_at_goal` (particles whose path reaches it). Plot
//!   `maze_paths.png`: every particle's path, one panel per method and seed.

use crate::presets::{self, EpisodicSize};
use crate::{JsParams, JsRepulsion, OmegaSchedule, SelfImitation, Sil};
use candle_core::{Device, Tensor};
use plotters::prelude::*;
use rand::Rng;
use serde::{Deserialize, Serialize};
use stein_envs::tasks::maze::{
    at_goal, goal_route, route_past_block, ARENA, GOAL, GOAL_RADIUS, WALLS,
};
use stein_envs::wrappers::EpisodicReward;
use stein_envs::{registry, Action, Env, Route, VecEnv};
use stein_nn::AdamParams;
use stein_pg::{evaluate, Agent, EpisodeEnd};
use stein_svpg::{Method, Sampling, Svpg, SvpgParams};
use stein_sweep::plot::{curve_panels, png, Curve};
use stein_sweep::RunCtx;
use stein_sweep::{Experiment, Metric, Outcome, Table};
use stein_sweep::{Result, SweepError};

/// The experiments of this family.
pub fn experiments() -> Vec<Experiment> {
    vec![
        Experiment {
            name: "sidp-episodic",
            description: "PPO, PPO + self-imitation (nu 0.8), A2C + SIL on the episodic hopper, swimmer and pendulum",
            paper: "Gangwani et al. 2019, Fig. 2 / Table 1: self-imitation is far better than PPO with episodic rewards",
            run: episodic,
        },
        Experiment {
            name: "sidp-maze",
            description: "Independent, SVPG-RBF and SVPG-JS particles on the two-route maze: distinct routes of the final policies",
            paper: "Gangwani et al. 2019, section 5.3: independent agents find one route, SVPG-JS agents several",
            run: maze,
        },
    ]
}

// ---------------------------------------------------------------- episodic

/// An episodic task: how to build its training env and which dense env
/// measures the true return.
struct Task {
    key: &'static str,
    /// Registered episodic env, or a registered dense env to wrap in
    /// `EpisodicReward`.
    train: &'static str,
    wrap: bool,
    dense: &'static str,
}

const TASKS: [Task; 3] = [
    Task {
        key: "hopper",
        train: "Hopper2dEpisodic-v0",
        wrap: false,
        dense: "Hopper2d-v0",
    },
    Task {
        key: "swimmer",
        train: "Swimmer2dEpisodic-v0",
        wrap: false,
        dense: "Swimmer2d-v0",
    },
    Task {
        key: "pendulum",
        train: "Pendulum-v1",
        wrap: true,
        dense: "Pendulum-v1",
    },
];

const METHODS: [&str; 3] = ["ppo", "ppo_si", "a2c_sil"];

fn train_env(task: &Task, copies: usize) -> Result<VecEnv> {
    if task.wrap {
        VecEnv::from_fn(copies, |_| {
            Ok(Box::new(EpisodicReward::new(registry::make(task.train)?)) as Box<dyn Env>)
        })
        .map_err(SweepError::library("stein-envs"))
    } else {
        VecEnv::make(task.train, copies).map_err(SweepError::library("stein-envs"))
    }
}

/// One cell: the final dense return and the learning curve (mean training
/// return per step bin).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct EpisodicCell {
    final_return: f64,
    curve: Vec<(f64, f64)>,
}

/// The settings of one profile: the run's length and the recipes' size.
struct EpisodicScale {
    steps: usize,
    size: EpisodicSize,
}

fn episodic_cell(task: &Task, method: &str, seed: u64, s: &EpisodicScale) -> Result<EpisodicCell> {
    let (agent, episodes): (Agent, Vec<EpisodeEnd>) = match method {
        "ppo" => {
            let est = presets::ppo(&s.size)
                .check()
                .map_err(SweepError::library("stein-pg"))?;
            let r = stein_pg::train_on(
                train_env(task, 1)?,
                task.train,
                &est,
                &est.get().run,
                seed,
                s.steps,
                None,
            )
            .map_err(SweepError::library("stein-pg"))?;
            (r.agent, r.episodes)
        }
        "ppo_si" => {
            let params = presets::ppo_si(&s.size)
                .check()
                .map_err(SweepError::library("stein-sidp"))?;
            let mut si = SelfImitation::on_vec_env(train_env(task, 1)?, &params, seed)
                .map_err(SweepError::library("stein-sidp"))?;
            si.run(s.steps).map_err(SweepError::library("stein-sidp"))?;
            (si.agent().clone(), si.episodes().to_vec())
        }
        _ => {
            let params = presets::a2c_sil(&s.size)
                .check()
                .map_err(SweepError::library("stein-sidp"))?;
            let copies = params.get().a2c.run.num_envs;
            let mut sil = Sil::on_vec_env(train_env(task, copies)?, &params, seed)
                .map_err(SweepError::library("stein-sidp"))?;
            sil.run(s.steps)
                .map_err(SweepError::library("stein-sidp"))?;
            (sil.agent().clone(), sil.episodes().to_vec())
        }
    };
    let eval = evaluate(
        &agent,
        task.dense,
        5,
        stein_envs::evaluation_seed(seed, 1),
        true,
    )
    .map_err(SweepError::library("stein-pg"))?;
    Ok(EpisodicCell {
        final_return: eval.iter().sum::<f64>() / eval.len().max(1) as f64,
        curve: stein_pg::binned_returns(
            episodes.iter().map(|e| (e.global_step, e.ret)),
            s.steps,
            30,
        ),
    })
}

fn episodic(ctx: &RunCtx) -> Result<Outcome> {
    let scale = ctx.profile.pick(
        EpisodicScale {
            steps: 24_576,
            size: EpisodicSize::small(),
        },
        EpisodicScale {
            steps: 1_000_000,
            size: EpisodicSize::paper(),
        },
    );
    let configs: Vec<String> = TASKS
        .iter()
        .flat_map(|t| METHODS.iter().map(move |m| format!("{}_{m}", t.key)))
        .collect();
    ctx.progress
        .set_length((configs.len() * ctx.seeds.len()) as u64);
    // A cell is its task and method (its label) at the profile's scale.
    let size = format!("{:?}", scale.size);
    let configs: Vec<(String, serde_json::Value)> = configs
        .into_iter()
        .map(|label| {
            let config = serde_json::json!({"steps": scale.steps, "size": size});
            (label, config)
        })
        .collect();
    let cells = ctx.over_grid(&configs, |config, seed, _rng| {
        let (task, method) = TASKS
            .iter()
            .find_map(|t| {
                config
                    .strip_prefix(t.key)
                    .and_then(|m| m.strip_prefix('_'))
                    .map(|m| (t, m))
            })
            .ok_or_else(|| SweepError::Usage(format!("unknown config {config}")))?;
        let c = episodic_cell(task, method, seed, &scale)?;
        ctx.progress.inc(1);
        Ok(c)
    })?;
    let mut out = Outcome::default();
    let mut header = vec!["seed".to_string()];
    header.extend(configs.iter().map(|(c, _)| format!("{c}_return")));
    out.table = Table {
        header,
        rows: Vec::new(),
    };
    for (i, s) in ctx.seeds.iter().enumerate() {
        let mut row = vec![s as f64];
        row.extend(cells.iter().map(|c| c[i].final_return));
        out.table.push(row);
    }
    for ((config, _), c) in configs.iter().zip(&cells) {
        let vals: Vec<f64> = c.iter().map(|x| x.final_return).collect();
        let about = format!(
            "{config}: deterministic final policy on the dense env (5 episodes), mean over {} seeds",
            ctx.seeds.len()
        );
        out.metrics.push(Metric::over_seeds(
            &format!("{config}_return"),
            &vals,
            &about,
        ));
    }
    // The threshold: PPO + SI beats PPO on every task (mean over seeds), the
    // SIDP paper's claim.
    for t in &TASKS {
        let m = |method: &str| {
            out.metrics
                .iter()
                .find(|x| x.key == format!("{}_{method}_return", t.key))
                .map_or(f64::NAN, |x| x.value)
        };
        let gap = m("ppo_si") - m("ppo");
        out.metrics.push(
            Metric::new(
                &format!("{}_si_minus_ppo", t.key),
                gap,
                "ppo_si_return - ppo_return (PPO + self-imitation beats PPO: > 0)",
            )
            .above(
                0.0,
                "Gangwani et al. 2019: self-imitation much better than PPO on episodic rewards",
            ),
        );
    }
    for (ti, t) in TASKS.iter().enumerate() {
        let file = format!("curves_{}.png", t.key);
        let curves: Vec<Curve> = METHODS
            .iter()
            .enumerate()
            .map(|(mi, m)| {
                let seeds = &cells[ti * METHODS.len() + mi];
                let bins: Vec<f64> = seeds
                    .first()
                    .map_or_else(Vec::new, |c| c.curve.iter().map(|p| p.0).collect());
                let runs: Vec<Vec<f64>> = seeds
                    .iter()
                    .map(|c| c.curve.iter().map(|p| p.1).collect())
                    .collect();
                Curve::over_seeds(method_label(m), &bins, &runs)
            })
            .collect();
        let title = format!("{}, episodic reward", t.dense);
        let panels = [(title, curves)];
        if !curve_panels(&ctx.path(&file), &panels, "env steps", "training return")? {
            out.notes.push(format!(
                "No usable font: {file} has no labels (blue PPO, orange PPO + SI, green A2C + SIL)."
            ));
        }
        out.files.push(file);
    }
    let size = &scale.size;
    out.config("steps_per_run", scale.steps);
    out.config("ppo_steps_per_batch", size.ppo_steps);
    out.config("ppo_lr", size.ppo_lr);
    out.config("hidden", format!("{:?}", size.hidden));
    out.config("sil_batch", size.sil_batch);
    out.notes.push(format!(
        "Each run: {} env steps. PPO: 1 env, {} steps per batch, 5 epochs, minibatches of 64, clip 0.2, Adam {} \
         (the paper's 1e-4 and 2048 at the paper profile), {:?} tanh networks; PPO + SI: the same PPO with nu = 0.8, \
         buffer of 10 trajectories, discriminator and SI critic of the same size; A2C + SIL: SB3's A2C (8 envs x 5 steps) \
         stepped with Adam (eps 1e-5) with 4 SIL updates of {} transitions per iteration. Pendulum pays only negative returns, so SIL stores nothing there \
         (Oh et al. keep positive-return episodes only) and a2c_sil is plain A2C on it.",
        scale.steps, size.ppo_steps, size.ppo_lr, size.hidden, size.sil_batch
    ));
    out.notes.push(
        "Learning curves: training return (the episodic reward sums to the dense return) per bin of steps, the mean over seeds with a band from the lowest to the highest seed."
            .into(),
    );
    Ok(out)
}

/// A method's name for plots.
fn method_label(method: &str) -> &str {
    match method {
        "ppo" => "PPO",
        "ppo_si" => "PPO + SI",
        "a2c_sil" => "A2C + SIL",
        other => other,
    }
}

// ---------------------------------------------------------------- maze

const MAZE: &str = "TwoRouteMazeDense-v0";
const MAZE_METHODS: [&str; 3] = ["independent", "svpg_rbf", "svpg_js"];

/// One seed of the maze: per method, each particle's route and path.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct MazeCell {
    /// `[method]`: distinct routes past the block among the particles.
    routes: Vec<usize>,
    /// `[method]`: distinct routes among the particles that reach the goal.
    goal_routes: Vec<usize>,
    /// `[method]`: particles whose path reaches the goal.
    at_goal: Vec<usize>,
    /// `[method][particle]`: "upper", "lower" or "none", with a `*` where the
    /// path reaches the goal.
    particle_routes: Vec<Vec<String>>,
    /// `[method][particle]`: the deterministic path, `[x, y]` per step.
    paths: Vec<Vec<Vec<[f64; 2]>>>,
    /// `[method][particle]`: the particle's route every [`TRACE_EVERY`]
    /// iterations (see [`route_char`]), the diagnostic of how routes form.
    route_trace: Vec<Vec<String>>,
    /// `[method][trace point]`: the mean off-diagonal kernel value then.
    kernel_trace: Vec<Vec<f64>>,
}

/// Iterations between two points of a cell's route trace.
const TRACE_EVERY: usize = 5;

#[derive(Serialize)]
struct MazeScale {
    particles: usize,
    envs: usize,
    iterations: usize,
    /// SVPG-JS's omega goes linearly from 1 to 0 over these first iterations.
    omega_iterations: usize,
    js_steps: usize,
    js_batch: usize,
}

fn route_name(r: Route) -> &'static str {
    match r {
        Route::Upper => "upper",
        Route::Lower => "lower",
        Route::None => "none",
    }
}

/// One character per route for the traces: `U`/`L` reach the goal by the
/// upper/lower route, `u`/`l` get past the block by it without reaching the
/// goal, `.` never get past.
fn route_char(path: &[[f64; 2]]) -> char {
    let arrived = path.last().is_some_and(|&e| at_goal(e));
    match (route_past_block(path), arrived) {
        (Route::Upper, true) => 'U',
        (Route::Upper, false) => 'u',
        (Route::Lower, true) => 'L',
        (Route::Lower, false) => 'l',
        (Route::None, _) => '.',
    }
}

/// Trains `svpg` for `iterations`, recording every particle's route and the
/// mean kernel value every [`TRACE_EVERY`] iterations.
fn train_traced<E: stein_pg::PolicyGradient, R: stein_svpg::Repulsion>(
    svpg: &mut Svpg<E, R>,
    iterations: usize,
    path_seed: u64,
) -> Result<(Vec<String>, Vec<f64>)> {
    let mut routes = vec![String::new(); svpg.agent().n()];
    let mut kernel = Vec::new();
    for it in 0..iterations {
        let stats = svpg.step().map_err(SweepError::library("stein-svpg"))?;
        if (it + 1) % TRACE_EVERY == 0 {
            for (r, q) in routes.iter_mut().zip(maze_paths(svpg.agent(), path_seed)?) {
                r.push(route_char(&q));
            }
            kernel.push(stats.mean_kernel);
        }
    }
    Ok((routes, kernel))
}

fn distinct(routes: impl Iterator<Item = Route>) -> usize {
    let mut d: Vec<&str> = routes
        .filter(|r| *r != Route::None)
        .map(route_name)
        .collect();
    d.sort_unstable();
    d.dedup();
    d.len()
}

/// Each particle's deterministic path from the start (one episode, the same
/// reset seed for all).
fn maze_paths(agent: &Agent, seed: u64) -> Result<Vec<Vec<[f64; 2]>>> {
    let n = agent.n();
    let mut envs: Vec<Box<dyn Env>> = (0..n)
        .map(|_| registry::make(MAZE))
        .collect::<std::result::Result<_, _>>()
        .map_err(SweepError::library("stein-envs"))?;
    let mut obs = Vec::with_capacity(2 * n);
    for e in &mut envs {
        obs.extend(
            e.reset(Some(seed))
                .map_err(SweepError::library("stein-envs"))?,
        );
    }
    let mut paths: Vec<Vec<[f64; 2]>> = (0..n)
        .map(|i| vec![[obs[2 * i] as f64, obs[2 * i + 1] as f64]])
        .collect();
    let mut done = vec![false; n];
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    while done.iter().any(|d| !d) {
        let x = Tensor::from_slice(&obs, (n, 1, 2), &Device::Cpu)
            .map_err(SweepError::library("candle"))?;
        let (a, _) = agent
            .act(&x, &mut rng, true)
            .map_err(SweepError::library("stein-pg"))?;
        for i in 0..n {
            if done[i] {
                continue;
            }
            let act = [a[2 * i].clamp(-1.0, 1.0), a[2 * i + 1].clamp(-1.0, 1.0)];
            let t = envs[i]
                .step(Action::Continuous(&act))
                .map_err(SweepError::library("stein-envs"))?;
            obs[2 * i] = t.obs[0];
            obs[2 * i + 1] = t.obs[1];
            paths[i].push([t.obs[0] as f64, t.obs[1] as f64]);
            done[i] = t.terminated || t.truncated;
        }
    }
    Ok(paths)
}

/// The maze policies' soft bound on their Gaussian mean (see [`maze_params`]).
const MAZE_MEAN_BOUND: stein_pg::MeanBound = stein_pg::MeanBound {
    bound: 1.1,
    coef: 0.1,
};

/// SVPG's settings for `method`: everything but the method (and, for
/// SVPG-JS, the repulsion) is the same for the three.
fn maze_params(method: &str, s: &MazeScale) -> SvpgParams {
    let mut p = SvpgParams::small();
    p.method = if method == "independent" {
        Method::Independent
    } else {
        Method::Svpg
    };
    p.num_particles = s.particles;
    p.num_envs = s.envs;
    p.num_steps = stein_envs::tasks::maze::MAZE_HORIZON;
    p.sampling = Sampling::FreshEpisodes;
    p.alpha = stein_ops::Schedule::Constant(10.0);
    p.policy_adam = AdamParams::with_lr(3e-3);
    p.critic_adam = AdamParams::with_lr(3e-3);
    p.agent.actor_hidden = vec![32, 32];
    p.agent.critic_hidden = vec![32, 32];
    // An unbounded Gaussian mean held near the action box by a soft bound
    // (stein-pg's `MeanBound`, rl_games' bound loss: bound 1.1, coefficient
    // 0.1, chosen on seeds 100 to 119), and an initial std of 1. Unbounded and
    // unpenalised, SVPG-JS's explore phase (its auxiliary reward is over
    // clipped state-action pairs, where a saturated action is a point mass)
    // drove the means to about +-3, into the walls, where every sample clipped
    // to the same move and PPO's exploit phase had no signal left. Squashed by
    // tanh, a mean saturated by the explore phase passes 2% of the gradient at
    // 0.99, and the upper route needs its x-action unlearned below saturation
    // near the goal: particles lost that route 14% of the time
    // (docs/stein-sidp.md).
    p.agent.log_std_init = 0.0;
    p.agent.actor_output_activation = stein_nn::Activation::Identity;
    p.agent.mean_bound = Some(MAZE_MEAN_BOUND);
    p
}

fn maze_cell(seed: u64, rng: &mut rand_chacha::ChaCha8Rng, s: &MazeScale) -> Result<MazeCell> {
    let mut cell = MazeCell {
        routes: Vec::new(),
        goal_routes: Vec::new(),
        at_goal: Vec::new(),
        particle_routes: Vec::new(),
        paths: Vec::new(),
        route_trace: Vec::new(),
        kernel_trace: Vec::new(),
    };
    // One initial policy shared by every particle (plus a 1e-3 jitter, so the
    // RBF's median bandwidth is defined): Independent agents then share its
    // bias, and only an interaction can spread them over the routes.
    let init_seed: u64 = rng.random();
    let jitter_seed: u64 = rng.random();
    // The estimator of all three: PPO (the SIDP paper's base algorithm) with
    // stein-pg's defaults (CleanRL's: 4 epochs of 4 minibatches, clip 0.2,
    // GAE 0.95, advantages standardised) but no entropy bonus, as the SIDP
    // paper's PPO and CleanRL's continuous-action PPO. The default 0.01 (for
    // discrete actions) kept the std near 1, and the final deterministic
    // paths of some particles stalled at a fixed point of the mean short of
    // the goal (docs/stein-sidp.md).
    let ppo = stein_pg::PpoParams {
        ent_coef: 0.0,
        ..Default::default()
    }
    .check()
    .map_err(SweepError::library("stein-pg"))?;
    for method in MAZE_METHODS {
        let p = maze_params(method, s);
        let params = p.check().map_err(SweepError::library("stein-svpg"))?;
        let path_seed = 7_000 + seed;
        let (trace, agent) = if method == "svpg_js" {
            let js = JsParams {
                steps: s.js_steps,
                batch: s.js_batch,
                omega: OmegaSchedule::Linear {
                    iterations: s.omega_iterations,
                },
                // Clipped as every particle's policy gradient is.
                max_explore_norm: p.max_grad_norm,
                ..Default::default()
            }
            .check()
            .map_err(SweepError::library("stein-sidp"))?;
            let rep = JsRepulsion::new(
                &js,
                &p.agent,
                2,
                &stein_envs::Space::uniform_box(2, -1.0, 1.0),
                s.particles,
                seed,
            )
            .map_err(SweepError::library("stein-sidp"))?;
            let mut svpg = Svpg::with_repulsion(MAZE, &params, ppo.clone(), rep, seed)
                .map_err(SweepError::library("stein-svpg"))?;
            shared_init(svpg.agent(), init_seed, jitter_seed)?;
            (
                train_traced(&mut svpg, s.iterations, path_seed)?,
                svpg.agent().clone(),
            )
        } else {
            let mut svpg = Svpg::new(MAZE, &params, ppo.clone(), seed)
                .map_err(SweepError::library("stein-svpg"))?;
            shared_init(svpg.agent(), init_seed, jitter_seed)?;
            (
                train_traced(&mut svpg, s.iterations, path_seed)?,
                svpg.agent().clone(),
            )
        };
        cell.route_trace.push(trace.0);
        cell.kernel_trace.push(trace.1);
        let paths = maze_paths(&agent, path_seed)?;
        let past: Vec<Route> = paths.iter().map(|q| route_past_block(q)).collect();
        let goal: Vec<Route> = paths.iter().map(|q| goal_route(q)).collect();
        cell.routes.push(distinct(past.iter().copied()));
        cell.goal_routes.push(distinct(goal.iter().copied()));
        cell.at_goal.push(
            paths
                .iter()
                .filter(|q| q.last().is_some_and(|&e| at_goal(e)))
                .count(),
        );
        cell.particle_routes.push(
            paths
                .iter()
                .zip(&past)
                .map(|(q, r)| {
                    let arrived = q.last().is_some_and(|&e| at_goal(e));
                    format!("{}{}", route_name(*r), if arrived { "*" } else { "" })
                })
                .collect(),
        );
        cell.paths.push(paths);
    }
    Ok(cell)
}

/// Sets every particle's actor to one draw (particle 0 of an ensemble drawn
/// from `init_seed`) plus `N(0, 1e-3)` per entry from `jitter_seed`.
fn shared_init(agent: &Agent, init_seed: u64, jitter_seed: u64) -> Result<()> {
    use rand::SeedableRng;
    let actor = &agent.actor;
    let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(init_seed);
    let fresh = stein_nn::Ensemble::new(actor.spec().clone(), 1, &mut r, actor.device())
        .map_err(SweepError::library("stein-nn"))?;
    let base = fresh.particle(0).map_err(SweepError::library("stein-nn"))?;
    let mut j = rand_chacha::ChaCha8Rng::seed_from_u64(jitter_seed);
    let normal = rand_distr::Normal::new(0.0f32, 1e-3).map_err(SweepError::library("rand"))?;
    let mut flat = Vec::with_capacity(base.len() * actor.n());
    for _ in 0..actor.n() {
        flat.extend(
            base.iter()
                .map(|v| v + rand_distr::Distribution::sample(&normal, &mut j)),
        );
    }
    actor
        .set_flat(&flat)
        .map_err(SweepError::library("stein-nn"))
}

fn maze(ctx: &RunCtx) -> Result<Outcome> {
    // SVPG-JS anneals omega over the first iterations (15 of the quick
    // profile's 140) and exploits for the rest, so each particle settles on,
    // and learns to finish, the route its exploration found.
    let scale = ctx.profile.pick(
        MazeScale {
            particles: 6,
            envs: 2,
            iterations: 140,
            omega_iterations: 15,
            js_steps: 3,
            js_batch: 64,
        },
        MazeScale {
            particles: 8,
            envs: 10,
            iterations: 300,
            omega_iterations: 112,
            js_steps: 20,
            js_batch: 256,
        },
    );
    // Twenty seeds in the quick profile: the route counts are small integers
    // per seed, and their thresholds need 20 seeds to hold with a margin.
    let seed_set = ctx.seeds.at_least(ctx.profile.pick(20, 5));
    let seeds = seed_set.len();
    ctx.progress.set_length(seeds as u64);
    let cells = ctx.over_seeds_in(&seed_set, &scale, |seed, rng| {
        let c = maze_cell(seed, rng, &scale)?;
        ctx.progress.inc(1);
        Ok(c)
    })?;
    let mut out = Outcome::default();
    let mut header = vec!["seed".to_string()];
    for m in MAZE_METHODS {
        header.extend([
            format!("{m}_routes"),
            format!("{m}_past_block_routes"),
            format!("{m}_at_goal"),
        ]);
    }
    out.table = Table {
        header,
        rows: Vec::new(),
    };
    for (s, c) in seed_set.iter().zip(&cells) {
        let mut row = vec![s as f64];
        for k in 0..MAZE_METHODS.len() {
            row.extend([
                c.goal_routes[k] as f64,
                c.routes[k] as f64,
                c.at_goal[k] as f64,
            ]);
        }
        out.table.push(row);
    }
    let n = scale.particles;
    for (k, m) in MAZE_METHODS.iter().enumerate() {
        // A route is taken when a particle's final policy reaches the goal by it.
        let vals: Vec<f64> = cells.iter().map(|c| c.goal_routes[k] as f64).collect();
        let about = format!(
            "{m}: distinct routes (upper/lower: the side of the block the path got past) among the {n} particles' \
             final deterministic paths that reach the goal, mean over {seeds} seeds"
        );
        let metric = Metric::over_seeds(&format!("{m}_routes"), &vals, &about);
        out.metrics.push(match *m {
            "independent" => metric.at_most(
                1.2,
                "Gangwani et al. 2019: independent agents find one route",
            ),
            "svpg_js" => metric.at_least(
                1.8,
                "Gangwani et al. 2019: SVPG with the JS kernel spreads over routes",
            ),
            _ => metric,
        });
    }
    for (k, m) in MAZE_METHODS.iter().enumerate() {
        let vals: Vec<f64> = cells.iter().map(|c| c.routes[k] as f64).collect();
        let about = format!(
            "{m}: distinct routes past the block of all {n} particles' final deterministic paths, whether or not \
             they reach the goal, mean over {seeds} seeds"
        );
        out.metrics.push(Metric::over_seeds(
            &format!("{m}_past_block_routes"),
            &vals,
            &about,
        ));
        let vals: Vec<f64> = cells.iter().map(|c| c.at_goal[k] as f64).collect();
        let about = format!(
            "{m}: particles (of {n}) whose final deterministic policy reaches the goal, mean over {seeds} seeds"
        );
        out.metrics
            .push(Metric::over_seeds(&format!("{m}_at_goal"), &vals, &about));
    }
    for (s, c) in seed_set.iter().zip(&cells) {
        for (k, m) in MAZE_METHODS.iter().enumerate() {
            out.notes
                .push(format!("seed {s}, {m}: {}", c.particle_routes[k].join(" ")));
        }
    }
    out.notes.push(format!(
        "Route traces: each particle's deterministic route every {TRACE_EVERY} iterations (U/L: reaches the goal by \
         the upper/lower route; u/l: gets past the block by it without reaching the goal; .: never gets past), then \
         the mean off-diagonal kernel value at the same points (SVPG methods)."
    ));
    for (s, c) in seed_set.iter().zip(&cells) {
        for (k, m) in MAZE_METHODS.iter().enumerate() {
            let mut line = format!("trace seed {s}, {m}: {}", c.route_trace[k].join(" "));
            if *m != "independent" {
                let ks: Vec<String> = c.kernel_trace[k]
                    .iter()
                    .map(|v| format!("{v:.2}"))
                    .collect();
                line.push_str(&format!("; kernel {}", ks.join(" ")));
            }
            out.notes.push(line);
        }
    }
    let file = "maze_paths.png";
    let text = maze_plot(&ctx.path(file), &cells, seed_set.as_slice())?;
    if !text {
        out.notes
            .push("No usable font: maze_paths.png has no labels (rows: independent, svpg_rbf, svpg_js; columns: seeds).".into());
    }
    out.files.push(file.into());
    out.config("particles", scale.particles);
    out.config("envs_per_particle", scale.envs);
    out.config("iterations", scale.iterations);
    out.config("omega_iterations", scale.omega_iterations);
    out.config("js_density_steps", scale.js_steps);
    out.config("js_density_batch", scale.js_batch);
    out.config("seeds", seeds);
    out.notes.push(format!(
        "{n} particles, PPO (stein-pg's defaults: 4 epochs x 4 minibatches, clip 0.2, GAE 0.95; no entropy bonus) over {} fresh \
         100-step episodes each per iteration, {} iterations, alpha 10 (the paper's), Adam 3e-3, each particle's policy \
         gradient clipped to norm 0.5, 32-32 tanh, an unbounded Gaussian mean with the soft bound {} mean(relu(|mu| - {})^2) added to the loss, initial log-std 0; all particles of a seed start from one shared initial \
         policy (plus a 1e-3 jitter). SVPG-JS: T 0.5, omega annealed linearly from 1 to 0 over the first {} iterations, then \
         0; the explore gradient clipped to norm 0.5 like the policy gradients; {} density-network steps of {} pairs per \
         particle per iteration. The maze's start and goal sit below the block's middle, so the lower route is the shorter \
         (about 27 steps against 34). A particle's route is the side of the block its deterministic path got past \
         (route_past_block; `none`: it never got past); a `*` marks a path that reaches the goal; *_routes counts \
         only those (a route is taken when the final policy reaches the goal by it), *_past_block_routes all.",
        scale.envs,
        scale.iterations,
        MAZE_MEAN_BOUND.coef,
        MAZE_MEAN_BOUND.bound,
        scale.omega_iterations,
        scale.js_steps,
        scale.js_batch
    ));
    Ok(out)
}

/// One column per seed (`seeds[i]` is cell `i`'s), one row per method.
fn maze_plot(path: &std::path::Path, cells: &[MazeCell], seeds: &[u64]) -> Result<bool> {
    let cols = cells.len().max(1);
    let rows = MAZE_METHODS.len();
    png(
        path,
        (300 * cols as u32, 260 * rows as u32),
        |root, text| {
            let areas = root.split_evenly((rows, cols));
            for (k, m) in MAZE_METHODS.iter().enumerate() {
                for (i, (cell, s)) in cells.iter().zip(seeds).enumerate() {
                    let area = &areas[k * cols + i];
                    let mut b = ChartBuilder::on(area);
                    b.margin(6);
                    if text {
                        b.caption(
                            format!("{m}, seed {s}: {} routes", cell.routes[k]),
                            ("sans-serif", 14),
                        );
                    }
                    let mut chart = b
                        .build_cartesian_2d(ARENA.x0..ARENA.x1, ARENA.y0..ARENA.y1)
                        .map_err(|e| e.to_string())?;
                    chart
                        .draw_series(WALLS.iter().map(|w| {
                            Rectangle::new([(w.x0, w.y0), (w.x1, w.y1)], BLACK.mix(0.6).filled())
                        }))
                        .map_err(|e| e.to_string())?;
                    chart
                        .draw_series(std::iter::once(Circle::new(
                            (GOAL[0], GOAL[1]),
                            (GOAL_RADIUS * 25.0) as i32,
                            GREEN.mix(0.5).filled(),
                        )))
                        .map_err(|e| e.to_string())?;
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(ARENA.x0, ARENA.y0), (ARENA.x1, ARENA.y1)],
                            BLACK.stroke_width(1),
                        )))
                        .map_err(|e| e.to_string())?;
                    let paths = &cell.paths[k];
                    for (i, p) in paths.iter().enumerate() {
                        let c = HSLColor(i as f64 / paths.len().max(1) as f64, 0.8, 0.45);
                        chart
                            .draw_series(LineSeries::new(
                                p.iter().map(|q| (q[0], q[1])),
                                c.stroke_width(2),
                            ))
                            .map_err(|e| e.to_string())?;
                    }
                }
            }
            Ok(())
        },
    )
}
