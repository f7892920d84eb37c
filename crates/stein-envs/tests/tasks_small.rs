//! Equations tests of the double pendulum, multigoal and maze tasks.

use std::f64::consts::PI;
use stein_envs::tasks::double_pendulum::{self as dp, DoublePendulum};
use stein_envs::tasks::maze::{self, MazeReward, Route, TwoRouteMaze};
use stein_envs::tasks::multigoal::{self as mg, MultiGoal};
use stein_envs::{Action, Env, EnvError};

#[test]
fn double_pendulum_energy_conserved_without_torque_and_power_with_it() {
    // Semi-implicit Euler is first order: the energy error over 0.5 s of a
    // large, chaotic swing shrinks in proportion to dt.
    let drift = |dt: f64| {
        let mut s = [2.0, 0.0, -1.0, 1.0];
        let e0 = dp::energy(&s);
        let mut worst: f64 = 0.0;
        for _ in 0..(0.5 / dt).round() as usize {
            s = dp::integrate(&s, 0.0, dt);
            worst = worst.max((dp::energy(&s) - e0).abs());
        }
        worst
    };
    let (coarse, fine) = (drift(1e-4), drift(1e-5));
    assert!(fine < 3e-3, "energy drift {fine}");
    assert!(
        fine < 0.2 * coarse,
        "drift {coarse} -> {fine} does not shrink with dt"
    );
    // The elbow torque's power is u (w2 - w1): checks the equations of motion.
    for k in 0..20 {
        let kf = k as f64;
        let s = [
            kf.sin() * 3.0,
            (0.3 * kf).cos(),
            kf * 0.7,
            (1.1 * kf).sin() * 2.0,
        ];
        let u = 20.0 * (0.5 * kf).cos();
        let h = 1e-5;
        let de = (dp::energy(&dp::integrate(&s, u, h)) - dp::energy(&dp::integrate(&s, u, -h)))
            / (2.0 * h);
        assert!(
            (de - u * (s[3] - s[1])).abs() < 1e-6 * (1.0 + u.abs()),
            "{de} vs {}",
            u * (s[3] - s[1])
        );
    }
    // At the env's own step, small swings neither blow up nor die out.
    let mut env = DoublePendulum::new();
    env.set_state(&[0.2, 0.0, 0.1, 0.0]).unwrap();
    let e0 = dp::energy(&[0.2, 0.0, 0.1, 0.0]);
    for _ in 0..dp::DOUBLE_PENDULUM_HORIZON {
        env.step(Action::Continuous(&[0.0])).unwrap();
        let s = env.state();
        let e = dp::energy(&[s[0], s[1], s[2], s[3]]);
        assert!(
            (e - e0).abs() < 0.05 * (e0 - dp::energy(&[0.0; 4])),
            "{e} vs {e0}"
        );
    }
}

#[test]
fn double_pendulum_step_matches_the_lagrangian_to_first_order() {
    // The Box2D-style step (project the previous configuration's body
    // velocities onto the joints' motions) must reproduce the equations of
    // motion, centripetal and Coriolis terms included, as dt -> 0.
    let h = 1e-6;
    for k in 0..20 {
        let kf = k as f64;
        let s = [
            kf.sin() * 3.0,
            5.0 * (0.3 * kf).cos(),
            kf * 0.7,
            7.0 * (1.1 * kf).sin(),
        ];
        let u = 20.0 * (0.5 * kf).cos();
        let (a1, a2) = dp::accelerations(&s, u);
        let n = dp::integrate(&s, u, h);
        let (d1, d2) = ((n[1] - s[1]) / h, (n[3] - s[3]) / h);
        assert!((d1 - a1).abs() < 1e-3 * (1.0 + a1.abs()), "{d1} vs {a1}");
        assert!((d2 - a2).abs() < 1e-3 * (1.0 + a2.abs()), "{d2} vs {a2}");
        assert_eq!([n[0], n[2]], [s[0] + h * n[1], s[2] + h * n[3]]);
    }
}

#[test]
fn double_pendulum_fast_swings_stay_finite_and_lose_energy() {
    // Evaluating the w^2 terms explicitly at dt = 0.01 gained energy here and
    // overflowed to NaN within 300 steps; the projection only removes energy.
    let mut s = [0.0, 30.0, 0.0, -30.0];
    let e0 = dp::energy(&s);
    for _ in 0..300 {
        s = dp::integrate(&s, 0.0, dp::PHYSICS_DT);
        assert!(s.iter().all(|v| v.is_finite()), "{s:?}");
    }
    assert!(dp::energy(&s) < 0.5 * e0, "{} vs {e0}", dp::energy(&s));
    // Torque that always does positive work, and random bang-bang torque:
    // finite, and within Box2D's rotation limit.
    let w_max = dp::MAX_ROTATION / dp::PHYSICS_DT;
    let mut env = DoublePendulum::new();
    for pumping in [true, false] {
        env.reset(Some(3)).unwrap();
        let mut sign = 1.0f32;
        for k in 0..20_000u32 {
            let st = env.state();
            sign = if pumping {
                if st[3] >= st[1] {
                    1.0
                } else {
                    -1.0
                }
            } else if k.wrapping_mul(2_654_435_761) >> 31 == 1 {
                -sign
            } else {
                sign
            };
            let t = env.step(Action::Continuous(&[sign])).unwrap();
            assert!(t.obs.iter().all(|v| v.is_finite()) && t.reward.is_finite());
            let st = env.state();
            assert!(st[1].abs() <= w_max && st[3].abs() <= w_max, "{st:?}");
        }
    }
}

#[test]
fn double_pendulum_box2d_velocity_clamps() {
    let h = dp::PHYSICS_DT;
    let limit = dp::MAX_ROTATION / h;
    // Below both limits nothing changes.
    let w = [40.0, -90.0];
    assert_eq!(dp::clamp_velocities([0.3, -1.0], w, h), w);
    // Rotation: each link's rate scaled to exactly b2_maxRotation / dt.
    let w = dp::clamp_velocities([0.0, PI], [300.0, -10.0], h);
    assert!((w[0] - limit).abs() < 1e-9 * limit, "{w:?}");
    // Translation: link 2's centre L w1 + lc w2 = 225 m/s (2.25 m per step)
    // is pulled back near 2 m per step without adding kinetic energy.
    let (q, w) = ([0.3, 0.3], [150.0, 150.0]);
    let c = dp::clamp_velocities(q, w, h);
    let v2 = |w: [f64; 2]| (dp::LINK_LENGTH * w[0] + 0.5 * dp::LINK_LENGTH * w[1]) * h;
    assert!(
        v2(c) < v2(w) && (v2(c) - dp::MAX_TRANSLATION).abs() < 0.1,
        "{c:?}"
    );
    let ke = |w: [f64; 2]| dp::energy(&[q[0], w[0], q[1], w[1]]);
    assert!(ke(c) < ke(w));
    // Negative dt (used by the power test) clamps by |dt|.
    let w = dp::clamp_velocities([0.0, 0.0], [1e4, 0.0], -h);
    assert!((w[0] - limit).abs() < 1e-9 * limit, "{w:?}");
}

#[test]
fn double_pendulum_reward_and_tip() {
    assert!(dp::reward(&[PI, 0.0, PI, 0.0]).abs() < 1e-12);
    assert!((dp::reward(&[0.0; 4]) + 4.0).abs() < 1e-12);
    let t = dp::tip(&[PI / 2.0, 0.0, PI / 2.0, 0.0]);
    assert!((t[0] - 2.0).abs() < 1e-12 && t[1].abs() < 1e-12);
    assert!((dp::reward(&[PI / 2.0, 0.0, PI / 2.0, 0.0]) + 8f64.sqrt()).abs() < 1e-12);
    // Upright is an equilibrium (up to sin(pi) rounding): reward stays ~0.
    let mut env = DoublePendulum::new();
    env.set_state(&[PI, 0.0, PI, 0.0]).unwrap();
    let t = env.step(Action::Continuous(&[0.0])).unwrap();
    assert!(t.reward > -1e-9 && !t.terminated);
    assert_eq!(t.obs.len(), 6);
    // Two substeps per action with the torque clipped to 50.
    let s = [0.3, -0.1, 0.2, 0.4];
    env.set_state(&s).unwrap();
    env.step(Action::Continuous(&[3.0])).unwrap();
    let expect = dp::integrate(&dp::integrate(&s, 50.0, 0.01), 50.0, 0.01);
    assert_eq!(env.state(), expect.to_vec());
    // The elbow torque turns link 2 one way and link 1 the other.
    env.set_state(&[0.0; 4]).unwrap();
    env.step(Action::Continuous(&[1.0])).unwrap();
    let s = env.state();
    assert!(s[3] > 0.0 && s[1] < 0.0);
}

#[test]
fn double_pendulum_reset_distribution() {
    let mut env = DoublePendulum::new();
    let (mut m, mut v) = (0.0, 0.0);
    let n = 2000;
    for seed in 0..n {
        env.reset(Some(seed)).unwrap();
        let s = env.state();
        m += s[0];
        v += s[0] * s[0];
        assert!(s[1].abs() < 0.06 && s[3].abs() < 0.06);
    }
    let (m, sd) = (m / n as f64, (v / n as f64).sqrt());
    assert!(
        m.abs() < 0.01 && (sd - 0.1).abs() < 0.01,
        "mean {m} sd {sd}"
    );
}

#[test]
fn multigoal_reward_done_and_clip() {
    // Reaching goal 0 from (4.5, 0) with a = (0.5, 0).
    assert!((mg::reward([4.5, 0.0], [0.5, 0.0]) - (-30.0 * 0.25 + 10.0)).abs() < 1e-12);
    let mut env = MultiGoal::new();
    env.set_state(&[4.5, 0.0]).unwrap();
    let t = env.step(Action::Continuous(&[0.5, 0.0])).unwrap();
    assert!(t.terminated && (t.reward - 2.5).abs() < 1e-12);
    assert_eq!(env.reached_goal(), Some(0));
    assert!(matches!(
        env.step(Action::Continuous(&[0.0, 0.0])),
        Err(EnvError::NeedsReset { .. })
    ));
    // Actions clip to [-1, 1] and positions to [-7, 7].
    env.set_state(&[6.8, 0.0]).unwrap();
    let t = env.step(Action::Continuous(&[3.0, 0.0])).unwrap();
    assert_eq!(t.obs, vec![7.0, 0.0]);
    assert!((t.reward - (-30.0 - 4.0)).abs() < 1e-12);
    assert!(!t.terminated);
    // At the origin with no action: all goals are 25 away.
    assert!((mg::reward([0.0, 0.0], [0.0, 0.0]) + 25.0).abs() < 1e-12);
    // The threshold is strict.
    assert_eq!(mg::goal_at([4.0, 0.0]), None);
    assert_eq!(mg::goal_at([4.01, 0.0]), Some(0));
    for (k, g) in mg::GOALS.iter().enumerate() {
        assert_eq!(mg::goal_at([g[0] * 0.9, g[1] * 0.9]), Some(k));
    }
}

#[test]
fn multigoal_scripted_rollouts_reach_every_goal() {
    let mut env = MultiGoal::new();
    for (k, g) in mg::GOALS.iter().enumerate() {
        let mut obs = env.reset(Some(k as u64)).unwrap();
        let mut ended = None;
        for _ in 0..mg::MULTIGOAL_HORIZON {
            let d = [g[0] as f32 - obs[0], g[1] as f32 - obs[1]];
            let n = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-6);
            let a = [0.5 * d[0] / n, 0.5 * d[1] / n];
            let t = env.step(Action::Continuous(&a)).unwrap();
            obs = t.obs;
            if t.terminated {
                ended = env.reached_goal();
                break;
            }
        }
        assert_eq!(ended, Some(k));
    }
}

#[test]
fn maze_walls_block_and_slide() {
    assert_eq!(maze::move_point([2.9, 0.0], [0.3, 0.0]), [3.0, 0.0]);
    assert_eq!(maze::move_point([7.1, 0.5], [-0.3, 0.0]), [7.0, 0.5]);
    assert_eq!(maze::move_point([5.0, 2.1], [0.0, -0.3]), [5.0, 2.0]);
    assert_eq!(maze::move_point([5.0, -2.1], [0.0, 0.3]), [5.0, -2.0]);
    // Diagonal into the corner: x passes (above the block), y is stopped.
    let p = maze::move_point([2.9, 2.1], [0.3, -0.3]);
    assert!((p[0] - 3.2).abs() < 1e-12 && p[1] == 2.0);
    // Outer walls.
    assert_eq!(maze::move_point([0.1, 3.9], [-0.3, 0.3]), [0.0, 4.0]);
    // Random walks never enter a wall nor leave the arena.
    let mut env = TwoRouteMaze::new(MazeReward::Sparse);
    env.reset(Some(0)).unwrap();
    let mut x = 12345u64;
    for _ in 0..3000 {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let a = [
            ((x >> 33) as f32 / (1u64 << 31) as f32) * 2.0 - 1.0,
            ((x >> 11 & 0xfffff) as f32 / 1048576.0) * 2.0 - 1.0,
        ];
        let t = env
            .step(Action::Continuous(&[a[0] * 1.5, a[1] * 1.5]))
            .unwrap();
        let p = env.position();
        assert!(
            !maze::WALLS[0].contains_strict(p),
            "inside the wall at {p:?}"
        );
        assert!(p[0] >= 0.0 && p[0] <= 10.0 && p[1] >= -4.0 && p[1] <= 4.0);
        if t.terminated {
            env.reset(None).unwrap();
        }
    }
}

fn follow(env: &mut TwoRouteMaze, waypoints: &[[f64; 2]]) -> (usize, f64, Vec<[f64; 2]>) {
    let mut k = 0;
    let mut ret = 0.0;
    let mut path = vec![env.position()];
    for step in 0..maze::MAZE_HORIZON {
        let p = env.position();
        let w = waypoints[k.min(waypoints.len() - 1)];
        let d = [w[0] - p[0], w[1] - p[1]];
        if (d[0] * d[0] + d[1] * d[1]).sqrt() < 0.3 && k + 1 < waypoints.len() {
            k += 1;
        }
        let a = [
            (d[0] / 0.3).clamp(-1.0, 1.0) as f32,
            (d[1] / 0.3).clamp(-1.0, 1.0) as f32,
        ];
        let t = env.step(Action::Continuous(&a)).unwrap();
        ret += t.reward;
        path.push(env.position());
        if t.terminated {
            return (step + 1, ret, path);
        }
    }
    (usize::MAX, ret, path)
}

#[test]
fn maze_both_routes_reach_the_goal_and_are_identified() {
    let dist =
        |p: [f64; 2]| ((p[0] - maze::GOAL[0]).powi(2) + (p[1] - maze::GOAL[1]).powi(2)).sqrt();
    let mut steps_of = Vec::new();
    for (route, y) in [(Route::Upper, 3.0), (Route::Lower, -3.0)] {
        for reward in [MazeReward::Sparse, MazeReward::Dense] {
            let mut env = TwoRouteMaze::new(reward);
            env.reset(Some(9)).unwrap();
            let start = env.position();
            let (steps, ret, path) = follow(&mut env, &[[2.5, y], [7.5, y], maze::GOAL]);
            assert!(steps <= 60, "{route:?}: {steps} steps");
            assert_eq!(env.route(), route);
            assert_eq!(maze::route_of(&path), route);
            assert_eq!(maze::route_past_block(&path), route);
            assert_eq!(maze::goal_route(&path), route);
            let expect = match reward {
                MazeReward::Sparse => 1.0,
                MazeReward::Dense => 1.0 + dist(start) - dist(env.position()),
            };
            assert!((ret - expect).abs() < 1e-9, "{ret} vs {expect}");
            steps_of.push((route, steps));
        }
    }
    // The start and goal sit below the block's middle: the same waypoint
    // follower needs fewer steps round the lower corner than the upper.
    let steps = |r: Route| steps_of.iter().find(|s| s.0 == r).unwrap().1;
    assert!(
        steps(Route::Lower) + 5 <= steps(Route::Upper),
        "{steps_of:?}"
    );
    // A trajectory that never goes round the block has no route; one that
    // tries the top, turns back and goes below counts as the lower route.
    assert_eq!(
        maze::route_of(&[[1.0, 0.0], [2.0, 1.0], [2.9, 0.0]]),
        Route::None
    );
    assert_eq!(
        maze::route_of(&[[3.5, 3.0], [2.0, 0.0], [4.0, -3.0], [8.0, 0.0]]),
        Route::Lower
    );
    // Past the block: the side of the crossing of its far face; a path that
    // enters the upper corridor and turns back took no route, and one that
    // got past and wandered off (not at the goal) has no route to the goal.
    let turned_back = [[2.0, 0.0], [3.5, 3.0], [6.9, 3.0], [3.5, 3.0], [2.0, 0.0]];
    assert_eq!(maze::route_of(&turned_back), Route::Upper);
    assert_eq!(maze::route_past_block(&turned_back), Route::None);
    let wandered = [
        [2.0, 0.0],
        [4.0, -3.0],
        [6.9, -3.0],
        [7.1, -3.0],
        [9.9, -3.9],
    ];
    assert_eq!(maze::route_past_block(&wandered), Route::Lower);
    assert_eq!(maze::goal_route(&wandered), Route::None);
    let upper = [[2.0, 0.0], [4.0, 2.5], [7.0, 2.0], [7.2, 1.8], [9.0, -1.0]];
    assert_eq!(maze::route_past_block(&upper), Route::Upper);
    assert_eq!(maze::goal_route(&upper), Route::Upper);
    assert_eq!(maze::route_past_block(&[]), Route::None);
    // Straight at the wall: blocked, never reaches the goal.
    let mut env = TwoRouteMaze::default();
    env.reset(Some(1)).unwrap();
    let (steps, ret, path) = follow(&mut env, &[maze::GOAL]);
    assert_eq!(steps, usize::MAX);
    assert_eq!(ret, 0.0);
    assert_eq!(env.route(), Route::None);
    assert_eq!(maze::route_past_block(&path), Route::None);
}
