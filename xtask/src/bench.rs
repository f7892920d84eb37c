//! Performance benchmarks: each prints one JSON line per case on stdout.

use candle_core::{DType, Device};
use serde_json::json;
use stein_kernels::{Bandwidth, Kernel, Rbf};
use stein_ops::rng::randn;
use stein_ops::{svgd_direction, Terms};
use stein_sweep::bench::{gemm_rate, median_ms};
use stein_sweep::{seeded_rng, Result, SweepError};

/// A registered benchmark.
pub struct Bench {
    pub name: &'static str,
    pub description: &'static str,
    pub run: fn(&BenchArgs) -> Result<()>,
}

/// What the command line passes to a benchmark.
#[derive(Default)]
pub struct BenchArgs {
    /// The agent counts `svpg` runs (None: its default sweep).
    pub agents: Option<Vec<usize>>,
}

pub fn registry() -> Vec<Bench> {
    vec![Bench {
        name: "svgd",
        description:
            "svgd_direction with the median-bandwidth RBF (bandwidth included), n x d x dtype grid",
        run: |_| svgd(),
    },
    Bench {
        name: "pg",
        description: "A2C training on CartPole-v1 (64-64 tanh policy and critic): env steps per second and ms per update for 1 and 16 particles",
        run: |_| pg(),
    },
    Bench {
        name: "svpg",
        description: "SVPG with A2C on cartpole swing-up at the paper's scale (10,000 samples per agent, 100-50-25 tanh): seconds per iteration for 16 agents, then for 2 to 64 agents",
        run: svpg,
    },
    Bench {
        name: "svgd-parts",
        description: "where an n = 1000, d = 10 direction's time goes: RBF with a fixed bandwidth, RBF with the median, the whole direction",
        run: |_| svgd_parts(),
    },
    Bench {
        name: "sql",
        description: "soft Q-learning gradient updates per second on multigoal (batch 128, K = 32, M = 16, 2 x 100 ReLU), DDPG's beside it",
        run: |_| stein_sql::experiments::bench(),
    },
    Bench {
        name: "sac",
        description: "one soft actor-critic update at batch 256 with 256-256 ReLU networks on Pendulum-v1's shapes, beside the one-thread GEMM rate",
        run: |_| stein_sql::experiments::bench_sac(),
    }]
}

/// Runs the named benchmark, or all of them; `agents` limits `svpg`'s sweep.
pub fn run(name: Option<&str>, agents: Option<Vec<usize>>) -> Result<()> {
    if agents
        .as_ref()
        .is_some_and(|a| a.is_empty() || a.contains(&0))
    {
        return Err(SweepError::Usage("--agents takes positive counts".into()));
    }
    let args = BenchArgs { agents };
    let all = registry();
    let chosen: Vec<&Bench> = match name {
        None => all.iter().collect(),
        Some(n) => match all.iter().find(|b| b.name == n) {
            Some(b) => vec![b],
            None => {
                let known: Vec<&str> = all.iter().map(|b| b.name).collect();
                return Err(SweepError::Usage(format!(
                    "unknown benchmark `{n}` (known: {})",
                    known.join(", ")
                )));
            }
        },
    };
    for b in chosen {
        eprintln!("bench {}: {}", b.name, b.description);
        (b.run)(&args)?;
    }
    Ok(())
}

fn svgd() -> Result<()> {
    let kernel = Rbf::default();
    let mut rng = seeded_rng("bench-svgd", 0);
    for dtype in [DType::F32, DType::F64] {
        for n in [100usize, 1000, 2000] {
            for d in [1usize, 10, 100] {
                let x = randn(&mut rng, &[n, d], dtype, &Device::Cpu)?;
                // The standard normal's score: any fixed scores do for timing.
                let scores = x.neg()?;
                let (ms, repeats) = median_ms(|| {
                    let dir = svgd_direction(&x, &scores, &kernel, 1.0, Terms::default())?;
                    std::hint::black_box(dir.phi);
                    Ok(())
                })?;
                let line = json!({
                    "bench": "svgd_direction",
                    "n": n,
                    "d": d,
                    "dtype": if dtype == DType::F32 { "f32" } else { "f64" },
                    "ms": (ms * 1e4).round() / 1e4,
                    "repeats": repeats,
                });
                println!("{line}");
            }
        }
    }
    Ok(())
}

fn svgd_parts() -> Result<()> {
    let (n, d) = (1000usize, 10usize);
    let mut rng = seeded_rng("bench-svgd", 1);
    for dtype in [DType::F32, DType::F64] {
        let x = randn(&mut rng, &[n, d], dtype, &Device::Cpu)?;
        let scores = x.neg()?;
        let median = Rbf::default();
        let h = median.evaluate(&x)?.bandwidth[0];
        let fixed = Rbf::new(Bandwidth::fixed(h)?)?;
        let dt = if dtype == DType::F32 { "f32" } else { "f64" };
        let cases: [(&str, &dyn Fn() -> Result<()>); 3] = [
            ("rbf_evaluate_fixed", &|| {
                std::hint::black_box(fixed.evaluate(&x)?);
                Ok(())
            }),
            ("rbf_evaluate_median", &|| {
                std::hint::black_box(median.evaluate(&x)?);
                Ok(())
            }),
            ("svgd_direction", &|| {
                std::hint::black_box(svgd_direction(&x, &scores, &median, 1.0, Terms::default())?);
                Ok(())
            }),
        ];
        // A plain single-threaded loop over the same pairs (squared distance and
        // exp only), to put the kernel's figure beside what the machine does.
        let host: Vec<f64> = x.to_dtype(DType::F64)?.flatten_all()?.to_vec1::<f64>()?;
        let plain = move || -> Result<()> {
            let mut acc = 0.0f64;
            for i in 0..n {
                let xi = &host[i * d..(i + 1) * d];
                for j in 0..n {
                    let xj = &host[j * d..(j + 1) * d];
                    let r2: f64 = xi.iter().zip(xj).map(|(a, b)| (a - b) * (a - b)).sum();
                    acc += (-r2 / h).exp();
                }
            }
            std::hint::black_box(acc);
            Ok(())
        };
        let (ms, repeats) = median_ms(plain)?;
        println!(
            "{}",
            json!({"bench": "plain_loop_f64_dist_exp", "n": n, "d": d, "dtype": dt, "ms": (ms * 1e4).round() / 1e4, "repeats": repeats})
        );
        for (name, f) in cases {
            let (ms, repeats) = median_ms(f)?;
            let line = json!({"bench": name, "n": n, "d": d, "dtype": dt, "ms": (ms * 1e4).round() / 1e4, "repeats": repeats});
            println!("{line}");
        }
    }
    Ok(())
}

fn pg() -> Result<()> {
    for particles in [1usize, 16] {
        let mut p = stein_pg::A2cParams::default();
        p.run.num_particles = particles;
        let p = p.check().map_err(SweepError::library("stein-pg"))?;
        let steps = 50_000 * particles.min(4);
        let r = stein_pg::train_a2c("CartPole-v1", &p, 0, steps, None)
            .map_err(SweepError::library("stein-pg"))?;
        let line = json!({
            "bench": "a2c_cartpole",
            "particles": particles,
            "hidden": [64, 64],
            "env_steps": r.global_steps,
            "sps": r.sps.round(),
            "ms_per_update": (r.ms_per_update * 1e3).round() / 1e3,
            "threads_candle": 1,
        });
        println!("{line}");
    }
    Ok(())
}

/// Seconds per SVPG iteration (A2C, swing-up, the paper's 10,000 samples per
/// agent as 20 copies x 500 steps), the median of a few iterations after one
/// warm-up, for the paper's 16 agents and then 2 to 64.
fn svpg(args: &BenchArgs) -> Result<()> {
    use stein_svpg::{StepTimes, Svpg, SvpgParams};
    let svpg_err = SweepError::library::<stein_svpg::SvpgError>("stein-svpg");
    let threads = rayon::current_num_threads();
    let sweep = args.agents.clone().unwrap_or(vec![16, 2, 4, 8, 32, 64]);
    for agents in sweep {
        // Measured beside each case, as a busy machine's rate drifts.
        let gemm = gemm_rate(512, threads);
        let params = SvpgParams {
            num_particles: agents,
            ..SvpgParams::default()
        }
        .check()
        .map_err(svpg_err)?;
        let est = stein_pg::A2cParams::default()
            .check()
            .map_err(SweepError::library("stein-pg"))?;
        let mut run = Svpg::new("RllabCartpoleSwingup-v0", &params, est, 0).map_err(svpg_err)?;
        run.step().map_err(svpg_err)?;
        let repeats = if agents >= 32 { 2 } else { 3 };
        let mut runs: Vec<StepTimes> = Vec::new();
        let flop_before = stein_nn::gemm_flop_count();
        for _ in 0..repeats {
            run.step().map_err(svpg_err)?;
            runs.push(run.last_times());
        }
        // The matrix products the iterations ran (counted by stein-nn's fused
        // layers: the rollout's actor and critic forwards, the update's
        // backwards; the update's forwards come from the rollout's tapes).
        let flop = (stein_nn::gemm_flop_count() - flop_before) as f64 / repeats as f64;
        runs.sort_by(|a, b| a.total_s.total_cmp(&b.total_s));
        let t = runs[runs.len() / 2];
        let steps = params.steps_per_iteration();
        let r = |x: f64| (x * 1e4).round() / 1e4;
        let share = |x: f64| (100.0 * x / t.total_s).round();
        let line = json!({
            "bench": "svpg_iteration",
            "env": "RllabCartpoleSwingup-v0",
            "estimator": "a2c",
            "agents": agents,
            "samples_per_agent": steps / agents,
            "s_per_iteration": r(t.total_s),
            "sps": (steps as f64 / t.total_s).round(),
            "breakdown_s": {
                "env_step": r(t.rollout.env_s),
                "acting_forward": r(t.rollout.act_s),
                "critic_values": r(t.rollout.values_s),
                "targets": r(t.targets_s),
                "update_forward_backward": r(t.update_s),
                "stein_direction": r(t.direction_s),
                "optimizer": r(t.optimizer_s),
            },
            "breakdown_pct": {
                "env_step": share(t.rollout.env_s),
                "acting_forward": share(t.rollout.act_s),
                "critic_values": share(t.rollout.values_s),
                "targets": share(t.targets_s),
                "update_forward_backward": share(t.update_s),
                "stein_direction": share(t.direction_s),
                "optimizer": share(t.optimizer_s),
            },
            "gflop_per_iteration": r(flop / 1e9),
            "gflops_achieved": (flop / t.total_s / 1e8).round() / 10.0,
            "gemm_gflops_512": (gemm * 10.0).round() / 10.0,
            "roofline_s": r(flop / (gemm * 1e9)),
            "times_roofline": ((t.total_s / (flop / (gemm * 1e9))) * 100.0).round() / 100.0,
            "threads": threads,
            "repeats": repeats,
            "all_runs_s": runs.iter().map(|t| r(t.total_s)).collect::<Vec<_>>(),
        });
        println!("{line}");
    }
    Ok(())
}
