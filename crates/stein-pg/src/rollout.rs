//! Rollouts of an ensemble on a [`VecEnv`].
//!
//! The vector env holds `n * E` copies; copy `c` belongs to particle `c / E`.
//! Each step is one actor forward on the `[n, E, obs_dim]` observations
//! (recorded on a [`stein_nn::ForwardTape`] for the update), one draw of every
//! copy's action from the caller's RNG and one `VecEnv::step`. Where copies are
//! truncated the critic is run on their `final_obs` so the returns can
//! bootstrap from it; the critic's values of all the observations come after
//! the last step, in one batch.

use std::time::Instant;

use candle_core::Device;
use rand::Rng;
use stein_envs::{VecActions, VecEnv};
use stein_nn::InferBuffers;

use crate::agent::{ActBuffers, ActionKind, Agent};
use crate::error::{PgError, Result};

/// A finished episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeEnd {
    pub particle: usize,
    /// The env copy's index in the vector env (`0..n * E`).
    pub copy: usize,
    /// Total env steps (all copies) when it ended.
    pub global_step: usize,
    pub ret: f64,
    pub len: usize,
    pub terminated: bool,
}

/// `T` steps of `n * E` copies, all arrays time-major `[T, n * E, ..]`.
#[derive(Debug, Clone)]
pub struct Rollout {
    pub n: usize,
    pub envs_per_particle: usize,
    pub steps: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub obs: Vec<f32>,
    /// The sampled (unclipped) actions; indices as f32 for discrete spaces.
    pub actions: Vec<f32>,
    pub log_probs: Vec<f32>,
    pub rewards: Vec<f32>,
    /// Critic values of `obs` (zero without a critic).
    pub values: Vec<f32>,
    /// Critic values of the observation each action led to, before autoreset
    /// (`V(final_obs)` at truncations, 0 at terminations; zero without a critic).
    pub next_values: Vec<f32>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// Episodes that ended during the rollout.
    pub episodes: Vec<EpisodeEnd>,
    /// Per-sample weights `[T, n * E]` of the estimators' means (`None`: every
    /// sample counts once); see [`Rollout::keep_first_episodes`].
    pub weights: Option<Vec<f32>>,
}

impl Rollout {
    /// Number of copies `n * E`.
    pub fn num_copies(&self) -> usize {
        self.n * self.envs_per_particle
    }

    /// Keeps only each copy's first episode: the samples after it ended get
    /// weight 0 and `episodes` keeps only the first episode of each copy. From
    /// freshly reset copies this leaves whole episodes only, each run to its
    /// end or to the horizon, as rllab's batch sampler collects them
    /// (`whole_paths`), instead of the restarted episodes that the rollout's
    /// end cuts.
    pub fn keep_first_episodes(&mut self) {
        self.keep_first_episodes_until(usize::MAX);
    }

    /// As [`Rollout::keep_first_episodes`], but each particle keeps its
    /// copies' first episodes in copy order only until they hold
    /// `min_samples` samples: whole paths, one after another, until the batch
    /// is full, as rllab's batch sampler draws them (the last path kept runs
    /// to its end). With more copies than the batch needs when no episode ends
    /// early, an agent whose episodes end early still gets `min_samples`
    /// samples; with too few, it gets what its copies hold.
    pub fn keep_first_episodes_until(&mut self, min_samples: usize) {
        let nc = self.num_copies();
        let e = self.envs_per_particle;
        // Each copy's first episode's length (the whole rollout if it never
        // ended).
        let first_len: Vec<usize> = (0..nc)
            .map(|c| {
                (0..self.steps)
                    .find(|&t| self.terminated[t * nc + c] || self.truncated[t * nc + c])
                    .map_or(self.steps, |t| t + 1)
            })
            .collect();
        let mut kept = vec![false; nc];
        for (copies, lens) in kept.chunks_mut(e.max(1)).zip(first_len.chunks(e.max(1))) {
            let mut samples = 0;
            for (keep, len) in copies.iter_mut().zip(lens) {
                if samples >= min_samples {
                    break;
                }
                *keep = true;
                samples += len;
            }
        }
        let mut weights = vec![0.0f32; self.steps * nc];
        for c in (0..nc).filter(|&c| kept[c]) {
            for t in 0..first_len[c] {
                weights[t * nc + c] = 1.0;
            }
        }
        let mut seen = vec![false; nc];
        self.episodes.retain(|ep| {
            kept.get(ep.copy).copied().unwrap_or(false)
                && seen
                    .get_mut(ep.copy)
                    .is_some_and(|s| !std::mem::replace(s, true))
        });
        self.weights = Some(weights);
    }

    /// The samples that carry weight in the estimators' means, all particles
    /// together: every row without [`Rollout::weights`], else the rows of
    /// nonzero weight.
    pub fn weighted_samples(&self) -> usize {
        match &self.weights {
            Some(w) => w.iter().filter(|&&w| w != 0.0).count(),
            None => self.steps * self.num_copies(),
        }
    }

    /// Rows per particle `T * E`.
    pub fn rows_per_particle(&self) -> usize {
        self.steps * self.envs_per_particle
    }

    /// Reorders a time-major `[T, n * E, width]` array into particle-major
    /// `[n, T * E, width]` (row `t * E + j` of particle `i` is copy `i * E + j` at
    /// step `t`).
    pub fn particle_major(&self, data: &[f32], width: usize) -> Result<Vec<f32>> {
        let (n, e, t) = (self.n, self.envs_per_particle, self.steps);
        if data.len() != t * n * e * width {
            return Err(PgError::Shape {
                context: "Rollout::particle_major",
                expected: (t * n * e * width).to_string(),
                got: data.len().to_string(),
            });
        }
        let mut out = Vec::with_capacity(data.len());
        for i in 0..n {
            for s in 0..t {
                let start = (s * n * e + i * e) * width;
                out.extend_from_slice(&data[start..start + e * width]);
            }
        }
        Ok(out)
    }
}

/// Seconds a rollout spent in each of its parts.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RolloutTimes {
    /// `VecEnv::step`.
    pub env_s: f64,
    /// The actor's forwards and the action draws.
    pub act_s: f64,
    /// The critic's forwards.
    pub values_s: f64,
}

/// Steps an ensemble's copies and records rollouts.
#[derive(Debug)]
pub struct Collector {
    venv: VecEnv,
    n: usize,
    e: usize,
    global_step: usize,
    device: Device,
    /// Buffers reused by every step and rollout.
    act: ActBuffers,
    values: InferBuffers,
    clipped: Vec<f32>,
    indices: Vec<usize>,
    times: RolloutTimes,
}

impl Collector {
    /// A collector for `n` particles with `envs_per_particle` copies each of the
    /// registered env `env_name`, reset with `seed` (copy `c` gets `seed + c`).
    pub fn new(
        env_name: &str,
        n: usize,
        envs_per_particle: usize,
        seed: u64,
        device: &Device,
    ) -> Result<Self> {
        let venv = VecEnv::make(env_name, n * envs_per_particle)?;
        Self::from_vec_env(venv, n, envs_per_particle, seed, device)
    }

    /// A collector over an existing vector env of `n * envs_per_particle` copies.
    pub fn from_vec_env(
        mut venv: VecEnv,
        n: usize,
        envs_per_particle: usize,
        seed: u64,
        device: &Device,
    ) -> Result<Self> {
        if n == 0 || envs_per_particle == 0 || venv.num_envs() != n * envs_per_particle {
            return Err(PgError::InvalidParam {
                name: "Collector",
                reason: format!(
                    "{} copies for {n} particles x {envs_per_particle} envs",
                    venv.num_envs()
                ),
            });
        }
        venv.reset(Some(seed))?;
        Ok(Self {
            venv,
            n,
            e: envs_per_particle,
            global_step: 0,
            device: device.clone(),
            act: ActBuffers::default(),
            values: InferBuffers::new(),
            clipped: Vec::new(),
            indices: Vec::new(),
            times: RolloutTimes::default(),
        })
    }

    /// The vector env.
    pub fn vec_env(&self) -> &VecEnv {
        &self.venv
    }

    /// The vector env, mutably (e.g. to set a rayon pool).
    pub fn vec_env_mut(&mut self) -> &mut VecEnv {
        &mut self.venv
    }

    /// Env steps taken so far (all copies).
    pub fn global_step(&self) -> usize {
        self.global_step
    }

    /// Sets the step counter (a run resumed from a checkpoint).
    pub fn set_global_step(&mut self, steps: usize) {
        self.global_step = steps;
    }

    /// The device rollouts' tensors are made on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Where the last rollout's time went.
    pub fn last_times(&self) -> RolloutTimes {
        self.times
    }

    /// Runs `steps` steps of every copy with `agent`'s (stochastic) policy.
    pub fn collect<R: Rng + ?Sized>(
        &mut self,
        agent: &Agent,
        steps: usize,
        rng: &mut R,
    ) -> Result<Rollout> {
        let (n, e) = (self.n, self.e);
        let nc = n * e;
        let d = self.venv.obs_dim();
        if agent.n() != n || agent.obs_dim != d {
            return Err(PgError::Shape {
                context: "Collector::collect",
                expected: format!("{n} particles, obs_dim {d}"),
                got: format!("{} particles, obs_dim {}", agent.n(), agent.obs_dim),
            });
        }
        if steps == 0 {
            return Err(PgError::InvalidParam {
                name: "steps",
                reason: "must be positive".into(),
            });
        }
        let ad = agent.kind.act_dim();
        let mut r = Rollout {
            n,
            envs_per_particle: e,
            steps,
            obs_dim: d,
            act_dim: ad,
            obs: Vec::with_capacity(steps * nc * d),
            actions: Vec::with_capacity(steps * nc * ad),
            log_probs: Vec::with_capacity(steps * nc),
            rewards: Vec::with_capacity(steps * nc),
            values: vec![0.0; steps * nc],
            next_values: vec![0.0; steps * nc],
            terminated: Vec::with_capacity(steps * nc),
            truncated: Vec::with_capacity(steps * nc),
            episodes: Vec::new(),
            weights: None,
        };
        let mut times = RolloutTimes::default();
        self.clipped.resize(nc * ad, 0.0);
        self.indices.resize(nc, 0);
        // The actor's forwards are recorded for the update, whose forward on
        // these observations then takes them (Ensemble::start_tape).
        self.act.tape = Some(agent.actor.start_tape(steps * e)?);
        for t in 0..steps {
            // The copies' observations are particle-major already (copy
            // `i * E + j` is particle i's j-th).
            let clock = Instant::now();
            r.obs.extend_from_slice(self.venv.obs());
            let obs = &r.obs[t * nc * d..(t + 1) * nc * d];
            agent.act_rows(obs, e, rng, false, &mut self.act)?;
            times.act_s += clock.elapsed().as_secs_f64();

            let clock = Instant::now();
            let step = match &agent.kind {
                ActionKind::Discrete(_) => {
                    for (i, a) in self.indices.iter_mut().zip(&self.act.actions) {
                        *i = *a as usize;
                    }
                    self.venv.step(VecActions::Discrete(&self.indices))?
                }
                ActionKind::Gaussian { low, high } => {
                    for (k, (c, a)) in self.clipped.iter_mut().zip(&self.act.actions).enumerate() {
                        let j = k % ad;
                        *c = a.clamp(low[j], high[j]);
                    }
                    self.venv.step(VecActions::Continuous(&self.clipped))?
                }
            };
            times.env_s += clock.elapsed().as_secs_f64();
            r.rewards.extend_from_slice(step.rewards);
            r.terminated.extend_from_slice(step.terminated);
            r.truncated.extend_from_slice(step.truncated);
            if step.truncated.iter().any(|x| *x) {
                let clock = Instant::now();
                if let Some(v) = agent.values_rows(step.final_obs, e, &mut self.values)? {
                    let row = &mut r.next_values[t * nc..(t + 1) * nc];
                    for (c, (nv, vc)) in row.iter_mut().zip(v).enumerate() {
                        if step.truncated[c] && !step.terminated[c] {
                            *nv = *vc;
                        }
                    }
                }
                times.values_s += clock.elapsed().as_secs_f64();
            }
            r.actions.extend_from_slice(&self.act.actions);
            r.log_probs.extend_from_slice(&self.act.log_probs);
            self.global_step += nc;
            for (copy, rec) in self.venv.take_finished() {
                r.episodes.push(EpisodeEnd {
                    particle: copy / e,
                    copy,
                    global_step: self.global_step,
                    ret: rec.ret,
                    len: rec.len,
                    terminated: rec.terminated,
                });
            }
        }
        if let Some(tape) = self.act.tape.take() {
            agent.actor.keep_tape(tape)?;
        }
        // The critic's values of every observation, one batch per particle
        // (the critic does not act, so it need not run step by step), recorded
        // for the update as the actor's are; then those of the last
        // observation for the bootstrap at the end of the rollout.
        let clock = Instant::now();
        if let Some(critic) = &agent.critic {
            let by_particle = r.particle_major(&r.obs, d)?;
            let mut tape = critic.start_tape(steps * e)?;
            let v = critic.tape_step(&mut tape, &by_particle, steps * e)?;
            for (i, vi) in v.chunks_exact(steps * e).enumerate() {
                for (s, vs) in vi.chunks_exact(e).enumerate() {
                    r.values[s * nc + i * e..s * nc + (i + 1) * e].copy_from_slice(vs);
                }
            }
            critic.keep_tape(tape)?;
        }
        let last = match agent.values_rows(self.venv.obs(), e, &mut self.values)? {
            Some(v) => v.to_vec(),
            None => vec![0.0; nc],
        };
        times.values_s += clock.elapsed().as_secs_f64();
        self.times = times;
        // Bootstrap values where the episode goes on: the next step's value, or the
        // value of the last observation at the end of the rollout.
        for t in 0..steps {
            for (c, last_c) in last.iter().enumerate() {
                let i = t * nc + c;
                if !(r.terminated[i] || r.truncated[i]) {
                    r.next_values[i] = if t + 1 < steps {
                        r.values[i + nc]
                    } else {
                        *last_c
                    };
                }
            }
        }
        if let Some(i) = r.rewards.iter().position(|x| !x.is_finite()) {
            return Err(PgError::NonFinite(format!(
                "reward at step {} copy {}",
                i / nc,
                i % nc
            )));
        }
        Ok(r)
    }
}
