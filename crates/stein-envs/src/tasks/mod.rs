//! The papers' tasks: rllab's cartpole swing-up, cartpole balancing, double
//! pendulum and mountain car (SVPG), soft Q-learning's multigoal task, a two-route point maze
//! (SIDP's diversity experiments) and two rapier2d physics tasks, a viscous
//! swimmer and a planar hopper (dense and episodic reward).
//!
//! Every env here is raw: it never truncates. Each module exports its horizon
//! as a `pub const ..._HORIZON` for the registry's `TimeLimit`.
//!
//! Conventions shared by all of them:
//! * a new env behaves as if `reset(Some(0))` had been called for its RNG, but
//!   stepping before the first `reset` (or `set_state`) is
//!   [`EnvError::NeedsReset`]; so is stepping after termination;
//! * `set_state` accepts any finite state of the right length and makes the env
//!   steppable again (it clears the "needs reset" flag);
//! * non-finite actions are [`EnvError::NonFinite`]; out-of-range continuous
//!   actions are clipped (each module says how);
//! * no env emits a non-finite observation, reward or state: a step that would
//!   (reachable from extreme states given to `set_state`) is
//!   [`EnvError::NonFinite`] instead;
//! * a step that returns an error changes neither the env nor the caller's
//!   observation buffer.

pub mod box2d;
pub mod cartpole_swingup;
pub mod double_pendulum;
pub mod hopper;
pub mod maze;
pub mod mountain_car;
pub mod multigoal;
mod physics;
pub mod swimmer;

pub use cartpole_swingup::{Box2dCartpole, Cartpole, CartpoleDynamics, CartpoleTask};
pub use double_pendulum::DoublePendulum;
pub use hopper::Hopper;
pub use maze::{MazeReward, Route, TwoRouteMaze};
pub use mountain_car::RllabMountainCar;
pub use multigoal::MultiGoal;
pub use physics::RewardMode;
pub use swimmer::Swimmer;

use crate::env::{Action, StepInfo};
#[cfg(doc)]
use crate::error::EnvError;
use crate::error::Result;
use crate::validate;

/// Clips a value into `[-1, 1]` (f64).
pub(crate) fn clip_unit(a: f32) -> f64 {
    f64::from(a).clamp(-1.0, 1.0)
}

/// The step of a task whose observation is its state and whose one action is
/// a force, `force_max` times the action clipped to `[-1, 1]` (the cartpoles
/// and the mountain car): `dynamics` maps the state and the force to the next
/// state, the reward and whether the episode ended. On an error neither the
/// state nor `obs` changes.
#[allow(clippy::too_many_arguments)]
pub(crate) fn step_force_task<const N: usize>(
    name: &'static str,
    state: &mut [f64; N],
    (ready, started): (&mut bool, bool),
    action: Action<'_>,
    obs: &mut [f32],
    force_max: f64,
    dynamics: impl FnOnce(&[f64; N], f64) -> ([f64; N], f64, bool),
) -> Result<StepInfo> {
    let a = validate::begin_task_step(name, obs, N, action, 1, (*ready, started))?;
    let (next, reward, terminated) = dynamics(state, force_max * clip_unit(a[0]));
    let out = next.map(|v| v as f32);
    validate::check_step(name, &next, &out, reward)?;
    *state = next;
    obs.copy_from_slice(&out);
    *ready = !terminated;
    Ok(StepInfo {
        reward,
        terminated,
        truncated: false,
    })
}
