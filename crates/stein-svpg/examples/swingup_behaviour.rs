//! What a trained swing-up policy does: trains A2C agents (Independent by
//! default, or SVPG or Joint) at the paper's per-agent scale (10,000 samples per iteration, the paper's 100-50-25
//! tanh Gaussian policy, GAE lambda 1, gamma 0.99), then runs each agent's
//! deterministic policy from four fixed resets and prints, per episode, the
//! return, how many steps the pole spent upright (`cos th > 0.95`), the total
//! angle the pole swept (in turns, either direction) and the final angular
//! velocity. A policy that balances spends most of its 500 steps upright and
//! sweeps about half a turn (the swing-up); one that spins the pole sweeps
//! several.
//!
//! docs/stein-svpg.md uses it to explain where the paper profile's swing-up
//! returns stall.
//!
//! Run: `cargo run --release -p stein-svpg --example swingup_behaviour -- \
//!   [iterations 1000] [agents 2] [adam step 1e-3] [seed 100] [initial log-std 0] \
//!   [method independent|svpg|joint] [objective return|per-sample] [actor output gain 0.01] \
//!   [initial states CSV, none, or box2d] [estimator a2c|reinforce|reinforce-returns] \
//!   [weight init orthogonal|glorot] [episodes per agent per iteration 20] \
//!   [sampling fresh|complete|whole]`
//!
//! With a CSV of initial states (one `x,xd,th,thd` per line), every training
//! and test episode starts from a state drawn from it (stein-envs'
//! `InitialStates`); `crates/stein-envs/scripts/rllab_cartpole_box2d.py --table`
//! writes the states rllab's Box2D cart-pole is in after its first step.
//! `box2d` there instead trains and tests on `RllabCartpoleSwingupBox2d-v0`,
//! the cart-pole stepped by Box2D's own solver with rllab's reset.
//!
//! `per-sample` is `SvpgParams::code()`: the scale of `grad J` in the SVPG
//! authors' released code (the mean over samples, not the trajectory return),
//! with their bandwidth scale 0.5; see `Objective` and docs/stein-svpg.md.
//!
//! The estimator is A2C by default; `reinforce` is stein-pg's REINFORCE with
//! its critic baseline, `reinforce-returns` the SVPG authors' released
//! REINFORCE: no critic, the advantages are the discounted returns
//! standardised over the batch. `glorot` draws every weight matrix as rllab's
//! MLP does (`WeightInit::GlorotUniform`; pass output gain 1 for rllab's).
//! `complete` is `Sampling::CompletePaths`: only each env copy's first
//! episode enters the estimate, whole, as rllab's batch sampler collects paths;
//! `whole` is `Sampling::WholePaths`, which also fills the batch to its size
//! with more whole paths (from twice the copies), as rllab's sampler does.

use candle_core::{Device, Tensor};
use rand::SeedableRng;
use std::sync::Arc;
use stein_envs::env::Action;
use stein_envs::wrappers::InitialStates;
use stein_envs::{Env, VecEnv};
use stein_kernels::Rbf;
use stein_pg::{A2cParams, PolicyGradient, ReinforceParams, WeightInit};
use stein_svpg::{KernelRepulsion, Method, Repulsion, Sampling, Svpg, SvpgParams};

const HORIZON: usize = 500;

fn arg<T: std::str::FromStr>(args: &[String], i: usize, default: T) -> Result<T, String> {
    match args.get(i) {
        None => Ok(default),
        Some(s) => s
            .parse()
            .map_err(|_| format!("argument {i} ({s:?}) does not parse")),
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let iterations: usize = arg(&args, 1, 1000)?;
    let agents: usize = arg(&args, 2, 2)?;
    let lr: f64 = arg(&args, 3, 1e-3)?;
    let seed: u64 = arg(&args, 4, 100)?;
    let log_std_init: f64 = arg(&args, 5, 0.0)?;
    let method = match args.get(6).map(String::as_str) {
        None | Some("independent") => Method::Independent,
        Some("svpg") => Method::Svpg,
        Some("joint") => Method::Joint,
        Some(other) => {
            return Err(format!("argument 6 ({other:?}): independent, svpg or joint").into())
        }
    };
    let base = match args.get(7).map(String::as_str) {
        None | Some("return") => SvpgParams::default(),
        Some("per-sample") => SvpgParams::code(),
        Some(other) => return Err(format!("argument 7 ({other:?}): return or per-sample").into()),
    };

    let actor_output_gain: f64 = arg(&args, 8, 0.01)?;
    // `box2d` steps rllab's world with Box2D's solver (stein-envs'
    // `CartpoleDynamics::Box2d`) instead of the reduced model.
    let env_id = match args.get(9).map(String::as_str) {
        Some("box2d") => "RllabCartpoleSwingupBox2d-v0",
        _ => "RllabCartpoleSwingup-v0",
    };
    let initial_states: Option<Arc<[Vec<f64>]>> = match args.get(9).map(String::as_str) {
        None | Some("none") | Some("box2d") => None,
        Some(path) => Some(read_states(path)?.into()),
    };
    // An env copy, starting from the listed states where there are some.
    let make_env = |k: u64| -> Result<Box<dyn Env>, Box<dyn std::error::Error>> {
        let env = stein_envs::registry::make(env_id)?;
        Ok(match &initial_states {
            Some(states) => Box::new(InitialStates::new(env, states.clone(), seed ^ (k << 32))?),
            None => env,
        })
    };

    let mut params = SvpgParams {
        method,
        num_particles: agents,
        ..base
    };
    params.policy_adam.lr = lr;
    params.agent.log_std_init = log_std_init;
    params.agent.actor_output_gain = actor_output_gain;
    params.agent.weight_init = match args.get(11).map(String::as_str) {
        None | Some("orthogonal") => WeightInit::Orthogonal,
        Some("glorot") => WeightInit::GlorotUniform,
        Some(other) => return Err(format!("argument 11 ({other:?}): orthogonal or glorot").into()),
    };
    params.num_envs = arg(&args, 12, params.num_envs)?;
    match args.get(13).map(String::as_str) {
        None | Some("fresh") => params.sampling = Sampling::FreshEpisodes,
        Some("complete") => params.sampling = Sampling::CompletePaths,
        // rllab's sampler: whole paths until the episodes' samples are
        // drawn, from twice as many copies.
        Some("whole") => params = params.with_whole_paths(),
        Some(other) => {
            return Err(format!("argument 13 ({other:?}): fresh, complete or whole").into())
        }
    }
    let a2c = A2cParams {
        gamma: 0.99,
        gae_lambda: 1.0,
        normalize_advantage: true,
        ..A2cParams::default()
    };
    let params = params.check()?;
    let copies = params.agents() * params.envs_per_agent();
    let venv = VecEnv::new(
        (0..copies as u64)
            .map(&make_env)
            .collect::<Result<_, _>>()?,
    )?;
    let repulsion = KernelRepulsion::new(Rbf::new(params.get().bandwidth)?);
    match args.get(10).map(String::as_str) {
        None | Some("a2c") => {
            let run = Svpg::on_vec_env(venv, &params, a2c.check()?, repulsion, seed)?;
            train_and_test(run, iterations, method, agents, seed, &make_env)
        }
        Some(name @ ("reinforce" | "reinforce-returns")) => {
            let reinforce = ReinforceParams {
                baseline: name == "reinforce",
                ..ReinforceParams::default()
            };
            let run = Svpg::on_vec_env(venv, &params, reinforce.check()?, repulsion, seed)?;
            train_and_test(run, iterations, method, agents, seed, &make_env)
        }
        Some(other) => {
            Err(format!("argument 10 ({other:?}): a2c, reinforce or reinforce-returns").into())
        }
    }
}

/// Trains for `iterations`, then runs each policy's deterministic actions
/// from four fixed resets and prints what the pole did.
fn train_and_test<E: PolicyGradient, K: Repulsion>(
    mut run: Svpg<E, K>,
    iterations: usize,
    method: Method,
    agents: usize,
    seed: u64,
    make_env: &dyn Fn(u64) -> Result<Box<dyn Env>, Box<dyn std::error::Error>>,
) -> Result<(), Box<dyn std::error::Error>> {
    // Training episodes that left the track, and the samples drawn after a
    // copy's first episode ended that way: the restarted episodes that the
    // iteration's end cuts, where rllab's whole-path sampler would have run
    // them to their end.
    let (mut episodes, mut terminated, mut restarted_samples) = (0usize, 0usize, 0usize);
    let samples_per_iteration = run.params().agents() * run.params().envs_per_agent() * HORIZON;
    // The highest best-agent training return so far and its iteration (the
    // authors' curves are read at their maximum).
    let mut peak = (f64::NEG_INFINITY, 0usize);
    // Each agent's highest mean training return, and on how many iterations
    // it was above 300 (balancing for most of the episode).
    let mut agent_peak = vec![f64::NEG_INFINITY; run.params().agents()];
    let mut agent_above_300 = vec![0usize; run.params().agents()];
    for i in 1..=iterations {
        let s = run.step()?;
        if s.best_return > peak.0 {
            peak = (s.best_return, i);
        }
        for (k, &r) in s.returns.iter().enumerate() {
            agent_peak[k] = agent_peak[k].max(r);
            agent_above_300[k] += usize::from(r > 300.0);
        }
        let mut first_ended = std::collections::HashSet::new();
        for e in run.last_episodes() {
            episodes += 1;
            terminated += usize::from(e.terminated);
            if first_ended.insert(e.copy) && e.terminated {
                restarted_samples += HORIZON - e.len;
            }
        }
        if i % 100 == 0 || i == iterations {
            let log_std: Vec<f32> = run.agent().actor.extra()?.flatten_all()?.to_vec1()?;
            let iters = if i % 100 == 0 { 100 } else { i % 100 };
            println!(
                "iteration {i}: best training return {:.1}, mean {:.1}, highest so far {:.1} (iteration {}), \
                 log-std per agent {log_std:.2?}; last {iters} iterations: {terminated} of {episodes} \
                 training episodes left the track, {:.2}% of samples after a copy's first episode did",
                s.best_return,
                s.mean_return,
                peak.0,
                peak.1,
                100.0 * restarted_samples as f64 / (iters * samples_per_iteration) as f64
            );
            (episodes, terminated, restarted_samples) = (0, 0, 0);
        }
    }

    println!(
        "each agent's highest mean training return: {agent_peak:.1?}; iterations above 300: {agent_above_300:?}"
    );
    let agent = run.agent();
    // Joint trains one policy on every agent's samples.
    let policies = if method == Method::Joint { 1 } else { agents };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for episode in 0..4u64 {
        let mut envs = (0..policies)
            .map(|k| make_env(1_000 + k as u64))
            .collect::<Result<Vec<_>, _>>()?;
        let mut obs = vec![[0f32; 4]; policies];
        for (env, o) in envs.iter_mut().zip(obs.iter_mut()) {
            env.reset_into(Some(1_000 + episode), o)?;
        }
        // The pole's angle from the observation `[x, xd, th, thd]` (the
        // Box2D env's `state()` is its whole world).
        let mut angle: Vec<f64> = obs.iter().map(|o| f64::from(o[2])).collect();
        let (mut ret, mut upright) = (vec![0.0; policies], vec![0usize; policies]);
        // Total angle the pole swept, in either direction.
        let mut swept = vec![0.0; policies];
        let (mut done, mut left_track) = (vec![false; policies], vec![false; policies]);
        for _ in 0..HORIZON {
            let flat: Vec<f32> = obs.iter().flatten().copied().collect();
            let batch = Tensor::from_vec(flat, (policies, 1, 4), &Device::Cpu)?;
            let (actions, _) = agent.act(&batch, &mut rng, true)?;
            for k in 0..policies {
                if done[k] {
                    continue;
                }
                let info =
                    envs[k].step_into(Action::Continuous(&actions[k..k + 1]), &mut obs[k])?;
                ret[k] += info.reward;
                let th = f64::from(obs[k][2]);
                upright[k] += usize::from(th.cos() > 0.95);
                swept[k] += (th - angle[k]).abs();
                angle[k] = th;
                done[k] = info.done();
                left_track[k] = info.terminated;
            }
        }
        for k in 0..policies {
            println!(
                "reset {episode}, agent {k}: return {:.1}, upright {} of {HORIZON} steps, swept {:.1} turns, \
                 final angular velocity {:.1} rad/s{}",
                ret[k],
                upright[k],
                swept[k] / std::f64::consts::TAU,
                obs[k][3],
                if left_track[k] { ", left the track" } else { "" }
            );
        }
    }
    Ok(())
}

/// The rows of a CSV of `x,xd,th,thd` states.
fn read_states(path: &str) -> Result<Vec<Vec<f64>>, Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, line)| {
            line.split(',')
                .map(|v| v.trim().parse::<f64>())
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| format!("{path} line {}: {e}", i + 1).into())
        })
        .collect()
}
