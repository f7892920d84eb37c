//! `cargo run -p stein-pg --example train -- a2c CartPole-v1 0 50000`
use stein_pg::*;

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let algo = args.get(1).map(String::as_str).unwrap_or("a2c");
    let env = args.get(2).map(String::as_str).unwrap_or("CartPole-v1");
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0);
    let steps: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(50_000);
    let particles: usize = args.get(5).and_then(|s| s.parse().ok()).unwrap_or(1);
    let r = match algo {
        "a2c" => {
            let mut p = A2cParams::default();
            p.run.num_particles = particles;
            train_a2c(env, &p.check()?, seed, steps, None)?
        }
        "ppo" => train_ppo(env, &PpoParams::default().check()?, seed, steps, None)?,
        "ppo-pendulum" => train_ppo(env, &PpoParams::pendulum().check()?, seed, steps, None)?,
        "ppo-continuous" => train_ppo(env, &PpoParams::continuous().check()?, seed, steps, None)?,
        "reinforce" => {
            train_reinforce(env, &ReinforceParams::default().check()?, seed, steps, None)?
        }
        a => return Err(format!("unknown algorithm {a}").into()),
    };
    let mut next = 0;
    for e in &r.episodes {
        if e.global_step >= next {
            let k = r
                .episodes
                .iter()
                .filter(|x| x.global_step <= e.global_step)
                .count();
            let w = &r.episodes[k.saturating_sub(20)..k];
            println!(
                "step {:>7} mean20 {:.1}",
                e.global_step,
                w.iter().map(|x| x.ret).sum::<f64>() / w.len() as f64
            );
            next += steps / 10;
        }
    }
    let eval = evaluate(
        &r.agent,
        env,
        if particles > 1 { 2 } else { 10 },
        1000,
        true,
    )?;
    println!(
        "{algo} {env} seed {seed}: steps {} wall {:.1}s sps {:.0} ms/update {:.2} last10 {:.1} first150 {:?} eval {:?}",
        r.global_steps, r.wall_s, r.sps, r.ms_per_update, r.mean_last_returns(10), r.first_step_reaching(150.0, 10), eval
    );
    Ok(())
}
