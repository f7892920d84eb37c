//! `svpg-ddpg`: SVPG over DDPG particles against Independent DDPG particles
//! (the SVPG-DDPG of the SVPG authors' companion code, jsikyoon's `svpg_ddpg`),
//! on MountainCarContinuous-v0, where exploration is hard and diversity in
//! parameter space could help, and on rllab's cart-pole balancing.
//!
//! jsikyoon's settings, at the paper profile: 3 particles, alpha 1; each
//! particle the DDPG of Lillicrap et al. 2016 (section 7) as Flood Sung's
//! TensorFlow DDPG writes it: 400-300 ReLU networks, critic Adam 1e-3 with an
//! L2 penalty of 1e-2, actor Adam 1e-4, Polyak targets at tau 0.001, batch 64,
//! discount 0.99, 10,000 transitions before the first update,
//! Ornstein-Uhlenbeck noise (theta 0.15, sigma 0.2) on the actor's action from
//! the first step, and observations mapped onto `[-1, 1]` by the box bounds
//! (their `filter_env`; stein-envs' `UnitBoxObservation`). Left out: the
//! batch normalisation of their actor, and the action entering their critic
//! at its second layer (here it enters with the state).
//!
//! jsikyoon ran MuJoCo's InvertedPendulum; the registry's pole task is
//! rllab's cart-pole (`RllabCartpole-v0`): a pole on a cart pushed by a
//! bounded force, 500 steps, reward 10 per step while the pole stays up,
//! where InvertedPendulum gives 1 per step for up to 1000 steps with a
//! MuJoCo cart-pole model. Both end an episode when the pole falls.
//!
//! A cell is one seed of one (task, method): its particles train for the
//! profile's env steps (every particle the same number: the same budget for
//! both methods), recording the first step at which any particle's training
//! episode reaches the goal, then every particle's deterministic test return.

use serde::{Deserialize, Serialize};
use stein_sql::{DdpgParams, QParams, TargetUpdate};
use stein_sweep::{GridExperiment, Metric, Outcome, Profile, Result, RunCtx, Table};

use super::svpg_err;
use crate::{Exploration, Method, OffPolicyParams, OffPolicySvpg, Prior};

/// The experiment (see the module docs).
pub struct SvpgDdpg;

/// A task and its goal.
#[derive(Debug, Clone, Copy, Serialize)]
struct Task {
    key: &'static str,
    env: &'static str,
    /// The training return that counts as reaching the goal.
    goal: f64,
}

const TASKS: [Task; 2] = [
    // Gymnasium's MountainCarContinuous-v0 gives 100 at the flag less the
    // actions' cost; 90 is its "solved" line (Gymnasium's reward threshold).
    Task {
        key: "mountaincar",
        env: "MountainCarContinuous-v0",
        goal: 90.0,
    },
    // rllab balancing: 95% of its 10-per-step maximum over 500 steps, as svpg-easy.
    Task {
        key: "balance",
        env: "RllabCartpole-v0",
        goal: 4750.0,
    },
];

const METHODS: [Method; 2] = [Method::Independent, Method::Svpg];

/// jsikyoon's agents' noise, from their first step: Ornstein-Uhlenbeck with
/// Lillicrap et al. 2016's theta 0.15 and sigma 0.2.
const EXPLORATION: Exploration = Exploration::OrnsteinUhlenbeck {
    theta: 0.15,
    sigma: 0.2,
};

/// Everything a cell depends on besides its seed.
#[derive(Debug, Clone, Serialize)]
pub struct Config {
    task: Task,
    method: &'static str,
    particles: usize,
    alpha: f64,
    hidden: Vec<usize>,
    steps: usize,
    test_episodes: usize,
    /// The particles' DDPG settings (no serde form: their `Debug` text).
    #[serde(rename = "ddpg_settings", serialize_with = "debug_text")]
    ddpg: DdpgParams,
    /// The exploration noise (its `Debug` text).
    #[serde(rename = "exploration_settings", serialize_with = "debug_text")]
    exploration: Exploration,
    unit_box_observations: bool,
}

/// A setting without a serde form, serialised as its `Debug` text.
fn debug_text<T: std::fmt::Debug, S: serde::Serializer>(
    value: &T,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(&format!("{value:?}"))
}

/// What one cell keeps.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Cell {
    /// The env step (per particle) at which each training episode that reached
    /// the goal ended, every particle's together, in order.
    goal_steps: Vec<usize>,
    /// Every particle's deterministic test return after training.
    tests: Vec<f64>,
}

impl Cell {
    /// The first step at which a particle's training episode reached the goal.
    fn first_goal(&self) -> Option<usize> {
        self.goal_steps.first().copied()
    }
}

impl GridExperiment for SvpgDdpg {
    type Config = Config;
    type Cell = Cell;

    fn configs(&self, profile: Profile) -> Result<Vec<(String, Config)>> {
        // jsikyoon's networks at the paper profile; smaller ones and a
        // shorter run keep the quick profile a smoke test of the setup.
        let hidden = profile.pick(vec![64, 64], vec![400, 300]);
        // jsikyoon's run has no fixed length (up to 10,000 episodes, ending
        // when a test passes 950). Ours: 20,000 steps per particle, 10,000
        // before learning and 10,000 updates each, which puts the 20 seeds of
        // both tasks and methods at about 4.5 hours of one core (a round of
        // the 3 particles at 400-300, env steps included, took 26 ms under
        // SVPG and 14 ms under Independent on this project's machine).
        let steps = profile.pick(5_000, 20_000);
        let ddpg = DdpgParams {
            q: QParams {
                hidden: hidden.clone(),
                // Lillicrap et al. 2016, section 7 (jsikyoon's critic): Adam
                // 1e-3 with an L2 penalty of 1e-2 on the critic's weights.
                // Their loss is mean (y - Q)^2 + 0.01 sum w^2 / 2; ours is half
                // that squared error, so the same balance is a weight decay of
                // 0.005.
                q_adam: stein_nn::AdamParams {
                    weight_decay: 0.005,
                    ..stein_nn::AdamParams::with_lr(1e-3)
                },
                replay_capacity: steps,
                batch_size: 64,
                discount: 0.99,
                reward_scale: 1.0,
                target_update: TargetUpdate::Polyak { tau: 0.001 },
                // jsikyoon's: 10,000 transitions before the first update; the
                // quick profile's short run starts at 1000.
                learning_starts: profile.pick(1000, 10_000),
                train_every: 1,
                gradient_steps: 1,
            },
            actor_adam: stein_nn::AdamParams::with_lr(1e-4),
            exploration_std: 0.1,
            actor_target_update: TargetUpdate::Polyak { tau: 0.001 },
        };
        let mut out = Vec::new();
        for task in TASKS {
            for method in METHODS {
                let config = Config {
                    task,
                    method: method.name(),
                    particles: 3,
                    alpha: 1.0,
                    hidden: hidden.clone(),
                    steps,
                    test_episodes: 3,
                    ddpg: ddpg.clone(),
                    exploration: EXPLORATION,
                    unit_box_observations: true,
                };
                out.push((format!("{}_{}", task.key, method.name()), config));
            }
        }
        Ok(out)
    }

    fn cell(&self, c: &Config, seed: u64, _rng: &mut rand_chacha::ChaCha8Rng) -> Result<Cell> {
        let method = METHODS
            .into_iter()
            .find(|m| m.name() == c.method)
            .unwrap_or(Method::Svpg);
        let params = OffPolicyParams {
            method,
            particles: c.particles,
            alpha: c.alpha,
            prior: Prior::Flat,
            ddpg: c.ddpg.clone(),
            exploration: c.exploration,
            unit_box_observations: c.unit_box_observations,
        }
        .check()
        .map_err(svpg_err)?;
        let mut run = OffPolicySvpg::new(c.task.env, &params, seed).map_err(svpg_err)?;
        for _ in 0..c.steps {
            run.step().map_err(svpg_err)?;
        }
        let mut goal_steps: Vec<usize> = run
            .episodes()
            .iter()
            .flat_map(|e| e.iter().filter(|(_, r)| *r >= c.task.goal).map(|(s, _)| *s))
            .collect();
        goal_steps.sort_unstable();
        let eval_seed = stein_envs::evaluation_seed(seed, stein_envs::OWN_STARTS_STRIDE);
        let tests = run.evaluate(c.test_episodes, eval_seed).map_err(svpg_err)?;
        Ok(Cell { goal_steps, tests })
    }

    fn report(
        &self,
        ctx: &RunCtx,
        configs: &[(String, Config)],
        cells: &[Vec<Cell>],
    ) -> Result<Outcome> {
        let mut out = Outcome {
            table: Table::new(&[
                "config",
                "seed",
                "first_goal_step",
                "goal_episodes_after_learning_starts",
                "best_test",
            ]),
            ..Default::default()
        };
        let best = |c: &Cell| c.tests.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        for (k, ((label, config), runs)) in configs.iter().zip(cells).enumerate() {
            let mut firsts = Vec::new();
            let starts = config.ddpg.q.learning_starts;
            let mut learned_goals = Vec::new();
            for (seed, c) in ctx.seeds.iter().zip(runs) {
                let first = c.first_goal().map_or(f64::NAN, |s| s as f64);
                let after = c.goal_steps.iter().filter(|s| **s > starts).count();
                learned_goals.push(after as f64);
                out.table
                    .push(vec![k as f64, seed as f64, first, after as f64, best(c)]);
                firsts.push(
                    c.first_goal()
                        .map_or("never".to_string(), |s| s.to_string()),
                );
            }
            let reached = runs.iter().filter(|c| c.first_goal().is_some()).count();
            out.metrics.push(Metric::new(
                &format!("{label}_goal_share"),
                reached as f64 / runs.len().max(1) as f64,
                &format!(
                    "share of seeds in which some particle's training episode reached the goal (return >= {}) within {} steps",
                    config.task.goal, config.steps
                ),
            ));
            out.metrics.push(Metric::over_seeds(
                &format!("{label}_goal_episodes_learning"),
                &learned_goals,
                &format!(
                    "training episodes (all particles) that reached the goal after learning started (step {starts}), mean over seeds"
                ),
            ));
            let tests: Vec<f64> = runs.iter().map(best).collect();
            let solved = tests.iter().filter(|t| **t >= config.task.goal).count();
            out.metrics.push(Metric::new(
                &format!("{label}_solved_share"),
                solved as f64 / runs.len().max(1) as f64,
                &format!(
                    "share of seeds whose best particle's deterministic test return (mean of {} episodes after training) is at least {}",
                    config.test_episodes, config.task.goal
                ),
            ));
            out.metrics.push(Metric::over_seeds(
                &format!("{label}_best_test"),
                &tests,
                "the best particle's deterministic test return after training, mean over seeds",
            ));
            let per_seed: Vec<String> = ctx
                .seeds
                .iter()
                .zip(&tests)
                .map(|(s, t)| format!("{s}: {t:.1}"))
                .collect();
            out.notes.push(format!(
                "{label}: first step at which a particle's training episode reached the goal, per seed: {}; \
                 the best particle's test return per seed: {}.",
                firsts.join(", "),
                per_seed.join(", ")
            ));
        }
        if let Some((_, c)) = configs.first() {
            out.config("particles", c.particles);
            out.config("alpha", c.alpha);
            out.config("hidden", serde_json::json!(c.hidden));
            out.config("env_steps_per_particle", c.steps);
            out.config("learning_starts", c.ddpg.q.learning_starts);
            out.config("exploration", format!("{:?}", c.exploration));
        }
        out.config(
            "configs",
            serde_json::json!(configs.iter().map(|(l, _)| l.as_str()).collect::<Vec<_>>()),
        );
        out.notes.push(
            "Both methods take the same env steps per particle and the same updates; SVPG's kernel is the RBF on \
             the actors' flat parameters with the median bandwidth. Up to learning_starts the particles act with \
             their untrained actors and the noise, identically under both methods (same seed, same draws): a goal \
             reached there is the noise's, so goal_episodes_learning counts only the episodes after it. No \
             threshold: the experiment measures what the repulsion does to exploration."
                .into(),
        );
        Ok(out)
    }
}
