//! Same seed, same parameters, bit for bit, whatever the thread count, where
//! training runs: a few SVPG iterations on the SVPG authors' released settings
//! (small scale) and a few soft Q-learning updates, each in child processes
//! with 1, 2 and 3 threads.
//!
//! The thread count has to be set before a process starts: rayon sizes its
//! global pool once, from `RAYON_NUM_THREADS`, and candle reads the same
//! variable at every matmul. So this test binary (no libtest harness) runs
//! itself as the child, and the parent compares the children's parameters.
//! With fewer particles than threads and more rows than one block, the fused
//! layers spread a backward over row blocks (`split_backward_count`); the test
//! checks that the 3-thread children took that path and the 1-thread ones did
//! not, so both paths are compared.

use std::path::Path;
use std::process::{Command, ExitCode};

use candle_core::Device;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use steinrl::nn::{split_backward_count, ReplaySample};
use steinrl::pg::{ReinforceParams, WeightInit};
use steinrl::sql::{Sql, SqlParams};
use steinrl::svpg::{Svpg, SvpgParams};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

const CHILD: &str = "STEINRL_THREAD_COUNTS_CHILD";
const OUT: &str = "STEINRL_THREAD_COUNTS_OUT";

/// Three SVPG iterations of the released settings (no critic, standardised
/// returns, Glorot initialisation at output gain 1, whole paths) with 2
/// particles x 4 copies x 200 steps: 800 rows per particle. The actor's
/// parameters `[2, P]`.
fn svpg() -> Res<Vec<f32>> {
    let mut params = SvpgParams {
        num_particles: 2,
        num_envs: 2,
        num_steps: 200,
        ..SvpgParams::code()
    };
    params.policy_adam.lr = 5e-3;
    params.agent.weight_init = WeightInit::GlorotUniform;
    params.agent.actor_output_gain = 1.0;
    let params = params.with_whole_paths().check()?;
    let reinforce = ReinforceParams {
        baseline: false,
        ..ReinforceParams::default()
    }
    .check()?;
    let mut run = Svpg::new("RllabCartpoleSwingupBox2d-v0", &params, reinforce, 5)?;
    run.run(3, None)?;
    Ok(run.agent().actor.to_flat()?)
}

/// Three soft Q-learning updates (the authors' code's settings, batch 128 x 16
/// value particles: 2048 rows in one network) on random transitions of a 4-D
/// state and 2-D action. The critic's and the sampler's parameters.
fn sql() -> Res<Vec<f32>> {
    let params = SqlParams::code().check()?;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (obs_dim, act_dim, b) = (4, 2, 128);
    let mut sql = Sql::new(obs_dim, act_dim, &params, &mut rng, &Device::Cpu)?;
    for _ in 0..3 {
        let mut draw =
            |len: usize| -> Vec<f32> { (0..len).map(|_| rng.random_range(-1.0f32..1.0)).collect() };
        let batch = ReplaySample {
            obs: draw(b * obs_dim),
            actions: draw(b * act_dim),
            rewards: draw(b),
            next_obs: draw(b * obs_dim),
            terminated: vec![0.0; b],
        };
        sql.update(&batch, &mut rng)?;
    }
    let mut flat = sql.critic().network().to_flat()?;
    flat.extend(sql.sampler().network().to_flat()?);
    Ok(flat)
}

/// The child: runs `workload`, writes its parameters' bits to `out`, and
/// prints how many backwards took the split path.
fn child(workload: &str, out: &Path) -> Res<()> {
    let flat = match workload {
        "svpg" => svpg()?,
        "sql" => sql()?,
        other => return Err(format!("unknown workload {other}").into()),
    };
    let bytes: Vec<u8> = flat
        .iter()
        .flat_map(|v| v.to_bits().to_le_bytes())
        .collect();
    std::fs::write(out, bytes)?;
    println!("split_backward_count {}", split_backward_count());
    Ok(())
}

/// Runs `workload` in a child process with `threads` threads; returns its
/// parameters' bytes and its split-backward count.
fn run_child(workload: &str, threads: usize, dir: &Path) -> Res<(Vec<u8>, u64)> {
    let out = dir.join(format!("{workload}-{threads}.bin"));
    let o = Command::new(std::env::current_exe()?)
        .env(CHILD, workload)
        .env(OUT, &out)
        .env("RAYON_NUM_THREADS", threads.to_string())
        .output()?;
    let stdout = String::from_utf8_lossy(&o.stdout);
    if !o.status.success() {
        return Err(format!(
            "{workload} on {threads} threads failed: {}\n{stdout}{}",
            o.status,
            String::from_utf8_lossy(&o.stderr)
        )
        .into());
    }
    let count = stdout
        .lines()
        .find_map(|l| l.strip_prefix("split_backward_count "))
        .ok_or("the child printed no split_backward_count")?
        .trim()
        .parse()?;
    Ok((std::fs::read(&out)?, count))
}

fn parent() -> Res<()> {
    let dir = std::env::temp_dir().join(format!("steinrl-thread-counts-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    for workload in ["svpg", "sql"] {
        let runs = [1, 2, 3]
            .iter()
            .map(|&t| run_child(workload, t, &dir))
            .collect::<Res<Vec<_>>>()?;
        let (one, split_one) = &runs[0];
        if one.is_empty() {
            return Err(format!("{workload}: no parameters").into());
        }
        for (threads, (bytes, _)) in [2, 3].iter().zip(&runs[1..]) {
            if bytes != one {
                return Err(format!(
                    "{workload}: the parameters on {threads} threads differ from those on 1"
                )
                .into());
            }
        }
        let split_three = runs[2].1;
        if *split_one != 0 || split_three == 0 {
            return Err(format!(
                "{workload}: split backwards on 1 thread {split_one}, on 3 threads {split_three}: \
                 the test must compare the per-particle path with the split one"
            )
            .into());
        }
        println!(
            "thread_counts {workload}: {} parameter bytes identical on 1, 2 and 3 threads \
             ({split_three} split backwards on 3)",
            one.len()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

fn main() -> ExitCode {
    let result = match (std::env::var(CHILD), std::env::var_os(OUT)) {
        (Ok(workload), Some(out)) => child(&workload, Path::new(&out)),
        _ => parent(),
    };
    match result {
        Ok(()) => {
            if std::env::var_os(CHILD).is_none() {
                println!("test result: ok. 1 passed; 0 failed");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("thread_counts: {e}");
            ExitCode::FAILURE
        }
    }
}
