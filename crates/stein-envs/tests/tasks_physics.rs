//! Equations and behaviour tests of the rapier2d swimmer and hopper.

use stein_envs::tasks::hopper::{self, Hopper};
use stein_envs::tasks::swimmer::{self, Swimmer};
use stein_envs::{Action, Env, EnvError};

fn wave(t: usize, lag: f64) -> [f32; 2] {
    let w = 2.0 * std::f64::consts::PI / 25.0; // period 25 steps = 1 s
    let ph = w * t as f64;
    [ph.sin() as f32, (ph - lag).sin() as f32]
}

#[test]
fn swimmer_at_rest_stays_at_rest() {
    let mut env = Swimmer::dense();
    env.reset(Some(0)).unwrap();
    let mut s = env.state();
    for b in 0..3 {
        for k in 3..6 {
            s[6 * b + k] = 0.0;
        }
    }
    env.set_state(&s).unwrap();
    for _ in 0..20 {
        let t = env.step(Action::Continuous(&[0.0, 0.0])).unwrap();
        assert!(t.reward.abs() < 1e-5, "reward {}", t.reward);
    }
    let s2 = env.state();
    for (a, b) in s.iter().zip(&s2) {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
}

#[test]
fn swimmer_drag_decays_motion() {
    let mut env = Swimmer::dense();
    env.reset(Some(3)).unwrap();
    let mut s = env.state();
    // Give every link the same translational velocity (1, 0.5) and a spin.
    for b in 0..3 {
        s[6 * b + 3] = 1.0;
        s[6 * b + 4] = 0.5;
        s[6 * b + 5] = 0.0;
    }
    env.set_state(&s).unwrap();
    let e0 = env.kinetic_energy();
    let p0 = env.linear_momentum();
    let mut last = e0;
    for _ in 0..50 {
        env.step(Action::Continuous(&[0.0, 0.0])).unwrap();
        let e = env.kinetic_energy();
        assert!(
            e <= last * (1.0 + 1e-6),
            "kinetic energy rose: {last} -> {e}"
        );
        last = e;
    }
    let p = env.linear_momentum();
    assert!(last < 0.05 * e0, "drag should dissipate: {e0} -> {last}");
    // Drag opposes motion: momentum keeps its direction and shrinks.
    assert!(
        p[0] > 0.0 && p[0] < 0.3 * p0[0],
        "momentum {p:?} from {p0:?}"
    );
}

/// A travelling-wave controller: each joint tracks `0.9 sin(w t - j lag)`
/// with a PD law on the observed joint angle and velocity (period 1 s).
fn wave_controller(obs: &[f32], t: usize, lag: f64) -> [f32; 2] {
    let ph = 2.0 * std::f64::consts::PI / 25.0 * t as f64;
    let des = [0.9 * ph.sin(), 0.9 * (ph - lag).sin()];
    let pd = |j: usize| (des[j] - f64::from(obs[1 + j]) - 0.3 * f64::from(obs[6 + j])) as f32;
    [pd(0), pd(1)]
}

#[test]
fn swimmer_travelling_wave_swims_forward_and_reverse_wave_backward() {
    let run = |lag: f64| {
        let mut env = Swimmer::dense();
        let mut obs = env.reset(Some(1)).unwrap();
        let x0 = env.root_position()[0];
        let mut ret = 0.0;
        for t in 0..250 {
            let a = wave_controller(&obs, t, lag);
            let tr = env.step(Action::Continuous(&a)).unwrap();
            ret += tr.reward;
            obs = tr.obs;
        }
        (env.root_position()[0] - x0, ret)
    };
    // A wave running from head to tail (tail joint lagging) pushes the
    // swimmer towards its head (+x); the reversed wave pushes it back.
    let (fwd, ret) = run(std::f64::consts::FRAC_PI_2);
    let (back, _) = run(-std::f64::consts::FRAC_PI_2);
    assert!(fwd > 0.8, "forward wave moved {fwd}");
    assert!(back < -0.6, "backward wave moved {back}");
    // Reward is the root's x velocity minus a small control cost: it sums to
    // displacement / dt.
    assert!(
        (ret * 0.04 - fwd).abs() < 0.02 * fwd.abs(),
        "{ret} vs {fwd}"
    );
}

#[test]
fn swimmer_joint_limits_hold() {
    let mut env = Swimmer::dense();
    env.reset(Some(2)).unwrap();
    for _ in 0..100 {
        env.step(Action::Continuous(&[1.0, -1.0])).unwrap();
        let [j1, j2] = env.joint_angles();
        assert!(j1.abs() < swimmer::JOINT_RANGE + 0.05 && j2.abs() < swimmer::JOINT_RANGE + 0.05);
    }
}

#[test]
fn hopper_falls_and_terminates_with_zero_action() {
    let mut env = Hopper::dense();
    env.reset(Some(0)).unwrap();
    let mut steps = 0;
    loop {
        let x0 = env.state()[0];
        let t = env.step(Action::Continuous(&[0.0, 0.0, 0.0])).unwrap();
        let x1 = env.state()[0];
        steps += 1;
        if t.terminated {
            // No healthy bonus on the step that ends it.
            assert!(!env.healthy());
            assert!((t.reward - (x1 - x0) / 0.008).abs() < 1e-9);
            break;
        }
        assert!((t.reward - 1.0 - (x1 - x0) / 0.008).abs() < 1e-9);
        assert!(steps < 1000, "the unactuated hopper never fell");
    }
    assert!(steps > 5, "fell implausibly fast: {steps}");
    let err = env.step(Action::Continuous(&[0.0, 0.0, 0.0])).unwrap_err();
    assert!(matches!(err, EnvError::NeedsReset { .. }));
}

#[test]
fn hopper_reward_while_healthy() {
    let mut env = Hopper::dense();
    env.reset(Some(5)).unwrap();
    let a = [0.3f32, -0.2, 0.1];
    for _ in 0..5 {
        let x0 = env.state()[0];
        let t = env.step(Action::Continuous(&a)).unwrap();
        assert!(!t.terminated);
        let x1 = env.state()[0];
        let ctrl: f64 = a.iter().map(|&v| f64::from(v) * f64::from(v)).sum::<f64>() * 1e-3;
        let expect = 1.0 + (x1 - x0) / 0.008 - ctrl;
        assert!((t.reward - expect).abs() < 1e-9, "{} vs {expect}", t.reward);
    }
    let obs = env.reset(Some(5)).unwrap();
    assert!((obs[0] - 1.25).abs() < 0.01 && obs[1].abs() < 0.01);
}

#[test]
fn hopper_healthy_rule() {
    let q = [0.0, 1.25, 0.0, -0.1, -0.1, 0.0];
    let v = [0.0; 6];
    assert!(hopper::is_healthy(&q, &v));
    assert!(!hopper::is_healthy(&[0.0, 0.69, 0.0, 0.0, 0.0, 0.0], &v));
    assert!(!hopper::is_healthy(&[0.0, 1.25, 0.21, 0.0, 0.0, 0.0], &v));
    assert!(!hopper::is_healthy(&q, &[0.0, 0.0, 0.0, 0.0, 101.0, 0.0]));
}

#[test]
fn hopper_generalised_coordinates_round_trip() {
    let mut env = Hopper::dense();
    let q = [0.3, 1.1, 0.1, -0.4, -0.6, 0.2];
    let v = [0.5, -0.2, 0.3, -1.0, 0.7, 0.1];
    env.set_generalised(&q, &v).unwrap();
    let (q2, v2) = env.generalised_coordinates();
    for (a, b) in q.iter().chain(&v).zip(q2.iter().chain(&v2)) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
}

#[test]
fn episodic_variants_pay_the_sum_at_the_end() {
    // Hopper: ends at termination.
    let mut dense = Hopper::dense();
    let mut epi = Hopper::episodic();
    dense.reset(Some(4)).unwrap();
    epi.reset(Some(4)).unwrap();
    let mut sum = 0.0;
    loop {
        let a = [0.0f32, 0.0, 0.0];
        let d = dense.step(Action::Continuous(&a)).unwrap();
        let e = epi.step(Action::Continuous(&a)).unwrap();
        sum += d.reward;
        assert_eq!(d.terminated, e.terminated);
        if d.terminated {
            assert!((e.reward - sum).abs() < 1e-9, "{} vs {sum}", e.reward);
            break;
        }
        assert_eq!(e.reward, 0.0);
    }
    // Swimmer: ends at its horizon; jump close to it through set_state.
    let mut dense = Swimmer::dense();
    let mut epi = Swimmer::episodic();
    dense.reset(Some(4)).unwrap();
    epi.reset(Some(4)).unwrap();
    let mut s = epi.state();
    assert_eq!(s.len(), 20);
    s[18] = 2.5;
    s[19] = (swimmer::SWIMMER_HORIZON - 3) as f64;
    epi.set_state(&s).unwrap();
    let mut sum = 2.5;
    for t in 0..3 {
        let a = wave(t, 1.0);
        let d = dense.step(Action::Continuous(&a)).unwrap();
        let e = epi.step(Action::Continuous(&a)).unwrap();
        sum += d.reward;
        if t < 2 {
            assert_eq!(e.reward, 0.0);
        } else {
            assert!((e.reward - sum).abs() < 1e-9);
        }
    }
}
