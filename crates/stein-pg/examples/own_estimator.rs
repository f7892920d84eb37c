//! A user's own estimator beside A2C, through the sweep engine and its command
//! line (`reproduce`, `--resume`, shards, `merge`, the report):
//! `cargo run --release -p stein-pg --features experiments --example own_estimator -- reproduce`.
//! `RankA2c` is A2C with its advantages replaced by their centred ranks in
//! [-1, 1] (as evolution strategies rank returns): no outlier sets their scale.
use rand_chacha::ChaCha8Rng;
use stein_pg::{evaluate, train, A2cParams, Batch, PolicyGradient, PolicyOutputs};
use stein_pg::{Losses, Result as PgResult, Rollout, Targets, ValidA2cParams};
use stein_sweep::{run_grid, Experiment, GridExperiment, Metric, Outcome, Profile, Registry};
use stein_sweep::{Result, RunCtx, SweepError};

/// A2C on rank-transformed advantages.
struct RankA2c(ValidA2cParams);

impl PolicyGradient for RankA2c {
    fn name(&self) -> &'static str {
        "rank-a2c"
    }
    fn needs_critic(&self) -> bool {
        true
    }
    fn targets(&self, rollout: &Rollout) -> PgResult<Targets> {
        let mut t = self.0.targets(rollout)?;
        let mut order: Vec<usize> = (0..t.advantages.len()).collect();
        order.sort_by(|&i, &j| t.advantages[i].total_cmp(&t.advantages[j]));
        let top = (order.len().max(2) - 1) as f32;
        for (rank, i) in order.into_iter().enumerate() {
            t.advantages[i] = 2.0 * rank as f32 / top - 1.0;
        }
        Ok(t)
    }
    fn loss(&self, batch: &Batch, out: &PolicyOutputs) -> PgResult<Losses> {
        self.0.loss(batch, out)
    }
}

/// A2C against rank-A2C on CartPole-v1: a cell is one run's test return.
struct RankVsA2c;

/// A cell's config: the estimator and the run's env steps.
#[derive(serde::Serialize)]
struct Run {
    estimator: &'static str,
    steps: usize,
}

impl GridExperiment for RankVsA2c {
    type Config = Run;
    type Cell = f64;
    fn configs(&self, profile: Profile) -> Result<Vec<(String, Run)>> {
        // A smoke test, or pg-sanity's 200k-step A2C budget.
        let steps = profile.pick(20_000, 200_000);
        let run = |estimator: &'static str| (estimator.to_string(), Run { estimator, steps });
        Ok(vec![run("a2c"), run("rank-a2c")])
    }
    fn cell(&self, run: &Run, seed: u64, _rng: &mut ChaCha8Rng) -> Result<f64> {
        let lib = SweepError::library::<stein_pg::PgError>("stein-pg");
        let a2c = A2cParams::default().check().map_err(lib)?;
        let (params, env) = (&a2c.get().run, "CartPole-v1");
        let report = match run.estimator {
            "a2c" => train(env, &a2c, params, seed, run.steps, None),
            _ => train(env, &RankA2c(a2c.clone()), params, seed, run.steps, None),
        };
        let eval_seed = stein_envs::evaluation_seed(seed, stein_envs::OWN_STARTS_STRIDE);
        let v = evaluate(&report.map_err(lib)?.agent, env, 20, eval_seed, true).map_err(lib)?;
        Ok(v.iter().sum::<f64>() / v.len() as f64)
    }
    fn report(&self, _ctx: &RunCtx, runs: &[(String, Run)], cells: &[Vec<f64>]) -> Result<Outcome> {
        let mut out = Outcome::default();
        let about = "CartPole-v1: mean deterministic test return (20 episodes), mean over seeds";
        for ((estimator, _), r) in runs.iter().zip(cells) {
            let key = format!("{}_cartpole", estimator.replace('-', "_"));
            out.metrics.push(Metric::over_seeds(&key, r, about));
        }
        out.config("steps", runs[0].1.steps);
        Ok(out)
    }
}

/// The program's experiments: its own (the library's could stand beside it).
pub fn registry() -> Registry {
    let rank_a2c = Experiment {
        name: "rank-a2c",
        description: "A2C and A2C on rank-transformed advantages on CartPole-v1",
        paper: "none: a user's own estimator beside A2C",
        run: |ctx| run_grid(&RankVsA2c, ctx),
    };
    let program = "cargo run -p stein-pg --features experiments --example own_estimator --";
    Registry::new(program, vec![rank_a2c])
}

pub fn main() -> std::process::ExitCode {
    stein_sweep::main(&registry())
}
