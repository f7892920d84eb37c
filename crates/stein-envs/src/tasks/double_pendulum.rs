//! rllab's double pendulum (`DoublePendulumEnv`, the SVPG paper's second hard
//! task): two rigid links hanging from a pin, only the elbow actuated, reward
//! the distance of the tip from the upright position.
//!
//! # Geometry and constants (REFERENCES section 7, rllab `double_pendulum.xml.mako`)
//!
//! | constant | value | source |
//! |---|---|---|
//! | link length `L` | 1 | `link_len = 1` (no noise) |
//! | link width | 0.1, density 5 | the Box2D fixtures |
//! | link mass `m` | 5 * 0.1 * 1 = 0.5 | density x area |
//! | inertia about the centre `I` | m (1^2 + 0.1^2) / 12 = 0.0420833 | Box2D's box inertia (REFERENCES: 0.042083) |
//! | gravity `g` | 10 | pybox2d's default `b2World` gravity `(0, -10)`; the XML sets none (as for the cartpole) |
//! | physics `dt` | 0.01, 2 steps per action | world `timestep="0.01"`, `frame_skip = 2` |
//! | elbow torque | clipped to +-50 | `ctrllimit="-50,50"` on `link_joint_2` |
//! | horizon | 500 | the SVPG experiments' `max_path_length` |
//!
//! Angles are absolute (each link's own Box2D angle), counter-clockwise
//! positive, 0 = hanging straight down (the XML builds both links pointing
//! down from the pin at the origin). rllab's torque control drives the elbow
//! joint's motor at +-1e5 rad/s with the torque limit `|u|`, which is an
//! internal torque: `+u` on link 2 and `-u` on link 1.
//!
//! # Equations (derived here, Lagrangian of two rigid rods)
//!
//! With `lc = L / 2`, link centres `c1 = lc (sin th1, -cos th1)` and
//! `c2 = L (sin th1, -cos th1) + lc (sin th2, -cos th2)`:
//!
//! ```text
//! T = 1/2 (m lc^2 + I + m L^2) w1^2 + 1/2 (m lc^2 + I) w2^2 + m L lc cos(th1 - th2) w1 w2
//! V = -m g lc cos th1 - m g (L cos th1 + lc cos th2)
//! ```
//!
//! and Lagrange's equations with the generalised forces `(-u, +u)`:
//!
//! ```text
//! M11 w1' + M12 w2' + m L lc sin(th1 - th2) w2^2 + m g (lc + L) sin th1 = -u
//! M12 w1' + M22 w2' - m L lc sin(th1 - th2) w1^2 + m g lc sin th2       = +u
//! M11 = m lc^2 + I + m L^2,  M12 = m L lc cos(th1 - th2),  M22 = m lc^2 + I
//! ```
//!
//! solved by Cramer's rule ([`accelerations`]) and integrated like Box2D with
//! semi-implicit Euler (velocities first, then angles) at 0.01 s, twice per
//! action with the torque held ([`integrate`]). Box2D solves the pin joints
//! iteratively, so this reduced model matches rllab closely but not bit for bit.
//!
//! # Observation, reset, reward
//!
//! * Observation `[sin th1, cos th1, w1, sin th2, cos th2, w2]`; state
//!   `[th1, w1, th2, w2]` (f64).
//! * Action in `[-1, 1]` (rllab's `normalize`), torque `u = 50 clip(a, -1, 1)`;
//!   out-of-range actions are clipped.
//! * Reset `th1, th2 ~ N(0, 0.1^2)`, `w1, w2 ~ N(0, 0.01^2)` (drawn in that order).
//! * Reward `-||tip - (0, 2L)||` with the true tip
//!   `L (sin th1 + sin th2, -cos th1 - cos th2)`: 0 when both links point
//!   straight up. rllab's `get_tip_pos` mirrors the tip's x offset of link 2
//!   (it subtracts `L sin th2` where the geometry adds it); this env uses the
//!   true tip, so rewards differ from rllab's when link 2 is tilted.
//! * Never terminates.

use crate::env::{Action, Env, StepInfo};
use crate::error::Result;
use crate::space::Space;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Link length `L` (m).
pub const LINK_LENGTH: f64 = 1.0;
/// Link mass `m` (kg): density 5 on a 1 x 0.1 box.
pub const LINK_MASS: f64 = 0.5;
/// Link inertia about its centre.
pub const LINK_INERTIA: f64 = LINK_MASS * (1.0 + 0.01) / 12.0;
/// Gravity (pybox2d's default world gravity).
pub const GRAVITY: f64 = 10.0;
/// Physics time step.
pub const PHYSICS_DT: f64 = 0.01;
/// Physics steps per action.
pub const FRAME_SKIP: usize = 2;
/// Largest elbow torque; actions in `[-1, 1]` are scaled by it.
pub const TORQUE_MAX: f64 = 50.0;
/// rllab's episode length for this task.
pub const DOUBLE_PENDULUM_HORIZON: usize = 500;

const LC: f64 = LINK_LENGTH / 2.0;

/// Angular accelerations `(w1', w2')` at state `[th1, w1, th2, w2]` with elbow
/// torque `u` (the module's equations).
pub fn accelerations(s: &[f64; 4], u: f64) -> (f64, f64) {
    let (th1, w1, th2, w2) = (s[0], s[1], s[2], s[3]);
    let (m, l, i, g) = (LINK_MASS, LINK_LENGTH, LINK_INERTIA, GRAVITY);
    let (sd, cd) = (th1 - th2).sin_cos();
    let m11 = m * LC * LC + i + m * l * l;
    let m12 = m * l * LC * cd;
    let m22 = m * LC * LC + i;
    let b1 = -u - m * l * LC * sd * w2 * w2 - m * g * (LC + l) * th1.sin();
    let b2 = u + m * l * LC * sd * w1 * w1 - m * g * LC * th2.sin();
    let det = m11 * m22 - m12 * m12;
    ((b1 * m22 - m12 * b2) / det, (m11 * b2 - m12 * b1) / det)
}

/// One semi-implicit Euler step of length `dt` with torque `u`.
pub fn integrate(s: &[f64; 4], u: f64, dt: f64) -> [f64; 4] {
    let (a1, a2) = accelerations(s, u);
    let w1 = s[1] + dt * a1;
    let w2 = s[3] + dt * a2;
    [s[0] + dt * w1, w1, s[2] + dt * w2, w2]
}

/// Total mechanical energy `T + V` (potential zero at the pin's height).
pub fn energy(s: &[f64; 4]) -> f64 {
    let (th1, w1, th2, w2) = (s[0], s[1], s[2], s[3]);
    let (m, l, i, g) = (LINK_MASS, LINK_LENGTH, LINK_INERTIA, GRAVITY);
    let t = 0.5 * (m * LC * LC + i + m * l * l) * w1 * w1
        + 0.5 * (m * LC * LC + i) * w2 * w2
        + m * l * LC * (th1 - th2).cos() * w1 * w2;
    let v = -m * g * LC * th1.cos() - m * g * (l * th1.cos() + LC * th2.cos());
    t + v
}

/// The true tip of link 2.
pub fn tip(s: &[f64; 4]) -> [f64; 2] {
    let (th1, th2) = (s[0], s[2]);
    [
        LINK_LENGTH * (th1.sin() + th2.sin()),
        -LINK_LENGTH * (th1.cos() + th2.cos()),
    ]
}

/// Reward at state `s`: minus the tip's distance from `(0, 2L)`.
pub fn reward(s: &[f64; 4]) -> f64 {
    let t = tip(s);
    -(t[0] * t[0] + (t[1] - 2.0 * LINK_LENGTH).powi(2)).sqrt()
}

/// rllab's double pendulum (see the module docs).
#[derive(Debug, Clone)]
pub struct DoublePendulum {
    state: [f64; 4],
    rng: ChaCha8Rng,
    ready: bool,
    obs_space: Space,
    act_space: Space,
}

impl Default for DoublePendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl DoublePendulum {
    /// A new double pendulum (step after `reset`).
    pub fn new() -> Self {
        let big = f32::INFINITY;
        DoublePendulum {
            state: [0.0; 4],
            rng: super::rng_from_seed(0),
            ready: false,
            obs_space: Space::boxed(
                vec![-1.0, -1.0, -big, -1.0, -1.0, -big],
                vec![1.0, 1.0, big, 1.0, 1.0, big],
            ),
            act_space: Space::uniform_box(1, -1.0, 1.0),
        }
    }

    fn write_obs(&self, obs: &mut [f32]) {
        let [th1, w1, th2, w2] = self.state;
        let (s1, c1) = th1.sin_cos();
        let (s2, c2) = th2.sin_cos();
        for (o, v) in obs.iter_mut().zip([s1, c1, w1, s2, c2, w2]) {
            *o = v as f32;
        }
    }
}

impl Env for DoublePendulum {
    fn name(&self) -> &'static str {
        "RllabDoublePendulum-v0"
    }

    fn observation_space(&self) -> &Space {
        &self.obs_space
    }

    fn action_space(&self) -> &Space {
        &self.act_space
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        super::check_obs(self.name(), obs, 6)?;
        if let Some(seed) = seed {
            self.rng = super::rng_from_seed(seed);
        }
        let mut normal = |sd: f64| sd * self.rng.sample::<f64, _>(StandardNormal);
        let (th1, th2) = (normal(0.1), normal(0.1));
        let (w1, w2) = (normal(0.01), normal(0.01));
        self.state = [th1, w1, th2, w2];
        self.ready = true;
        self.write_obs(obs);
        Ok(())
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        let name = self.name();
        super::check_obs(name, obs, 6)?;
        let a = super::continuous_action(name, action, 1)?;
        if !self.ready {
            return Err(super::needs_reset(name, false));
        }
        let u = TORQUE_MAX * super::clip_unit(a[0]);
        for _ in 0..FRAME_SKIP {
            self.state = integrate(&self.state, u, PHYSICS_DT);
        }
        self.write_obs(obs);
        Ok(StepInfo {
            reward: reward(&self.state),
            terminated: false,
            truncated: false,
        })
    }

    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }

    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        super::check_state(self.name(), state, 4)?;
        self.state.copy_from_slice(state);
        self.ready = true;
        Ok(())
    }

    fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
        super::check_obs(self.name(), obs, 6)?;
        self.write_obs(obs);
        Ok(())
    }
}
