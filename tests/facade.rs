//! The crates compose through the facade: an SVGD step on a target, scored with KSD.

use candle_core::{DType, Device};
use rand::SeedableRng;
use steinrl::kernels::{Imq, Rbf};
use steinrl::ops::{
    ksd, rng::randn, targets::GaussianMixture, Schedule, Score, Statistic, SvgdParams, SvgdSampler,
};

#[test]
fn svgd_lowers_ksd_through_the_facade() {
    let target = GaussianMixture::new(
        vec![0.5, 0.5],
        vec![vec![-2.0, 0.0], vec![2.0, 0.0]],
        vec![vec![1.0, 1.0], vec![1.0, 1.0]],
    )
    .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let x0 = randn(&mut rng, &[60, 2], DType::F64, &Device::Cpu).unwrap();
    let params = SvgdParams {
        step_size: Schedule::Constant(0.1),
        ..Default::default()
    };
    let mut svgd = SvgdSampler::new(params, Rbf::default()).unwrap();
    let before = ksd(
        &x0,
        &target.score(&x0).unwrap(),
        &Imq::default(),
        Statistic::V,
    )
    .unwrap();
    let x = svgd.run(x0, &target, 300, |_, _| Ok(())).unwrap();
    let after = ksd(
        &x,
        &target.score(&x).unwrap(),
        &Imq::default(),
        Statistic::V,
    )
    .unwrap();
    assert!(after < 0.5 * before, "KSD {before} -> {after}");
    let env = steinrl::envs::registry::make("CartPole-v1");
    assert!(env.is_ok());
}
