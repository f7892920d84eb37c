//! A user's own estimator beside A2C, through the sweep engine and its command
//! line (`reproduce`, `--resume`, shards, `merge`, the report):
//! `cargo run --release -p stein-pg --features experiments --example own_estimator -- reproduce`.
//! `RankA2c` is A2C with its advantages replaced by their centred ranks in
//! [-1, 1] (as evolution strategies rank returns): no outlier sets their scale.
use stein_pg::{evaluate, train, A2cParams, Batch, PolicyGradient, PolicyOutputs};
use stein_pg::{Losses, Result as PgResult, Rollout, Targets, ValidA2cParams};
use stein_sweep::{Experiment, Metric, Outcome, Registry, Result, RunCtx, SweepError, Table};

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

/// Env steps per run: a smoke test, or pg-sanity's 200k-step A2C budget.
fn steps(ctx: &RunCtx) -> usize {
    ctx.profile.pick(20_000, 200_000)
}

fn rank_a2c(ctx: &RunCtx) -> Result<Outcome> {
    let lib = |e: stein_pg::PgError| SweepError::Library(format!("stein-pg: {e}"));
    let a2c = A2cParams::default().check().map_err(lib)?;
    // Each cell's config: what it depends on besides its label and seed.
    let methods = ["a2c", "rank-a2c"].map(|m| (m.to_string(), steps(ctx)));
    ctx.progress.set_length(2 * ctx.seeds.len() as u64);
    let returns = ctx.over_grid(&methods, |method, seed, _rng| {
        let (run, steps) = (&a2c.get().run, steps(ctx));
        let report = match method {
            "a2c" => train("CartPole-v1", &a2c, run, seed, steps, None),
            _ => train("CartPole-v1", &RankA2c(a2c.clone()), run, seed, steps, None),
        };
        let eval_seed = stein_envs::evaluation_seed(seed, stein_envs::OWN_STARTS_STRIDE);
        let v = evaluate(
            &report.map_err(lib)?.agent,
            "CartPole-v1",
            20,
            eval_seed,
            true,
        );
        ctx.progress.inc(1);
        Ok(v.map_err(lib)?.iter().sum::<f64>() / 20.0)
    })?;
    let mut out = Outcome {
        table: Table::new(&["seed", "a2c", "rank_a2c"]),
        ..Default::default()
    };
    for (k, seed) in ctx.seeds.iter().enumerate() {
        out.table
            .push(vec![seed as f64, returns[0][k], returns[1][k]]);
    }
    let about = "CartPole-v1: mean deterministic test return (20 episodes), mean over seeds";
    for ((method, _), r) in methods.iter().zip(&returns) {
        let key = format!("{}_cartpole", method.replace('-', "_"));
        out.metrics.push(Metric::over_seeds(&key, r, about));
    }
    out.config("steps", steps(ctx));
    Ok(out)
}

/// The program's experiments: its own (the library's could stand beside it).
pub fn registry() -> Registry {
    let description = "A2C and A2C on rank-transformed advantages on CartPole-v1";
    let paper = "none: a user's own estimator beside A2C";
    let run = rank_a2c;
    let program = "cargo run -p stein-pg --features experiments --example own_estimator --";
    Registry::new(
        program,
        vec![Experiment {
            name: "rank-a2c",
            description,
            paper,
            run,
        }],
    )
}

pub fn main() -> std::process::ExitCode {
    stein_sweep::main(&registry())
}
