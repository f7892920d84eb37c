//! Equations tests of rllab's mountain car on its bead-on-a-curve model.

use stein_envs::tasks::mountain_car::{
    self as mc, acceleration, energy, integrate, track, RllabMountainCar,
};
use stein_envs::{registry, Action, Env, EnvError};

#[test]
fn track_is_rllabs_sine_chain_and_its_derivatives() {
    // rllab's chain: points (0.02 i, sin((i / 100 - 0.5) pi)) on a body at height 1.
    for i in -100..=100 {
        let x = 0.02 * i as f64;
        let chain = 1.0 + ((i as f64 / 100.0 - 0.5) * std::f64::consts::PI).sin();
        assert!((track(x).0 - chain).abs() < 1e-12, "x {x}");
    }
    let eps = 1e-5;
    for k in 0..40 {
        let x = -1.9 + 0.095 * k as f64;
        let (_, d1, d2) = track(x);
        let fd1 = (track(x + eps).0 - track(x - eps).0) / (2.0 * eps);
        let fd2 = (track(x + eps).1 - track(x - eps).1) / (2.0 * eps);
        assert!((d1 - fd1).abs() < 1e-8 && (d2 - fd2).abs() < 1e-8);
    }
}

#[test]
fn acceleration_satisfies_the_lagrange_equation() {
    // d/dt (m (1 + h'^2) xd) - 1/2 m d(1 + h'^2)/dx xd^2 + m g h' = F
    // i.e. m (1 + h'^2) xdd + m h' h'' xd^2 + m g h' = F.
    for k in 0..50 {
        let kf = k as f64;
        let (x, xd, f) = (-1.8 + 0.07 * kf, (0.9 * kf).sin() * 2.0, (1.3 * kf).cos());
        let (_, d1, d2) = track(x);
        let xdd = acceleration(x, xd, f);
        let m = mc::CART_MASS;
        let residual = m * (1.0 + d1 * d1) * xdd + m * d1 * d2 * xd * xd + m * mc::GRAVITY * d1 - f;
        assert!(residual.abs() < 1e-12, "residual {residual}");
    }
    // At the valley's bottom the only acceleration is the force's.
    assert!((acceleration(0.0, 1.0, 1.0) - 1.0 / mc::CART_MASS).abs() < 1e-12);
}

#[test]
fn energy_is_conserved_without_force_and_small_dt() {
    let mut s = [0.0, 2.5];
    let e0 = energy(&s);
    let (mut worst, mut top): (f64, f64) = (0.0, 0.0);
    for _ in 0..100_000 {
        s = integrate(&s, 0.0, 2e-5);
        worst = worst.max((energy(&s) - e0).abs());
        top = top.max(track(s[0]).0);
    }
    assert!(worst < 1e-3 * e0, "energy drift {worst} of {e0}");
    // With 2.5 m/s at the bottom the bead climbs to xd^2 / 2g = 0.3125.
    assert!(
        (top - 2.5 * 2.5 / (2.0 * mc::GRAVITY)).abs() < 1e-3,
        "top {top}"
    );
}

#[test]
fn step_reward_termination_and_errors() {
    let mut env = RllabMountainCar::new();
    assert!(matches!(
        env.step(Action::Continuous(&[0.0])),
        Err(EnvError::NeedsReset { .. })
    ));
    env.set_state(&[0.3, 0.5]).unwrap();
    // Actions clip to [-1, 1] and scale to 1 N.
    let want = integrate(&[0.3, 0.5], 1.0, mc::DT);
    let t = env.step(Action::Continuous(&[7.0])).unwrap();
    assert_eq!(env.state(), want.to_vec());
    assert_eq!(t.obs, vec![want[0] as f32, want[1] as f32]);
    assert!((t.reward - (-1.0 + track(want[0]).0 + 0.1)).abs() < 1e-12);
    assert!(!t.terminated && !t.truncated);
    // Crossing the goal ends the episode (the step still pays -1 + y).
    env.set_state(&[0.599, 1.0]).unwrap();
    let t = env.step(Action::Continuous(&[1.0])).unwrap();
    assert!(t.terminated && t.reward > -1.0 + track(0.6).0);
    assert!(matches!(
        env.step(Action::Continuous(&[0.0])),
        Err(EnvError::NeedsReset { .. })
    ));
    // So does leaving the track on the left.
    env.set_state(&[-1.999, -1.0]).unwrap();
    assert!(env.step(Action::Continuous(&[-1.0])).unwrap().terminated);
    env.set_state(&[0.0, 0.0]).unwrap();
    assert!(matches!(
        env.step(Action::Continuous(&[f32::NAN])),
        Err(EnvError::NonFinite { .. })
    ));
    assert!(env.set_state(&[0.0]).is_err());
}

#[test]
fn reset_starts_at_the_bottom_with_a_uniform_velocity() {
    let mut env = RllabMountainCar::new();
    let mut speeds = Vec::new();
    for seed in 0..400 {
        let obs = env.reset(Some(seed)).unwrap();
        assert_eq!(obs[0], 0.0);
        assert!(obs[1].abs() < 1.0);
        speeds.push(f64::from(obs[1]));
    }
    let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
    let var = speeds.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / speeds.len() as f64;
    // U(-1, 1): mean 0, variance 1/3.
    assert!(
        mean.abs() < 0.1 && (var - 1.0 / 3.0).abs() < 0.05,
        "{mean} {var}"
    );
    // The same seed gives the same start.
    assert_eq!(env.reset(Some(7)).unwrap(), env.reset(Some(7)).unwrap());
}

/// Pushes along the velocity (energy pumping); returns (return, steps).
fn run(env: &mut RllabMountainCar, seed: u64, policy: impl Fn(&[f64]) -> f32) -> (f64, usize) {
    env.reset(Some(seed)).unwrap();
    let mut ret = 0.0;
    for t in 0..mc::MOUNTAIN_CAR_HORIZON {
        let a = policy(&env.state());
        let s = env.step(Action::Continuous(&[a])).unwrap();
        ret += s.reward;
        if s.terminated {
            return (ret, t + 1);
        }
    }
    (ret, mc::MOUNTAIN_CAR_HORIZON)
}

#[test]
fn pumping_reaches_the_goal_and_pushing_right_alone_does_not() {
    let mut env = RllabMountainCar::new();
    for seed in 0..10 {
        let (ret, steps) = run(&mut env, seed, |s| if s[1] >= 0.0 { 1.0 } else { -1.0 });
        assert!(
            steps < 100 && env.state()[0] >= mc::GOAL_X,
            "seed {seed}: {steps} steps"
        );
        assert!(ret > -60.0, "seed {seed}: return {ret}");
        // Full force to the right never climbs the slope: 1 N is less than
        // gravity's pull along it, so the cart rocks below the goal.
        let (ret, steps) = run(&mut env, seed, |_| 1.0);
        assert_eq!(steps, mc::MOUNTAIN_CAR_HORIZON, "seed {seed}");
        assert!(ret < -300.0, "seed {seed}: return {ret}");
    }
    // The registry's copy is the same env under a 500-step limit.
    let mut made = registry::make("RllabMountainCar-v0").unwrap();
    made.reset(Some(0)).unwrap();
    let mut steps = 0;
    loop {
        steps += 1;
        let t = made.step(Action::Continuous(&[0.0])).unwrap();
        if t.terminated || t.truncated {
            assert!(t.truncated && !t.terminated);
            break;
        }
    }
    assert_eq!(steps, mc::MOUNTAIN_CAR_HORIZON);
}
