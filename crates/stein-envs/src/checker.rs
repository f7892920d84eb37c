//! An environment checker (in the spirit of Gymnasium's `check_env`).
//!
//! [`check_env`] runs an env through random episodes and checks the contract of
//! [`Env`]:
//! * spaces: a non-empty observation; box bounds ordered and not NaN;
//! * every observation (after reset and after every step) inside the observation
//!   space, every reward finite, the state finite;
//! * the same seed gives the same trajectory, bit for bit (random actions drawn
//!   from a [`ChaCha8Rng`] seeded with the same seed);
//! * after `terminated` or `truncated`, stepping without a reset is
//!   [`EnvError::NeedsReset`], and a reset gives a valid observation and steps again;
//! * `set_state(state())` leaves the state and the observation unchanged, and the
//!   next step from it is the same as without the round trip;
//! * invalid input is an error, not a panic: an action of the other kind, a
//!   non-finite continuous action, an out-of-range discrete index, a buffer of the
//!   wrong length.

use std::fmt;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::env::{Action, Env, StepInfo};
use crate::error::EnvError;
use crate::space::Space;

/// What a successful check saw.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckReport {
    /// The env's name.
    pub env: &'static str,
    /// Steps taken per trajectory.
    pub steps: usize,
    /// Episodes that ended by termination in one trajectory.
    pub terminations: usize,
    /// Episodes that ended by truncation (and not termination) in one trajectory.
    pub truncations: usize,
}

/// The first check that failed.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckFailure {
    /// The env's name.
    pub env: &'static str,
    /// Which check.
    pub check: &'static str,
    /// What went wrong.
    pub detail: String,
}

impl fmt::Display for CheckFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: check `{}` failed: {}",
            self.env, self.check, self.detail
        )
    }
}

impl std::error::Error for CheckFailure {}

/// Steps per trajectory unless an episode has yet to end (then up to [`MAX_STEPS`]).
pub const MIN_STEPS: usize = 600;
/// Hard cap on the steps of one trajectory.
pub const MAX_STEPS: usize = 5000;

struct Checker<'e> {
    env: &'e mut dyn Env,
    name: &'static str,
}

#[derive(PartialEq)]
struct Trajectory {
    obs: Vec<u32>,
    rewards: Vec<u64>,
    flags: Vec<(bool, bool)>,
    terminations: usize,
    truncations: usize,
}

/// A random action of `space` into `buf` (box: uniform on the bounds intersected with
/// `[-1, 1]` where a bound is infinite).
fn sample(space: &Space, rng: &mut ChaCha8Rng, buf: &mut Vec<f32>) -> Option<usize> {
    match space {
        Space::Discrete(n) => Some(rng.random_range(0..(*n).max(1))),
        Space::Box { low, high } => {
            buf.clear();
            for (&lo, &hi) in low.iter().zip(high) {
                let lo = if lo.is_finite() { lo } else { -1.0f32.min(hi) };
                let hi = if hi.is_finite() { hi } else { 1.0f32.max(lo) };
                buf.push(lo + (hi - lo) * rng.random::<f32>());
            }
            None
        }
    }
}

fn action<'a>(d: Option<usize>, buf: &'a [f32]) -> Action<'a> {
    match d {
        Some(i) => Action::Discrete(i),
        None => Action::Continuous(buf),
    }
}

fn ok<T>(
    env: &'static str,
    check: &'static str,
    r: Result<T, EnvError>,
) -> Result<T, CheckFailure> {
    r.map_err(|e| CheckFailure {
        env,
        check,
        detail: e.to_string(),
    })
}

impl Checker<'_> {
    fn fail<T>(&self, check: &'static str, detail: impl Into<String>) -> Result<T, CheckFailure> {
        Err(CheckFailure {
            env: self.name,
            check,
            detail: detail.into(),
        })
    }

    fn spaces(&self) -> Result<(), CheckFailure> {
        let obs = self.env.observation_space();
        if obs.flat_dim() == 0 {
            return self.fail("spaces", "empty observation space");
        }
        for (what, space) in [("observation", obs), ("action", self.env.action_space())] {
            match space {
                Space::Box { low, high } => {
                    if low.len() != high.len()
                        || low
                            .iter()
                            .zip(high)
                            .any(|(l, h)| l.is_nan() || h.is_nan() || l > h)
                    {
                        return self
                            .fail("spaces", format!("{what} space has bad bounds: {space}"));
                    }
                }
                Space::Discrete(0) => {
                    return self.fail("spaces", format!("{what} space is Discrete(0)"))
                }
                Space::Discrete(_) => {}
            }
        }
        Ok(())
    }

    fn check_obs(&self, when: &str, obs: &[f32]) -> Result<(), CheckFailure> {
        if !self.env.observation_space().contains(obs) {
            return self.fail(
                "observation in space",
                format!("{when}: {obs:?} outside {}", self.env.observation_space()),
            );
        }
        Ok(())
    }

    fn check_state(&self, when: &str) -> Result<(), CheckFailure> {
        let s = self.env.state();
        if s.iter().any(|v| !v.is_finite()) {
            return self.fail("finite state", format!("{when}: {s:?}"));
        }
        Ok(())
    }

    fn trajectory(&mut self, seed: u64) -> Result<Trajectory, CheckFailure> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut obs = vec![0.0f32; self.env.observation_space().flat_dim()];
        let mut abuf = Vec::new();
        ok(
            self.name,
            "reset",
            self.env.reset_into(Some(seed), &mut obs),
        )?;
        self.check_obs("after reset", &obs)?;
        let mut t = Trajectory {
            obs: obs.iter().map(|v| v.to_bits()).collect(),
            rewards: Vec::new(),
            flags: Vec::new(),
            terminations: 0,
            truncations: 0,
        };
        let mut step = 0;
        while step < MIN_STEPS || (t.terminations + t.truncations == 0 && step < MAX_STEPS) {
            step += 1;
            let space = self.env.action_space().clone();
            let d = sample(&space, &mut rng, &mut abuf);
            let info: StepInfo = ok(
                self.name,
                "step",
                self.env.step_into(action(d, &abuf), &mut obs),
            )?;
            self.check_obs(&format!("after step {step}"), &obs)?;
            self.check_state(&format!("after step {step}"))?;
            if !info.reward.is_finite() {
                return self.fail("finite reward", format!("step {step}: {}", info.reward));
            }
            t.obs.extend(obs.iter().map(|v| v.to_bits()));
            t.rewards.push(info.reward.to_bits());
            t.flags.push((info.terminated, info.truncated));
            if info.done() {
                if info.terminated {
                    t.terminations += 1;
                } else {
                    t.truncations += 1;
                }
                let d = sample(&space, &mut rng, &mut abuf);
                match self.env.step_into(action(d, &abuf), &mut obs) {
                    Err(EnvError::NeedsReset { .. }) => {}
                    other => {
                        return self.fail(
                            "step after the end needs a reset",
                            format!("step {step} ended the episode ({info:?}); stepping again gave {other:?}"),
                        )
                    }
                }
                ok(
                    self.name,
                    "reset after an end",
                    self.env.reset_into(None, &mut obs),
                )?;
                self.check_obs(&format!("reset after step {step}"), &obs)?;
                t.obs.extend(obs.iter().map(|v| v.to_bits()));
            }
        }
        Ok(t)
    }

    fn round_trip(&mut self, seed: u64) -> Result<(), CheckFailure> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(1));
        let dim = self.env.observation_space().flat_dim();
        let (mut obs, mut o1, mut o2, mut abuf) = (
            vec![0.0f32; dim],
            vec![0.0f32; dim],
            vec![0.0f32; dim],
            Vec::new(),
        );
        let space = self.env.action_space().clone();
        ok(
            self.name,
            "reset",
            self.env.reset_into(Some(seed), &mut obs),
        )?;
        for _ in 0..3 {
            let d = sample(&space, &mut rng, &mut abuf);
            let info = ok(
                self.name,
                "step",
                self.env.step_into(action(d, &abuf), &mut obs),
            )?;
            if info.done() {
                ok(self.name, "reset", self.env.reset_into(None, &mut obs))?;
            }
        }
        let s = self.env.state();
        ok(self.name, "set_state(state())", self.env.set_state(&s))?;
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        if bits(&self.env.state()) != bits(&s) {
            return self.fail(
                "set_state(state())",
                format!("state {s:?} became {:?}", self.env.state()),
            );
        }
        ok(self.name, "observe", self.env.observe_into(&mut o1))?;
        if o1
            .iter()
            .map(|v| v.to_bits())
            .ne(obs.iter().map(|v| v.to_bits()))
        {
            return self.fail(
                "set_state(state())",
                format!("observation {obs:?} became {o1:?}"),
            );
        }
        let d = sample(&space, &mut rng, &mut abuf);
        let t1 = ok(
            self.name,
            "step",
            self.env.step_into(action(d, &abuf), &mut o1),
        )?;
        let s1 = self.env.state();
        if t1.done() {
            return Ok(());
        }
        ok(self.name, "set_state", self.env.set_state(&s))?;
        let t2 = ok(
            self.name,
            "step after set_state",
            self.env.step_into(action(d, &abuf), &mut o2),
        )?;
        let same = o1
            .iter()
            .map(|v| v.to_bits())
            .eq(o2.iter().map(|v| v.to_bits()))
            && t1.reward.to_bits() == t2.reward.to_bits()
            && t1.terminated == t2.terminated
            && bits(&s1) == bits(&self.env.state());
        if !same {
            return self.fail(
                "step after set_state(state())",
                format!("{t1:?} {o1:?} then, from the same state, {t2:?} {o2:?}"),
            );
        }
        Ok(())
    }

    fn invalid_input(&mut self, seed: u64) -> Result<(), CheckFailure> {
        let dim = self.env.observation_space().flat_dim();
        let mut obs = vec![0.0f32; dim];
        let mut short = vec![0.0f32; dim + 1];
        if self.env.reset_into(Some(seed), &mut short).is_ok() {
            return self.fail(
                "invalid input",
                "reset into a buffer of the wrong length succeeded",
            );
        }
        ok(
            self.name,
            "reset",
            self.env.reset_into(Some(seed), &mut obs),
        )?;
        let space = self.env.action_space().clone();
        let bad: Vec<(&str, Vec<f32>, Option<usize>)> = match &space {
            Space::Discrete(n) => vec![
                ("a continuous action", vec![0.0], None),
                ("index n", vec![], Some(*n)),
            ],
            Space::Box { low, .. } => {
                let mut nan = vec![0.0f32; low.len()];
                nan[0] = f32::NAN;
                vec![
                    ("a discrete action", vec![], Some(0)),
                    ("a NaN action", nan, None),
                    (
                        "an action one entry too long",
                        vec![0.0; low.len() + 1],
                        None,
                    ),
                ]
            }
        };
        for (what, buf, d) in &bad {
            if self.env.step_into(action(*d, buf), &mut obs).is_ok() {
                return self.fail("invalid input", format!("stepping with {what} succeeded"));
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut abuf = Vec::new();
        let d = sample(&space, &mut rng, &mut abuf);
        if self.env.step_into(action(d, &abuf), &mut short).is_ok() {
            return self.fail(
                "invalid input",
                "step into a buffer of the wrong length succeeded",
            );
        }
        if self.env.set_state(&[]).is_ok() && !self.env.state().is_empty() {
            return self.fail("invalid input", "set_state with an empty state succeeded");
        }
        Ok(())
    }
}

/// Checks `env` (see the module docs); `seed` seeds the env and the random actions.
/// Each trajectory runs [`MIN_STEPS`] steps, or more (up to [`MAX_STEPS`]) until an
/// episode has ended. Leaves the env in an arbitrary state: reset it afterwards.
pub fn check_env(env: &mut dyn Env, seed: u64) -> Result<CheckReport, CheckFailure> {
    let name = env.name();
    let mut c = Checker { env, name };
    c.spaces()?;
    let a = c.trajectory(seed)?;
    let b = c.trajectory(seed)?;
    if a != b {
        let first = a.rewards.iter().zip(&b.rewards).position(|(x, y)| x != y);
        return c.fail(
            "same seed, same trajectory",
            format!("trajectories differ (first reward difference at {first:?})"),
        );
    }
    c.round_trip(seed)?;
    c.invalid_input(seed)?;
    Ok(CheckReport {
        env: name,
        steps: a.rewards.len(),
        terminations: a.terminations,
        truncations: a.truncations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::classic::CartPole;
    use crate::error::Result;

    /// CartPole with one deliberate flaw.
    struct Broken {
        inner: CartPole,
        flaw: Flaw,
        resets: u64,
        space: Space,
    }

    #[derive(Clone, Copy, PartialEq)]
    enum Flaw {
        None,
        TinySpace,
        IgnoresSeed,
        StepsAfterEnd,
        SetStateNoop,
        AcceptsAnyAction,
    }

    impl Broken {
        fn new(flaw: Flaw) -> Self {
            let inner = CartPole::new();
            let space = match flaw {
                Flaw::TinySpace => Space::uniform_box(4, -0.01, 0.01),
                _ => inner.observation_space().clone(),
            };
            Self {
                inner,
                flaw,
                resets: 0,
                space,
            }
        }
    }

    impl Env for Broken {
        fn name(&self) -> &'static str {
            "Broken"
        }
        fn observation_space(&self) -> &Space {
            &self.space
        }
        fn action_space(&self) -> &Space {
            self.inner.action_space()
        }
        fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
            self.resets += 1;
            let seed = if self.flaw == Flaw::IgnoresSeed {
                Some(self.resets)
            } else {
                seed
            };
            self.inner.reset_into(seed, obs)
        }
        fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
            let action = match (self.flaw, action) {
                (Flaw::AcceptsAnyAction, Action::Continuous(_)) => Action::Discrete(0),
                (_, a) => a,
            };
            match self.inner.step_into(action, obs) {
                Err(EnvError::NeedsReset { .. }) if self.flaw == Flaw::StepsAfterEnd => {
                    self.inner.reset_into(None, obs)?;
                    Ok(StepInfo {
                        reward: 0.0,
                        terminated: false,
                        truncated: false,
                    })
                }
                r => r,
            }
        }
        fn state(&self) -> Vec<f64> {
            self.inner.state()
        }
        fn set_state(&mut self, state: &[f64]) -> Result<()> {
            if self.flaw == Flaw::SetStateNoop {
                return Ok(());
            }
            self.inner.set_state(state)
        }
        fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
            self.inner.observe_into(obs)
        }
    }

    #[test]
    fn catches_each_flaw() {
        assert!(check_env(&mut Broken::new(Flaw::None), 3).is_ok());
        for (flaw, check) in [
            (Flaw::TinySpace, "observation in space"),
            (Flaw::IgnoresSeed, "same seed, same trajectory"),
            (Flaw::StepsAfterEnd, "step after the end needs a reset"),
            (Flaw::SetStateNoop, "step after set_state(state())"),
            (Flaw::AcceptsAnyAction, "invalid input"),
        ] {
            match check_env(&mut Broken::new(flaw), 3) {
                Err(f) => assert_eq!(f.check, check, "{f}"),
                Ok(r) => panic!("flaw not caught: {r:?}"),
            }
        }
    }
}
