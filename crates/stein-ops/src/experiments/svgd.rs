//! SVGD family: the authors' demos (Liu & Wang 2016) and amortized SVGD
//! (Wang & Liu 2016) on small targets (Liu & Wang 2016, arXiv 1608.04471; Liu,
//! Lee & Jordan 2016, arXiv 1602.03253; Wang & Liu 2016, arXiv 1611.01722).

use crate::rng::{normal, randn};
use crate::targets::{Gaussian, GaussianMixture};
use crate::{ksd, AmortizedSvgd, Optimizer, Schedule, Score, Statistic, SvgdParams, SvgdSampler};
use candle_core::{DType, Device, Tensor};
use candle_nn::Optimizer as _;
use rand::Rng;
use stein_kernels::{Imq, Rbf};
use stein_sweep::plot::{histogram_panels, scatter, HistPanel};
use stein_sweep::RunCtx;
use stein_sweep::{Experiment, Metric, Outcome, Table};
use stein_sweep::{Result, SweepError};

/// The experiments of this family.
pub fn experiments() -> Vec<Experiment> {
    vec![
        Experiment {
            name: "svgd-mvn",
            description: "SVGD with 10 particles on the authors' 2-D Gaussian (precision A), 1000 iterations",
            paper: "Liu & Wang 2016, public code's multivariate-normal demo: the particle mean approaches the true mean",
            run: mvn,
        },
        Experiment {
            name: "svgd-gmm1d",
            description: "SVGD with 100 particles from N(-10, 1) on 1/3 N(-2, 1) + 2/3 N(2, 1), 500 iterations",
            paper: "Liu & Wang 2016, Fig. 1: particles recover both modes (mean 0.6667, variance 4.5556, P(x > 0) 0.6591)",
            run: gmm1d,
        },
        Experiment {
            name: "amortized-svgd-2d",
            description: "A sampler x = 3 xi + MLP(xi) (noise 2 -> 64 -> 64 -> 2) trained by amortized SVGD on 4 equal 2-D Gaussians",
            paper: "Wang & Liu 2016 (amortized SVGD): a network trained with the SVGD direction samples every mode",
            run: amortized_2d,
        },
    ]
}

fn rows(x: &Tensor) -> Result<Vec<Vec<f64>>> {
    Ok(x.to_dtype(DType::F64)?.to_vec2::<f64>()?)
}

fn column_mean(p: &[Vec<f64>]) -> Vec<f64> {
    let d = p.first().map_or(0, |r| r.len());
    let n = p.len().max(1) as f64;
    (0..d)
        .map(|a| p.iter().map(|r| r[a]).sum::<f64>() / n)
        .collect()
}

fn finite(v: f64, what: &str) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(SweepError::NonFinite {
            what: what.to_string(),
        })
    }
}

/// U-statistic KSD^2 of points against a target, RBF Stein kernel with the median bandwidth.
fn ksd_u(x: &Tensor, target: &dyn Score) -> Result<f64> {
    let x = x.to_dtype(DType::F64)?;
    let s = target.score(&x)?;
    Ok(ksd(&x, &s, &Rbf::default(), Statistic::U)?)
}

/// U-statistic KSD^2 with the IMQ Stein kernel (c = 1, beta = -1/2, h = 1).
fn ksd_imq(x: &Tensor, target: &dyn Score) -> Result<f64> {
    let x = x.to_dtype(DType::F64)?;
    let s = target.score(&x)?;
    Ok(ksd(&x, &s, &Imq::default(), Statistic::U)?)
}

/// SVGD as the authors run it: RBF with `h = med / log(n + 1)`, AdaGrad with
/// momentum at a constant step.
pub(crate) fn authors_svgd(step: f64) -> Result<SvgdSampler<Rbf>> {
    let params = SvgdParams {
        step_size: Schedule::Constant(step),
        optimizer: Optimizer::adagrad_momentum(),
        ..Default::default()
    };
    Ok(SvgdSampler::new(params, Rbf::default())?)
}

// ---------------------------------------------------------------------------
// svgd-mvn

fn mvn(ctx: &RunCtx) -> Result<Outcome> {
    let mean = vec![-0.6871, 0.8010];
    let a = [[0.2260, 0.1652], [0.1652, 0.6779]];
    let target = Gaussian::from_precision(mean.clone(), a.iter().map(|r| r.to_vec()).collect())?;
    let cov = target.covariance();
    let (n, iterations, step, every) = (10usize, 1000usize, 0.01, 50usize);
    ctx.progress
        .set_length((ctx.seeds.len() * iterations) as u64);

    let mut table = Table::new(&["seed", "iteration", "mean_error", "mean_0", "mean_1"]);
    let err = |p: &[Vec<f64>]| {
        let m = column_mean(p);
        ((m[0] - mean[0]).powi(2) + (m[1] - mean[1]).powi(2)).sqrt()
    };
    // Per seed: (mean error, covariance error, metrics.csv rows).
    let config = serde_json::json!({
        "target": "the authors' 2-D Gaussian (precision A)",
        "particles": n, "iterations": iterations, "step": step, "record_every": every,
    });
    let per_seed = ctx.over_seeds(&config, |seed, rng| {
        let x0 = normal(rng, &[n, 2], 0.0, 1.0, DType::F64, &Device::Cpu)?;
        let mut svgd = authors_svgd(step)?;
        let mut trace: Vec<Vec<f64>> = Vec::new();
        let mut record = |t: usize, x: &Tensor| -> Result<()> {
            let p = rows(x)?;
            let m = column_mean(&p);
            trace.push(vec![seed as f64, t as f64, err(&p), m[0], m[1]]);
            Ok(())
        };
        record(0, &x0)?;
        let mut x = x0;
        for t in 1..=iterations {
            x = svgd.step(&x, &target)?.0;
            if t % every == 0 {
                record(t, &x)?;
            }
            ctx.progress.inc(1);
        }
        let p = rows(&x)?;
        let m = column_mean(&p);
        let mut c = [[0.0; 2]; 2];
        for r in &p {
            for i in 0..2 {
                for j in 0..2 {
                    c[i][j] += (r[i] - m[i]) * (r[j] - m[j]) / n as f64;
                }
            }
        }
        let cov_err = (0..2)
            .flat_map(|i| (0..2).map(move |j| (i, j)))
            .map(|(i, j)| (c[i][j] - cov[i][j]).powi(2))
            .sum::<f64>()
            .sqrt();
        Ok((finite(err(&p), "mean error")?, cov_err, trace))
    })?;
    for r in &per_seed {
        table.rows.extend(r.2.iter().cloned());
    }
    let mean_errors: Vec<f64> = per_seed.iter().map(|r| r.0).collect();
    let cov_errors: Vec<f64> = per_seed.iter().map(|r| r.1).collect();

    let mut out = Outcome {
        table,
        ..Default::default()
    };
    out.metrics.push(
        Metric::over_seeds(
            "mean_error",
            &mean_errors,
            "||mean of the 10 particles - true mean|| after 1000 iterations, mean over seeds",
        )
        .at_most(0.05, "project"),
    );
    out.metrics.push(Metric::over_seeds(
        "cov_error",
        &cov_errors,
        "Frobenius norm of (particle covariance - true covariance), 10 particles (informative only)",
    ));
    out.config("particles", n);
    out.config("iterations", iterations);
    out.config("step_size", step);
    out.config("optimizer", "AdaGrad with momentum (alpha 0.9, fudge 1e-6)");
    out.config("kernel", "RBF, h = med / log(n + 1) (full matrix)");
    out.config("init", "N(0, I)");
    out.notes.push(
        "The paper's code gives no number for this demo; the threshold mean_error <= 0.05 is the project's own, \
         chosen after measuring (worst of seeds 0..10: 0.013; 10 exact i.i.d. samples would give a mean error of about 0.85)."
            .into(),
    );
    out.notes
        .push("metrics.csv: the particle mean every 50 iterations of every seed.".into());
    Ok(out)
}

// ---------------------------------------------------------------------------
// svgd-gmm1d

const GMM_SNAPSHOTS: [usize; 6] = [0, 50, 75, 100, 150, 500];

#[derive(serde::Serialize, serde::Deserialize)]
struct Moments {
    mean: f64,
    var: f64,
    frac_pos: f64,
}

fn moments(v: &[f64]) -> Moments {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    Moments {
        mean,
        var: v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n,
        frac_pos: v.iter().filter(|x| **x > 0.0).count() as f64 / n,
    }
}

fn gmm1d(ctx: &RunCtx) -> Result<Outcome> {
    let target = GaussianMixture::svgd_paper_1d();
    let (true_mean, true_var, true_pos) = (2.0 / 3.0, 4.555_555_555_555_555, 0.659_1);
    let (n, iterations, step) = (100usize, 500usize, 0.25);
    ctx.progress
        .set_length((ctx.seeds.len() * iterations) as u64);

    let mut table = Table::new(&["seed", "iteration", "mean", "var", "frac_pos", "ksd"]);
    // Per seed: (final moments, KSD, exact-sample KSD, IMQ KSDs, metrics.csv rows,
    // the particles at each snapshot; the plot shows the first seed's).
    let config = serde_json::json!({
        "target": "1/3 N(-2, 1) + 2/3 N(2, 1)", "init": "N(-10, 1)",
        "particles": n, "iterations": iterations, "step": step,
    });
    let per_seed = ctx.over_seeds(&config, |seed, rng| {
        let x0 = normal(rng, &[n, 1], -10.0, 1.0, DType::F64, &Device::Cpu)?;
        let mut svgd = authors_svgd(step)?;
        let mut trace: Vec<Vec<f64>> = Vec::new();
        let mut snaps: Vec<(usize, Vec<f64>)> = Vec::new();
        let mut record = |t: usize, x: &Tensor| -> Result<Moments> {
            let v: Vec<f64> = x.flatten_all()?.to_vec1::<f64>()?;
            let m = moments(&v);
            let k = ksd_u(x, &target)?;
            trace.push(vec![seed as f64, t as f64, m.mean, m.var, m.frac_pos, k]);
            snaps.push((t, v));
            Ok(m)
        };
        record(0, &x0)?;
        let mut x = x0;
        for t in 1..=iterations {
            x = svgd.step(&x, &target)?.0;
            if GMM_SNAPSHOTS.contains(&t) && t != iterations {
                record(t, &x)?;
            }
            ctx.progress.inc(1);
        }
        let m = record(iterations, &x)?;
        let k = ksd_u(&x, &target)?;
        let exact = target.sample(rng, n, DType::F64, &Device::Cpu)?;
        let k_exact = ksd_u(&exact, &target)?;
        let imq = [ksd_imq(&x, &target)?, ksd_imq(&exact, &target)?];
        Ok((m, finite(k, "KSD")?, k_exact, imq, trace, snaps))
    })?;
    let mut snapshots: Vec<HistPanel> = Vec::new();
    for r in &per_seed {
        table.rows.extend(r.4.iter().cloned());
    }
    if let Some(first) = per_seed.first() {
        snapshots.extend(first.5.iter().map(|(t, v)| HistPanel {
            title: format!("iteration {t}"),
            samples: v.clone(),
        }));
    }
    let plotted = ctx.seeds.as_slice().first().copied().unwrap_or(0);

    type Row = (
        Moments,
        f64,
        f64,
        [f64; 2],
        Vec<Vec<f64>>,
        Vec<(usize, Vec<f64>)>,
    );
    let col = |f: &dyn Fn(&Row) -> f64| per_seed.iter().map(f).collect::<Vec<f64>>();
    let mut out = Outcome {
        table,
        ..Default::default()
    };
    out.metrics.push(
        Metric::over_seeds(
            "mean",
            &col(&|r| r.0.mean),
            "particle mean after 500 iterations",
        )
        .paper(true_mean),
    );
    out.metrics.push(
        Metric::over_seeds(
            "var",
            &col(&|r| r.0.var),
            "particle variance (1/n) after 500 iterations",
        )
        .paper(true_var),
    );
    out.metrics.push(
        Metric::over_seeds(
            "frac_pos",
            &col(&|r| r.0.frac_pos),
            "share of particles > 0",
        )
        .paper(true_pos),
    );
    out.metrics.push(Metric::over_seeds(
        "ksd",
        &col(&|r| r.1),
        "U-statistic KSD^2 of the final particles, RBF Stein kernel, median bandwidth",
    ));
    out.metrics.push(Metric::over_seeds(
        "ksd_exact",
        &col(&|r| r.2),
        "the same KSD^2 of 100 exact samples of the target, for scale",
    ));
    out.metrics.push(Metric::over_seeds(
        "ksd_imq",
        &col(&|r| r.3[0]),
        "U-statistic KSD^2 of the final particles with the IMQ Stein kernel (c 1, beta -1/2, h 1)",
    ));
    out.metrics.push(Metric::over_seeds(
        "ksd_imq_exact",
        &col(&|r| r.3[1]),
        "the IMQ KSD^2 of 100 exact samples, for scale",
    ));
    out.metrics.push(
        Metric::over_seeds(
            "mean_abs_err",
            &col(&|r| (r.0.mean - true_mean).abs()),
            "|mean - 0.6667| per seed, averaged over seeds",
        )
        .at_most(
            0.1,
            "ours: the particles recover the mixture of Liu & Wang 2016, Fig. 1 (its mean 0.6667)",
        ),
    );
    out.metrics.push(
        Metric::over_seeds(
            "var_rel_err",
            &col(&|r| (r.0.var - true_var).abs() / true_var),
            "|var - 4.5556| / 4.5556 per seed, averaged over seeds",
        )
        .at_most(
            0.1,
            "ours: the particles recover the mixture of Liu & Wang 2016, Fig. 1 (its variance 4.5556)",
        ),
    );
    out.metrics.push(
        Metric::over_seeds(
            "frac_pos_abs_err",
            &col(&|r| (r.0.frac_pos - true_pos).abs()),
            "|frac_pos - 0.6591| per seed, averaged over seeds",
        )
        .at_most(
            0.05,
            "ours: both modes get their mass, as in Liu & Wang 2016, Fig. 1 (P(x > 0) = 0.6591)",
        ),
    );
    out.config("particles", n);
    out.config("iterations", iterations);
    out.config("step_size", step);
    out.config("optimizer", "AdaGrad with momentum (alpha 0.9, fudge 1e-6)");
    out.config("kernel", "RBF, h = med / log(n + 1) (full matrix)");
    out.config("init", "N(-10, 1)");
    out.notes.push(
        "A numpy run of the reference update (step 0.25, 500 iterations) ends at mean 0.651, variance 4.73, \
         fraction positive 0.66 (docs/stein-ops.md, reference figures)."
            .into(),
    );
    out.notes.push(
        "SVGD's own particles are not i.i.d.: with the kernel SVGD used, the V-statistic KSD^2 of a fixed point equals \
         the mean divergence of phi, which is negative at a stable one, so a negative `ksd` is expected; compare with \
         `ksd_exact` and with the IMQ figures."
            .into(),
    );
    out.notes.push(format!(
        "metrics.csv: moments and KSD^2 at iterations 0, 50, 75, 100, 150, 500 of every seed; the plot shows seed {plotted}."
    ));

    if !snapshots.is_empty() {
        let file = "particles.png";
        let x_range = (-14.0, 7.0);
        let bins = 42;
        let width = (x_range.1 - x_range.0) / bins as f64;
        let mut y_max: f64 = 0.3;
        for p in &snapshots {
            let mut counts = vec![0usize; bins];
            for &v in &p.samples {
                let b = ((v - x_range.0) / width).floor();
                if b >= 0.0 && (b as usize) < bins {
                    counts[b as usize] += 1;
                }
            }
            let top = counts.iter().copied().max().unwrap_or(0) as f64
                / (p.samples.len().max(1) as f64 * width);
            y_max = y_max.max(top);
        }
        let density = |x: f64| target.density(&[x]);
        let text = histogram_panels(
            &ctx.path(file),
            (2, 3),
            &snapshots,
            &density,
            x_range,
            y_max * 1.05,
            bins,
        )?;
        if !text {
            out.notes
                .push("No usable font: particles.png has no labels (panels are iterations 0, 50, 75 / 100, 150, 500).".into());
        }
        out.files.push(file.into());
    }
    Ok(out)
}

// ---------------------------------------------------------------------------
// amortized-svgd-2d

/// The sampler `x = skip * xi + MLP(xi)`: stein-nn's ReLU MLP (one network of
/// its ensembles) plus a fixed linear skip of the noise. The weights start He
/// uniform (`U(+-gain sqrt(3 / fan_in))`, gain `sqrt 2` before a ReLU and
/// `out_gain` on the output layer), the biases at 0. With a small `out_gain`
/// the initial sampler is close to `N(0, skip^2 I)`.
struct Sampler {
    net: stein_nn::Ensemble,
    skip: f64,
}

impl Sampler {
    fn new(hidden: usize, out_gain: f64, skip: f64, rng: &mut impl Rng) -> Result<Self> {
        use stein_nn::{Activation, Init, MlpSpec};
        let spec = MlpSpec::new(2, &[hidden, hidden], 2)
            .activation(Activation::Relu)
            .init(
                Init::KaimingUniform { gain: 2f64.sqrt() },
                Init::KaimingUniform { gain: out_gain },
            );
        let net = stein_nn::Ensemble::new(spec, 1, rng, &Device::Cpu)
            .map_err(SweepError::library("stein-nn"))?;
        Ok(Sampler { net, skip })
    }

    /// Samples `[B, 2]` from noise `xi` `[B, 2]`.
    fn forward(&self, xi: &Tensor) -> Result<Tensor> {
        let h = self
            .net
            .forward_shared(xi)
            .map_err(SweepError::library("stein-nn"))?
            .squeeze(0)?;
        Ok((h + xi.affine(self.skip, 0.0)?)?)
    }
}

/// Share of points nearest to each centre.
fn mode_shares(points: &[Vec<f64>], centres: &[Vec<f64>]) -> Vec<f64> {
    let mut counts = vec![0usize; centres.len()];
    for p in points {
        let nearest = centres
            .iter()
            .enumerate()
            .map(|(k, c)| (k, (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)))
            .fold(
                (0, f64::INFINITY),
                |best, cur| if cur.1 < best.1 { cur } else { best },
            )
            .0;
        counts[nearest] += 1;
    }
    let n = points.len().max(1) as f64;
    counts.into_iter().map(|c| c as f64 / n).collect()
}

fn amortized_2d(ctx: &RunCtx) -> Result<Outcome> {
    let radius = 3.0;
    let modes = 4usize;
    let centres: Vec<Vec<f64>> = (0..modes)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / modes as f64;
            vec![radius * a.cos(), radius * a.sin()]
        })
        .collect();
    let std = 0.5;
    let target = GaussianMixture::new(
        vec![1.0; modes],
        centres.clone(),
        vec![vec![std, std]; modes],
    )?;
    let weights = target.weights();
    let steps = ctx.profile.pick(1500usize, 5000);
    let batch = ctx.profile.pick(100usize, 200);
    let lr = ctx.profile.pick(1e-3, 3e-4);
    let (skip, out_gain) = (radius, 0.3);
    let hidden = 64usize;
    let eval_n = 1000usize;
    let eval_every = ctx.profile.pick(250usize, 500);
    ctx.progress.set_length((ctx.seeds.len() * steps) as u64);

    let mut header = vec!["seed".to_string(), "step".to_string(), "ksd".to_string()];
    header.extend((0..modes).map(|k| format!("mode_share_{k}")));
    let mut table = Table {
        header,
        rows: Vec::new(),
    };
    let evaluate = |net: &Sampler,
                    rng: &mut rand_chacha::ChaCha8Rng|
     -> Result<(f64, Vec<f64>, Vec<Vec<f64>>)> {
        let xi = randn(rng, &[eval_n, 2], DType::F32, &Device::Cpu)?;
        let x = net.forward(&xi)?.detach();
        let k = ksd_u(&x, &target)?;
        let p = rows(&x)?;
        Ok((k, mode_shares(&p, &centres), p))
    };
    // Per seed: (KSD, mode shares, exact-sample KSD, initial KSD, metrics.csv
    // rows, the final samples; the plot shows the first seed's).
    let config = serde_json::json!({
        "target": {"modes": modes, "radius": radius, "std": std},
        "sampler": "stein-nn ReLU MLP + skip", "steps": steps, "batch": batch, "lr": lr, "hidden": hidden, "skip": skip,
        "out_gain": out_gain, "eval_samples": eval_n, "eval_every": eval_every,
    });
    let per_seed = ctx.over_seeds(&config, |seed, rng| {
        let mut trace: Vec<Vec<f64>> = Vec::new();
        let net = Sampler::new(hidden, out_gain, skip, rng)?;
        let mut opt = candle_nn::AdamW::new(
            vec![net.net.var().clone()],
            candle_nn::ParamsAdamW {
                lr,
                weight_decay: 0.0,
                ..Default::default()
            },
        )?;
        let asvgd = AmortizedSvgd::new(Rbf::default());
        let mut k_init = f64::NAN;
        for t in 0..steps {
            if t % eval_every == 0 {
                let (k, shares, _) = evaluate(&net, rng)?;
                if t == 0 {
                    k_init = k;
                }
                let mut row = vec![seed as f64, t as f64, k];
                row.extend(shares);
                trace.push(row);
            }
            let xi = randn(rng, &[batch, 2], DType::F32, &Device::Cpu)?;
            let samples = net.forward(&xi)?;
            asvgd.step(&samples, &target, &mut opt)?;
            ctx.progress.inc(1);
        }
        let (k, shares, p) = evaluate(&net, rng)?;
        let mut row = vec![seed as f64, steps as f64, k];
        row.extend(shares.iter().copied());
        trace.push(row);
        let points: Vec<(f64, f64)> = p.iter().map(|r| (r[0], r[1])).collect();
        let exact = target.sample(rng, eval_n, DType::F64, &Device::Cpu)?;
        let k_exact = ksd_u(&exact, &target)?;
        Ok((finite(k, "KSD")?, shares, k_exact, k_init, trace, points))
    })?;
    for r in &per_seed {
        table.rows.extend(r.4.iter().cloned());
    }
    let plot_points: Vec<(f64, f64)> = per_seed.first().map(|r| r.5.clone()).unwrap_or_default();
    let plotted = ctx.seeds.as_slice().first().copied().unwrap_or(0);

    let mut out = Outcome {
        table,
        ..Default::default()
    };
    let ks: Vec<f64> = per_seed.iter().map(|r| r.0).collect();
    let ks_exact: Vec<f64> = per_seed.iter().map(|r| r.2).collect();
    let ks_init: Vec<f64> = per_seed.iter().map(|r| r.3).collect();
    out.metrics.push(Metric::over_seeds(
        "ksd",
        &ks,
        "U-statistic KSD^2 of 1000 samples of the trained sampler (RBF Stein kernel, median bandwidth)",
    ));
    out.metrics.push(Metric::over_seeds(
        "ksd_exact",
        &ks_exact,
        "the same KSD^2 of 1000 exact samples of the target, for scale",
    ));
    out.metrics.push(Metric::over_seeds(
        "ksd_init",
        &ks_init,
        "the same KSD^2 of 1000 samples of the untrained sampler",
    ));
    for k in 0..modes {
        let shares: Vec<f64> = per_seed.iter().map(|r| r.1[k]).collect();
        out.metrics.push(
            Metric::over_seeds(
                &format!("mode_share_{k}"),
                &shares,
                &format!(
                    "share of 1000 samples nearest to mode {k} at ({:.2}, {:.2}), true weight {:.2}",
                    centres[k][0] + 0.0, centres[k][1] + 0.0, weights[k]
                ),
            )
            .paper(weights[k]),
        );
    }
    let ratios: Vec<f64> = per_seed
        .iter()
        .flat_map(|r| {
            r.1.iter()
                .zip(&weights)
                .map(|(s, w)| s / w)
                .collect::<Vec<f64>>()
        })
        .collect();
    let min_ratio = ratios.iter().copied().fold(f64::INFINITY, f64::min);
    let max_ratio = ratios.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    out.metrics.push(
        Metric::new(
            "min_share_ratio",
            min_ratio,
            "smallest share / true weight over every mode and every seed",
        )
        .at_least(
            0.5,
            "ours: no mode gets under half its weight (Wang & Liu 2016: the amortized sampler covers the modes)",
        ),
    );
    out.metrics.push(
        Metric::new(
            "max_share_ratio",
            max_ratio,
            "largest share / true weight over every mode and every seed",
        )
        .at_most(
            2.0,
            "ours: no mode gets over twice its weight (Wang & Liu 2016: the amortized sampler covers the modes)",
        ),
    );
    out.config("modes", modes);
    out.config("mode_radius", radius);
    out.config("mode_std", std);
    out.config(
        "network",
        format!(
            "x = {skip} xi + MLP(xi), MLP 2 -> {hidden} -> {hidden} -> 2 ReLU, He-uniform init (output gain {out_gain}), zero biases, from the seed's RNG"
        ),
    );
    out.config("optimizer", format!("AdamW lr {lr}, weight decay 0"));
    out.config("steps", steps);
    out.config("batch", batch);
    out.config("kernel", "RBF, h = med / log(n + 1) (full matrix)");
    out.config("noise", "N(0, I_2)");
    out.notes.push(
        "The paper column of mode_share_k is the true weight of mode k (the paper gives no table for this demo)."
            .into(),
    );
    out.notes.push(format!(
        "The skip term makes the untrained sampler nearly N(0, {skip}^2 I), which already puts about a quarter of its \
         samples nearest each mode: the shares check that training keeps every mode, and ksd_init -> ksd shows what \
         it learned. Without the skip (a plain He-initialised MLP) the sampler collapsed onto one or two modes in every \
         seed (measured while building this experiment, quick profile)."
    ));
    out.notes.push(format!(
        "metrics.csv: KSD^2 and mode shares of {eval_n} fresh samples every {eval_every} steps of every seed; the plot shows seed {plotted}."
    ));
    if !plot_points.is_empty() {
        let file = "samples.png";
        let c: Vec<(f64, f64)> = centres.iter().map(|c| (c[0], c[1])).collect();
        let text = scatter(
            &ctx.path(file),
            &format!("amortized SVGD: 1000 samples (seed {plotted})"),
            &plot_points,
            &c,
            radius + 2.5,
        )?;
        if !text {
            out.notes
                .push("No usable font: samples.png has no labels.".into());
        }
        out.files.push(file.into());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_shares_count_nearest_centres() {
        let centres = vec![vec![0.0, 0.0], vec![10.0, 0.0]];
        let pts = vec![
            vec![1.0, 0.0],
            vec![9.0, 1.0],
            vec![-3.0, 2.0],
            vec![6.0, 0.0],
        ];
        assert_eq!(mode_shares(&pts, &centres), vec![0.5, 0.5]);
    }

    #[test]
    fn moments_of_a_small_set() {
        let m = moments(&[-1.0, 1.0, 3.0, 1.0]);
        assert_eq!(m.mean, 1.0);
        assert_eq!(m.var, 2.0);
        assert_eq!(m.frac_pos, 0.75);
    }
}
