//! Wrappers: each implements [`Env`] over any inner `Env` and changes one thing.
//!
//! | wrapper | changes |
//! |---------|---------|
//! | [`TimeLimit`] | sets `truncated` on the `max_steps`-th step of an episode (Gymnasium's `TimeLimit`) |
//! | [`EpisodicReward`] | reward 0 on every step, the episode's summed reward on the step it ends (Gangwani, Liu & Peng 2019, arXiv 1805.10309) |
//! | [`RewardScale`] | multiplies the reward by a constant |
//! | [`NormalizeObservation`] | standardises observations with running mean and variance (Gymnasium's `NormalizeObservation`) |
//! | [`UnitBoxObservation`] | maps each bounded observation dimension onto `[-1, 1]`, leaving unbounded ones as they are |
//! | [`EpisodeStats`] | records the return and length of finished episodes (Gymnasium's `RecordEpisodeStatistics`) |
//! | [`InitialStates`] | starts every episode from a state drawn from a fixed list (e.g. another simulator's start states) |
//!
//! Order matters as in Gymnasium: put [`EpisodicReward`] and [`EpisodeStats`]
//! outside [`TimeLimit`] so that a truncation ends their episode too. All wrappers
//! delegate `state`/`set_state` to the inner env; their own bookkeeping (step
//! counters, sums, statistics) is not part of the state and is untouched by
//! `set_state`.

use std::collections::VecDeque;
use std::sync::Arc;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::env::{Action, Env, StepInfo};
use crate::error::{EnvError, Result};
use crate::space::Space;

macro_rules! delegate_common {
    () => {
        fn name(&self) -> &'static str {
            self.inner.name()
        }
        fn action_space(&self) -> &Space {
            self.inner.action_space()
        }
        fn state(&self) -> Vec<f64> {
            self.inner.state()
        }
        fn set_state(&mut self, state: &[f64]) -> Result<()> {
            self.inner.set_state(state)
        }
    };
}

macro_rules! inner_access {
    () => {
        /// The wrapped env.
        pub fn inner(&self) -> &E {
            &self.inner
        }
        /// The wrapped env, mutably.
        pub fn inner_mut(&mut self) -> &mut E {
            &mut self.inner
        }
        /// Unwraps the inner env.
        pub fn into_inner(self) -> E {
            self.inner
        }
    };
}

/// Truncates episodes after `max_steps` steps (Gymnasium's `TimeLimit`).
///
/// `truncated` is set on the step that brings the episode's step count to
/// `max_steps`, whether or not that step also terminated (as Gymnasium). Stepping
/// after a truncation without a reset gives [`EnvError::NeedsReset`]. The step count
/// restarts at `reset`; `set_state` leaves it as it is.
#[derive(Debug, Clone)]
pub struct TimeLimit<E> {
    inner: E,
    max_steps: usize,
    elapsed: usize,
    truncated: bool,
}

impl<E: Env> TimeLimit<E> {
    /// Wraps `inner`; `max_steps` must be at least 1.
    pub fn new(inner: E, max_steps: usize) -> Result<Self> {
        if max_steps == 0 {
            return Err(EnvError::InvalidParam {
                name: "max_steps",
                reason: "must be at least 1".into(),
            });
        }
        Ok(Self {
            inner,
            max_steps,
            elapsed: 0,
            truncated: false,
        })
    }

    /// The limit.
    pub fn max_steps(&self) -> usize {
        self.max_steps
    }

    /// Steps taken in the current episode.
    pub fn elapsed(&self) -> usize {
        self.elapsed
    }

    inner_access!();
}

impl<E: Env> Env for TimeLimit<E> {
    delegate_common!();

    fn observation_space(&self) -> &Space {
        self.inner.observation_space()
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        self.inner.reset_into(seed, obs)?;
        self.elapsed = 0;
        self.truncated = false;
        Ok(())
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        if self.truncated {
            return Err(EnvError::NeedsReset {
                env: self.inner.name(),
                what: "step after truncation",
            });
        }
        let mut info = self.inner.step_into(action, obs)?;
        self.elapsed += 1;
        if self.elapsed >= self.max_steps {
            info.truncated = true;
            self.truncated = true;
        }
        Ok(info)
    }

    fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
        self.inner.observe_into(obs)
    }
}

/// The episodic (delayed) reward setting of Gangwani, Liu & Peng 2019 (arXiv
/// 1805.10309):
/// reward 0 on every step, the sum of the episode's rewards on the step it ends
/// (terminated or truncated). The sum restarts at `reset`.
#[derive(Debug, Clone)]
pub struct EpisodicReward<E> {
    inner: E,
    sum: f64,
}

impl<E: Env> EpisodicReward<E> {
    /// Wraps `inner`.
    pub fn new(inner: E) -> Self {
        Self { inner, sum: 0.0 }
    }

    /// The inner reward summed so far in this episode.
    pub fn pending(&self) -> f64 {
        self.sum
    }

    inner_access!();
}

impl<E: Env> Env for EpisodicReward<E> {
    delegate_common!();

    fn observation_space(&self) -> &Space {
        self.inner.observation_space()
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        self.inner.reset_into(seed, obs)?;
        self.sum = 0.0;
        Ok(())
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        let mut info = self.inner.step_into(action, obs)?;
        self.sum += info.reward;
        if info.done() {
            info.reward = self.sum;
            self.sum = 0.0;
        } else {
            info.reward = 0.0;
        }
        Ok(info)
    }

    fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
        self.inner.observe_into(obs)
    }
}

/// Multiplies every reward by a finite constant.
#[derive(Debug, Clone)]
pub struct RewardScale<E> {
    inner: E,
    scale: f64,
}

impl<E: Env> RewardScale<E> {
    /// Wraps `inner`; `scale` must be finite.
    pub fn new(inner: E, scale: f64) -> Result<Self> {
        if !scale.is_finite() {
            return Err(EnvError::InvalidParam {
                name: "scale",
                reason: format!("must be finite, got {scale}"),
            });
        }
        Ok(Self { inner, scale })
    }

    /// The factor.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    inner_access!();
}

impl<E: Env> Env for RewardScale<E> {
    delegate_common!();

    fn observation_space(&self) -> &Space {
        self.inner.observation_space()
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        self.inner.reset_into(seed, obs)
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        let mut info = self.inner.step_into(action, obs)?;
        info.reward *= self.scale;
        Ok(info)
    }

    fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
        self.inner.observe_into(obs)
    }
}

/// Running mean and variance of vectors (parallel-moments update, as Gymnasium's
/// `RunningMeanStd`): starts at mean 0, variance 1, count `1e-4`.
#[derive(Debug, Clone, PartialEq)]
pub struct RunningMeanStd {
    /// Per-entry mean.
    pub mean: Vec<f64>,
    /// Per-entry (population) variance.
    pub var: Vec<f64>,
    /// Number of vectors seen (plus the initial `1e-4`).
    pub count: f64,
}

impl RunningMeanStd {
    /// Fresh statistics of `dim`-vectors.
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    /// Adds one vector (a batch of one: its variance 0).
    pub fn update(&mut self, x: &[f32]) {
        let tot = self.count + 1.0;
        for ((m, v), &xi) in self.mean.iter_mut().zip(&mut self.var).zip(x) {
            let delta = f64::from(xi) - *m;
            *m += delta / tot;
            let m2 = *v * self.count + delta * delta * self.count / tot;
            *v = m2 / tot;
        }
        self.count = tot;
    }

    fn check(&self, dim: usize) -> Result<()> {
        let ok = self.mean.len() == dim
            && self.var.len() == dim
            && self.count.is_finite()
            && self.count > 0.0
            && self.mean.iter().all(|m| m.is_finite())
            && self.var.iter().all(|v| v.is_finite() && *v >= 0.0);
        if ok {
            Ok(())
        } else {
            Err(EnvError::InvalidParam {
                name: "RunningMeanStd",
                reason: format!(
                    "needs {dim} finite means, {dim} finite variances >= 0 and a count > 0"
                ),
            })
        }
    }
}

/// Standardises observations: `(obs - mean) / sqrt(var + epsilon)` with running
/// statistics updated by every observation from `reset` and `step` (before it is
/// normalised, as Gymnasium), unless frozen. `epsilon` defaults to `1e-8`. The
/// observation space becomes unbounded. `observe_into` normalises without updating.
#[derive(Debug, Clone)]
pub struct NormalizeObservation<E> {
    inner: E,
    stats: RunningMeanStd,
    epsilon: f64,
    frozen: bool,
    space: Space,
}

impl<E: Env> NormalizeObservation<E> {
    /// Wraps `inner` with fresh statistics.
    pub fn new(inner: E) -> Self {
        let dim = inner.observation_space().flat_dim();
        Self {
            inner,
            stats: RunningMeanStd::new(dim),
            epsilon: 1e-8,
            frozen: false,
            space: Space::uniform_box(dim, f32::NEG_INFINITY, f32::INFINITY),
        }
    }

    /// Sets the epsilon added to the variance (finite and > 0).
    pub fn with_epsilon(mut self, epsilon: f64) -> Result<Self> {
        if !(epsilon.is_finite() && epsilon > 0.0) {
            return Err(EnvError::InvalidParam {
                name: "epsilon",
                reason: format!("must be > 0, got {epsilon}"),
            });
        }
        self.epsilon = epsilon;
        Ok(self)
    }

    /// Stops updating the statistics (for evaluation).
    pub fn freeze(&mut self) {
        self.frozen = true;
    }

    /// Resumes updating the statistics.
    pub fn unfreeze(&mut self) {
        self.frozen = false;
    }

    /// Whether the statistics are frozen.
    pub fn is_frozen(&self) -> bool {
        self.frozen
    }

    /// The running statistics.
    pub fn stats(&self) -> &RunningMeanStd {
        &self.stats
    }

    /// Replaces the statistics (e.g. from a checkpoint); they must match the
    /// observation dimension and be finite with `var >= 0`, `count > 0`.
    pub fn set_stats(&mut self, stats: RunningMeanStd) -> Result<()> {
        stats.check(self.space.flat_dim())?;
        self.stats = stats;
        Ok(())
    }

    /// Normalises `obs` in place with the current statistics.
    pub fn normalize(&self, obs: &mut [f32]) {
        for ((o, m), v) in obs.iter_mut().zip(&self.stats.mean).zip(&self.stats.var) {
            *o = ((f64::from(*o) - m) / (v + self.epsilon).sqrt()) as f32;
        }
    }

    fn process(&mut self, obs: &mut [f32]) {
        if !self.frozen {
            self.stats.update(obs);
        }
        self.normalize(obs);
    }

    inner_access!();
}

impl<E: Env> Env for NormalizeObservation<E> {
    delegate_common!();

    fn observation_space(&self) -> &Space {
        &self.space
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        self.inner.reset_into(seed, obs)?;
        self.process(obs);
        Ok(())
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        let info = self.inner.step_into(action, obs)?;
        self.process(obs);
        Ok(info)
    }

    fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
        self.inner.observe_into(obs)?;
        self.normalize(obs);
        Ok(())
    }
}

/// Maps each observation dimension with finite bounds `[low, high]` linearly
/// onto `[-1, 1]`, `2 (obs - low) / (high - low) - 1`, and leaves a dimension
/// with an infinite bound as it is: the observation filter that Flood Sung's
/// TensorFlow DDPG, which jsikyoon's SVPG-DDPG builds on, puts around every
/// env. The observation space's finite bounds become `[-1, 1]`.
#[derive(Debug, Clone)]
pub struct UnitBoxObservation<E> {
    inner: E,
    /// Per dimension `(centre, half-width)`; `(0, 1)` leaves it unchanged.
    affine: Vec<(f32, f32)>,
    space: Space,
}

impl<E: Env> UnitBoxObservation<E> {
    /// Wraps `inner`, whose observation space must be a box with `low < high`
    /// wherever both bounds are finite.
    pub fn new(inner: E) -> Result<Self> {
        let Space::Box { low, high } = inner.observation_space() else {
            return Err(EnvError::InvalidParam {
                name: "observation_space",
                reason: "UnitBoxObservation needs a box observation space".into(),
            });
        };
        let mut affine = Vec::with_capacity(low.len());
        let (mut new_low, mut new_high) = (low.clone(), high.clone());
        for (d, (&l, &h)) in low.iter().zip(high).enumerate() {
            if l.is_finite() && h.is_finite() {
                if h <= l {
                    return Err(EnvError::InvalidParam {
                        name: "observation_space",
                        reason: format!("dimension {d} has low {l} >= high {h}"),
                    });
                }
                affine.push((0.5 * (l + h), 0.5 * (h - l)));
                new_low[d] = -1.0;
                new_high[d] = 1.0;
            } else {
                affine.push((0.0, 1.0));
            }
        }
        Ok(Self {
            inner,
            affine,
            space: Space::boxed(new_low, new_high),
        })
    }

    fn map(&self, obs: &mut [f32]) {
        for (o, (centre, half)) in obs.iter_mut().zip(&self.affine) {
            *o = (*o - centre) / half;
        }
    }

    inner_access!();
}

impl<E: Env> Env for UnitBoxObservation<E> {
    delegate_common!();

    fn observation_space(&self) -> &Space {
        &self.space
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        self.inner.reset_into(seed, obs)?;
        self.map(obs);
        Ok(())
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        let info = self.inner.step_into(action, obs)?;
        self.map(obs);
        Ok(info)
    }

    fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
        self.inner.observe_into(obs)?;
        self.map(obs);
        Ok(())
    }
}

/// The return and length of one finished episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeRecord {
    /// Sum of the rewards the wrapper saw.
    pub ret: f64,
    /// Number of steps.
    pub len: usize,
    /// Whether it ended by termination (else by truncation).
    pub terminated: bool,
}

/// Records the return and length of every finished episode (Gymnasium's
/// `RecordEpisodeStatistics`). Keeps the last `capacity` records (default 100);
/// `take_finished` drains them. An episode cut short by `reset` is not recorded.
#[derive(Debug, Clone)]
pub struct EpisodeStats<E> {
    inner: E,
    ret: f64,
    len: usize,
    finished: VecDeque<EpisodeRecord>,
    capacity: usize,
    total: usize,
}

impl<E: Env> EpisodeStats<E> {
    /// Wraps `inner`, keeping the last 100 records.
    pub fn new(inner: E) -> Self {
        Self {
            inner,
            ret: 0.0,
            len: 0,
            finished: VecDeque::new(),
            capacity: 100,
            total: 0,
        }
    }

    /// Keeps the last `capacity` records (at least 1).
    pub fn with_capacity(mut self, capacity: usize) -> Result<Self> {
        if capacity == 0 {
            return Err(EnvError::InvalidParam {
                name: "capacity",
                reason: "must be at least 1".into(),
            });
        }
        self.capacity = capacity;
        while self.finished.len() > capacity {
            self.finished.pop_front();
        }
        Ok(self)
    }

    /// The most recent finished episode.
    pub fn last(&self) -> Option<EpisodeRecord> {
        self.finished.back().copied()
    }

    /// The kept records, oldest first.
    pub fn finished(&self) -> impl ExactSizeIterator<Item = &EpisodeRecord> {
        self.finished.iter()
    }

    /// Removes and returns the kept records, oldest first.
    pub fn take_finished(&mut self) -> Vec<EpisodeRecord> {
        self.finished.drain(..).collect()
    }

    /// How many episodes have finished since the wrapper was built.
    pub fn total_finished(&self) -> usize {
        self.total
    }

    /// Return and length of the episode in progress.
    pub fn current(&self) -> (f64, usize) {
        (self.ret, self.len)
    }

    inner_access!();
}

impl<E: Env> Env for EpisodeStats<E> {
    delegate_common!();

    fn observation_space(&self) -> &Space {
        self.inner.observation_space()
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        self.inner.reset_into(seed, obs)?;
        self.ret = 0.0;
        self.len = 0;
        Ok(())
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        let info = self.inner.step_into(action, obs)?;
        self.ret += info.reward;
        self.len += 1;
        if info.done() {
            if self.finished.len() == self.capacity {
                self.finished.pop_front();
            }
            self.finished.push_back(EpisodeRecord {
                ret: self.ret,
                len: self.len,
                terminated: info.terminated,
            });
            self.total += 1;
            self.ret = 0.0;
            self.len = 0;
        }
        Ok(info)
    }

    fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
        self.inner.observe_into(obs)
    }
}

/// Starts every episode from a state drawn uniformly from a fixed list, set
/// through the inner env's `set_state` after its own reset (so the inner env's
/// episode bookkeeping, such as a [`TimeLimit`]'s step count, restarts as
/// usual). The list is shared (`Arc`) so that many env copies hold one.
///
/// The draw uses the wrapper's own RNG, reseeded by `reset(Some(seed))` as the
/// inner env's is, so a seeded reset gives the same start state every time.
#[derive(Debug, Clone)]
pub struct InitialStates<E> {
    inner: E,
    states: Arc<[Vec<f64>]>,
    rng: ChaCha8Rng,
}

impl<E: Env> InitialStates<E> {
    /// Wraps `inner`. `states` must be non-empty, every state as long as
    /// `inner.state()` and finite; `seed` seeds the draws until a seeded reset.
    pub fn new(inner: E, states: Arc<[Vec<f64>]>, seed: u64) -> Result<Self> {
        let dim = inner.state().len();
        if states.is_empty() {
            return Err(EnvError::InvalidParam {
                name: "states",
                reason: "the list of initial states is empty".into(),
            });
        }
        for (i, s) in states.iter().enumerate() {
            if s.len() != dim || !s.iter().all(|v| v.is_finite()) {
                return Err(EnvError::InvalidParam {
                    name: "states",
                    reason: format!(
                        "state {i} must be {dim} finite numbers (the inner env's state), got {s:?}"
                    ),
                });
            }
        }
        Ok(Self {
            inner,
            states,
            rng: crate::validate::rng_from_seed(seed),
        })
    }

    inner_access!();
}

impl<E: Env> Env for InitialStates<E> {
    delegate_common!();

    fn observation_space(&self) -> &Space {
        self.inner.observation_space()
    }

    fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<()> {
        self.inner.reset_into(seed, obs)?;
        if let Some(seed) = seed {
            self.rng = crate::validate::rng_from_seed(seed);
        }
        let i = self.rng.random_range(0..self.states.len());
        self.inner.set_state(&self.states[i])?;
        self.inner.observe_into(obs)
    }

    fn step_into(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepInfo> {
        self.inner.step_into(action, obs)
    }

    fn observe_into(&self, obs: &mut [f32]) -> Result<()> {
        self.inner.observe_into(obs)
    }
}
