//! The `Env` trait: Gymnasium semantics with flat f32 observations.

use crate::error::Result;
use crate::space::Space;

/// An action: an index for a discrete space, a slice for a box space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action<'a> {
    Discrete(usize),
    Continuous(&'a [f32]),
}

/// What one step returns besides the observation (written into the caller's buffer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Reward of the transition (f64, as Gymnasium's Python floats).
    pub reward: f64,
    /// The MDP reached a terminal state: do not bootstrap.
    pub terminated: bool,
    /// The episode was cut (time limit): bootstrap from the observation.
    pub truncated: bool,
}

impl StepInfo {
    /// Whether the episode is over for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// One step's full result, for the allocating convenience API.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    pub obs: Vec<f32>,
    pub reward: f64,
    pub terminated: bool,
    pub truncated: bool,
}

/// An environment with Gymnasium semantics.
///
/// * `reset_into(Some(seed))` reseeds the env's own RNG (ChaCha8) and draws the
///   initial state; `reset_into(None)` continues from the RNG as it is. A new env
///   behaves as if seeded with 0, so nothing depends on entropy.
/// * `step_into` returns reward, terminated and truncated. Raw envs never truncate;
///   the `TimeLimit` wrapper (which `make` applies) does.
/// * `state`/`set_state` read and write the exact internal state (f64), so tests
///   can drive an env step by step against its reference equations.
pub trait Env: Send {
    /// Registered name, e.g. `"CartPole-v1"`.
    fn name(&self) -> &'static str;
    fn observation_space(&self) -> &Space;
    fn action_space(&self) -> &Space;
    /// Starts an episode and writes the first observation into `obs`.
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()>;
    /// Advances one step and writes the next observation into `obs`.
    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo>;
    /// The exact internal state.
    fn state(&self) -> Vec<f64>;
    /// Sets the exact internal state (as if reached by stepping).
    fn set_state(&mut self, state: &[f64]) -> Result<()>;
    /// The observation the current state produces.
    fn observe_into(&self, obs: &mut [f32]) -> Result<()>;

    /// Allocating form of [`Env::reset_into`].
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>> {
        let mut obs = vec![0.0; self.observation_space().flat_dim()];
        self.reset_into(seed, &mut obs)?;
        Ok(obs)
    }

    /// Allocating form of [`Env::step_into`].
    fn step(&mut self, action: Action<'_>) -> Result<Transition> {
        let mut obs = vec![0.0; self.observation_space().flat_dim()];
        let info = self.step_into(action, &mut obs)?;
        Ok(Transition {
            obs,
            reward: info.reward,
            terminated: info.terminated,
            truncated: info.truncated,
        })
    }
}

impl<E: Env + ?Sized> Env for Box<E> {
    fn name(&self) -> &'static str {
        (**self).name()
    }
    fn observation_space(&self) -> &Space {
        (**self).observation_space()
    }
    fn action_space(&self) -> &Space {
        (**self).action_space()
    }
    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        (**self).reset_into(seed, obs)
    }
    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        (**self).step_into(action, obs)
    }
    fn state(&self) -> Vec<f64> {
        (**self).state()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<()> {
        (**self).set_state(state)
    }
    fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
        (**self).observe_into(obs)
    }
}
