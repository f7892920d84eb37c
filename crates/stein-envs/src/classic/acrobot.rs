//! Acrobot-v1 (Sutton 1996; dynamics from Sutton & Barto's book), as Gymnasium's
//! `acrobot.py` with its defaults ("book" dynamics, no torque noise).

use super::uniform;
use crate::env::{Action, Env, StepInfo};
#[cfg(any(test, doc))]
use crate::error::EnvError;
use crate::error::Result;
use crate::space::Space;
use crate::validate::{
    begin_classic_step, begin_reset, check_buf, discrete_action, set_array_state,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

const NAME: &str = "Acrobot-v1";
/// Time step of the one RK4 step per action (s).
pub const DT: f64 = 0.2;
/// Link lengths (m).
pub const LINK_LENGTH_1: f64 = 1.0;
/// Link lengths (m).
pub const LINK_LENGTH_2: f64 = 1.0;
/// Link masses (kg).
pub const LINK_MASS_1: f64 = 1.0;
/// Link masses (kg).
pub const LINK_MASS_2: f64 = 1.0;
/// Positions of the links' centres of mass (m).
pub const LINK_COM_POS_1: f64 = 0.5;
/// Positions of the links' centres of mass (m).
pub const LINK_COM_POS_2: f64 = 0.5;
/// Moments of inertia of both links.
pub const LINK_MOI: f64 = 1.0;
/// Largest |w1| (rad/s).
pub const MAX_VEL_1: f64 = 4.0 * PI;
/// Largest |w2| (rad/s).
pub const MAX_VEL_2: f64 = 9.0 * PI;
/// Torques of the three actions.
pub const AVAIL_TORQUE: [f64; 3] = [-1.0, 0.0, 1.0];
const G: f64 = 9.8;

/// Wraps `x` into `[m, M]` by whole periods, as Gymnasium's `wrap`.
fn wrap(mut x: f64, m: f64, big_m: f64) -> f64 {
    let diff = big_m - m;
    while x > big_m {
        x -= diff;
    }
    while x < m {
        x += diff;
    }
    x
}

/// Acrobot-v1: swing the tip of a two-link chain above the bar with elbow torque.
///
/// * State (f64): `[theta1, theta2, w1, w2]`, `theta1` from hanging down, `theta2`
///   relative to link 1. Gymnasium stores the state drawn at reset as float32
///   (`U(-0.1, 0.1)^4` cast), so reset rounds it to float32 values; steps are in f64.
/// * One RK4 step over `dt = 0.2` with the torque held, then the angles wrapped to
///   `[-pi, pi]` and the velocities clipped to `4 pi` and `9 pi`.
/// * Observation `[cos th1, sin th1, cos th2, sin th2, w1, w2]` (f32).
/// * Reward -1 per step, 0 on the terminating step; terminates when the tip is
///   more than one link above the bar: `-cos th1 - cos(th1 + th2) > 1`.
/// * Actions: `Action::Discrete(0 | 1 | 2)` for torque -1, 0, +1; any other index is
///   [`EnvError::InvalidAction`].
#[derive(Debug, Clone)]
pub struct Acrobot {
    state: [f64; 4],
    rng: ChaCha8Rng,
    ready: bool,
    obs_space: Space,
    act_space: Space,
}

impl Default for Acrobot {
    fn default() -> Self {
        Self::new()
    }
}

impl Acrobot {
    /// A new env; its RNG acts as seeded with 0. Call `reset` before stepping.
    pub fn new() -> Self {
        let high = vec![1.0, 1.0, 1.0, 1.0, MAX_VEL_1 as f32, MAX_VEL_2 as f32];
        Self {
            state: [0.0; 4],
            rng: ChaCha8Rng::seed_from_u64(0),
            ready: false,
            obs_space: Space::boxed(high.iter().map(|h| -h).collect(), high),
            act_space: Space::Discrete(3),
        }
    }

    /// Time derivative of `[theta1, theta2, w1, w2, torque]` ("book" dynamics).
    pub fn dsdt(s: &[f64; 5]) -> [f64; 5] {
        let (m1, m2, l1) = (LINK_MASS_1, LINK_MASS_2, LINK_LENGTH_1);
        let (lc1, lc2, i1, i2) = (LINK_COM_POS_1, LINK_COM_POS_2, LINK_MOI, LINK_MOI);
        let [theta1, theta2, dtheta1, dtheta2, a] = *s;
        let (c2, s2) = (theta2.cos(), theta2.sin());
        let d1 = m1 * (lc1 * lc1) + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2) + i1 + i2;
        let d2 = m2 * (lc2 * lc2 + l1 * lc2 * c2) + i2;
        let phi2 = m2 * lc2 * G * (theta1 + theta2 - PI / 2.0).cos();
        let phi1 = -m2 * l1 * lc2 * (dtheta2 * dtheta2) * s2
            - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * s2
            + (m1 * lc1 + m2 * l1) * G * (theta1 - PI / 2.0).cos()
            + phi2;
        let ddtheta2 = (a + d2 / d1 * phi1 - m2 * l1 * lc2 * (dtheta1 * dtheta1) * s2 - phi2)
            / (m2 * (lc2 * lc2) + i2 - (d2 * d2) / d1);
        let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
        [dtheta1, dtheta2, ddtheta1, ddtheta2, 0.0]
    }

    /// One classical RK4 step of [`Acrobot::dsdt`] over `dt`.
    pub fn rk4(y0: &[f64; 5], dt: f64) -> [f64; 5] {
        let dt2 = dt / 2.0;
        let add = |y: &[f64; 5], k: &[f64; 5], h: f64| -> [f64; 5] {
            std::array::from_fn(|i| y[i] + h * k[i])
        };
        let k1 = Self::dsdt(y0);
        let k2 = Self::dsdt(&add(y0, &k1, dt2));
        let k3 = Self::dsdt(&add(y0, &k2, dt2));
        let k4 = Self::dsdt(&add(y0, &k3, dt));
        let h = dt / 6.0;
        std::array::from_fn(|i| y0[i] + h * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
    }

    /// The state after one step with action index `a` (torque `AVAIL_TORQUE[a]`).
    pub fn dynamics(s: [f64; 4], torque: f64) -> [f64; 4] {
        let ns = Self::rk4(&[s[0], s[1], s[2], s[3], torque], DT);
        [
            wrap(ns[0], -PI, PI),
            wrap(ns[1], -PI, PI),
            ns[2].clamp(-MAX_VEL_1, MAX_VEL_1),
            ns[3].clamp(-MAX_VEL_2, MAX_VEL_2),
        ]
    }

    /// Whether the tip is above the bar by more than one link length.
    pub fn is_terminal(s: &[f64; 4]) -> bool {
        -s[0].cos() - (s[1] + s[0]).cos() > 1.0
    }
}

impl Env for Acrobot {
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
        begin_reset("Acrobot-v1 observation", obs, 6, &mut self.rng, seed)?;
        for v in &mut self.state {
            *v = f64::from(uniform(&mut self.rng, -0.1, 0.1) as f32);
        }
        self.ready = true;
        self.observe_into(obs)
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        let a = discrete_action(NAME, action, 3)?;
        begin_classic_step(
            NAME,
            "Acrobot-v1 observation",
            obs,
            6,
            self.ready,
            "step before reset or after termination",
        )?;
        self.state = Self::dynamics(self.state, AVAIL_TORQUE[a]);
        let terminated = Self::is_terminal(&self.state);
        self.ready = !terminated;
        self.observe_into(obs)?;
        Ok(StepInfo {
            reward: if terminated { 0.0 } else { -1.0 },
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
        check_buf("Acrobot-v1 observation", obs, 6)?;
        let s = &self.state;
        let vals = [s[0].cos(), s[0].sin(), s[1].cos(), s[1].sin(), s[2], s[3]];
        for (o, v) in obs.iter_mut().zip(vals) {
            *o = v as f32;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Total mechanical energy of the two links (for checking the dynamics): the
    /// kinetic energy from the mass matrix, the potential from the heights of the
    /// centres of mass (y up, pivot at 0, hanging = -).
    fn energy(s: &[f64; 4]) -> f64 {
        let [t1, t2, w1, w2] = *s;
        let (m1, m2, l1, lc1, lc2, i1, i2) = (1.0, 1.0, 1.0, 0.5, 0.5, 1.0, 1.0);
        let d11 = m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * t2.cos()) + i1 + i2;
        let d12 = m2 * (lc2 * lc2 + l1 * lc2 * t2.cos()) + i2;
        let d22 = m2 * lc2 * lc2 + i2;
        let kin = 0.5 * (d11 * w1 * w1 + 2.0 * d12 * w1 * w2 + d22 * w2 * w2);
        let y1 = -lc1 * t1.cos();
        let y2 = -l1 * t1.cos() - lc2 * (t1 + t2).cos();
        kin + G * (m1 * y1 + m2 * y2)
    }

    #[test]
    fn energy_is_conserved_without_torque() {
        // RK4 with dt 0.2 conserves energy closely for small swings.
        let mut s = [0.3, -0.2, 0.0, 0.0];
        let e0 = energy(&s);
        for _ in 0..50 {
            s = Acrobot::dynamics(s, 0.0);
        }
        assert!(
            (energy(&s) - e0).abs() < 1e-2 * e0.abs().max(1.0),
            "{} vs {e0}",
            energy(&s)
        );
    }

    #[test]
    fn torque_changes_energy_by_its_work() {
        // Over one short RK4 step dE/dt = torque * w2.
        let s = [0.1, 0.2, 0.5, 1.0];
        let ns = Acrobot::rk4(&[s[0], s[1], s[2], s[3], 1.0], 1e-3);
        let de = energy(&[ns[0], ns[1], ns[2], ns[3]]) - energy(&s);
        assert!((de - 1.0 * 1.0 * 1e-3).abs() < 1e-5, "{de}");
    }

    #[test]
    fn rest_hanging_is_an_equilibrium() {
        let mut env = Acrobot::new();
        env.set_state(&[0.0; 4]).unwrap();
        let t = env.step(Action::Discrete(1)).unwrap();
        assert!(env.state().iter().all(|v| v.abs() < 1e-15));
        assert_eq!(t.reward, -1.0);
        let want = [1.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        assert!(
            t.obs.iter().zip(want).all(|(o, w)| (o - w).abs() < 1e-12),
            "{:?}",
            t.obs
        );
    }

    #[test]
    fn wraps_clips_and_terminates() {
        assert!((wrap(4.0, -PI, PI) - (4.0 - 2.0 * PI)).abs() < 1e-15);
        assert!((wrap(-7.0, -PI, PI) - (-7.0 + 2.0 * PI)).abs() < 1e-15);
        assert!((wrap(10.0, -PI, PI) - (10.0 - 4.0 * PI)).abs() < 1e-14);
        let mut env = Acrobot::new();
        env.set_state(&[3.0, 0.0, 30.0, -40.0]).unwrap();
        env.step(Action::Discrete(2)).unwrap();
        let s = env.state();
        assert!(s[0].abs() <= PI && s[1].abs() <= PI);
        assert!(s[2].abs() <= MAX_VEL_1 && s[3].abs() <= MAX_VEL_2);
        // Upright and still: terminal, reward 0, then the env needs a reset.
        env.set_state(&[PI - 0.01, 0.0, 0.0, 0.0]).unwrap();
        let t = env.step(Action::Discrete(1)).unwrap();
        assert!(t.terminated && t.reward == 0.0);
        assert!(matches!(
            env.step(Action::Discrete(1)),
            Err(EnvError::NeedsReset { .. })
        ));
        assert!(!Acrobot::is_terminal(&[PI / 2.0, 0.0, 0.0, 0.0]));
        assert!(Acrobot::is_terminal(&[2.0, 0.5, 0.0, 0.0]));
    }

    #[test]
    fn reset_stores_float32_values_and_actions_are_checked() {
        let mut env = Acrobot::new();
        env.reset(Some(9)).unwrap();
        for v in env.state() {
            assert!(v.abs() <= 0.1);
            assert_eq!(f64::from(v as f32), v);
        }
        assert!(matches!(
            env.step(Action::Discrete(3)),
            Err(EnvError::InvalidAction { .. })
        ));
        assert!(matches!(
            env.step(Action::Continuous(&[0.0])),
            Err(EnvError::ActionKind { .. })
        ));
    }
}
