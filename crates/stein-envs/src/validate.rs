//! Checks and small helpers shared by every env in [`crate::classic`] and
//! [`crate::tasks`]: action, buffer and state validation, the reset/step
//! preambles and the RNG every env owns.

use crate::env::Action;
use crate::error::{EnvError, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The RNG every env owns; `reset(Some(seed))` reseeds it.
pub(crate) fn rng_from_seed(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Checks an output buffer's length.
pub(crate) fn check_buf(what: &'static str, buf: &[f32], expected: usize) -> Result<()> {
    if buf.len() == expected {
        Ok(())
    } else {
        Err(EnvError::BufferShape {
            what,
            expected,
            got: buf.len(),
        })
    }
}

/// The common start of `reset_into`: checks the observation buffer, then
/// reseeds `rng` when a seed is given.
pub(crate) fn begin_reset(
    what: &'static str,
    obs: &[f32],
    dim: usize,
    rng: &mut ChaCha8Rng,
    seed: Option<u64>,
) -> Result<()> {
    check_buf(what, obs, dim)?;
    if let Some(seed) = seed {
        *rng = rng_from_seed(seed);
    }
    Ok(())
}

/// The index of a discrete action in `0..n`, or a typed error.
pub(crate) fn discrete_action(env: &'static str, action: Action<'_>, n: usize) -> Result<usize> {
    match action {
        Action::Discrete(a) if a < n => Ok(a),
        Action::Discrete(a) => Err(EnvError::InvalidAction {
            env,
            action: a.to_string(),
            space: format!("Discrete({n})"),
        }),
        Action::Continuous(_) => Err(EnvError::ActionKind {
            env,
            expected: "discrete",
        }),
    }
}

/// A continuous action of length `dim` with finite entries, or a typed error.
pub(crate) fn continuous_action<'a>(
    env: &'static str,
    action: Action<'a>,
    dim: usize,
) -> Result<&'a [f32]> {
    match action {
        Action::Continuous(a) if a.len() != dim => Err(EnvError::ActionShape {
            env,
            expected: dim,
            got: a.len(),
        }),
        Action::Continuous(a) if a.iter().any(|v| !v.is_finite()) => Err(EnvError::NonFinite {
            env,
            what: "action",
        }),
        Action::Continuous(a) => Ok(a),
        Action::Discrete(_) => Err(EnvError::ActionKind {
            env,
            expected: "continuous",
        }),
    }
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

/// Checks `state` for `set_state` and copies it into a fixed-size state.
pub(crate) fn set_array_state<const N: usize>(
    env: &'static str,
    dst: &mut [f64; N],
    state: &[f64],
) -> Result<()> {
    check_state(env, state, N)?;
    dst.copy_from_slice(state);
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

/// The common start of a task's `step_into`: checks the observation buffer,
/// the action (continuous, `act_dim` finite entries) and that the env may step,
/// in that order, and returns the action.
pub(crate) fn begin_task_step<'a>(
    env: &'static str,
    obs: &[f32],
    obs_dim: usize,
    action: Action<'a>,
    act_dim: usize,
    (ready, started): (bool, bool),
) -> Result<&'a [f32]> {
    check_buf(env, obs, obs_dim)?;
    let a = continuous_action(env, action, act_dim)?;
    if !ready {
        return Err(needs_reset(env, started));
    }
    Ok(a)
}

/// The common end of a task's `step_into`, given [`check_step`]'s verdict on
/// the step: when it passed, copies `out` into `obs`; otherwise calls `undo`
/// (which puts the env back as before the step) and returns the error.
pub(crate) fn commit_step(
    checked: Result<()>,
    out: &[f32],
    obs: &mut [f32],
    undo: impl FnOnce(),
) -> Result<()> {
    if let Err(e) = checked {
        undo();
        return Err(e);
    }
    obs.copy_from_slice(out);
    Ok(())
}

/// The common start of a classic env's `step_into`, after its action is
/// parsed: checks the observation buffer, then that the env may step (`what`
/// says why not).
pub(crate) fn begin_classic_step(
    env: &'static str,
    buf_what: &'static str,
    obs: &[f32],
    obs_dim: usize,
    ready: bool,
    what: &'static str,
) -> Result<()> {
    check_buf(buf_what, obs, obs_dim)?;
    if !ready {
        return Err(EnvError::NeedsReset { env, what });
    }
    Ok(())
}
