//! CartPole-v1 (Barto, Sutton & Anderson 1983), as Gymnasium's `cartpole.py`.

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

const NAME: &str = "CartPole-v1";
/// Gravity (m/s^2).
pub const GRAVITY: f64 = 9.8;
/// Cart mass (kg).
pub const MASS_CART: f64 = 1.0;
/// Pole mass (kg).
pub const MASS_POLE: f64 = 0.1;
/// Half the pole's length (m).
pub const LENGTH: f64 = 0.5;
/// Magnitude of the push (N).
pub const FORCE_MAG: f64 = 10.0;
/// Time step (s).
pub const TAU: f64 = 0.02;
/// |x| beyond which the episode terminates (m).
pub const X_THRESHOLD: f64 = 2.4;
/// |theta| beyond which the episode terminates: 12 degrees, `12 * 2 * pi / 360`.
pub const THETA_THRESHOLD: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;

const TOTAL_MASS: f64 = MASS_POLE + MASS_CART;
const POLEMASS_LENGTH: f64 = MASS_POLE * LENGTH;

/// CartPole-v1: push a cart left (action 0) or right (action 1) to keep a pole up.
///
/// * State (f64, as Gymnasium): `[x, x_dot, theta, theta_dot]`; observation the
///   same in f32. Explicit Euler with `tau = 0.02`.
/// * Reward +1 on every step, the terminating one included.
/// * Terminates when `|x| > 2.4` or `|theta| > 12 deg`; initial state `U(-0.05, 0.05)^4`.
/// * Actions: `Action::Discrete(0 | 1)`; any other index is
///   [`EnvError::InvalidAction`], a continuous action [`EnvError::ActionKind`].
#[derive(Debug, Clone)]
pub struct CartPole {
    state: [f64; 4],
    rng: ChaCha8Rng,
    ready: bool,
    obs_space: Space,
    act_space: Space,
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new()
    }
}

impl CartPole {
    /// A new env; its RNG acts as seeded with 0. Call `reset` before stepping.
    pub fn new() -> Self {
        let high = [
            (X_THRESHOLD * 2.0) as f32,
            f32::INFINITY,
            (THETA_THRESHOLD * 2.0) as f32,
            f32::INFINITY,
        ];
        Self {
            state: [0.0; 4],
            rng: ChaCha8Rng::seed_from_u64(0),
            ready: false,
            obs_space: Space::boxed(high.iter().map(|h| -h).collect(), high.to_vec()),
            act_space: Space::Discrete(2),
        }
    }

    /// The state after one Euler step from `s` with action `a` (0 pushes left, 1 right).
    pub fn dynamics(s: [f64; 4], a: usize) -> [f64; 4] {
        let [x, x_dot, theta, theta_dot] = s;
        let force = if a == 1 { FORCE_MAG } else { -FORCE_MAG };
        let (sintheta, costheta) = (theta.sin(), theta.cos());
        let temp = (force + POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS;
        let thetaacc = (GRAVITY * sintheta - costheta * temp)
            / (LENGTH * (4.0 / 3.0 - MASS_POLE * (costheta * costheta) / TOTAL_MASS));
        let xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS;
        [
            x + TAU * x_dot,
            x_dot + TAU * xacc,
            theta + TAU * theta_dot,
            theta_dot + TAU * thetaacc,
        ]
    }

    /// Whether a state is terminal.
    pub fn is_terminal(s: &[f64; 4]) -> bool {
        let (x, theta) = (s[0], s[2]);
        !(-X_THRESHOLD..=X_THRESHOLD).contains(&x)
            || !(-THETA_THRESHOLD..=THETA_THRESHOLD).contains(&theta)
    }
}

impl Env for CartPole {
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
        begin_reset("CartPole-v1 observation", obs, 4, &mut self.rng, seed)?;
        for v in &mut self.state {
            *v = uniform(&mut self.rng, -0.05, 0.05);
        }
        self.ready = true;
        self.observe_into(obs)
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        let a = discrete_action(NAME, action, 2)?;
        begin_classic_step(
            NAME,
            "CartPole-v1 observation",
            obs,
            4,
            self.ready,
            "step before reset or after termination",
        )?;
        self.state = Self::dynamics(self.state, a);
        let terminated = Self::is_terminal(&self.state);
        self.ready = !terminated;
        self.observe_into(obs)?;
        Ok(StepInfo {
            reward: 1.0,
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
        check_buf("CartPole-v1 observation", obs, 4)?;
        for (o, s) in obs.iter_mut().zip(&self.state) {
            *o = *s as f32;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_by_hand() {
        // From x = 0.1, x_dot = -0.2, theta = 0.05, theta_dot = 0.3, push right.
        let (x, xd, th, thd) = (0.1f64, -0.2f64, 0.05f64, 0.3f64);
        let (m, mp, l, g, f) = (1.1f64, 0.1f64, 0.5f64, 9.8f64, 10.0f64);
        // Florian's corrected equations as in Gymnasium (frictionless).
        let temp = (f + mp * l * thd * thd * th.sin()) / m;
        let thacc =
            (g * th.sin() - th.cos() * temp) / (l * (4.0 / 3.0 - mp * th.cos().powi(2) / m));
        let xacc = temp - mp * l * thacc * th.cos() / m;
        let want = [
            x + 0.02 * xd,
            xd + 0.02 * xacc,
            th + 0.02 * thd,
            thd + 0.02 * thacc,
        ];
        let mut env = CartPole::new();
        env.set_state(&[x, xd, th, thd]).unwrap();
        let t = env.step(Action::Discrete(1)).unwrap();
        for (s, w) in env.state().iter().zip(want) {
            assert!((s - w).abs() < 1e-14, "{s} vs {w}");
        }
        assert_eq!(t.reward, 1.0);
        assert!(!t.terminated && !t.truncated);
        // Pushing right accelerates the cart right and the pole left (backwards).
        assert!(xacc > 0.0 && thacc < 0.0);
        assert_eq!(t.obs, want.map(|v| v as f32).to_vec());
    }

    #[test]
    fn terminates_beyond_thresholds_with_reward_one() {
        let mut env = CartPole::new();
        env.set_state(&[2.399, 1.0, 0.0, 0.0]).unwrap();
        let t = env.step(Action::Discrete(1)).unwrap();
        assert!(t.terminated);
        assert_eq!(t.reward, 1.0);
        assert!(matches!(
            env.step(Action::Discrete(1)),
            Err(EnvError::NeedsReset { .. })
        ));
        env.set_state(&[0.0, 0.0, 0.2094, 0.1]).unwrap();
        assert!(env.step(Action::Discrete(0)).unwrap().terminated);
        const { assert!(THETA_THRESHOLD > 0.2094 && THETA_THRESHOLD < 0.2095) };
    }

    #[test]
    fn reset_is_seeded_and_small() {
        let mut a = CartPole::new();
        let mut b = CartPole::new();
        let oa = a.reset(Some(3)).unwrap();
        assert_eq!(oa, b.reset(Some(3)).unwrap());
        assert_ne!(oa, b.reset(Some(4)).unwrap());
        assert!(oa.iter().all(|v| v.abs() <= 0.05));
        // A new env acts as seeded with 0.
        let mut c = CartPole::new();
        assert_eq!(
            c.reset(None).unwrap(),
            CartPole::new().reset(Some(0)).unwrap()
        );
    }

    #[test]
    fn invalid_actions_are_errors() {
        let mut env = CartPole::new();
        assert!(matches!(
            env.step(Action::Discrete(0)),
            Err(EnvError::NeedsReset { .. })
        ));
        env.reset(Some(0)).unwrap();
        assert!(matches!(
            env.step(Action::Discrete(2)),
            Err(EnvError::InvalidAction { .. })
        ));
        assert!(matches!(
            env.step(Action::Continuous(&[1.0])),
            Err(EnvError::ActionKind { .. })
        ));
        let mut short = [0.0f32; 3];
        assert!(matches!(
            env.step_into(Action::Discrete(0), &mut short),
            Err(EnvError::BufferShape { .. })
        ));
        assert!(matches!(
            env.set_state(&[0.0, f64::NAN, 0.0, 0.0]),
            Err(EnvError::NonFinite { .. })
        ));
        assert!(matches!(
            env.set_state(&[0.0; 3]),
            Err(EnvError::StateShape { .. })
        ));
    }
}
