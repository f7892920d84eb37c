//! The discriminator's reward and the JS estimate against closed forms on known
//! Gaussians; the JS kernel of a policy with itself and of disjoint policies.

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};
use stein_kernels::{kernel_floor, JsKernel};
use stein_nn::AdamParams;
use stein_sidp::{
    si_reward, DensityRatio, Discriminator, DiscriminatorParams, ExpertPairs, JsParams,
};

/// `n` draws of `N(mean, I)` in 2-D, flat.
fn gaussian(rng: &mut ChaCha8Rng, n: usize, mean: [f32; 2]) -> Vec<f32> {
    let z = Normal::new(0.0f32, 1.0).unwrap_or_else(|_| unreachable!());
    (0..n)
        .flat_map(|_| [mean[0] + z.sample(rng), mean[1] + z.sample(rng)])
        .collect()
}

/// `JS(N(0, 1), N(mu, 1))` by quadrature of `0.5 p log(2p / (p + q)) + 0.5 q
/// log(2q / (p + q))` on a fine grid.
fn gaussian_js(mu: f64) -> f64 {
    let pdf = |x: f64, m: f64| (-(x - m).powi(2) / 2.0).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let (lo, hi, h) = (-15.0, 15.0 + mu, 1e-3);
    let steps = ((hi - lo) / h) as usize;
    (0..steps)
        .map(|k| {
            let x = lo + (k as f64 + 0.5) * h;
            let (p, q) = (pdf(x, 0.0), pdf(x, mu));
            let m = 0.5 * (p + q);
            let t = |a: f64| if a > 0.0 { a * (a / m).ln() } else { 0.0 };
            0.5 * (t(p) + t(q)) * h
        })
        .sum()
}

#[test]
fn the_reward_formula() -> stein_sidp::Result<()> {
    let l = Tensor::new(&[-3.0f32, 0.0, 2.0, 30.0], &Device::Cpu)?;
    let r = si_reward(&l)?.to_vec1::<f32>()?;
    for (x, got) in [-3.0f64, 0.0, 2.0, 30.0].iter().zip(&r) {
        let d = 1.0 / (1.0 + (-x).exp());
        let want = -(1.0 - d + 1e-8).ln();
        assert!((*got as f64 - want).abs() < 1e-4, "{got} vs {want}");
    }
    Ok(())
}

#[test]
fn discriminator_reward_matches_the_optimal_discriminator() -> stein_sidp::Result<()> {
    // Buffer ~ N((1, 0), I), policy ~ N((-1, 0), I): the optimal logit is
    // log p_B - log p_pi = 2 x_0, so r_SI* = -log(1 - sigmoid(2 x_0)) = softplus(2 x_0).
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let m = 4000;
    let expert = ExpertPairs {
        x: gaussian(&mut rng, m, [1.0, 0.0]),
        w: vec![1.0; m],
    };
    let policy = Tensor::from_vec(gaussian(&mut rng, m, [-1.0, 0.0]), (1, m, 2), &Device::Cpu)?;
    let params = DiscriminatorParams {
        hidden: vec![32],
        adam: AdamParams::with_lr(1e-2),
        steps: 150,
        batch: 2000,
        ..Default::default()
    };
    let mut d = Discriminator::new(&params, 2, 1, &mut rng, &Device::Cpu)?;
    d.train(&[expert], &policy, &mut rng)?;
    let xs = [-1.0f32, -0.5, 0.0, 0.5, 1.0];
    let pts: Vec<f32> = xs.iter().flat_map(|x| [*x, 0.3]).collect();
    let r = d
        .reward(&Tensor::from_vec(pts, (1, xs.len(), 2), &Device::Cpu)?)?
        .flatten_all()?
        .to_vec1::<f32>()?;
    for (x, got) in xs.iter().zip(&r) {
        let want = (1.0 + (2.0 * *x as f64).exp()).ln();
        assert!(
            (*got as f64 - want).abs() < 0.15,
            "x0 = {x}: r_SI {got} vs closed form {want}"
        );
    }
    Ok(())
}

fn trained(data: &Tensor, seed: u64) -> stein_sidp::Result<(Vec<f64>, usize)> {
    let n = data.dims()[0];
    let params = JsParams {
        steps: 150,
        batch: 256,
        hidden: vec![32, 32],
        adam: AdamParams::with_lr(3e-3),
        ..Default::default()
    }
    .check()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut dr = DensityRatio::new(&params, data.dims()[2], n, &mut rng, &Device::Cpu)?;
    dr.train(data, &mut rng)?;
    Ok((dr.estimate(data)?.0, n))
}

#[test]
fn js_estimate_is_within_005_of_the_true_divergence() -> stein_sidp::Result<()> {
    for (seed, mu) in [(3u64, 1.0f32), (4, 2.0)] {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let m = 3000;
        let mut x = gaussian(&mut rng, m, [0.0, 0.0]);
        x.extend(gaussian(&mut rng, m, [mu, 0.0]));
        let data = Tensor::from_vec(x, (2, m, 2), &Device::Cpu)?;
        let (js, _) = trained(&data, seed)?;
        let truth = gaussian_js(mu as f64);
        assert!((js[1] - js[2]).abs() < 1e-12, "symmetric");
        assert!(
            (js[1] - truth).abs() < 0.05,
            "mu {mu}: estimate {} vs true JS {truth}",
            js[1]
        );
    }
    Ok(())
}

#[test]
fn js_kernel_of_itself_is_near_one_and_of_disjoint_policies_near_the_floor(
) -> stein_sidp::Result<()> {
    // Particles 0 and 1 visit the same distribution; particle 2 a disjoint one.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let m = 2000;
    let u = Uniform::new(0.0f32, 1.0).unwrap_or_else(|_| unreachable!());
    let mut x: Vec<f32> = (0..2 * m * 2).map(|_| u.sample(&mut rng)).collect();
    x.extend((0..m * 2).map(|_| 3.0 + u.sample(&mut rng)));
    let data = Tensor::from_vec(x, (3, m, 2), &Device::Cpu)?;
    let (js, n) = trained(&data, 5)?;
    let k = JsKernel::new(0.5)?.gram(&js, n)?;
    assert!(k[1] > 0.93, "k(self) = {}", k[1]);
    let floor = kernel_floor(0.5);
    assert!(
        (k[2] - floor).abs() < 0.02,
        "k(disjoint) = {} vs {floor}",
        k[2]
    );
    assert!(
        (k[5] - floor).abs() < 0.02,
        "k(disjoint) = {} vs {floor}",
        k[5]
    );
    Ok(())
}
