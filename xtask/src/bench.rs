//! Performance benchmarks: each prints one JSON line per case on stdout.

use crate::error::{Result, XtaskError};
use crate::sweep::seeded_rng;
use candle_core::{DType, Device};
use serde_json::json;
use std::time::Instant;
use stein_kernels::Rbf;
use stein_ops::rng::randn;
use stein_ops::{svgd_direction, Terms};

/// A registered benchmark.
pub struct Bench {
    pub name: &'static str,
    pub description: &'static str,
    pub run: fn() -> Result<()>,
}

pub fn registry() -> Vec<Bench> {
    vec![Bench {
        name: "svgd",
        description:
            "svgd_direction with the median-bandwidth RBF (bandwidth included), n x d x dtype grid",
        run: svgd,
    }]
}

/// Runs the named benchmark, or all of them.
pub fn run(name: Option<&str>) -> Result<()> {
    let all = registry();
    let chosen: Vec<&Bench> = match name {
        None => all.iter().collect(),
        Some(n) => match all.iter().find(|b| b.name == n) {
            Some(b) => vec![b],
            None => {
                let known: Vec<&str> = all.iter().map(|b| b.name).collect();
                return Err(XtaskError::Usage(format!(
                    "unknown benchmark `{n}` (known: {})",
                    known.join(", ")
                )));
            }
        },
    };
    for b in chosen {
        eprintln!("bench {}: {}", b.name, b.description);
        (b.run)()?;
    }
    Ok(())
}

/// Median wall time in ms of `f` after two warm-up calls; repeats until about
/// half a second is spent (at least 5, at most 50 repeats).
pub fn median_ms(mut f: impl FnMut() -> Result<()>) -> Result<(f64, usize)> {
    f()?;
    f()?;
    let mut times = Vec::new();
    let start = Instant::now();
    while times.len() < 5 || (times.len() < 50 && start.elapsed().as_secs_f64() < 0.5) {
        let t = Instant::now();
        f()?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    let k = times.len();
    let median = if k % 2 == 1 {
        times[k / 2]
    } else {
        0.5 * (times[k / 2 - 1] + times[k / 2])
    };
    Ok((median, k))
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
