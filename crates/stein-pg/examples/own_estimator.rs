//! A user's own estimator, reproduced beside A2C through the sweep engine.
//!
//! `RankA2c` is A2C with its advantages replaced by their centred ranks in
//! [-1, 1] (a rank transform, as evolution strategies use on returns): the
//! same critic and loss, advantages whose scale no outlier sets. The
//! `rank-a2c` experiment trains both on CartPole-v1 over the sweep's seeds.
//! The program is the same command line as `cargo xtask`:
//!
//! ```text
//! cargo run --release -p stein-pg --features experiments --example own_estimator -- \
//!     reproduce --out results/own        # then --resume, --shard 1/2, merge ...
//! ```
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

/// Env steps per run: the quick profile is a smoke test, the paper one A2C's
/// 200k-step CartPole budget (stein-pg's pg-sanity).
fn steps(ctx: &RunCtx) -> usize {
    ctx.profile.pick(20_000, 200_000)
}

fn rank_a2c(ctx: &RunCtx) -> Result<Outcome> {
    let lib = |e: stein_pg::PgError| SweepError::Library(format!("stein-pg: {e}"));
    let a2c = A2cParams::default().check().map_err(lib)?;
    let methods = ["a2c".to_string(), "rank-a2c".to_string()];
    ctx.progress
        .set_length((methods.len() * ctx.seeds.len()) as u64);
    let returns = ctx.over_grid(&methods, |method, seed, _rng| {
        let run = &a2c.get().run;
        let report = match method {
            "a2c" => train("CartPole-v1", &a2c, run, seed, steps(ctx), None),
            _ => train(
                "CartPole-v1",
                &RankA2c(a2c.clone()),
                run,
                seed,
                steps(ctx),
                None,
            ),
        }
        .map_err(lib)?;
        let eval_seed = stein_envs::evaluation_seed(seed, stein_envs::OWN_STARTS_STRIDE);
        let v = evaluate(&report.agent, "CartPole-v1", 20, eval_seed, true).map_err(lib)?;
        ctx.progress.inc(1);
        Ok(v.iter().sum::<f64>() / v.len() as f64)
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
    for (method, r) in methods.iter().zip(&returns) {
        let key = format!("{}_cartpole", method.replace('-', "_"));
        out.metrics.push(Metric::over_seeds(&key, r, about));
    }
    out.config("steps", steps(ctx));
    Ok(out)
}

/// The program's experiments: its own only (the library's can be added beside it).
pub fn registry() -> Registry {
    let experiment = Experiment {
        name: "rank-a2c",
        description: "A2C and A2C on rank-transformed advantages on CartPole-v1",
        paper: "none: a user's own estimator beside A2C",
        run: rank_a2c,
    };
    Registry::new(
        "cargo run -p stein-pg --features experiments --example own_estimator --",
        vec![experiment],
    )
}

pub fn main() -> std::process::ExitCode {
    stein_sweep::main(&registry())
}
