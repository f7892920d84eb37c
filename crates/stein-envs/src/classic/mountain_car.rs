//! MountainCarContinuous-v0, as Gymnasium's `continuous_mountain_car.py`.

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

const NAME: &str = "MountainCarContinuous-v0";
/// Action bounds (the force is clipped to them).
pub const MIN_ACTION: f32 = -1.0;
/// Action bounds (the force is clipped to them).
pub const MAX_ACTION: f32 = 1.0;
/// Left wall (position is clipped to it and the velocity zeroed there).
pub const MIN_POSITION: f64 = -1.2;
/// Right bound of the position.
pub const MAX_POSITION: f64 = 0.6;
/// Largest |velocity|.
pub const MAX_SPEED: f64 = 0.07;
/// The episode terminates at `position >= 0.45` with `velocity >= 0`.
pub const GOAL_POSITION: f64 = 0.45;
/// Goal velocity (Gymnasium's default 0).
pub const GOAL_VELOCITY: f64 = 0.0;
/// Force multiplier.
pub const POWER: f64 = 0.0015;

/// MountainCarContinuous-v0: drive an underpowered car up the right hill.
///
/// * State `[position, velocity]`; observation the same in f32.
/// * `v += 0.0015 f - 0.0025 cos(3 x)`, clipped to `+-0.07`; `x += v`, clipped to
///   `[-1.2, 0.6]`; `v = 0` when `x` sits on the left wall moving left.
/// * Reward `-0.1 a^2` per step (the **raw** action, as Gymnasium), `+100` on reaching
///   the goal; terminates at `x >= 0.45` with `v >= 0`.
/// * Actions: `Action::Continuous(&[a])`; the force is **clipped** to `[-1, 1]` as
///   Gymnasium does; non-finite `a` is [`EnvError::NonFinite`].
/// * Precision, as Gymnasium 1.x under NumPy 2: the state is stored as float32 after
///   every step, so a step from float32 values runs in float32 arithmetic (the cosine
///   in f64); the state after reset is float64 (velocity 0, position `U(-0.6, -0.4)`)
///   and its first step mixes f64 and f32. This env stores the state as f64 and takes
///   the float32 path exactly when both entries are float32 values, which is what
///   Gymnasium does on every state a reset or step can produce.
#[derive(Debug, Clone)]
pub struct MountainCarContinuous {
    state: [f64; 2],
    rng: ChaCha8Rng,
    ready: bool,
    obs_space: Space,
    act_space: Space,
}

impl Default for MountainCarContinuous {
    fn default() -> Self {
        Self::new()
    }
}

fn is_f32(v: f64) -> bool {
    f64::from(v as f32) == v
}

impl MountainCarContinuous {
    /// A new env; its RNG acts as seeded with 0. Call `reset` before stepping.
    pub fn new() -> Self {
        Self {
            state: [0.0; 2],
            rng: ChaCha8Rng::seed_from_u64(0),
            ready: false,
            obs_space: Space::boxed(
                vec![MIN_POSITION as f32, -MAX_SPEED as f32],
                vec![MAX_POSITION as f32, MAX_SPEED as f32],
            ),
            act_space: Space::boxed(vec![MIN_ACTION], vec![MAX_ACTION]),
        }
    }

    /// One step from `s` with action `a`: the new state (float32 values), the reward
    /// and whether it terminated.
    pub fn dynamics(s: [f64; 2], a: f32) -> ([f64; 2], f64, bool) {
        // Python's `min(max(a, -1.0), 1.0)` keeps the float32 action unless it is out of
        // range, in which case the force is the Python float bound (f64 arithmetic).
        let clipped = if a < MIN_ACTION {
            Some(f64::from(MIN_ACTION))
        } else if a > MAX_ACTION {
            Some(f64::from(MAX_ACTION))
        } else {
            None
        };
        let (position, velocity, terminated) = if is_f32(s[0]) && is_f32(s[1]) {
            Self::step_f32(s[0] as f32, s[1] as f32, a, clipped)
        } else {
            Self::step_f64(s[0], s[1], a, clipped)
        };
        let base = if terminated { 100.0 } else { 0.0 };
        let a64 = f64::from(a);
        let reward = base - a64 * a64 * 0.1;
        (
            [f64::from(position as f32), f64::from(velocity as f32)],
            reward,
            terminated,
        )
    }

    /// The step from a float32 state (every step after the first): NumPy 2 computes
    /// `np.float32 op python_float` in float32.
    fn step_f32(p: f32, v: f32, a: f32, clipped: Option<f64>) -> (f64, f64, bool) {
        let c = 0.0025 * f64::from(3.0f32 * p).cos();
        let mut v = match clipped {
            None => v + (a * POWER as f32 - c as f32),
            Some(f) => v + (f * POWER - c) as f32,
        };
        let (lo_v, hi_v) = (-MAX_SPEED as f32, MAX_SPEED as f32);
        if v > hi_v {
            v = hi_v;
        }
        if v < lo_v {
            v = lo_v;
        }
        let mut p = p + v;
        if p > MAX_POSITION as f32 {
            p = MAX_POSITION as f32;
        }
        if p < MIN_POSITION as f32 {
            p = MIN_POSITION as f32;
        }
        if p == MIN_POSITION as f32 && v < 0.0 {
            v = 0.0;
        }
        // The goal test compares float32 values with the constants cast to float32.
        let terminated = p >= GOAL_POSITION as f32 && v >= GOAL_VELOCITY as f32;
        (f64::from(p), f64::from(v), terminated)
    }

    /// The step from a float64 state (the first after reset).
    fn step_f64(p: f64, v: f64, a: f32, clipped: Option<f64>) -> (f64, f64, bool) {
        let c = 0.0025 * (3.0 * p).cos();
        let mut v = match clipped {
            None => v + f64::from(a * POWER as f32 - c as f32),
            Some(f) => v + (f * POWER - c),
        };
        v = v.clamp(-MAX_SPEED, MAX_SPEED);
        let mut p = p + v;
        p = p.clamp(MIN_POSITION, MAX_POSITION);
        if p == MIN_POSITION && v < 0.0 {
            v = 0.0;
        }
        (p, v, p >= GOAL_POSITION && v >= GOAL_VELOCITY)
    }
}

impl Env for MountainCarContinuous {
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
        begin_reset(
            "MountainCarContinuous-v0 observation",
            obs,
            2,
            &mut self.rng,
            seed,
        )?;
        self.state = [uniform(&mut self.rng, -0.6, -0.4), 0.0];
        self.ready = true;
        self.observe_into(obs)
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        let a = continuous_action(NAME, action, 1)?[0];
        begin_classic_step(
            NAME,
            "MountainCarContinuous-v0 observation",
            obs,
            2,
            self.ready,
            "step before reset or after termination",
        )?;
        let (state, reward, terminated) = Self::dynamics(self.state, a);
        self.state = state;
        self.ready = !terminated;
        self.observe_into(obs)?;
        Ok(StepInfo {
            reward,
            terminated,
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
        check_buf("MountainCarContinuous-v0 observation", obs, 2)?;
        obs[0] = self.state[0] as f32;
        obs[1] = self.state[1] as f32;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f32s(x: f64) -> f64 {
        f64::from(x as f32)
    }

    #[test]
    fn one_step_by_hand_in_float32() {
        let (p, v, a) = (-0.5f32, 0.01f32, 0.5f32);
        let mut env = MountainCarContinuous::new();
        env.set_state(&[f64::from(p), f64::from(v)]).unwrap();
        let t = env.step(Action::Continuous(&[a])).unwrap();
        let v1 = f64::from(v) + 0.0015 * 0.5 - 0.0025 * (3.0 * f64::from(p)).cos();
        let p1 = f64::from(p) + v1;
        let s = env.state();
        assert!(
            (s[0] - p1).abs() < 1e-7 && (s[1] - v1).abs() < 1e-7,
            "{s:?} vs {p1} {v1}"
        );
        // Stored as float32 values, as Gymnasium.
        assert_eq!(s, vec![f32s(s[0]), f32s(s[1])]);
        assert_eq!(t.reward, -0.025);
        assert!(!t.terminated);
    }

    #[test]
    fn first_step_after_reset_in_float64() {
        let mut env = MountainCarContinuous::new();
        let o = env.reset(Some(5)).unwrap();
        let p = env.state()[0];
        assert!((-0.6..-0.4).contains(&p) && env.state()[1] == 0.0);
        assert_eq!(o, vec![p as f32, 0.0]);
        env.step(Action::Continuous(&[0.0])).unwrap();
        let v1 = -0.0025 * (3.0 * p).cos();
        let s = env.state();
        assert_eq!(s, vec![f32s(p + v1), f32s(v1)]);
    }

    #[test]
    fn clips_force_speed_and_walls() {
        let mut env = MountainCarContinuous::new();
        // A force beyond 1 acts as 1, but the reward charges the raw action.
        env.set_state(&[-0.5, 0.0]).unwrap();
        let big = env.step(Action::Continuous(&[3.0])).unwrap();
        env.set_state(&[-0.5, 0.0]).unwrap();
        let one = env.step(Action::Continuous(&[1.0])).unwrap();
        assert_eq!(big.obs, one.obs);
        assert!((big.reward + 0.9).abs() < 1e-12 && (one.reward + 0.1).abs() < 1e-12);
        // Speed limit.
        env.set_state(&[-0.5, 0.0695]).unwrap();
        env.step(Action::Continuous(&[1.0])).unwrap();
        assert_eq!(env.state()[1], f32s(0.07));
        // Left wall: position clipped, velocity zeroed.
        env.set_state(&[-1.19, -0.05]).unwrap();
        env.step(Action::Continuous(&[-1.0])).unwrap();
        assert_eq!(env.state(), vec![f32s(-1.2), 0.0]);
    }

    #[test]
    fn goal_terminates_with_bonus() {
        let mut env = MountainCarContinuous::new();
        env.set_state(&[0.44, 0.05]).unwrap();
        let t = env.step(Action::Continuous(&[1.0])).unwrap();
        assert!(t.terminated);
        assert!((t.reward - 99.9).abs() < 1e-12);
        assert!(matches!(
            env.step(Action::Continuous(&[0.0])),
            Err(EnvError::NeedsReset { .. })
        ));
        // At the goal position but moving left does not terminate.
        env.set_state(&[0.5, -0.06]).unwrap();
        assert!(!env.step(Action::Continuous(&[-1.0])).unwrap().terminated);
    }

    #[test]
    fn bad_actions_are_errors() {
        let mut env = MountainCarContinuous::new();
        env.reset(None).unwrap();
        assert!(matches!(
            env.step(Action::Continuous(&[f32::NEG_INFINITY])),
            Err(EnvError::NonFinite { .. })
        ));
        assert!(matches!(
            env.step(Action::Discrete(1)),
            Err(EnvError::ActionKind { .. })
        ));
        assert!(matches!(
            env.step(Action::Continuous(&[])),
            Err(EnvError::ActionShape { .. })
        ));
    }
}
