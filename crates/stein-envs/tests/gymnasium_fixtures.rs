//! Replays the Gymnasium trajectories recorded by `scripts/gen_fixtures.py`.
//!
//! Each fixture segment starts from an explicit state, applies recorded actions and
//! records Gymnasium's state, observation, reward, terminated and truncated after
//! every step (see the script for the protocol). Two replays:
//! * free running: set the start state once, then step through the whole segment;
//!   every state within 1e-5 (1e-4 for Acrobot), observations within the same,
//!   rewards within 1e-9 (the last bits of sin/cos differ between NumPy and Rust),
//!   terminated and truncated exactly;
//! * one step from Gymnasium's own previous state: the reward, terminated and
//!   truncated exactly equal, the state within 1e-12.

use serde::Deserialize;
use stein_envs::{registry, Action, Env};

#[derive(Deserialize)]
#[serde(untagged)]
enum RecordedAction {
    Discrete(usize),
    Continuous(Vec<f64>),
}

#[derive(Deserialize)]
struct Segment {
    run: usize,
    start: Vec<f64>,
    actions: Vec<RecordedAction>,
    states: Vec<Vec<f64>>,
    obs: Vec<Vec<f64>>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

#[derive(Deserialize)]
struct Fixture {
    env: String,
    max_episode_steps: usize,
    steps_per_run: usize,
    segments: Vec<Segment>,
}

fn load(name: &str) -> Fixture {
    let path = format!("{}/tests/fixtures/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn step(env: &mut dyn Env, action: &RecordedAction, buf: &mut [f32]) -> stein_envs::StepInfo {
    match action {
        RecordedAction::Discrete(a) => env.step_into(Action::Discrete(*a), buf),
        RecordedAction::Continuous(a) => {
            let a: Vec<f32> = a.iter().map(|&v| v as f32).collect();
            env.step_into(Action::Continuous(&a), buf)
        }
    }
    .unwrap()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Replays `name`'s fixture; returns the largest state deviation of the free run.
fn replay(name: &str, tol: f64) -> f64 {
    let fx = load(name);
    assert_eq!(fx.env, name);
    assert_eq!(
        registry::spec(name).unwrap().max_episode_steps,
        Some(fx.max_episode_steps)
    );
    let mut env = registry::make(name).unwrap();
    let mut obs = vec![0.0f32; env.observation_space().flat_dim()];
    let mut worst: f64 = 0.0;
    let mut steps_per_run = std::collections::BTreeMap::new();
    let (mut n_term, mut n_trunc) = (0, 0);
    for (k, seg) in fx.segments.iter().enumerate() {
        let n = seg.actions.len();
        assert!(
            n > 0
                && [seg.states.len(), seg.obs.len(), seg.rewards.len()]
                    .iter()
                    .all(|&m| m == n)
        );
        *steps_per_run.entry(seg.run).or_insert(0) += n;
        n_term += seg.terminated.iter().filter(|&&t| t).count();
        n_trunc += seg.truncated.iter().filter(|&&t| t).count();

        // Free run from the start state.
        env.reset(Some(k as u64)).unwrap();
        env.set_state(&seg.start).unwrap();
        for t in 0..n {
            let info = step(&mut *env, &seg.actions[t], &mut obs);
            let dev = max_abs_diff(&env.state(), &seg.states[t]);
            worst = worst.max(dev);
            assert!(
                dev <= tol,
                "{name} segment {k} step {t}: state {:?} vs {:?}",
                env.state(),
                seg.states[t]
            );
            let o: Vec<f64> = obs.iter().map(|&v| f64::from(v)).collect();
            assert!(
                max_abs_diff(&o, &seg.obs[t]) <= tol,
                "{name} segment {k} step {t}: obs {o:?} vs {:?}",
                seg.obs[t]
            );
            let r = seg.rewards[t];
            assert!(
                (info.reward - r).abs() <= 1e-9 * r.abs().max(1.0),
                "{name} {k}/{t}: reward {} vs {r}",
                info.reward
            );
            assert_eq!(
                info.terminated, seg.terminated[t],
                "{name} segment {k} step {t}: terminated"
            );
            assert_eq!(
                info.truncated, seg.truncated[t],
                "{name} segment {k} step {t}: truncated"
            );
        }

        // Each step from Gymnasium's own previous state.
        env.reset(Some(k as u64)).unwrap();
        for t in 0..n {
            env.set_state(if t == 0 {
                &seg.start
            } else {
                &seg.states[t - 1]
            })
            .unwrap();
            let info = step(&mut *env, &seg.actions[t], &mut obs);
            assert_eq!(
                info.reward, seg.rewards[t],
                "{name} segment {k} step {t}: reward from the recorded state"
            );
            assert_eq!(
                info.terminated, seg.terminated[t],
                "{name} segment {k} step {t}: terminated"
            );
            assert_eq!(
                info.truncated, seg.truncated[t],
                "{name} segment {k} step {t}: truncated"
            );
            let dev = max_abs_diff(&env.state(), &seg.states[t]);
            assert!(
                dev <= 1e-12,
                "{name} segment {k} step {t}: one-step state deviation {dev}"
            );
        }
    }
    // The fixture covers what it claims: >= 3 runs of the full length.
    assert!(steps_per_run.len() >= 3);
    assert!(
        steps_per_run.values().all(|&n| n == fx.steps_per_run),
        "{steps_per_run:?}"
    );
    eprintln!("{name}: {} segments, {n_term} terminations, {n_trunc} truncations, worst state deviation {worst:e}",
        fx.segments.len());
    worst
}

#[test]
fn cartpole_matches_gymnasium() {
    replay("CartPole-v1", 1e-5);
}

#[test]
fn pendulum_matches_gymnasium() {
    replay("Pendulum-v1", 1e-5);
}

#[test]
fn mountain_car_continuous_matches_gymnasium() {
    replay("MountainCarContinuous-v0", 1e-5);
}

#[test]
fn acrobot_matches_gymnasium() {
    replay("Acrobot-v1", 1e-4);
}
