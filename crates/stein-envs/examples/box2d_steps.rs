//! Steps `RllabCartpoleSwingupBox2d-v0` with pseudo-random forces, resetting
//! at each episode's end, and prints the sum of the cart positions seen (so
//! that two builds can be checked for the same trajectory). For instruction
//! counts of the Box2D step:
//! `valgrind --tool=callgrind target/release/examples/box2d_steps [steps 20000]`.

use stein_envs::{Action, Env};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let steps: usize = match std::env::args().nth(1) {
        Some(s) => s
            .parse()
            .map_err(|_| format!("steps {s:?} is not a count"))?,
        None => 20_000,
    };
    let mut env = stein_envs::registry::make("RllabCartpoleSwingupBox2d-v0")?;
    let mut obs = env.reset(Some(1))?;
    // A linear congruential generator: the same forces in every build.
    let mut state: u64 = 12345;
    let mut sum = 0.0f64;
    for _ in 0..steps {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let force = [((state >> 33) as f32 / (1u64 << 31) as f32) * 2.0 - 1.0];
        let info = env.step_into(Action::Continuous(&force), &mut obs)?;
        sum += obs[0] as f64;
        if info.terminated || info.truncated {
            env.reset(None)?;
        }
    }
    println!("{sum}");
    Ok(())
}
