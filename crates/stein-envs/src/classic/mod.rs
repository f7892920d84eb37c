//! Gymnasium's classic-control environments, step for step.
//!
//! Each env mirrors the Python source of Gymnasium 1.x (checked against 1.4.0 with
//! NumPy 2.4), including the places where NumPy's type rules compute in float32:
//!
//! | env | state | actions | out of range |
//! |-----|-------|---------|--------------|
//! | [`CartPole`] (`CartPole-v1`) | f64 `[x, x_dot, theta, theta_dot]` | `Discrete(2)` | [`EnvError::InvalidAction`] |
//! | [`Pendulum`] (`Pendulum-v1`) | f64 `[theta, theta_dot]` | `Box([-2], [2])` | clipped, as Gymnasium |
//! | [`MountainCarContinuous`] (`MountainCarContinuous-v0`) | `[position, velocity]`, float32 values after a step | `Box([-1], [1])` | clipped (the reward uses the raw action, as Gymnasium) |
//! | [`Acrobot`] (`Acrobot-v1`) | f64 `[theta1, theta2, w1, w2]` (float32 values after reset) | `Discrete(3)` | [`EnvError::InvalidAction`] |
//!
//! Common behaviour:
//! * Each env owns a [`ChaCha8Rng`], reseeded by `reset(Some(seed))`; a new env
//!   behaves as if seeded with 0. The draws are not numpy's, so Gymnasium's initial
//!   states for a seed are not reproduced; everything after the initial state is.
//! * Non-finite actions give [`EnvError::NonFinite`]; an action of the wrong kind
//!   [`EnvError::ActionKind`]; of the wrong length [`EnvError::ActionShape`].
//! * `step` before the first `reset` (or `set_state`), or after `terminated` without a
//!   reset, gives [`EnvError::NeedsReset`] (Gymnasium's order enforcing; Gymnasium
//!   itself only warns on the latter).
//! * `set_state` accepts any finite state of the right length and makes the env
//!   ready to step from it (as assigning `env.unwrapped.state` in Gymnasium).
//! * Raw envs never truncate; [`crate::registry::make`] adds the time limit.

pub mod acrobot;
pub mod cartpole;
pub mod mountain_car;
pub mod pendulum;

pub use acrobot::Acrobot;
pub use cartpole::CartPole;
pub use mountain_car::MountainCarContinuous;
pub use pendulum::Pendulum;

#[cfg(doc)]
use crate::error::EnvError;
#[cfg(doc)]
use rand_chacha::ChaCha8Rng;

use rand::Rng;

/// A draw from U[low, high) the way numpy's `uniform` forms it: `low + (high - low) * u`.
pub(crate) fn uniform<R: Rng + ?Sized>(rng: &mut R, low: f64, high: f64) -> f64 {
    low + (high - low) * rng.random::<f64>()
}
