//! Equations tests of rllab's cartpole swing-up and balancing model.

use stein_envs::tasks::cartpole_swingup::{
    self as cp, accelerations, energy, integrate, momentum, Cartpole, CartpoleTask,
};
use stein_envs::{Action, Env, EnvError};

#[test]
fn accelerations_satisfy_the_lagrange_equations() {
    let (mm, m, l, i, g) = (
        cp::CART_MASS,
        cp::POLE_MASS,
        cp::POLE_COM,
        cp::POLE_INERTIA,
        cp::GRAVITY,
    );
    assert!((i - 0.008417).abs() < 1e-6);
    for k in 0..50 {
        let kf = k as f64;
        let s = [
            0.1 * kf - 2.0,
            (0.7 * kf).sin(),
            0.37 * kf,
            2.0 * (1.3 * kf).cos(),
        ];
        let f = 10.0 * (0.9 * kf).sin();
        let (xdd, thdd) = accelerations(&s, f);
        let (sn, cs) = s[2].sin_cos();
        let r1 = (mm + m) * xdd - m * l * cs * thdd - (f - m * l * sn * s[3] * s[3]);
        let r2 = -m * l * cs * xdd + (m * l * l + i) * thdd - m * g * l * sn;
        assert!(r1.abs() < 1e-12 && r2.abs() < 1e-12, "residuals {r1} {r2}");
    }
}

#[test]
fn energy_and_momentum_conserved_with_no_force_and_small_dt() {
    let mut s = [0.0, 0.5, 2.0, 1.0];
    let (e0, p0) = (energy(&s), momentum(&s));
    let mut worst: f64 = 0.0;
    for _ in 0..20_000 {
        s = integrate(&s, 0.0, 1e-4);
        worst = worst.max((energy(&s) - e0).abs());
    }
    assert!(
        worst < 1e-3 * e0.abs().max(1.0),
        "energy drift {worst} of {e0}"
    );
    assert!(
        (momentum(&s) - p0).abs() < 1e-3,
        "momentum {} vs {p0}",
        momentum(&s)
    );
    // The force does work F xd: pushing along the cart's motion adds energy.
    let s = [0.0, 1.0, 0.5, 0.0];
    let h = 1e-6;
    let de = energy(&integrate(&s, 5.0, h)) - energy(&s);
    assert!((de / h - 5.0 * 1.0).abs() < 1e-3, "power {}", de / h);
}

#[test]
fn env_step_is_one_semi_implicit_step_with_scaled_clipped_force() {
    let mut env = Cartpole::swingup();
    let s = [0.3, -0.2, 2.5, 0.7];
    env.set_state(&s).unwrap();
    env.step(Action::Continuous(&[0.375])).unwrap();
    assert_eq!(env.state(), integrate(&s, 3.75, 0.05).to_vec());
    env.set_state(&s).unwrap();
    env.step(Action::Continuous(&[7.0])).unwrap();
    assert_eq!(env.state(), integrate(&s, 10.0, 0.05).to_vec());
    // Semi-implicit: the position moves with the new velocity.
    let n = integrate(&s, 0.0, 0.05);
    assert!((n[0] - (s[0] + 0.05 * n[1])).abs() < 1e-15);
}

#[test]
fn swingup_reward_and_termination_at_known_states() {
    let mut env = Cartpole::swingup();
    env.set_state(&[0.0, 0.0, 0.0, 0.0]).unwrap();
    let t = env.step(Action::Continuous(&[0.0])).unwrap();
    assert_eq!(t.reward, 1.0);
    assert!(!t.terminated && !t.truncated);
    env.set_state(&[0.0, 0.0, std::f64::consts::PI, 0.0])
        .unwrap();
    let t = env.step(Action::Continuous(&[0.0])).unwrap();
    assert!((t.reward + 1.0).abs() < 1e-12);
    env.set_state(&[2.99, 2.0, 0.0, 0.0]).unwrap();
    let t = env.step(Action::Continuous(&[1.0])).unwrap();
    assert!(t.terminated);
    assert_eq!(t.reward, -100.0);
    let e = env.step(Action::Continuous(&[0.0])).unwrap_err();
    assert!(matches!(e, EnvError::NeedsReset { .. }));
}

#[test]
fn balance_reward_and_termination_at_known_states() {
    let mut env = Cartpole::balance();
    env.set_state(&[0.0, 0.0, 0.0, 0.0]).unwrap();
    let t = env.step(Action::Continuous(&[0.5])).unwrap();
    let th = env.state()[2];
    assert!((t.reward - (10.0 - (1.0 - th.cos()) - 1e-5 * 25.0)).abs() < 1e-12);
    env.set_state(&[0.0, 0.0, 0.199, 2.0]).unwrap();
    let t = env.step(Action::Continuous(&[0.0])).unwrap();
    assert!(t.terminated);
    assert_eq!(t.reward, 0.0);
    env.set_state(&[2.39, 1.0, 0.0, 0.0]).unwrap();
    assert!(env.step(Action::Continuous(&[0.0])).unwrap().terminated);
}

#[test]
fn reset_distributions() {
    let mut env = Cartpole::swingup();
    for seed in 0..200 {
        env.reset(Some(seed)).unwrap();
        let s = env.state();
        assert!(s[0].abs() <= 1.0 && s[1].abs() <= 2.0 && s[3].abs() <= 3.0);
        assert!((s[2] - std::f64::consts::PI).abs() <= 1.0);
    }
    let mut env = Cartpole::balance();
    for seed in 0..200 {
        env.reset(Some(seed)).unwrap();
        let s = env.state();
        assert!(s[0].abs() <= 0.12 && s[1].abs() <= 0.2 && s[2].abs() <= 0.01 && s[3].abs() <= 0.2);
    }
}

/// A linear state-feedback balance controller `F = -k . s` (gains chosen by a
/// grid search on this model; the positive-feedback cart terms are the usual
/// non-minimum-phase signs of an inverted pendulum on a cart).
const K: [f64; 4] = [-2.0, -3.0, 20.0, 6.0];

fn balance_action(s: &[f64]) -> f32 {
    let f: f64 = -(0..4).map(|i| K[i] * s[i]).sum::<f64>();
    (f / cp::FORCE_MAX) as f32
}

#[test]
fn feedback_controller_balances_both_tasks() {
    for seed in 0..3 {
        let mut env = Cartpole::balance();
        env.reset(Some(seed)).unwrap();
        let mut ret = 0.0;
        for _ in 0..cp::CARTPOLE_HORIZON {
            let a = balance_action(&env.state());
            let t = env.step(Action::Continuous(&[a])).unwrap();
            assert!(!t.terminated, "fell at {:?}", env.state());
            ret += t.reward;
        }
        assert!(ret > 0.999 * 10.0 * 500.0, "return {ret}");
    }
    // The swing-up env started near upright: the controller holds it.
    let mut env = Cartpole::new(CartpoleTask::Swingup);
    env.set_state(&[0.5, 0.0, 0.1, -0.2]).unwrap();
    let mut ret = 0.0;
    for _ in 0..cp::CARTPOLE_HORIZON {
        let a = balance_action(&env.state());
        let t = env.step(Action::Continuous(&[a])).unwrap();
        assert!(!t.terminated);
        ret += t.reward;
    }
    assert!(ret > 480.0, "return {ret}");
    assert!(env.state()[2].abs() < 0.2, "{:?}", env.state());
    // Without control the pole falls over.
    env.set_state(&[0.0, 0.0, 0.1, 0.0]).unwrap();
    for _ in 0..40 {
        env.step(Action::Continuous(&[0.0])).unwrap();
    }
    assert!(env.state()[2].abs() > 1.0);
}

/// The discrete-time LQR gain of the swing-up model about upright rest, from
/// a central-difference linearisation of one env step and the Riccati
/// recursion (one input, so its inverse is a division).
fn lqr_gain(q: [f64; 4], r: f64) -> [f64; 4] {
    let eps = 1e-6;
    let mut a = [[0.0; 4]; 4];
    for j in 0..4 {
        let (mut up, mut down) = ([0.0; 4], [0.0; 4]);
        up[j] = eps;
        down[j] = -eps;
        let (fu, fd) = (integrate(&up, 0.0, cp::DT), integrate(&down, 0.0, cp::DT));
        for i in 0..4 {
            a[i][j] = (fu[i] - fd[i]) / (2.0 * eps);
        }
    }
    let (bu, bd) = (
        integrate(&[0.0; 4], eps, cp::DT),
        integrate(&[0.0; 4], -eps, cp::DT),
    );
    let b: [f64; 4] = std::array::from_fn(|i| (bu[i] - bd[i]) / (2.0 * eps));
    let mut p = [[0.0; 4]; 4];
    for i in 0..4 {
        p[i][i] = q[i];
    }
    let mut k = [0.0; 4];
    for _ in 0..2000 {
        // pa = P A, pb = P b
        let pa: [[f64; 4]; 4] = std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..4).map(|m| p[i][m] * a[m][j]).sum())
        });
        let pb: [f64; 4] = std::array::from_fn(|i| (0..4).map(|m| p[i][m] * b[m]).sum());
        let s = r + (0..4).map(|i| b[i] * pb[i]).sum::<f64>();
        // K = (r + b'Pb)^-1 b'PA
        k = std::array::from_fn(|j| (0..4).map(|i| b[i] * pa[i][j]).sum::<f64>() / s);
        // P = Q + A'PA - A'Pb K
        let apb: [f64; 4] = std::array::from_fn(|i| (0..4).map(|m| a[m][i] * pb[m]).sum());
        p = std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                let apa: f64 = (0..4).map(|m| a[m][i] * pa[m][j]).sum();
                (if i == j { q[i] } else { 0.0 }) + apa - apb[i] * k[j]
            })
        });
    }
    k
}

#[test]
fn energy_pumping_swings_up_then_lqr_holds_near_the_papers_best() {
    // Astrom-Furuta style: push the cart so that the pole's energy rises to
    // the upright energy (keeping the cart near the centre), then hand over to
    // an LQR balance controller near the top. On 19 of 20 fresh resets this
    // hand-written controller scores 426 to 466 of the 500 a perfect one could:
    // the SVPG paper's best swing-up return (436.8, Liu et al. 2017, Table 1)
    // is within this model's reach, so a learner far below it is the
    // learner's shortfall, not the model's (docs/stein-svpg.md).
    let (m, l, i, g) = (cp::POLE_MASS, cp::POLE_COM, cp::POLE_INERTIA, cp::GRAVITY);
    let pi = std::f64::consts::PI;
    let k = lqr_gain([1.0, 1.0, 10.0, 1.0], 0.01);
    let mut returns = Vec::new();
    for seed in 0..20 {
        let mut env = Cartpole::swingup();
        env.reset(Some(seed)).unwrap();
        let mut ret = 0.0;
        for _ in 0..cp::CARTPOLE_HORIZON {
            let s = env.state();
            let th = (s[2] + pi).rem_euclid(2.0 * pi) - pi;
            let force = if th.cos() > 0.8 {
                -(k[0] * s[0] + k[1] * s[1] + k[2] * th + k[3] * s[3])
            } else {
                let e = 0.5 * (m * l * l + i) * s[3] * s[3] + m * g * l * (th.cos() - 1.0);
                -30.0 * e * s[3] * th.cos() - 3.0 * s[0] - 6.0 * s[1]
            };
            let a = (force / cp::FORCE_MAX).clamp(-1.0, 1.0) as f32;
            let t = env.step(Action::Continuous(&[a])).unwrap();
            ret += t.reward;
            if t.terminated {
                break;
            }
        }
        returns.push(ret);
    }
    // A start that drives the cart off the track costs -100 (one of these 20
    // does): the claim is about what the model allows, so count the starts.
    let above = returns.iter().filter(|&&r| r > 425.0).count();
    assert!(above >= 18, "returns {returns:?}");
    // Without the pumping the pole never comes up: the LQR alone from hanging.
    let mut env = Cartpole::swingup();
    env.reset(Some(0)).unwrap();
    let mut upright = 0;
    for _ in 0..cp::CARTPOLE_HORIZON {
        let s = env.state();
        let th = (s[2] + pi).rem_euclid(2.0 * pi) - pi;
        let f = -(k[0] * s[0] + k[1] * s[1] + k[2] * th + k[3] * s[3]);
        let t = env
            .step(Action::Continuous(&[
                (f / cp::FORCE_MAX).clamp(-1.0, 1.0) as f32
            ]))
            .unwrap();
        upright += usize::from(t.reward > 0.95);
        if t.terminated {
            break;
        }
    }
    assert!(upright < 100, "upright for {upright} steps without pumping");
}
