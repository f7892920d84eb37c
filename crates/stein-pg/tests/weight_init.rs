//! rllab's initialisation: every weight matrix Glorot-uniform (gain 1 on the
//! hidden layers, `actor_output_gain` on the actor's output), biases 0.
use candle_core::Device;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use stein_envs::Space;
use stein_pg::*;

#[test]
fn glorot_uniform_draws_rllabs_bounds() -> Result<()> {
    let space = Space::uniform_box(1, -1.0, 1.0);
    let spec = AgentSpec {
        actor_hidden: vec![100, 50],
        critic: false,
        actor_output_gain: 0.5,
        weight_init: WeightInit::GlorotUniform,
        ..AgentSpec::default()
    };
    let agent = Agent::new(
        &spec,
        4,
        &space,
        2,
        &mut ChaCha8Rng::seed_from_u64(1),
        &Device::Cpu,
    )?;
    let flat = agent.actor.to_flat()?;
    let per_particle = flat.len() / 2;
    // (fan_in, fan_out, gain) per layer; the log-std (0) comes last.
    let layers = [(4usize, 100usize, 1.0f64), (100, 50, 1.0), (50, 1, 0.5)];
    for particle in flat.chunks(per_particle) {
        let mut at = 0;
        for &(fan_in, fan_out, gain) in &layers {
            let bound = gain * (6.0 / (fan_in + fan_out) as f64).sqrt();
            let w = &particle[at..at + fan_in * fan_out];
            let largest = w.iter().fold(0.0f64, |m, v| m.max(v.abs() as f64));
            assert!(
                largest <= bound,
                "layer {fan_in}x{fan_out}: {largest} > {bound}"
            );
            // Uniform on [-b, b]: the largest of 50+ draws is near b, and the
            // mean square is b^2 / 3.
            assert!(largest > 0.9 * bound, "layer {fan_in}x{fan_out}: {largest}");
            let mean_sq = w.iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / w.len() as f64;
            assert!(
                (mean_sq / (bound * bound / 3.0) - 1.0).abs() < 0.35,
                "{mean_sq}"
            );
            at += fan_in * fan_out;
            assert!(particle[at..at + fan_out].iter().all(|b| *b == 0.0));
            at += fan_out;
        }
        assert_eq!(&particle[at..], &[0.0]);
    }
    // The two particles are drawn apart.
    assert_ne!(flat[..per_particle], flat[per_particle..]);
    Ok(())
}
