//! The registry: names to constructors, as Gymnasium's `gym.make`.
//!
//! [`REGISTRY`] is a table of [`EnvSpec`]s, one line per env; [`make`] builds the raw
//! env and wraps it in a [`TimeLimit`] with the spec's `max_episode_steps` (as
//! `gym.make` does), [`make_raw`] builds it bare.

use crate::classic::{Acrobot, CartPole, MountainCarContinuous, Pendulum};
use crate::env::Env;
use crate::error::{EnvError, Result};
use crate::tasks::cartpole_swingup::CARTPOLE_HORIZON;
use crate::tasks::double_pendulum::DOUBLE_PENDULUM_HORIZON;
use crate::tasks::hopper::HOPPER_HORIZON;
use crate::tasks::maze::MAZE_HORIZON;
use crate::tasks::mountain_car::MOUNTAIN_CAR_HORIZON;
use crate::tasks::multigoal::MULTIGOAL_HORIZON;
use crate::tasks::swimmer::SWIMMER_HORIZON;
use crate::tasks::{
    Cartpole, DoublePendulum, Hopper, MazeReward, MultiGoal, RllabMountainCar, Swimmer,
    TwoRouteMaze,
};
use crate::wrappers::TimeLimit;

/// Builds a raw env.
pub type Constructor = fn() -> Box<dyn Env>;

/// One registered env.
#[derive(Debug, Clone, Copy)]
pub struct EnvSpec {
    /// The name `make` takes, e.g. `"CartPole-v1"`.
    pub name: &'static str,
    /// Time limit `make` applies (Gymnasium's `max_episode_steps`); `None`: no limit.
    pub max_episode_steps: Option<usize>,
    /// Builds the raw env (no wrappers).
    pub constructor: Constructor,
}

impl EnvSpec {
    /// A table entry.
    pub const fn new(
        name: &'static str,
        max_episode_steps: Option<usize>,
        constructor: Constructor,
    ) -> Self {
        Self {
            name,
            max_episode_steps,
            constructor,
        }
    }

    /// The env with its time limit, as [`make`] returns it.
    pub fn make(&self) -> Result<Box<dyn Env>> {
        let env = (self.constructor)();
        match self.max_episode_steps {
            Some(n) => Ok(Box::new(TimeLimit::new(env, n)?)),
            None => Ok(env),
        }
    }
}

/// Every registered env: one line each.
pub static REGISTRY: &[EnvSpec] = &[
    EnvSpec::new("CartPole-v1", Some(500), || Box::new(CartPole::new())),
    EnvSpec::new("Pendulum-v1", Some(200), || Box::new(Pendulum::new())),
    EnvSpec::new("MountainCarContinuous-v0", Some(999), || {
        Box::new(MountainCarContinuous::new())
    }),
    EnvSpec::new("Acrobot-v1", Some(500), || Box::new(Acrobot::new())),
    // The papers' tasks; their horizons are the tasks' own (rllab's max_path_length,
    // soft Q-learning's 30 steps, Gymnasium's 1000 for the MuJoCo-like tasks).
    EnvSpec::new("RllabCartpoleSwingup-v0", Some(CARTPOLE_HORIZON), || {
        Box::new(Cartpole::swingup())
    }),
    EnvSpec::new(
        "RllabCartpoleSwingupBox2d-v0",
        Some(CARTPOLE_HORIZON),
        || Box::new(Cartpole::swingup_box2d()),
    ),
    EnvSpec::new("RllabCartpole-v0", Some(CARTPOLE_HORIZON), || {
        Box::new(Cartpole::balance())
    }),
    EnvSpec::new("RllabMountainCar-v0", Some(MOUNTAIN_CAR_HORIZON), || {
        Box::new(RllabMountainCar::new())
    }),
    EnvSpec::new(
        "RllabDoublePendulum-v0",
        Some(DOUBLE_PENDULUM_HORIZON),
        || Box::new(DoublePendulum::new()),
    ),
    EnvSpec::new("MultiGoal-v0", Some(MULTIGOAL_HORIZON), || {
        Box::new(MultiGoal::new())
    }),
    EnvSpec::new("TwoRouteMaze-v0", Some(MAZE_HORIZON), || {
        Box::new(TwoRouteMaze::new(MazeReward::Sparse))
    }),
    EnvSpec::new("TwoRouteMazeDense-v0", Some(MAZE_HORIZON), || {
        Box::new(TwoRouteMaze::new(MazeReward::Dense))
    }),
    EnvSpec::new("Swimmer2d-v0", Some(SWIMMER_HORIZON), || {
        Box::new(Swimmer::dense())
    }),
    EnvSpec::new("Swimmer2dEpisodic-v0", Some(SWIMMER_HORIZON), || {
        Box::new(Swimmer::episodic())
    }),
    EnvSpec::new("Hopper2d-v0", Some(HOPPER_HORIZON), || {
        Box::new(Hopper::dense())
    }),
    EnvSpec::new("Hopper2dEpisodic-v0", Some(HOPPER_HORIZON), || {
        Box::new(Hopper::episodic())
    }),
];

/// The registered names, in table order.
pub fn registered() -> Vec<&'static str> {
    REGISTRY.iter().map(|s| s.name).collect()
}

/// The spec registered under `name`, or [`EnvError::UnknownEnv`] listing the known names.
pub fn spec(name: &str) -> Result<&'static EnvSpec> {
    REGISTRY
        .iter()
        .find(|s| s.name == name)
        .ok_or_else(|| EnvError::UnknownEnv {
            name: name.to_string(),
            known: registered().join(", "),
        })
}

/// Builds the env registered under `name` with its time limit (as `gym.make`).
///
/// ```
/// use stein_envs::{registry, Action, Env};
/// let mut env = registry::make("CartPole-v1")?;
/// let obs = env.reset(Some(42))?;
/// assert_eq!(obs.len(), 4);
/// let t = env.step(Action::Discrete(1))?;
/// assert_eq!(t.reward, 1.0);
/// assert!(registry::make("CartPole-v9").is_err());
/// # Ok::<(), stein_envs::EnvError>(())
/// ```
pub fn make(name: &str) -> Result<Box<dyn Env>> {
    spec(name)?.make()
}

/// Builds the env registered under `name` without any wrapper.
pub fn make_raw(name: &str) -> Result<Box<dyn Env>> {
    Ok((spec(name)?.constructor)())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_match_the_envs() {
        let names = registered();
        for (i, n) in names.iter().enumerate() {
            assert!(!names[..i].contains(n), "{n} registered twice");
            assert_eq!(make(n).unwrap().name(), *n);
        }
    }

    #[test]
    fn unknown_names_list_the_known_ones() {
        match make("Nope-v0") {
            Err(EnvError::UnknownEnv { name, known }) => {
                assert_eq!(name, "Nope-v0");
                for n in registered() {
                    assert!(known.contains(n));
                }
            }
            Err(e) => panic!("wrong error {e}"),
            Ok(_) => panic!("made an unknown env"),
        }
    }

    #[test]
    fn gymnasium_time_limits() {
        for (name, limit) in [
            ("CartPole-v1", 500),
            ("Pendulum-v1", 200),
            ("MountainCarContinuous-v0", 999),
            ("Acrobot-v1", 500),
        ] {
            assert_eq!(spec(name).unwrap().max_episode_steps, Some(limit));
        }
        // Pendulum never terminates: the limit truncates on step 200 exactly.
        let mut env = make("Pendulum-v1").unwrap();
        env.reset(Some(0)).unwrap();
        for i in 1..=200 {
            let t = env.step(crate::Action::Continuous(&[0.0])).unwrap();
            assert_eq!(t.truncated, i == 200);
            assert!(!t.terminated);
        }
        assert!(matches!(
            env.step(crate::Action::Continuous(&[0.0])),
            Err(EnvError::NeedsReset { .. })
        ));
        env.reset(None).unwrap();
        assert!(
            !env.step(crate::Action::Continuous(&[0.0]))
                .unwrap()
                .truncated
        );
    }
}
