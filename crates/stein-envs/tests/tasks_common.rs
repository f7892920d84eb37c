//! Contract tests over every task env: same seed same trajectory (bit for
//! bit), exact `set_state(state())` round trips into a fresh env, typed errors.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stein_envs::tasks::{
    Cartpole, DoublePendulum, Hopper, MazeReward, MultiGoal, RewardMode, Swimmer, TwoRouteMaze,
};
use stein_envs::{Action, Env, EnvError};

type Maker = Box<dyn Fn() -> Box<dyn Env>>;
/// `(index, value)` edits to a state.
type Edits = Vec<(usize, f64)>;

/// Every task env's constructor and action dimension.
fn all() -> Vec<(Maker, usize)> {
    vec![
        (
            Box::new(|| Box::new(Cartpole::swingup()) as Box<dyn Env>),
            1,
        ),
        (
            Box::new(|| Box::new(Cartpole::swingup_box2d()) as Box<dyn Env>),
            1,
        ),
        (
            Box::new(|| Box::new(Cartpole::balance()) as Box<dyn Env>),
            1,
        ),
        (
            Box::new(|| Box::new(DoublePendulum::new()) as Box<dyn Env>),
            1,
        ),
        (Box::new(|| Box::new(MultiGoal::new()) as Box<dyn Env>), 2),
        (
            Box::new(|| Box::new(TwoRouteMaze::new(MazeReward::Sparse)) as Box<dyn Env>),
            2,
        ),
        (
            Box::new(|| Box::new(TwoRouteMaze::new(MazeReward::Dense)) as Box<dyn Env>),
            2,
        ),
        (
            Box::new(|| Box::new(Swimmer::new(RewardMode::Dense)) as Box<dyn Env>),
            2,
        ),
        (
            Box::new(|| Box::new(Swimmer::new(RewardMode::Episodic)) as Box<dyn Env>),
            2,
        ),
        (
            Box::new(|| Box::new(Hopper::new(RewardMode::Dense)) as Box<dyn Env>),
            3,
        ),
        (
            Box::new(|| Box::new(Hopper::new(RewardMode::Episodic)) as Box<dyn Env>),
            3,
        ),
    ]
}

/// Observations' bits, rewards' bits and flags of a rollout with seeded
/// random actions in [-1.2, 1.2] (a little outside the box, to exercise
/// clipping), resetting after termination.
fn rollout(env: &mut dyn Env, seed: u64, dim: usize, steps: usize) -> Vec<(Vec<u32>, u64, bool)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xabc);
    let obs = env.reset(Some(seed)).unwrap();
    let mut out = vec![(obs.iter().map(|v| v.to_bits()).collect(), 0, false)];
    for _ in 0..steps {
        let a: Vec<f32> = (0..dim).map(|_| rng.random_range(-1.2f32..1.2)).collect();
        let t = env.step(Action::Continuous(&a)).unwrap();
        assert!(
            env.observation_space().contains(&t.obs),
            "{}: {:?}",
            env.name(),
            t.obs
        );
        assert!(!t.truncated, "raw envs never truncate");
        out.push((
            t.obs.iter().map(|v| v.to_bits()).collect(),
            t.reward.to_bits(),
            t.terminated,
        ));
        if t.terminated {
            env.reset(None).unwrap();
        }
    }
    out
}

#[test]
fn same_seed_same_trajectory() {
    for (make, dim) in all() {
        let (mut a, mut b) = (make(), make());
        let ra = rollout(a.as_mut(), 17, dim, 60);
        let rb = rollout(b.as_mut(), 17, dim, 60);
        assert_eq!(ra, rb, "{}", a.name());
        let rc = rollout(b.as_mut(), 18, dim, 60);
        assert_ne!(
            ra,
            rc,
            "{}: seeds 17 and 18 gave the same trajectory",
            a.name()
        );
        // A new env draws as if seeded with 0.
        let (mut c, mut d) = (make(), make());
        assert_eq!(
            c.reset(None).unwrap(),
            d.reset(Some(0)).unwrap(),
            "{}",
            c.name()
        );
    }
}

#[test]
fn set_state_round_trip_reproduces_the_next_steps_exactly() {
    for (make, dim) in all() {
        let mut a = make();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        a.reset(Some(3)).unwrap();
        for _ in 0..15 {
            let act: Vec<f32> = (0..dim).map(|_| rng.random_range(-0.5f32..0.5)).collect();
            if a.step(Action::Continuous(&act)).unwrap().terminated {
                a.reset(None).unwrap();
            }
        }
        let s = a.state();
        let mut b = make();
        b.set_state(&s).unwrap();
        assert_eq!(b.state(), s, "{}", a.name());
        let (mut oa, mut ob) = (
            vec![0.0; a.observation_space().flat_dim()],
            vec![0.0; b.observation_space().flat_dim()],
        );
        a.observe_into(&mut oa).unwrap();
        b.observe_into(&mut ob).unwrap();
        assert_eq!(oa, ob, "{}", a.name());
        for _ in 0..10 {
            let act: Vec<f32> = (0..dim).map(|_| rng.random_range(-0.5f32..0.5)).collect();
            let ta = a.step(Action::Continuous(&act));
            let tb = b.step(Action::Continuous(&act));
            assert_eq!(ta, tb, "{}", a.name());
            if ta.map(|t| t.terminated).unwrap_or(true) {
                break;
            }
        }
    }
}

#[test]
fn typed_errors() {
    for (make, dim) in all() {
        let mut env = make();
        let name = env.name();
        let zeros = vec![0.0f32; dim];
        assert!(
            matches!(
                env.step(Action::Continuous(&zeros)),
                Err(EnvError::NeedsReset { .. })
            ),
            "{name}"
        );
        env.reset(Some(1)).unwrap();
        let mut nan = zeros.clone();
        nan[0] = f32::NAN;
        assert!(
            matches!(
                env.step(Action::Continuous(&nan)),
                Err(EnvError::NonFinite { .. })
            ),
            "{name}"
        );
        nan[0] = f32::INFINITY;
        assert!(
            matches!(
                env.step(Action::Continuous(&nan)),
                Err(EnvError::NonFinite { .. })
            ),
            "{name}"
        );
        assert!(
            matches!(
                env.step(Action::Continuous(&[0.0; 5])),
                Err(EnvError::ActionShape { .. })
            ),
            "{name}"
        );
        assert!(
            matches!(
                env.step(Action::Discrete(0)),
                Err(EnvError::ActionKind { .. })
            ),
            "{name}"
        );
        let mut short = vec![0.0f32; 1];
        assert!(
            matches!(
                env.step_into(Action::Continuous(&zeros), &mut short),
                Err(EnvError::BufferShape { .. })
            ),
            "{name}"
        );
        let n = env.state().len();
        assert!(
            matches!(
                env.set_state(&vec![0.0; n + 1]),
                Err(EnvError::StateShape { .. })
            ),
            "{name}"
        );
        let mut bad = env.state();
        bad[0] = f64::NAN;
        assert!(
            matches!(env.set_state(&bad), Err(EnvError::NonFinite { .. })),
            "{name}"
        );
        // Errors leave the env usable.
        env.step(Action::Continuous(&zeros)).unwrap();
    }
}

#[test]
fn steps_that_overflow_are_non_finite_errors_and_change_nothing() {
    // Extreme but finite states given to set_state, per env: (index, value).
    let cases: Vec<(Box<dyn Env>, Edits)> = vec![
        (
            Box::new(DoublePendulum::new()),
            vec![(1, f64::MAX), (3, f64::MAX)],
        ),
        (Box::new(Cartpole::swingup()), vec![(3, 1e200)]),
        (
            Box::new(TwoRouteMaze::new(MazeReward::Dense)),
            vec![(0, 1e300), (1, -1e300)],
        ),
        (Box::new(Swimmer::new(RewardMode::Dense)), vec![(0, 1e39)]),
        (Box::new(Hopper::new(RewardMode::Episodic)), vec![(0, 1e39)]),
    ];
    for (mut env, edits) in cases {
        let name = env.name();
        env.reset(Some(1)).unwrap();
        let mut s = env.state();
        for (i, v) in edits {
            s[i] = v;
        }
        env.set_state(&s).unwrap();
        let dim = env.action_space().flat_dim();
        let mut obs = vec![7.0f32; env.observation_space().flat_dim()];
        let r = env.step_into(Action::Continuous(&vec![1.0; dim]), &mut obs);
        assert!(
            matches!(r, Err(EnvError::NonFinite { .. })),
            "{name}: {r:?}"
        );
        assert!(obs.iter().all(|&v| v == 7.0), "{name}: buffer changed");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&env.state()), bits(&s), "{name}: state changed");
        env.reset(Some(1)).unwrap();
        env.step(Action::Continuous(&vec![0.5; dim])).unwrap();
    }
}
