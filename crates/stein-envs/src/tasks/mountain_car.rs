//! rllab's mountain car (the SVPG paper's second easy task; Liu et al. 2017,
//! section 5), on a reduced one-coordinate model.
//!
//! # Model
//!
//! rllab simulates a Box2D box (the cart) pushed sideways along a static chain
//! shaped as a sine (rllab's `mountain_car.xml.mako` and its `sine_chain`
//! fixture: the chain's points `(0.02 i, sin((i / 100 - 0.5) pi))` for `i` in
//! `-100..=100`, on a body at height 1). That is the track
//!
//! ```text
//! h(x) = 1 - cos(pi x / 2),   |x| <= 2
//! ```
//!
//! with its valley at `x = 0` and crests of height 2 at `x = +-2`. Here the cart
//! is a bead on that curve: with the horizontal force `F` as the generalised
//! force of `x`, the Lagrangian `1/2 m (1 + h'^2) xd^2 - m g h` gives
//!
//! ```text
//! xdd = (F / m - h' (g + h'' xd^2)) / (1 + h'^2)
//! ```
//!
//! integrated like Box2D (semi-implicit Euler: velocity first, then position
//! with the new velocity), one physics step of 0.05 s per action.
//!
//! # Constants and their sources (rllab's `mountain_car.xml.mako`, Box2D)
//!
//! | constant | value | source |
//! |---|---|---|
//! | cart mass | 0.4 | box 0.4 x 0.2 (half-extents 0.2, 0.1), density 5 |
//! | force | `[-1, 1]` N, horizontal | the control's `ctrllimit` |
//! | gravity | 10 | pybox2d's default world gravity (the file sets none) |
//! | time step | 0.05 s | the world's `timestep` |
//! | goal | `x >= 0.6` | `goal_cart_pos` |
//! | track ends | `|x| >= 2` | `max_cart_pos` |
//! | horizon | 500 | the SVPG authors' `max_path_length` |
//!
//! # Reward, termination, reset
//!
//! Each step pays `-1 + y` with `y` the cart's height (rllab's `height_bonus`
//! of 1 times the box's centre height), so the fastest way to the goal earns
//! the most. Here `y = h(x) + 0.1`, the box's centre half its height above the
//! track. The episode ends at the goal or at either end of the track. Reset
//! puts the cart at rest at the valley's bottom and then gives it a velocity
//! `xd ~ U(-1, 1)`, as rllab's reset does. Observations are `[x, xd]`.
//!
//! # Differences from rllab's Box2D world
//!
//! * Box2D's box touches the chain at its corners and tilts with the slope; the
//!   bead has no width, so its height and its path along the track differ from
//!   the box's by up to about the box's half-width times the slope.
//! * The chain's friction of 0.0005 is left out.
//! * rllab's reset sets only the horizontal velocity of a box resting in the
//!   valley; the bead's velocity is along the track, whose slope there is 0.

use crate::env::{Action, Env, StepInfo};
use crate::error::Result;
use crate::space::Space;
use crate::validate;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

/// The cart's mass (kg).
pub const CART_MASS: f64 = 0.4;
/// The largest horizontal force (N); actions in `[-1, 1]` scale to it.
pub const FORCE_MAX: f64 = 1.0;
/// Gravity (m/s^2).
pub const GRAVITY: f64 = 10.0;
/// Seconds per step.
pub const DT: f64 = 0.05;
/// The episode ends once `x >= GOAL_X`.
pub const GOAL_X: f64 = 0.6;
/// The episode ends once `|x| >= TRACK_END`.
pub const TRACK_END: f64 = 2.0;
/// The box's centre sits this far above the track.
pub const CART_HALF_HEIGHT: f64 = 0.1;
/// Steps per episode (the SVPG authors' `max_path_length`).
pub const MOUNTAIN_CAR_HORIZON: usize = 500;

/// The track's height `h(x) = 1 - cos(pi x / 2)` and its first two derivatives.
pub fn track(x: f64) -> (f64, f64, f64) {
    let (sin, cos) = (0.5 * PI * x).sin_cos();
    (1.0 - cos, 0.5 * PI * sin, 0.25 * PI * PI * cos)
}

/// `xdd` of a bead of mass [`CART_MASS`] on the track under the horizontal
/// force `force`.
pub fn acceleration(x: f64, xd: f64, force: f64) -> f64 {
    let (_, d1, d2) = track(x);
    (force / CART_MASS - d1 * (GRAVITY + d2 * xd * xd)) / (1.0 + d1 * d1)
}

/// One semi-implicit Euler step of length `dt` from `[x, xd]`.
pub fn integrate(s: &[f64; 2], force: f64, dt: f64) -> [f64; 2] {
    let xd = s[1] + dt * acceleration(s[0], s[1], force);
    [s[0] + dt * xd, xd]
}

/// Kinetic plus potential energy of the bead (conserved without force as
/// `dt -> 0`).
pub fn energy(s: &[f64; 2]) -> f64 {
    let (h, d1, _) = track(s[0]);
    0.5 * CART_MASS * (1.0 + d1 * d1) * s[1] * s[1] + CART_MASS * GRAVITY * h
}

/// Whether the episode is over at `[x, xd]`.
pub fn is_done(s: &[f64; 2]) -> bool {
    s[0] >= GOAL_X || s[0].abs() >= TRACK_END
}

/// The reward after a step that ended at `[x, xd]`: `-1 + y`.
pub fn reward(s: &[f64; 2]) -> f64 {
    -1.0 + track(s[0]).0 + CART_HALF_HEIGHT
}

/// rllab's `MountainCarEnv` (see the module docs).
#[derive(Debug, Clone)]
pub struct RllabMountainCar {
    state: [f64; 2],
    rng: ChaCha8Rng,
    ready: bool,
    started: bool,
    obs_space: Space,
    act_space: Space,
}

impl Default for RllabMountainCar {
    fn default() -> Self {
        Self::new()
    }
}

impl RllabMountainCar {
    pub fn new() -> Self {
        RllabMountainCar {
            state: [0.0; 2],
            rng: validate::rng_from_seed(0),
            ready: false,
            started: false,
            obs_space: Space::uniform_box(2, f32::NEG_INFINITY, f32::INFINITY),
            act_space: Space::uniform_box(1, -1.0, 1.0),
        }
    }

    fn write_obs(&self, obs: &mut [f32]) {
        for (o, s) in obs.iter_mut().zip(self.state) {
            *o = s as f32;
        }
    }
}

impl Env for RllabMountainCar {
    fn name(&self) -> &'static str {
        "RllabMountainCar-v0"
    }

    fn observation_space(&self) -> &Space {
        &self.obs_space
    }

    fn action_space(&self) -> &Space {
        &self.act_space
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        validate::begin_reset(self.name(), obs, 2, &mut self.rng, seed)?;
        self.state = [0.0, self.rng.random_range(-1.0..1.0)];
        self.ready = true;
        self.started = true;
        self.write_obs(obs);
        Ok(())
    }

    /// Actions are clipped to `[-1, 1]` and scaled to [`FORCE_MAX`].
    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        let flags = (&mut self.ready, self.started);
        let name = "RllabMountainCar-v0";
        super::step_force_task(
            name,
            &mut self.state,
            flags,
            action,
            obs,
            FORCE_MAX,
            |s, f| {
                let next = integrate(s, f, DT);
                (next, reward(&next), is_done(&next))
            },
        )
    }

    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }

    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        validate::set_array_state(self.name(), &mut self.state, state)?;
        self.ready = true;
        self.started = true;
        Ok(())
    }

    fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
        validate::check_buf(self.name(), obs, 2)?;
        self.write_obs(obs);
        Ok(())
    }
}
