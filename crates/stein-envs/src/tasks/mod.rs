//! The papers' tasks: rllab's cartpole swing-up, cartpole balancing and double
//! pendulum (SVPG), soft Q-learning's multigoal task, a two-route point maze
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

pub mod cartpole_swingup;
pub mod double_pendulum;
pub mod hopper;
pub mod maze;
pub mod multigoal;
mod physics;
pub mod swimmer;

pub use cartpole_swingup::{Cartpole, CartpoleTask};
pub use double_pendulum::DoublePendulum;
pub use hopper::Hopper;
pub use maze::{MazeReward, Route, TwoRouteMaze};
pub use multigoal::MultiGoal;
pub use physics::RewardMode;
pub use swimmer::Swimmer;

use crate::env::Action;
use crate::error::{EnvError, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The RNG every task owns; `reset(Some(seed))` reseeds it.
pub(crate) fn rng_from_seed(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Checks that `action` is a finite continuous action of length `dim` and
/// returns its entries.
pub(crate) fn continuous_action<'a>(
    env: &'static str,
    action: Action<'a>,
    dim: usize,
) -> Result<&'a [f32]> {
    match action {
        Action::Discrete(_) => Err(EnvError::ActionKind {
            env,
            expected: "continuous",
        }),
        Action::Continuous(a) => {
            if a.len() != dim {
                return Err(EnvError::ActionShape {
                    env,
                    expected: dim,
                    got: a.len(),
                });
            }
            if a.iter().any(|v| !v.is_finite()) {
                return Err(EnvError::NonFinite {
                    env,
                    what: "action",
                });
            }
            Ok(a)
        }
    }
}

/// Checks an observation buffer's length.
pub(crate) fn check_obs(env: &'static str, obs: &[f32], dim: usize) -> Result<()> {
    if obs.len() != dim {
        return Err(EnvError::BufferShape {
            what: env,
            expected: dim,
            got: obs.len(),
        });
    }
    Ok(())
}

/// Checks a state given to `set_state`: its length and that it is finite.
pub(crate) fn check_state(env: &'static str, state: &[f64], dim: usize) -> Result<()> {
    if state.len() != dim {
        return Err(EnvError::StateShape {
            env,
            expected: dim,
            got: state.len(),
        });
    }
    if state.iter().any(|v| !v.is_finite()) {
        return Err(EnvError::NonFinite { env, what: "state" });
    }
    Ok(())
}

/// Checks what a step computed before the env commits to it: the new state,
/// the observation and the reward must all be finite (the observation in f32,
/// so a finite f64 state too large for f32 is caught as well).
pub(crate) fn check_step(env: &'static str, state: &[f64], obs: &[f32], reward: f64) -> Result<()> {
    if state.iter().all(|v| v.is_finite())
        && obs.iter().all(|v| v.is_finite())
        && reward.is_finite()
    {
        Ok(())
    } else {
        Err(EnvError::NonFinite {
            env,
            what: "the state, observation or reward after the step",
        })
    }
}

/// The error for a step that needs a reset first.
pub(crate) fn needs_reset(env: &'static str, started: bool) -> EnvError {
    EnvError::NeedsReset {
        env,
        what: if started {
            "the episode has ended"
        } else {
            "step before the first reset"
        },
    }
}

/// Clips a value into `[-1, 1]` (f64).
pub(crate) fn clip_unit(a: f32) -> f64 {
    f64::from(a).clamp(-1.0, 1.0)
}
