//! Pendulum-v1, as Gymnasium's `pendulum.py` (g = 10).

use super::uniform;
use crate::env::{Action, Env, StepInfo};
#[cfg(any(test, doc))]
use crate::error::EnvError;
use crate::error::Result;
use crate::space::Space;
use crate::validate::{
    begin_classic_step, begin_reset, check_buf, continuous_action, set_array_state,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

const NAME: &str = "Pendulum-v1";
/// Largest |theta_dot| (rad/s); the new velocity is clipped to it.
pub const MAX_SPEED: f64 = 8.0;
/// Largest |torque|; actions are clipped to it.
pub const MAX_TORQUE: f32 = 2.0;
/// Time step (s).
pub const DT: f64 = 0.05;
/// Gravity (Gymnasium's default `g = 10.0`).
pub const G: f64 = 10.0;
/// Mass (kg).
pub const M: f64 = 1.0;
/// Length (m).
pub const L: f64 = 1.0;

/// `((x + pi) mod 2 pi) - pi` with NumPy's floored `%` (the result takes the sign of
/// the divisor, and an exact zero is +0): an angle in `[-pi, pi)`.
pub fn angle_normalize(x: f64) -> f64 {
    let mut r = (x + PI) % TAU;
    if r == 0.0 {
        r = 0.0;
    } else if r < 0.0 {
        r += TAU;
    }
    r - PI
}

/// Pendulum-v1: swing a pendulum up with a bounded torque.
///
/// * State (f64): `[theta, theta_dot]`, `theta = 0` upright; observation
///   `[cos theta, sin theta, theta_dot]` (f32).
/// * `theta_dot' = clip(theta_dot + (3 g / (2 l) sin theta + 3 / (m l^2) u) dt, +-8)`,
///   `theta' = theta + theta_dot' dt`.
/// * Reward `-(angle_normalize(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2)` (before the step).
/// * Actions: `Action::Continuous(&[u])`, **clipped** to `[-2, 2]` as Gymnasium does;
///   non-finite `u` is [`EnvError::NonFinite`]. As in Gymnasium under NumPy 2, `u` is
///   float32 and the terms `3 u` and `0.001 u^2` are computed in float32.
/// * Never terminates; reset draws `theta ~ U(-pi, pi)`, `theta_dot ~ U(-1, 1)`.
#[derive(Debug, Clone)]
pub struct Pendulum {
    state: [f64; 2],
    rng: ChaCha8Rng,
    ready: bool,
    obs_space: Space,
    act_space: Space,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Pendulum {
    /// A new env; its RNG acts as seeded with 0. Call `reset` before stepping.
    pub fn new() -> Self {
        let hs = MAX_SPEED as f32;
        Self {
            state: [0.0; 2],
            rng: ChaCha8Rng::seed_from_u64(0),
            ready: false,
            obs_space: Space::boxed(vec![-1.0, -1.0, -hs], vec![1.0, 1.0, hs]),
            act_space: Space::boxed(vec![-MAX_TORQUE], vec![MAX_TORQUE]),
        }
    }

    /// One step from `s` with torque `u` (clipped): the new state and the reward.
    pub fn dynamics(s: [f64; 2], u: f32) -> ([f64; 2], f64) {
        let [th, thdot] = s;
        let u = u.clamp(-MAX_TORQUE, MAX_TORQUE);
        let th_n = angle_normalize(th);
        let costs = th_n * th_n + 0.1 * (thdot * thdot) + f64::from(0.001f32 * (u * u));
        let accel = 3.0 * G / (2.0 * L) * th.sin() + f64::from((3.0 / (M * L * L)) as f32 * u);
        let newthdot = (thdot + accel * DT).clamp(-MAX_SPEED, MAX_SPEED);
        let newth = th + newthdot * DT;
        ([newth, newthdot], -costs)
    }
}

impl Env for Pendulum {
    fn name(&self) -> &'static str {
        NAME
    }

    fn observation_space(&self) -> &Space {
        &self.obs_space
    }

    fn action_space(&self) -> &Space {
        &self.act_space
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        begin_reset("Pendulum-v1 observation", obs, 3, &mut self.rng, seed)?;
        self.state[0] = uniform(&mut self.rng, -PI, PI);
        self.state[1] = uniform(&mut self.rng, -1.0, 1.0);
        self.ready = true;
        self.observe_into(obs)
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        let u = continuous_action(NAME, action, 1)?[0];
        begin_classic_step(
            NAME,
            "Pendulum-v1 observation",
            obs,
            3,
            self.ready,
            "step before reset",
        )?;
        let (state, reward) = Self::dynamics(self.state, u);
        self.state = state;
        self.observe_into(obs)?;
        Ok(StepInfo {
            reward,
            terminated: false,
            truncated: false,
        })
    }

    fn state(&self) -> Vec<f64> {
        self.state.to_vec()
    }

    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        set_array_state(NAME, &mut self.state, state)?;
        self.ready = true;
        Ok(())
    }

    fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
        check_buf("Pendulum-v1 observation", obs, 3)?;
        let [th, thdot] = self.state;
        obs[0] = th.cos() as f32;
        obs[1] = th.sin() as f32;
        obs[2] = thdot as f32;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_normalize_wraps_like_numpy() {
        assert_eq!(angle_normalize(0.0), 0.0);
        assert_eq!(angle_normalize(PI), -PI);
        assert!((angle_normalize(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((angle_normalize(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert!((angle_normalize(7.0) - (7.0 - TAU)).abs() < 1e-12);
        for k in -20..20 {
            let x = 0.37 * f64::from(k);
            let y = angle_normalize(x);
            assert!((-PI..PI).contains(&y), "{x} -> {y}");
            assert!(((x - y) / TAU - ((x - y) / TAU).round()).abs() < 1e-9);
        }
    }

    #[test]
    fn one_step_by_hand() {
        let mut env = Pendulum::new();
        env.set_state(&[0.5, -0.25]).unwrap();
        let t = env.step(Action::Continuous(&[1.5])).unwrap();
        let thdot = -0.25 + (15.0 * 0.5f64.sin() + 4.5) * 0.05;
        let th = 0.5 + thdot * 0.05;
        let s = env.state();
        assert!((s[0] - th).abs() < 1e-12 && (s[1] - thdot).abs() < 1e-12);
        let cost = 0.25 + 0.1 * 0.0625 + 0.001 * 2.25;
        assert!((t.reward + cost).abs() < 1e-9, "{}", t.reward);
        assert_eq!(t.obs, vec![th.cos() as f32, th.sin() as f32, thdot as f32]);
        assert!(!t.terminated && !t.truncated);
    }

    #[test]
    fn torque_and_velocity_are_clipped() {
        let mut env = Pendulum::new();
        // Torque 5 acts as 2, including in the reward.
        env.set_state(&[0.0, 0.0]).unwrap();
        let big = env.step(Action::Continuous(&[5.0])).unwrap();
        env.set_state(&[0.0, 0.0]).unwrap();
        let two = env.step(Action::Continuous(&[2.0])).unwrap();
        assert_eq!(big, two);
        assert!((two.reward + 0.004).abs() < 1e-9);
        // From theta_dot = 7.9 at theta = pi/2 the velocity would exceed 8.
        env.set_state(&[PI / 2.0, 7.9]).unwrap();
        env.step(Action::Continuous(&[2.0])).unwrap();
        let s = env.state();
        assert_eq!(s[1], 8.0);
        assert_eq!(s[0], PI / 2.0 + 8.0 * 0.05);
        env.set_state(&[-PI / 2.0, -7.9]).unwrap();
        env.step(Action::Continuous(&[-2.0])).unwrap();
        assert_eq!(env.state()[1], -8.0);
    }

    #[test]
    fn upright_at_rest_stays_with_zero_reward() {
        let mut env = Pendulum::new();
        env.set_state(&[0.0, 0.0]).unwrap();
        let t = env.step(Action::Continuous(&[0.0])).unwrap();
        assert_eq!(t.reward, 0.0);
        assert_eq!(env.state(), vec![0.0, 0.0]);
    }

    #[test]
    fn bad_actions_are_errors() {
        let mut env = Pendulum::new();
        env.reset(Some(1)).unwrap();
        assert!(matches!(
            env.step(Action::Continuous(&[f32::NAN])),
            Err(EnvError::NonFinite { .. })
        ));
        assert!(matches!(
            env.step(Action::Continuous(&[f32::INFINITY])),
            Err(EnvError::NonFinite { .. })
        ));
        assert!(matches!(
            env.step(Action::Continuous(&[0.0, 0.0])),
            Err(EnvError::ActionShape { .. })
        ));
        assert!(matches!(
            env.step(Action::Discrete(0)),
            Err(EnvError::ActionKind { .. })
        ));
        let o = env.reset(Some(1)).unwrap();
        assert!(env.observation_space().contains(&o));
        assert!(o[2].abs() <= 1.0);
    }
}
