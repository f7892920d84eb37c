//! Bayesian models with SVGD (Liu & Wang 2016, arXiv 1608.04471, section 5):
//! logistic regression and a Bayesian neural network, both on the red
//! wine-quality data (the paper's logistic regression runs on Covertype, which
//! cannot be downloaded here; the wine data ships in the linfa-datasets crate).

use super::svgd::authors_svgd;
use crate::targets::{bnn_evaluate, BayesLogReg, Bnn, Dataset, Standardizer};
use crate::{Ascent, Optimizer, Score};
use candle_core::{DType, Device, Tensor};
use rand::seq::index::sample;
use rand::Rng;
use rand_distr::{Distribution, Gamma, StandardNormal};
use stein_sweep::RunCtx;
use stein_sweep::{Experiment, Metric, Outcome, Table};
use stein_sweep::{Result, SweepError};

/// The experiments of this family.
pub fn experiments() -> Vec<Experiment> {
    vec![
        Experiment {
            name: "svgd-bayeslr",
            description: "Bayesian logistic regression (Gershman et al. prior) by SVGD, 100 particles, minibatch 100, on red wine (quality >= 6), 80/20 splits",
            paper: "Liu & Wang 2016, Fig. 3 (Covertype, accuracy about 0.75): SVGD's posterior predictive is at least as accurate as a point estimate",
            run: bayeslr,
        },
        Experiment {
            name: "svgd-bnn",
            description: "Bayesian neural network (PBP setup, 50 ReLU units) by SVGD, 20 particles, on red wine quality, random 90/10 splits",
            paper: "Liu & Wang 2016, Table 2, wine: SVGD RMSE 0.609 +- 0.010, test LL -0.925 +- 0.014",
            run: bnn,
        },
    ]
}

/// `batch` row indices drawn without replacement.
fn minibatch(rng: &mut impl Rng, n: usize, batch: usize) -> Vec<usize> {
    sample(rng, n, batch.min(n)).into_vec()
}

// ---------------------------------------------------------------------------
// svgd-bayeslr

fn bayeslr(ctx: &RunCtx) -> Result<Outcome> {
    let (particles, batch, step) = (100usize, 100usize, 0.05);
    let iterations = ctx.profile.pick(3000usize, 6000);
    ctx.progress
        .set_length((ctx.seeds.len() * 2 * iterations) as u64);
    let data = Dataset::wine_quality_binary();
    let mut table = Table::new(&["seed", "test_accuracy", "map_accuracy"]);
    let config = serde_json::json!({
        "data": "red wine quality, binary", "particles": particles, "minibatch": batch,
        "step": step, "iterations": iterations,
    });
    let per_seed = ctx.over_seeds(&config, |_seed, rng| {
        let (train, test) = data.split(0.2, rng)?;
        let st = Standardizer::fit(&train);
        let (train, test) = (
            st.apply(&train, false).with_intercept(),
            st.apply(&test, false).with_intercept(),
        );
        let d = train.d;
        let model = BayesLogReg::new(train.clone())?;

        // SVGD from the authors' initialisation: alpha ~ Gamma(1, scale 0.01),
        // w ~ N(0, 1/alpha), theta = [w, log alpha].
        let prior =
            Gamma::new(1.0, 0.01).map_err(|e| SweepError::Library(format!("rand_distr: {e}")))?;
        let mut init = Vec::with_capacity(particles * (d + 1));
        for _ in 0..particles {
            let alpha = Distribution::<f64>::sample(&prior, rng).max(1e-12);
            for _ in 0..d {
                let z: f64 = StandardNormal.sample(rng);
                init.push(z / alpha.sqrt());
            }
            init.push(alpha.ln());
        }
        let mut theta = Tensor::from_vec(init, (particles, d + 1), &Device::Cpu)?;
        let mut svgd = authors_svgd(step)?;
        for _ in 0..iterations {
            let idx = minibatch(rng, train.n, batch);
            theta = svgd.step(&theta, &model.batch(&idx)?)?.0;
            ctx.progress.inc(1);
        }
        let acc = BayesLogReg::accuracy(&theta, &test)?;

        // MAP of the same posterior: full-batch gradient ascent on log p(theta | D),
        // same optimizer and step, from w = 0, log alpha = 0.
        let full = model.full()?;
        let mut map = Tensor::zeros((1, d + 1), DType::F64, &Device::Cpu)?;
        let mut ascent = Ascent::new(Optimizer::adagrad_momentum());
        for _ in 0..iterations {
            let g = full.score(&map)?;
            map = ascent.step(&map, &g, step)?;
            ctx.progress.inc(1);
        }
        let map_acc = BayesLogReg::accuracy(&map, &test)?;
        Ok((acc, map_acc))
    })?;
    for (seed, r) in ctx.seeds.iter().zip(&per_seed) {
        table.push(vec![seed as f64, r.0, r.1]);
    }
    let accs: Vec<f64> = per_seed.iter().map(|r| r.0).collect();
    let maps: Vec<f64> = per_seed.iter().map(|r| r.1).collect();
    let map_mean = stein_sweep::mean_std(&maps).0;
    let mut out = Outcome {
        table,
        ..Default::default()
    };
    out.metrics.push(
        Metric::over_seeds(
            "test_accuracy",
            &accs,
            "test accuracy of SVGD's posterior predictive (mean over particles of sigmoid(w.x) > 0.5), mean over splits",
        )
        .at_least(
            map_mean - 0.01,
            "ours: SVGD's posterior predictive no less accurate than the MAP fit, within 0.01",
        ),
    );
    out.metrics.push(Metric::over_seeds(
        "map_accuracy",
        &maps,
        "test accuracy of the MAP estimate of the same posterior, fitted in the same run",
    ));
    out.config("particles", particles);
    out.config("minibatch", batch);
    out.config("iterations", iterations);
    out.config("step_size", step);
    out.config("optimizer", "AdaGrad with momentum (alpha 0.9)");
    out.config("data", "red wine quality, label quality >= 6, standardised features + intercept, random 80/20 splits");
    out.notes.push(
        "The paper's figure (accuracy about 0.75) is on Covertype, which cannot be downloaded here; \
         on wine the comparison that carries over is SVGD's predictive against a point estimate of the same model."
            .into(),
    );
    Ok(out)
}

// ---------------------------------------------------------------------------
// svgd-bnn

fn bnn(ctx: &RunCtx) -> Result<Outcome> {
    let (particles, hidden, batch, step) = (20usize, 50usize, 100usize, 1e-3);
    let iterations = ctx.profile.pick(2000usize, 2000);
    let splits = ctx.seeds.at_least(5);
    ctx.progress.set_length((splits.len() * iterations) as u64);
    let data = Dataset::wine_quality();
    let mut table = Table::new(&["split", "rmse", "test_ll"]);
    // Split `s` is seed `s`'s cell.
    let config = serde_json::json!({
        "data": "red wine quality", "particles": particles, "hidden": hidden,
        "minibatch": batch, "step": step, "iterations": iterations,
    });
    let results = ctx.over_seeds_in(&splits, &config, |_split, rng| {
        let (train_all, test) = data.split(0.1, rng)?;
        let st = Standardizer::fit(&train_all);
        let train_all = st.apply(&train_all, true);
        let test = st.apply(&test, true);
        // As in the authors' code: a development set of min(10%, 500) training rows
        // for re-fitting each particle's noise precision, held out from training.
        let n_dev = ((0.1 * train_all.n as f64).round() as usize).min(500);
        let idx: Vec<usize> = (0..train_all.n).collect();
        let (train, dev) = (
            train_all.select(&idx[..train_all.n - n_dev]),
            train_all.select(&idx[train_all.n - n_dev..]),
        );
        let model = Bnn::new(train.clone(), hidden)?;
        let mut theta = model.init_particles(particles, rng)?;
        let mut svgd = authors_svgd(step)?;
        for _ in 0..iterations {
            let b = minibatch(rng, train.n, batch);
            theta = svgd.step(&theta, &model.batch(&b)?)?.0;
            ctx.progress.inc(1);
        }
        Ok(bnn_evaluate(
            &model, &theta, &dev, &test, st.y_mean, st.y_std,
        )?)
    })?;
    for (split, r) in splits.iter().zip(&results) {
        table.push(vec![split as f64, r.0, r.1]);
    }
    let rmses: Vec<f64> = results.iter().map(|r| r.0).collect();
    let lls: Vec<f64> = results.iter().map(|r| r.1).collect();
    let mut out = Outcome {
        table,
        ..Default::default()
    };
    out.metrics.push(
        Metric::over_seeds(
            "rmse",
            &rmses,
            "test RMSE of the particle-averaged prediction, mean over splits",
        )
        .paper(0.609)
        .at_most(
            0.65,
            "ours: within 7% of the paper's 0.609 (Liu & Wang 2016, Table 2, red wine)",
        ),
    );
    out.metrics.push(
        Metric::over_seeds(
            "test_ll",
            &lls,
            "test log-likelihood of the particle mixture, mean over splits",
        )
        .paper(-0.925)
        .at_least(
            -1.0,
            "ours: within 0.08 of the paper's -0.925 (Liu & Wang 2016, Table 2, red wine)",
        ),
    );
    out.config("particles", particles);
    out.config("hidden", hidden);
    out.config("minibatch", batch);
    out.config("iterations", iterations);
    out.config("step_size", step);
    out.config("splits", splits.len());
    out.config(
        "priors",
        "Gamma(1, 0.1) on noise and weight precisions, sampled in log space",
    );
    out.notes.push(
        "Each particle's noise precision is re-fit on a development set (min(10%, 500) training rows, held out) \
         before testing, as in the SVGD authors' code. At least 5 splits are run whatever --seeds says."
            .into(),
    );
    Ok(out)
}
