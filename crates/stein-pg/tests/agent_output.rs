//! The actor's output activation: a `Tanh` Gaussian mean is the identity
//! actor's mean squashed into `[-1, 1]`, and log-probabilities are those of a
//! Gaussian around the squashed mean.
use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use stein_envs::Space;
use stein_nn::Activation;
use stein_pg::*;

type R = std::result::Result<(), Box<dyn std::error::Error>>;

#[test]
fn tanh_output_squashes_the_gaussian_mean() -> R {
    let dev = Device::Cpu;
    let space = Space::uniform_box(2, -1.0, 1.0);
    // A large output gain, so the identity actor's means leave [-1, 1].
    let spec = AgentSpec {
        actor_hidden: vec![8],
        critic: false,
        actor_output_gain: 5.0,
        log_std_init: -0.5,
        ..AgentSpec::default()
    };
    let tanh_spec = AgentSpec {
        actor_output_activation: Activation::Tanh,
        ..spec.clone()
    };
    // The same seed draws the same weights for both.
    let plain = Agent::new(&spec, 2, &space, 2, &mut ChaCha8Rng::seed_from_u64(4), &dev)?;
    let squashed = Agent::new(
        &tanh_spec,
        2,
        &space,
        2,
        &mut ChaCha8Rng::seed_from_u64(4),
        &dev,
    )?;
    let obs: Vec<f32> = vec![9.0, -3.0, 0.5, 0.2, -7.0, 4.0, 1.0, -1.0];
    let x = Tensor::from_slice(&obs, (2, 2, 2), &dev)?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (mu, _) = plain.act(&x, &mut rng, true)?;
    let (mu_t, lp_t) = squashed.act(&x, &mut rng, true)?;
    assert!(mu.iter().any(|m| m.abs() > 1.0), "identity means {mu:?}");
    for (a, b) in mu.iter().zip(&mu_t) {
        assert!((a.tanh() - b).abs() < 1e-5, "tanh({a}) != {b}");
        assert!(b.abs() <= 1.0);
    }
    // At its mean, a diagonal Gaussian's log-density is -sum(log_std) - d/2 ln(2 pi).
    let want = -(2.0 * -0.5) - std::f64::consts::TAU.ln();
    for lp in lp_t {
        assert!((lp as f64 - want).abs() < 1e-4, "{lp} vs {want}");
    }
    Ok(())
}
