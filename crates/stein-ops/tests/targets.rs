//! Autodiff scores of every target against their closed forms (or finite
//! differences for the BNN), and KSD with its bootstrap test.

use candle_core::{DType, Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use stein_kernels::{Imq, Rbf};
use stein_ops::rng::{normal, randn};
use stein_ops::targets::*;
use stein_ops::*;

fn flat(t: &Tensor) -> Vec<f64> {
    t.to_dtype(DType::F64)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f64>()
        .unwrap()
}

fn assert_close(a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= tol * (1.0 + y.abs()), "{x} vs {y}");
    }
}

#[test]
fn gaussian_and_mixture_scores_match_closed_forms() {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let dev = Device::Cpu;
    let g = Gaussian::new(
        vec![1.0, -1.0, 0.5],
        vec![
            vec![2.0, 0.3, 0.1],
            vec![0.3, 1.0, -0.2],
            vec![0.1, -0.2, 0.5],
        ],
    )
    .unwrap();
    let x = randn(&mut rng, &[8, 3], DType::F64, &dev).unwrap();
    assert_close(
        &flat(&g.score(&x).unwrap()),
        &flat(&g.analytic_score(&x).unwrap()),
        1e-10,
    );
    // log density against the textbook formula at one point
    let lp = flat(
        &g.log_prob(&Tensor::new(&[[1.0f64, -1.0, 0.5]], &dev).unwrap())
            .unwrap(),
    )[0];
    let det = 2.0 * (1.0 * 0.5 - 0.04) - 0.3 * (0.3 * 0.5 + 0.02) + 0.1 * (-0.06 - 0.1);
    let want = -0.5 * (3.0 * (2.0 * std::f64::consts::PI).ln() + f64::ln(det));
    assert!((lp - want).abs() < 1e-10, "{lp} vs {want}");

    let m1 = GaussianMixture::svgd_paper_1d();
    let x = normal(&mut rng, &[20, 1], 0.0, 4.0, DType::F64, &dev).unwrap();
    assert_close(
        &flat(&m1.score(&x).unwrap()),
        &flat(&m1.analytic_score(&x).unwrap()),
        1e-9,
    );
    let m2 = GaussianMixture::new(
        vec![1.0, 2.0, 1.0],
        vec![vec![0.0, 3.0], vec![-3.0, 0.0], vec![2.0, -2.0]],
        vec![vec![1.0, 0.5], vec![0.7, 0.7], vec![1.5, 1.0]],
    )
    .unwrap();
    let x = normal(&mut rng, &[20, 2], 0.0, 3.0, DType::F64, &dev).unwrap();
    assert_close(
        &flat(&m2.score(&x).unwrap()),
        &flat(&m2.analytic_score(&x).unwrap()),
        1e-9,
    );
    // f32 points work too
    let x32 = x.to_dtype(DType::F32).unwrap();
    assert_close(
        &flat(&m2.score(&x32).unwrap()),
        &flat(&m2.analytic_score(&x).unwrap()),
        1e-4,
    );
    assert!(Gaussian::new(vec![0.0], vec![vec![-1.0]]).is_err());
    assert!(GaussianMixture::one_d(vec![1.0], vec![0.0], vec![0.0]).is_err());
}

#[test]
fn logistic_regression_score_matches_closed_form() {
    let ds = Dataset::wine_quality_binary();
    let st = Standardizer::fit(&ds);
    let data = st.apply(&ds, false).with_intercept();
    let model = BayesLogReg::new(data).unwrap();
    let batch = model.batch(&[0, 5, 17, 99, 1500]).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let theta = normal(&mut rng, &[6, 13], 0.0, 0.5, DType::F64, &Device::Cpu).unwrap();
    assert_close(
        &flat(&batch.score(&theta).unwrap()),
        &flat(&batch.analytic_score(&theta).unwrap()),
        1e-9,
    );
    assert!(model.batch(&[100_000]).is_err());
    let wrong = Tensor::zeros((2, 5), DType::F64, &Device::Cpu).unwrap();
    assert!(matches!(batch.score(&wrong), Err(OpsError::Shape { .. })));
}

#[test]
fn bnn_autodiff_score_matches_finite_differences() {
    let ds = Dataset::wine_quality();
    let st = Standardizer::fit(&ds);
    let model = Bnn::new(st.apply(&ds, true), 5).unwrap();
    let batch = model.batch(&[1, 2, 3, 40, 500, 900]).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let theta = model.init_particles(3, &mut rng).unwrap();
    let g = flat(&batch.score(&theta).unwrap());
    let p = batch.dim();
    let th = theta.to_vec2::<f64>().unwrap();
    let eps = 1e-6;
    for (i, row) in th.iter().enumerate() {
        for k in (0..p).step_by(7).chain([p - 2, p - 1]) {
            let eval = |delta: f64| {
                let mut r = row.clone();
                r[k] += delta;
                let t = Tensor::from_vec(r, (1, p), &Device::Cpu).unwrap();
                flat(&batch.log_prob(&t).unwrap())[0]
            };
            let fd = (eval(eps) - eval(-eps)) / (2.0 * eps);
            let got = g[i * p + k];
            assert!(
                (got - fd).abs() <= 1e-5 * (1.0 + fd.abs()),
                "particle {i} coord {k}: {got} vs {fd}"
            );
        }
    }
}

#[test]
fn ksd_is_small_for_exact_samples_and_the_test_rejects_a_shift() {
    let g = Gaussian::new(vec![0.0, 0.0], vec![vec![1.0, 0.5], vec![0.5, 1.0]]).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let dev = Device::Cpu;
    let exact = g.sample(&mut rng, 500, DType::F64, &dev).unwrap();
    let shifted = (exact.clone() + 0.5).unwrap();
    let k = Imq::default();
    let s_exact = g.score(&exact).unwrap();
    let s_shift = g.score(&shifted).unwrap();
    let u_exact = ksd(&exact, &s_exact, &k, Statistic::U).unwrap();
    let u_shift = ksd(&shifted, &s_shift, &k, Statistic::U).unwrap();
    let v_exact = ksd(&exact, &s_exact, &k, Statistic::V).unwrap();
    assert!(u_exact.abs() < 0.01, "{u_exact}");
    assert!(
        u_shift > 10.0 * u_exact.abs().max(1e-3),
        "{u_shift} vs {u_exact}"
    );
    assert!(v_exact >= u_exact);
    let t_shift = ksd_test(&shifted, &s_shift, &k, 500, &mut rng).unwrap();
    assert!(t_shift.p_value < 0.05, "p = {}", t_shift.p_value);
    let t_exact = ksd_test(&exact, &s_exact, &Rbf::default(), 500, &mut rng).unwrap();
    assert!(t_exact.p_value > 0.05, "p = {}", t_exact.p_value);
}
