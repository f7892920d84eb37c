//! Same seed, same returns, whatever the thread count (candle's matmul threads
//! via RAYON_NUM_THREADS, and a VecEnv rayon pool). Alone in its test binary,
//! since it sets the environment variable.
use std::sync::Arc;

use stein_envs::VecEnv;
use stein_pg::{train_on, A2cParams, PpoParams};

fn run(threads: usize, ppo: bool) -> Result<(Vec<f64>, Vec<f32>), Box<dyn std::error::Error>> {
    std::env::set_var("RAYON_NUM_THREADS", threads.to_string());
    let pool = Arc::new(rayon_pool(threads)?);
    let (report, _) = if ppo {
        let mut p = PpoParams::default();
        p.run.num_steps = 32;
        let p = p.check()?;
        let venv = VecEnv::make("CartPole-v1", 4)?
            .with_pool(pool)
            .with_min_chunk(1);
        (
            train_on(venv, "CartPole-v1", &p, &p.get().run, 11, 2_000, None)?,
            (),
        )
    } else {
        let p = A2cParams::default().check()?;
        let venv = VecEnv::make("CartPole-v1", 8)?
            .with_pool(pool)
            .with_min_chunk(1);
        (
            train_on(venv, "CartPole-v1", &p, &p.get().run, 11, 4_000, None)?,
            (),
        )
    };
    let rets = report.episodes.iter().map(|e| e.ret).collect();
    Ok((rets, report.agent.actor.to_flat()?))
}

fn rayon_pool(threads: usize) -> Result<rayon::ThreadPool, rayon::ThreadPoolBuildError> {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build()
}

#[test]
fn same_seed_same_returns_whatever_the_thread_count() -> Result<(), Box<dyn std::error::Error>> {
    for ppo in [false, true] {
        let (r1, p1) = run(1, ppo)?;
        let (r2, p2) = run(2, ppo)?;
        let (r3, p3) = run(1, ppo)?;
        assert!(!r1.is_empty());
        assert_eq!(r1, r2, "returns differ between 1 and 2 threads (ppo {ppo})");
        assert_eq!(r1, r3);
        assert_eq!(
            p1, p2,
            "parameters differ between 1 and 2 threads (ppo {ppo})"
        );
        assert_eq!(p1, p3);
    }
    Ok(())
}
