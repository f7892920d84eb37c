//! Wrappers over the classic envs.

use std::sync::Arc;
use stein_envs::wrappers::{
    EpisodeStats, EpisodicReward, InitialStates, NormalizeObservation, RewardScale, RunningMeanStd,
    TimeLimit, UnitBoxObservation,
};
use stein_envs::{Action, CartPole, Env, EnvError, MountainCarContinuous, Pendulum, Space};

fn push(i: usize) -> Action<'static> {
    Action::Discrete(i % 2)
}

#[test]
fn time_limit_truncates_on_the_last_step() {
    let mut env = TimeLimit::new(CartPole::new(), 5).unwrap();
    env.reset(Some(1)).unwrap();
    for i in 1..=5 {
        let t = env.step(push(i)).unwrap();
        assert_eq!(t.truncated, i == 5);
        assert_eq!(env.elapsed(), i);
    }
    assert!(matches!(
        env.step(push(0)),
        Err(EnvError::NeedsReset { .. })
    ));
    env.reset(None).unwrap();
    assert_eq!(env.elapsed(), 0);
    assert!(!env.step(push(0)).unwrap().truncated);
    // Terminated on the limit's step: both flags, as Gymnasium.
    let mut env = TimeLimit::new(CartPole::new(), 1).unwrap();
    env.reset(Some(0)).unwrap();
    env.set_state(&[2.39, 1.0, 0.0, 0.0]).unwrap();
    let t = env.step(push(1)).unwrap();
    assert!(t.terminated && t.truncated);
    assert!(TimeLimit::new(CartPole::new(), 0).is_err());
}

#[test]
fn episodic_reward_pays_the_sum_at_the_end() {
    // CartPole: 0 per step, the episode length on the terminating step.
    let mut env = EpisodicReward::new(CartPole::new());
    env.reset(Some(3)).unwrap();
    let mut n = 0;
    loop {
        n += 1;
        let t = env.step(Action::Discrete(1)).unwrap();
        if t.terminated {
            assert_eq!(t.reward, n as f64);
            break;
        }
        assert_eq!(t.reward, 0.0);
    }
    // Pendulum with a time limit: the sum of the dense rewards on the truncating step.
    let mut dense = TimeLimit::new(Pendulum::new(), 50).unwrap();
    let mut sparse = EpisodicReward::new(TimeLimit::new(Pendulum::new(), 50).unwrap());
    for ep in 0..2 {
        dense.reset(Some(ep)).unwrap();
        sparse.reset(Some(ep)).unwrap();
        let mut sum = 0.0;
        for i in 0..50 {
            let a = [((i as f32) * 0.37).sin() * 2.0];
            let d = dense.step(Action::Continuous(&a)).unwrap();
            let s = sparse.step(Action::Continuous(&a)).unwrap();
            sum += d.reward;
            assert_eq!(s.obs, d.obs);
            if i < 49 {
                assert_eq!(s.reward, 0.0);
                assert!((sparse.pending() - sum).abs() < 1e-12);
            } else {
                assert!(s.truncated);
                assert_eq!(s.reward, sum);
                assert!(sum < 0.0);
            }
        }
    }
}

#[test]
fn reward_scale_multiplies() {
    let mut a = RewardScale::new(Pendulum::new(), 0.25).unwrap();
    let mut b = Pendulum::new();
    a.reset(Some(2)).unwrap();
    b.reset(Some(2)).unwrap();
    for _ in 0..10 {
        let (x, y) = (
            a.step(Action::Continuous(&[1.0])).unwrap(),
            b.step(Action::Continuous(&[1.0])).unwrap(),
        );
        assert_eq!(x.reward, 0.25 * y.reward);
        assert_eq!(x.obs, y.obs);
    }
    assert!(RewardScale::new(Pendulum::new(), f64::NAN).is_err());
    assert!(RewardScale::new(Pendulum::new(), f64::INFINITY).is_err());
}

#[test]
fn normalize_observation_tracks_running_moments() {
    let mut env = NormalizeObservation::new(Pendulum::new());
    let mut raw = Pendulum::new();
    let mut seen: Vec<Vec<f32>> = vec![raw.reset(Some(8)).unwrap()];
    env.reset(Some(8)).unwrap();
    for i in 0..300 {
        let a = [((i as f32) * 0.11).cos() * 2.0];
        seen.push(raw.step(Action::Continuous(&a)).unwrap().obs);
        let t = env.step(Action::Continuous(&a)).unwrap();
        // The returned observation is normalised with the statistics including it.
        let s = env.stats();
        let last = seen.last().unwrap();
        for (j, (&x, &o)) in last.iter().zip(&t.obs).enumerate() {
            let want = (f64::from(x) - s.mean[j]) / (s.var[j] + 1e-8).sqrt();
            assert!((f64::from(o) - want).abs() < 1e-5);
        }
    }
    // Moments of the data merged with the prior (mean 0, variance 1, count 1e-4).
    let (n, eps) = (seen.len() as f64, 1e-4);
    let s = env.stats().clone();
    assert!((s.count - (n + eps)).abs() < 1e-9);
    for j in 0..3 {
        let m_data = seen.iter().map(|o| f64::from(o[j])).sum::<f64>() / n;
        let ss = seen
            .iter()
            .map(|o| (f64::from(o[j]) - m_data).powi(2))
            .sum::<f64>();
        let mean = n * m_data / (n + eps);
        let var = (eps + ss + n * eps / (n + eps) * m_data * m_data) / (n + eps);
        assert!((s.mean[j] - mean).abs() < 1e-9, "{} vs {mean}", s.mean[j]);
        assert!(
            (s.var[j] - var).abs() < 1e-9 * var.max(1.0),
            "{} vs {var}",
            s.var[j]
        );
    }
    // Frozen statistics do not move; observe normalises without updating.
    env.freeze();
    assert!(env.is_frozen());
    for _ in 0..20 {
        env.step(Action::Continuous(&[2.0])).unwrap();
    }
    let mut o = [0.0f32; 3];
    env.observe_into(&mut o).unwrap();
    assert_eq!(env.stats(), &s);
    // Statistics can be read and set (e.g. from a checkpoint), and are validated.
    let mut other = NormalizeObservation::new(Pendulum::new());
    other.set_stats(s.clone()).unwrap();
    assert_eq!(other.stats(), &s);
    let mut bad = RunningMeanStd::new(3);
    bad.var[1] = -1.0;
    assert!(other.set_stats(bad).is_err());
    assert!(other.set_stats(RunningMeanStd::new(2)).is_err());
    assert!(other.observation_space().contains(&[1e30, -1e30, 0.0]));
}

#[test]
fn episode_stats_records_returns_and_lengths() {
    let mut env = EpisodeStats::new(TimeLimit::new(CartPole::new(), 30).unwrap())
        .with_capacity(3)
        .unwrap();
    let mut lengths = vec![];
    env.reset(Some(0)).unwrap();
    let mut len = 0;
    let mut i = 0;
    while lengths.len() < 5 {
        i += 1;
        len += 1;
        let t = env
            .step(Action::Discrete(if i % 3 == 0 { 0 } else { 1 }))
            .unwrap();
        assert_eq!(
            env.current().1,
            if t.terminated || t.truncated { 0 } else { len }
        );
        if t.terminated || t.truncated {
            lengths.push((len, t.terminated));
            let last = env.last().unwrap();
            assert_eq!(
                (last.len, last.ret, last.terminated),
                (len, len as f64, t.terminated)
            );
            len = 0;
            env.reset(None).unwrap();
        }
    }
    assert_eq!(env.total_finished(), 5);
    let kept: Vec<_> = env
        .take_finished()
        .iter()
        .map(|r| (r.len, r.terminated))
        .collect();
    assert_eq!(kept, lengths[2..]);
    assert_eq!(env.finished().len(), 0);
    assert!(EpisodeStats::new(CartPole::new()).with_capacity(0).is_err());
}

#[test]
fn wrappers_stack_and_delegate_state() {
    let mut env = EpisodeStats::new(EpisodicReward::new(NormalizeObservation::new(
        TimeLimit::new(CartPole::new(), 10).unwrap(),
    )));
    env.reset(Some(4)).unwrap();
    assert_eq!(env.name(), "CartPole-v1");
    env.set_state(&[0.0, 0.1, 0.0, -0.1]).unwrap();
    assert_eq!(env.state(), vec![0.0, 0.1, 0.0, -0.1]);
    let mut n = 0;
    loop {
        n += 1;
        if env.step(Action::Discrete(n % 2)).unwrap().truncated {
            break;
        }
    }
    assert_eq!(n, 10);
    // The episodic reward passed to the statistics: the return is the sum.
    assert_eq!(env.last().unwrap().ret, 10.0);
}

/// Every reset starts from one of the listed states (observed as that state),
/// a seeded reset always from the same one, and the episode then runs on from
/// it under the inner env's dynamics with its time limit restarted.
#[test]
fn initial_states_start_each_episode_from_a_listed_state() {
    let list: Arc<[Vec<f64>]> = vec![
        vec![0.1, 0.0, 0.02, 0.0],
        vec![-0.2, 0.5, -0.03, 0.1],
        vec![0.0, -0.4, 0.05, -0.2],
    ]
    .into();
    let mut env =
        InitialStates::new(TimeLimit::new(CartPole::new(), 3).unwrap(), list.clone(), 7).unwrap();
    let mut seen = [false; 3];
    for episode in 0..40 {
        let obs = env.reset(None).unwrap();
        let state = env.state();
        let i = list
            .iter()
            .position(|s| *s == state)
            .expect("a listed state");
        seen[i] = true;
        let expected: Vec<f32> = state.iter().map(|&v| v as f32).collect();
        assert_eq!(obs, expected, "episode {episode}");
        for step in 1..=3 {
            let t = env.step(push(step)).unwrap();
            assert_eq!(t.truncated, step == 3);
            assert_ne!(env.state(), state);
            if t.terminated {
                break;
            }
        }
    }
    assert!(
        seen.iter().all(|&s| s),
        "40 draws from 3 states reach all: {seen:?}"
    );
    let first = {
        env.reset(Some(5)).unwrap();
        env.state()
    };
    env.reset(None).unwrap();
    env.reset(Some(5)).unwrap();
    assert_eq!(env.state(), first);
}

#[test]
fn initial_states_reject_an_empty_short_or_non_finite_list() {
    let make = |states: Vec<Vec<f64>>| InitialStates::new(CartPole::new(), states.into(), 0);
    for bad in [
        vec![],
        vec![vec![0.0; 3]],
        vec![vec![0.0, f64::NAN, 0.0, 0.0]],
    ] {
        assert!(matches!(
            make(bad),
            Err(EnvError::InvalidParam { name: "states", .. })
        ));
    }
    assert!(make(vec![vec![0.0; 4]]).is_ok());
}

#[test]
fn unit_box_maps_bounded_dimensions_onto_minus_one_one() {
    // MountainCarContinuous-v0: position in [-1.2, 0.6], velocity in [-0.07, 0.07].
    let mut env = UnitBoxObservation::new(MountainCarContinuous::new()).unwrap();
    let mut raw = MountainCarContinuous::new();
    let (a, b) = (env.reset(Some(3)).unwrap(), raw.reset(Some(3)).unwrap());
    let expect = |o: &[f32]| {
        [
            2.0 * (o[0] + 1.2) / 1.8 - 1.0,
            2.0 * (o[1] + 0.07) / 0.14 - 1.0,
        ]
    };
    for _ in 0..50 {
        let e = expect(&b);
        assert!((a[0] - e[0]).abs() < 1e-5 && (a[1] - e[1]).abs() < 1e-5);
        let (t, u) = (
            env.step(Action::Continuous(&[1.0])).unwrap(),
            raw.step(Action::Continuous(&[1.0])).unwrap(),
        );
        assert_eq!(t.reward, u.reward);
        let e = expect(&u.obs);
        assert!((t.obs[0] - e[0]).abs() < 1e-5 && (t.obs[1] - e[1]).abs() < 1e-5);
        assert!(t.obs.iter().all(|v| (-1.0..=1.0).contains(v)));
    }
    assert_eq!(
        env.observation_space(),
        &Space::boxed(vec![-1.0, -1.0], vec![1.0, 1.0])
    );
    // CartPole: x and theta are bounded, the velocities are not and stay as they are.
    let mut cart = UnitBoxObservation::new(CartPole::new()).unwrap();
    cart.reset(Some(0)).unwrap();
    cart.set_state(&[1.2, 0.5, 0.1, -0.3]).unwrap();
    let mut obs = [0.0f32; 4];
    cart.observe_into(&mut obs).unwrap();
    assert!((obs[0] - 0.25).abs() < 1e-6, "{obs:?}");
    assert!((obs[1] - 0.5).abs() < 1e-6);
    assert!((obs[2] - 0.1 / (24.0f32.to_radians())).abs() < 1e-5);
    assert!((obs[3] + 0.3).abs() < 1e-6);
}
