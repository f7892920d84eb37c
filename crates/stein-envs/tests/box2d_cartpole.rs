//! stein-envs' Box2D solver against pybox2d 2.3.10 stepping rllab's cart-pole
//! world, from `scripts/rllab_cartpole_box2d.py --trajectory`: 12 episodes of
//! 60 steps in one world (so warm starting carries across resets, as in rllab),
//! each from rllab's reset, under random forces.

use stein_envs::tasks::cartpole_swingup::{self, Box2dCartpole, FORCE_MAX};
use stein_envs::{Action, Cartpole, Env, EnvError};

struct Row {
    step: usize,
    reset: [f64; 4],
    force: f64,
    after: [f64; 4],
}

fn fixture() -> Vec<Row> {
    let path = format!(
        "{}/tests/fixtures/rllab_cartpole_box2d.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).expect("fixture");
    text.lines()
        .skip(1)
        .map(|line| {
            let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            Row {
                step: v[1] as usize,
                reset: [v[2], v[3], v[4], v[5]],
                force: v[6],
                after: [v[7], v[8], v[9], v[10]],
            }
        })
        .collect()
}

#[test]
fn box2d_world_replays_pybox2d() {
    let rows = fixture();
    assert_eq!(rows.len(), 720);
    let mut world = Box2dCartpole::new();
    let mut worst = [0.0f64; 4];
    for row in &rows {
        if row.step == 0 {
            world.reset(row.reset);
        }
        world.step(row.force.clamp(-FORCE_MAX, FORCE_MAX));
        let got = world.observe();
        for k in 0..4 {
            worst[k] = worst[k].max((got[k] - row.after[k]).abs());
        }
    }
    eprintln!("largest |ours - pybox2d| over 720 steps (x, xd, th, thd): {worst:?}");
    for (k, w) in worst.iter().enumerate() {
        assert!(*w < 1e-4, "component {k} differs by {w}");
    }
}

/// The reduced model, stepped from pybox2d's own states, is off by far more:
/// the solver emulation is what the fixture pins down, not just the physics.
#[test]
fn reduced_model_is_further_from_pybox2d_than_the_solver() {
    let rows = fixture();
    let mut worst = 0.0f64;
    for pair in rows
        .windows(2)
        .filter(|p| p[1].step == p[0].step + 1 && p[0].step >= 5)
    {
        let next = cartpole_swingup::integrate(
            &pair[0].after,
            pair[1].force.clamp(-FORCE_MAX, FORCE_MAX),
            cartpole_swingup::DT,
        );
        worst = worst.max((next[3] - pair[1].after[3]).abs());
    }
    assert!(worst > 1e-2, "reduced model one-step thd error {worst}");
}

/// Box2D's pendulum loses energy with no force (0.46 J of 0.52 above the
/// rest state in 20 s from this start); the reduced model keeps it within 0.08
/// (semi-implicit Euler's energy oscillates, so the last 100 steps' mean is
/// compared).
#[test]
fn box2d_dynamics_dissipate_and_reduced_conserve() {
    let start = [0.0, 0.0, std::f64::consts::PI - 1.0, 3.0];
    let mut world = Box2dCartpole::new();
    world.reset(start);
    world.step(0.0);
    let mut reduced = world.observe();
    let e0 = cartpole_swingup::energy(&reduced);
    let (mut e_box2d, mut e_reduced) = (0.0, 0.0);
    for t in 0..400 {
        world.step(0.0);
        reduced = cartpole_swingup::integrate(&reduced, 0.0, cartpole_swingup::DT);
        if t >= 300 {
            e_box2d += cartpole_swingup::energy(&world.observe()) / 100.0;
            e_reduced += cartpole_swingup::energy(&reduced) / 100.0;
        }
    }
    assert!(e0 - e_box2d > 0.3, "Box2D energy {e0} -> {e_box2d}");
    assert!(
        (e0 - e_reduced).abs() < 0.1,
        "reduced energy {e0} -> {e_reduced}"
    );
}

#[test]
fn box2d_env_steps_like_the_world_and_restores_its_state() {
    let mut env = Cartpole::swingup_box2d();
    assert_eq!(env.name(), "RllabCartpoleSwingupBox2d-v0");
    let obs = env.reset(Some(3)).unwrap();
    let mut world = Box2dCartpole::new();
    world.reset(
        obs.iter()
            .map(|&v| f64::from(v))
            .collect::<Vec<_>>()
            .try_into()
            .unwrap(),
    );
    let saved = env.state();
    assert_eq!(saved.len(), Box2dCartpole::STATE_LEN);
    let mut first = Vec::new();
    for t in 0..30 {
        let a = [((t as f32) * 0.7).sin() * 1.5];
        let tr = env.step(Action::Continuous(&a)).unwrap();
        world.step(FORCE_MAX * f64::from(a[0].clamp(-1.0, 1.0)));
        let w: Vec<f32> = world.observe().iter().map(|&v| v as f32).collect();
        assert_eq!(tr.obs, w);
        first.push(tr.obs);
    }
    env.set_state(&saved).unwrap();
    for (t, expected) in first.iter().enumerate() {
        let a = [((t as f32) * 0.7).sin() * 1.5];
        assert_eq!(&env.step(Action::Continuous(&a)).unwrap().obs, expected);
    }
    assert!(matches!(
        env.set_state(&[0.0; 4]),
        Err(EnvError::StateShape { .. })
    ));
    let mut huge = saved.clone();
    huge[0] = 1e300;
    assert!(matches!(
        env.set_state(&huge),
        Err(EnvError::NonFinite { .. })
    ));
}
