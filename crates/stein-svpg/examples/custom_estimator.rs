//! A new policy-gradient estimator plugged into SVPG: REINFORCE whose baseline
//! is the mean return of each particle's own batch (no critic), written against
//! `stein_pg::PolicyGradient` only. SVPG, Independent and Joint then run it
//! unchanged; docs/stein-svpg.md walks through it.
//!
//! Run: `cargo run --release -p stein-svpg --example custom_estimator`

use candle_core::D;
use stein_pg::{
    discounted_returns, Batch, Losses, PolicyGradient, PolicyOutputs, Result, Rollout, Targets,
};
use stein_svpg::{Method, Sampling, Svpg, SvpgParams};

/// REINFORCE with a batch-mean baseline: `A_t = G_t - mean(G)` per particle.
#[derive(Debug, Clone, Copy)]
struct MeanBaselineReinforce {
    gamma: f64,
}

impl PolicyGradient for MeanBaselineReinforce {
    fn name(&self) -> &'static str {
        "reinforce-mean-baseline"
    }

    fn needs_critic(&self) -> bool {
        false
    }

    /// Discounted returns (time-major `[T, n * E]`), minus each particle's mean.
    fn targets(&self, r: &Rollout) -> Result<Targets> {
        let returns = discounted_returns(
            &r.rewards,
            &r.next_values,
            &r.terminated,
            &r.truncated,
            r.num_copies(),
            self.gamma,
        )?;
        let copies = r.num_copies();
        let per_particle = r.envs_per_particle;
        let mut sums = vec![(0.0f64, 0usize); r.n];
        for (i, g) in returns.iter().enumerate() {
            let s = &mut sums[(i % copies) / per_particle];
            s.0 += *g as f64;
            s.1 += 1;
        }
        let advantages = returns
            .iter()
            .enumerate()
            .map(|(i, g)| {
                let (sum, count) = sums[(i % copies) / per_particle];
                g - (sum / count as f64) as f32
            })
            .collect();
        Ok(Targets {
            advantages,
            returns,
        })
    }

    /// `-(1/M) sum_t A_t log pi(a_t | s_t)` per particle: its gradient is minus
    /// the REINFORCE estimate, every particle in its own row.
    fn loss(&self, batch: &Batch, out: &PolicyOutputs) -> Result<Losses> {
        let policy = (batch.advantages.detach() * &out.log_probs)?
            .mean(D::Minus1)?
            .neg()?;
        let entropy = out.entropy.mean(D::Minus1)?;
        let total = policy.sum_all()?;
        Ok(Losses {
            policy,
            value: None,
            entropy,
            total,
            approx_kl: None,
            clipfrac: None,
        })
    }
}

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let est = MeanBaselineReinforce { gamma: 0.99 };
    for method in [Method::Independent, Method::Svpg] {
        let params = SvpgParams {
            method,
            num_particles: 4,
            num_envs: 4,
            num_steps: 500,
            sampling: Sampling::FreshEpisodes,
            ..SvpgParams::small()
        }
        .check()?;
        let mut run = Svpg::new("CartPole-v1", &params, est, 0)?;
        let history = run.run(25, None)?;
        let last = &history[history.len() - 1];
        println!(
            "{:>11}: best agent {:.1}, mean agent {:.1}, mean kernel {:.3}",
            method.name(),
            last.best_return,
            last.mean_return,
            last.mean_kernel
        );
    }
    Ok(())
}
