//! `VecEnv`: N copies of an env stepped together into contiguous buffers.
//!
//! Buffers, all copy-major (copy `i` owns entries `i * dim .. (i + 1) * dim`):
//! * `obs` `[N * obs_dim]` (f32): after [`VecEnv::step`] the observation to act on
//!   next, i.e. the first observation of a new episode where a copy's episode ended;
//! * `final_obs` `[N * obs_dim]` (f32): the observation each copy's action led to,
//!   before any reset. Where a copy is done it is the last observation of the
//!   finished episode (bootstrap from it when `truncated`); elsewhere it equals `obs`;
//! * `rewards` `[N]` (f32), `terminated` `[N]`, `truncated` `[N]` (bool).
//!
//! Autoreset (Gymnasium's `AutoresetMode.SAME_STEP`): when a copy's episode ends,
//! its final observation is copied into `final_obs` and the copy is reset in the same
//! call with `reset(None)` (continuing its own RNG), so every step returns an
//! observation to act on. `reset(Some(seed))` seeds copy `i` with `seed + i`.
//!
//! Parallelism: sequential by default; [`VecEnv::with_pool`] steps the copies on a
//! rayon pool the caller owns, in chunks of at least `min_chunk` copies. Each copy
//! only touches its own env and its own slices, so the buffers are bit-identical
//! whatever the pool's thread count. Errors: the error of the lowest-numbered
//! failing copy, as [`EnvError::VecCopy`]; after an error the buffers are
//! unspecified and the vector env should be reset.

use std::sync::Arc;

use rayon::prelude::*;
use rayon::ThreadPool;

use crate::env::{Action, Env, StepInfo};
use crate::error::{EnvError, Result};
use crate::registry;
use crate::space::Space;
use crate::wrappers::EpisodeRecord;

/// One action per copy: indices for a discrete action space, a flat
/// `[N * act_dim]` slice for a box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VecActions<'a> {
    Discrete(&'a [usize]),
    Continuous(&'a [f32]),
}

/// The buffers after a step or reset (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VecStep<'a> {
    pub obs: &'a [f32],
    pub final_obs: &'a [f32],
    pub rewards: &'a [f32],
    pub terminated: &'a [bool],
    pub truncated: &'a [bool],
}

/// N copies of one env, stepped together (see the module docs).
pub struct VecEnv {
    envs: Vec<Box<dyn Env>>,
    pool: Option<Arc<ThreadPool>>,
    min_chunk: usize,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    final_obs: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    results: Vec<Result<StepInfo>>,
    ep_return: Vec<f64>,
    ep_len: Vec<usize>,
    finished: Vec<(usize, EpisodeRecord)>,
}

impl std::fmt::Debug for VecEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VecEnv")
            .field("env", &self.envs.first().map(|e| e.name()))
            .field("num_envs", &self.envs.len())
            .field(
                "threads",
                &self.pool.as_ref().map(|p| p.current_num_threads()),
            )
            .finish()
    }
}

/// Steps one copy with same-step autoreset.
fn step_copy(
    env: &mut dyn Env,
    action: Action<'_>,
    obs: &mut [f32],
    final_obs: &mut [f32],
) -> Result<StepInfo> {
    let info = env.step_into(action, obs)?;
    final_obs.copy_from_slice(obs);
    if info.done() {
        env.reset_into(None, obs)?;
    }
    Ok(info)
}

impl VecEnv {
    /// A vector env over the given copies: at least one, all with the same spaces and
    /// a non-empty observation.
    pub fn new(envs: Vec<Box<dyn Env>>) -> Result<Self> {
        let first = envs.first().ok_or_else(|| EnvError::InvalidParam {
            name: "envs",
            reason: "needs at least one env".into(),
        })?;
        let (obs_space, act_space) = (
            first.observation_space().clone(),
            first.action_space().clone(),
        );
        if envs
            .iter()
            .any(|e| *e.observation_space() != obs_space || *e.action_space() != act_space)
        {
            return Err(EnvError::InvalidParam {
                name: "envs",
                reason: "all copies must have the same observation and action spaces".into(),
            });
        }
        let (n, obs_dim, act_dim) = (envs.len(), obs_space.flat_dim(), act_space.flat_dim());
        if obs_dim == 0 {
            return Err(EnvError::InvalidParam {
                name: "envs",
                reason: "empty observations".into(),
            });
        }
        Ok(Self {
            envs,
            pool: None,
            min_chunk: 8,
            obs_dim,
            act_dim,
            obs: vec![0.0; n * obs_dim],
            final_obs: vec![0.0; n * obs_dim],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            results: Vec::with_capacity(n),
            ep_return: vec![0.0; n],
            ep_len: vec![0; n],
            finished: Vec::new(),
        })
    }

    /// `n` copies built by `f(i)`.
    pub fn from_fn(n: usize, mut f: impl FnMut(usize) -> Result<Box<dyn Env>>) -> Result<Self> {
        Self::new((0..n).map(&mut f).collect::<Result<Vec<_>>>()?)
    }

    /// `n` copies of the registered env `name` (with its time limit, as `make`).
    pub fn make(name: &str, n: usize) -> Result<Self> {
        let spec = registry::spec(name)?;
        Self::from_fn(n, |_| spec.make())
    }

    /// Steps the copies on `pool` (results do not depend on its thread count).
    pub fn with_pool(mut self, pool: Arc<ThreadPool>) -> Self {
        self.pool = Some(pool);
        self
    }

    /// Sets or removes the pool.
    pub fn set_pool(&mut self, pool: Option<Arc<ThreadPool>>) {
        self.pool = pool;
    }

    /// Smallest number of copies a pool task steps (default 8; at least 1).
    pub fn with_min_chunk(mut self, min_chunk: usize) -> Self {
        self.min_chunk = min_chunk.max(1);
        self
    }

    /// Number of copies.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Entries of one observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Entries of one action (1 for a discrete space).
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// The copies' observation space.
    pub fn observation_space(&self) -> &Space {
        self.envs[0].observation_space()
    }

    /// The copies' action space.
    pub fn action_space(&self) -> &Space {
        self.envs[0].action_space()
    }

    /// The copies.
    pub fn envs(&self) -> &[Box<dyn Env>] {
        &self.envs
    }

    /// The copies, mutably (changing one's state behind the vector env's back is the
    /// caller's business).
    pub fn envs_mut(&mut self) -> &mut [Box<dyn Env>] {
        &mut self.envs
    }

    /// Observations `[N * obs_dim]`.
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }

    /// Observations the last actions led to, before autoreset `[N * obs_dim]`.
    pub fn final_obs(&self) -> &[f32] {
        &self.final_obs
    }

    /// Rewards of the last step `[N]`.
    pub fn rewards(&self) -> &[f32] {
        &self.rewards
    }

    /// Terminated flags of the last step `[N]`.
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }

    /// Truncated flags of the last step `[N]`.
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }

    /// All buffers at once.
    pub fn buffers(&self) -> VecStep<'_> {
        VecStep {
            obs: &self.obs,
            final_obs: &self.final_obs,
            rewards: &self.rewards,
            terminated: &self.terminated,
            truncated: &self.truncated,
        }
    }

    /// Episodes finished since the last call, as `(copy, record)` in step order and,
    /// within a step, copy order; drains them.
    pub fn take_finished(&mut self) -> Vec<(usize, EpisodeRecord)> {
        std::mem::take(&mut self.finished)
    }

    /// Resets every copy: copy `i` with `seed + i` (wrapping), or continuing its RNG
    /// when `seed` is `None`. Clears rewards, flags and the episode counters;
    /// `final_obs` equals `obs`.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<VecStep<'_>> {
        let d = self.obs_dim;
        let work = |(i, env, o): (usize, &mut Box<dyn Env>, &mut [f32])| -> Result<StepInfo> {
            env.reset_into(seed.map(|s| s.wrapping_add(i as u64)), o)?;
            Ok(StepInfo {
                reward: 0.0,
                terminated: false,
                truncated: false,
            })
        };
        let (envs, obs, results) = (&mut self.envs, &mut self.obs, &mut self.results);
        match &self.pool {
            Some(pool) => pool.install(|| {
                envs.par_iter_mut()
                    .zip(obs.par_chunks_mut(d))
                    .enumerate()
                    .with_min_len(self.min_chunk)
                    .map(|(i, (e, o))| work((i, e, o)))
                    .collect_into_vec(results)
            }),
            None => {
                results.clear();
                results.extend(
                    envs.iter_mut()
                        .zip(obs.chunks_mut(d))
                        .enumerate()
                        .map(|(i, (e, o))| work((i, e, o))),
                );
            }
        }
        first_error(results)?;
        self.final_obs.copy_from_slice(&self.obs);
        self.rewards.fill(0.0);
        self.terminated.fill(false);
        self.truncated.fill(false);
        self.ep_return.fill(0.0);
        self.ep_len.fill(0);
        self.finished.clear();
        Ok(self.buffers())
    }

    /// Steps every copy with its action, autoresetting copies whose episode ends.
    pub fn step(&mut self, actions: VecActions<'_>) -> Result<VecStep<'_>> {
        let (n, d, ad) = (self.envs.len(), self.obs_dim, self.act_dim);
        let name = self.envs[0].name();
        match (actions, self.envs[0].action_space()) {
            (VecActions::Discrete(a), Space::Discrete(_)) if a.len() != n => {
                return Err(EnvError::ActionShape {
                    env: name,
                    expected: n,
                    got: a.len(),
                })
            }
            (VecActions::Continuous(a), Space::Box { .. }) if a.len() != n * ad => {
                return Err(EnvError::ActionShape {
                    env: name,
                    expected: n * ad,
                    got: a.len(),
                })
            }
            (VecActions::Discrete(_), Space::Box { .. }) => {
                return Err(EnvError::ActionKind {
                    env: name,
                    expected: "continuous",
                })
            }
            (VecActions::Continuous(_), Space::Discrete(_)) => {
                return Err(EnvError::ActionKind {
                    env: name,
                    expected: "discrete",
                })
            }
            _ => {}
        }
        let action_of = |i: usize| match actions {
            VecActions::Discrete(a) => Action::Discrete(a[i]),
            VecActions::Continuous(a) => Action::Continuous(&a[i * ad..(i + 1) * ad]),
        };
        let (envs, obs, final_obs, results) = (
            &mut self.envs,
            &mut self.obs,
            &mut self.final_obs,
            &mut self.results,
        );
        match &self.pool {
            Some(pool) => pool.install(|| {
                envs.par_iter_mut()
                    .zip(obs.par_chunks_mut(d))
                    .zip(final_obs.par_chunks_mut(d))
                    .enumerate()
                    .with_min_len(self.min_chunk)
                    .map(|(i, ((e, o), fo))| step_copy(&mut **e, action_of(i), o, fo))
                    .collect_into_vec(results)
            }),
            None => {
                results.clear();
                results.extend(
                    envs.iter_mut()
                        .zip(obs.chunks_mut(d))
                        .zip(final_obs.chunks_mut(d))
                        .enumerate()
                        .map(|(i, ((e, o), fo))| step_copy(&mut **e, action_of(i), o, fo)),
                );
            }
        }
        first_error(results)?;
        for (i, r) in self.results.iter().enumerate() {
            if let Ok(info) = r {
                self.rewards[i] = info.reward as f32;
                self.terminated[i] = info.terminated;
                self.truncated[i] = info.truncated;
                self.ep_return[i] += info.reward;
                self.ep_len[i] += 1;
                if info.done() {
                    let rec = EpisodeRecord {
                        ret: self.ep_return[i],
                        len: self.ep_len[i],
                        terminated: info.terminated,
                    };
                    self.finished.push((i, rec));
                    self.ep_return[i] = 0.0;
                    self.ep_len[i] = 0;
                }
            }
        }
        Ok(self.buffers())
    }
}

fn first_error(results: &mut [Result<StepInfo>]) -> Result<()> {
    for (index, r) in results.iter_mut().enumerate() {
        if let Err(e) = r {
            let source = Box::new(std::mem::replace(
                e,
                EnvError::InvalidParam {
                    name: "VecEnv",
                    reason: "error already reported".into(),
                },
            ));
            return Err(EnvError::VecCopy { index, source });
        }
    }
    Ok(())
}
