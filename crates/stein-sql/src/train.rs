//! The off-policy loop shared by soft Q-learning, DDPG and SAC: collect one
//! environment step at a time into the replay buffer, update from minibatches,
//! evaluate, write metrics as CSV, checkpoint and resume.
//!
//! * Actions live in `[-1, 1]^D` (the tanh outputs); the loop maps them affinely
//!   onto the environment's box. The buffer stores the `[-1, 1]` action.
//! * `terminated` is stored for the Bellman target; a time-limit truncation is
//!   stored as not terminated, so it bootstraps (Pardo, Tavakoli, Levdik &
//!   Kormushev 2018, "Time Limits in Reinforcement Learning", arXiv 1712.00378).
//! * Before `learning_starts` steps, actions are uniform on `[-1, 1]^D`.
//! * Episode `e` of seed `s` resets the env with seed [`episode_seed`]`(s, e)`, so
//!   a run resumed from a checkpoint (taken at an episode boundary) continues
//!   exactly as the uninterrupted run would have.
//! * [`train_observed`] calls an observer at every episode's end, which sees the
//!   run's progress and can end it early (the final evaluation still runs).
//! * Files in the run folder: `metrics.csv` (`global_step,metric,value`, CleanRL's
//!   names: `charts/episodic_return`, `eval/mean_return`, `losses/*`),
//!   `checkpoint.safetensors` (networks, optimizers, replay buffer) and
//!   `state.json` (counters, the RNG's position, the evaluations so far), each
//!   written atomically.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use candle_core::Device;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use stein_envs::{registry, Action, Env, Space};
use stein_nn::{Checkpoint, ReplayBuffer, ReplaySample};

use crate::algorithm::Sql;
use crate::ddpg::Ddpg;
use crate::error::{Result, SqlError};
use crate::params::QParams;
use crate::sac::Sac;

/// An off-policy learner the loop can drive.
pub trait Learner {
    /// The shared Q settings (buffer, batch, schedule).
    fn q_params(&self) -> &QParams;
    /// State and action dimensions the networks take.
    fn dims(&self) -> (usize, usize);
    /// The action to collect with, in `[-1, 1]^D`.
    fn explore(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> Result<Vec<f32>>;
    /// The action of an evaluation rollout (SQL: a sample of the stochastic
    /// policy; DDPG: `mu(s)`; SAC: `tanh(mu(s))`).
    fn evaluation_action(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> Result<Vec<f32>>;
    /// One gradient update; named figures for the CSV.
    fn learn(
        &mut self,
        batch: &ReplaySample,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<(&'static str, f64)>>;
    fn save(&self, ck: &mut Checkpoint) -> Result<()>;
    fn restore(&mut self, ck: &Checkpoint) -> Result<()>;
}

impl Learner for Sql {
    fn q_params(&self) -> &QParams {
        &self.params().get().q
    }
    fn dims(&self) -> (usize, usize) {
        (self.critic().obs_dim(), self.critic().act_dim())
    }
    fn explore(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        self.sample_actions(obs, 1, rng)
    }
    fn evaluation_action(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        self.sample_actions(obs, 1, rng)
    }
    fn learn(
        &mut self,
        batch: &ReplaySample,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<(&'static str, f64)>> {
        let s = self.update(batch, rng)?;
        Ok(vec![
            ("losses/q_loss", s.q_loss),
            ("losses/mean_q", s.mean_q),
            ("losses/soft_value", s.mean_value),
            ("svgd/bandwidth", s.bandwidth),
            ("svgd/mean_kernel", s.mean_kernel),
            ("svgd/phi_norm", s.phi_norm),
        ])
    }
    fn save(&self, ck: &mut Checkpoint) -> Result<()> {
        Sql::save(self, ck)
    }
    fn restore(&mut self, ck: &Checkpoint) -> Result<()> {
        Sql::restore(self, ck)
    }
}

impl Learner for Ddpg {
    fn q_params(&self) -> &QParams {
        self.params_q()
    }
    fn dims(&self) -> (usize, usize) {
        (self.critic().obs_dim(), self.critic().act_dim())
    }
    fn explore(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        self.action(obs, true, rng)
    }
    fn evaluation_action(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        self.action(obs, false, rng)
    }
    fn learn(
        &mut self,
        batch: &ReplaySample,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<(&'static str, f64)>> {
        let s = self.update(batch, rng)?;
        Ok(vec![
            ("losses/q_loss", s.q_loss),
            ("losses/mean_q", s.mean_q),
            ("losses/actor_loss", s.actor_loss),
        ])
    }
    fn save(&self, ck: &mut Checkpoint) -> Result<()> {
        Ddpg::save(self, ck)
    }
    fn restore(&mut self, ck: &Checkpoint) -> Result<()> {
        Ddpg::restore(self, ck)
    }
}

impl Learner for Sac {
    fn q_params(&self) -> &QParams {
        &self.params().get().q
    }
    fn dims(&self) -> (usize, usize) {
        (self.actor().obs_dim(), self.actor().act_dim())
    }
    fn explore(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        self.action(obs, false, rng)
    }
    /// `tanh(mu(s))`, as Stable-Baselines3's and rl-zoo's deterministic
    /// evaluation.
    fn evaluation_action(&self, obs: &[f32], rng: &mut ChaCha8Rng) -> Result<Vec<f32>> {
        self.action(obs, true, rng)
    }
    fn learn(
        &mut self,
        batch: &ReplaySample,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<(&'static str, f64)>> {
        let s = self.update(batch, rng)?;
        Ok(vec![
            ("losses/q_loss", s.q_loss),
            ("losses/mean_q", s.mean_q),
            ("losses/actor_loss", s.actor_loss),
            ("losses/alpha", s.alpha),
            ("losses/alpha_loss", s.alpha_loss),
            ("losses/entropy", s.entropy),
        ])
    }
    fn save(&self, ck: &mut Checkpoint) -> Result<()> {
        Sac::save(self, ck)
    }
    fn restore(&mut self, ck: &Checkpoint) -> Result<()> {
        Sac::restore(self, ck)
    }
}

/// The env seed of episode `episode` of a run seeded `seed`.
pub fn episode_seed(seed: u64, episode: u64) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ episode
}

/// An env's observation size and action dimension, checking its actions are a
/// bounded box.
pub fn env_dims(env: &dyn Env) -> Result<(usize, usize)> {
    let unsupported = |reason: &str| SqlError::UnsupportedEnv {
        env: env.name().to_string(),
        reason: reason.to_string(),
    };
    match env.action_space() {
        Space::Box { low, high } => {
            if low.iter().chain(high).any(|v| !v.is_finite()) {
                return Err(unsupported("the action box must be bounded"));
            }
            Ok((env.observation_space().flat_dim(), low.len()))
        }
        Space::Discrete(_) => Err(unsupported("soft Q-learning needs continuous actions")),
    }
}

/// Maps `a` in `[-1, 1]^D` (a [`Learner`]'s action) onto the env's action box
/// into `out`, as the loop steps the env with it.
pub fn to_env_action(space: &Space, a: &[f32], out: &mut Vec<f32>) {
    out.clear();
    if let Space::Box { low, high } = space {
        out.extend(
            a.iter()
                .zip(low.iter().zip(high))
                .map(|(v, (lo, hi))| lo + (v.clamp(-1.0, 1.0) + 1.0) * 0.5 * (hi - lo)),
        );
    }
}

/// One evaluation episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalEpisode {
    pub ret: f64,
    pub len: usize,
    pub terminated: bool,
    /// The env's exact state after the reset (and after `start_state`, if given).
    pub start_state: Vec<f64>,
    /// The env's exact state at the end.
    pub final_state: Vec<f64>,
    /// The observations visited, row-major (the first included), if recorded.
    pub path: Vec<f32>,
}

/// How evaluation rollouts run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EvalOptions {
    pub episodes: usize,
    /// Episode `k` resets with seed `seed + k`.
    pub seed: u64,
    /// Overrides the state after each reset (e.g. multigoal's origin).
    pub start_state: Option<Vec<f64>>,
    /// Keep each episode's observations.
    pub record_paths: bool,
}

/// Runs `opts.episodes` evaluation episodes of `learner` on the env `env_name`
/// (with its registry time limit).
pub fn evaluate<L: Learner + ?Sized>(
    learner: &L,
    env_name: &str,
    opts: &EvalOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<EvalEpisode>> {
    let mut env = registry::make(env_name)?;
    evaluate_in(learner, env.as_mut(), opts, rng)
}

/// [`evaluate`] on a given env (for instance a wrapped one), each episode
/// reset with its seed `opts.seed + k`.
pub fn evaluate_in<L: Learner + ?Sized>(
    learner: &L,
    env: &mut dyn Env,
    opts: &EvalOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<EvalEpisode>> {
    let space = env.action_space().clone();
    let (obs_dim, _) = env_dims(env)?;
    let mut obs = vec![0.0f32; obs_dim];
    let mut env_a = Vec::new();
    let mut out = Vec::with_capacity(opts.episodes);
    for k in 0..opts.episodes {
        env.reset_into(Some(opts.seed.wrapping_add(k as u64)), &mut obs)?;
        if let Some(s) = &opts.start_state {
            env.set_state(s)?;
            env.observe_into(&mut obs)?;
        }
        let start_state = env.state();
        let mut path = Vec::new();
        let (mut ret, mut len) = (0.0, 0usize);
        let terminated = loop {
            if opts.record_paths {
                path.extend_from_slice(&obs);
            }
            let a = learner.evaluation_action(&obs, rng)?;
            to_env_action(&space, &a, &mut env_a);
            let info = env.step_into(Action::Continuous(&env_a), &mut obs)?;
            ret += info.reward;
            len += 1;
            if info.done() {
                break info.terminated;
            }
        };
        if opts.record_paths {
            path.extend_from_slice(&obs);
        }
        out.push(EvalEpisode {
            ret,
            len,
            terminated,
            start_state,
            final_state: env.state(),
            path,
        });
    }
    Ok(out)
}

/// Evaluation seeds per run ([`stein_envs::evaluation_seed`]'s stride):
/// [`stein_envs::OWN_STARTS_STRIDE`], above any evaluation's episode count, so
/// that no two runs' evaluation episodes share a reset.
pub const EVAL_SEED_STRIDE: u64 = stein_envs::OWN_STARTS_STRIDE;

/// A training run's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    /// A registry name (the env gets the registry's time limit).
    pub env: String,
    /// Environment steps in all.
    pub total_steps: usize,
    pub seed: u64,
    /// Evaluate every this many env steps (0: only at the end).
    pub eval_every: usize,
    /// Evaluation settings. Every evaluation of a run, during training and at
    /// the end, resets episode `k` with seed `eval.seed + k`, so that it starts
    /// from the same states: a curve's points differ by the policy alone (as
    /// the Stable-Baselines3 reference of `scripts/sb3_sac_pendulum.py`
    /// scores its curve).
    pub eval: EvalOptions,
    /// Average the update figures over this many env steps per CSV row.
    pub log_every: usize,
    /// Run folder for metrics.csv, checkpoints and state; `None`: nothing written.
    pub dir: Option<PathBuf>,
    /// Checkpoint at the first episode end after every this many env steps (0: never).
    pub checkpoint_every: usize,
    /// Continue from the folder's checkpoint if there is one.
    pub resume: bool,
}

impl RunConfig {
    /// `total_steps` on `env` with seed `seed`, 10 evaluation episodes at the
    /// end, nothing written.
    pub fn new(env: &str, total_steps: usize, seed: u64) -> Self {
        RunConfig {
            env: env.to_string(),
            total_steps,
            seed,
            eval_every: 0,
            eval: EvalOptions {
                episodes: 10,
                seed: stein_envs::evaluation_seed(seed, EVAL_SEED_STRIDE),
                ..Default::default()
            },
            log_every: 1000,
            dir: None,
            checkpoint_every: 0,
            resume: false,
        }
    }
}

/// One evaluation during training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalPoint {
    pub global_step: usize,
    pub mean_return: f64,
}

/// What a run did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    pub global_steps: usize,
    pub updates: u64,
    /// `(global_step at its end, return)` of every training episode.
    pub episodes: Vec<(usize, f64)>,
    pub evals: Vec<EvalPoint>,
    /// The evaluation episodes at the end.
    pub final_eval: Vec<EvalEpisode>,
    /// Whether this run continued from a checkpoint.
    pub resumed: bool,
}

impl TrainReport {
    /// Mean return of the final evaluation.
    pub fn final_return(&self) -> f64 {
        let n = self.final_eval.len().max(1) as f64;
        self.final_eval.iter().map(|e| e.ret).sum::<f64>() / n
    }
}

/// The loop's position, saved beside the checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct LoopState {
    env: String,
    seed: u64,
    global_step: usize,
    episode: u64,
    updates: u64,
    rng_seed: Vec<u8>,
    rng_stream: u64,
    rng_word_pos: String,
    episodes: Vec<(usize, f64)>,
    evals: Vec<EvalPoint>,
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> SqlError + '_ {
    move |source| SqlError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// `global_step,metric,value` rows, flushed after each batch of rows.
struct Csv {
    path: PathBuf,
    w: BufWriter<File>,
}

impl Csv {
    fn open(path: &Path, append: bool) -> Result<Self> {
        let fresh = !append || !path.exists();
        let f = if fresh {
            File::create(path)
        } else {
            OpenOptions::new().append(true).open(path)
        }
        .map_err(io_err(path))?;
        let mut csv = Csv {
            path: path.to_path_buf(),
            w: BufWriter::new(f),
        };
        if fresh {
            csv.rows(&[], "global_step,metric,value")?;
        }
        Ok(csv)
    }

    fn rows(&mut self, rows: &[(usize, &str, f64)], header: &str) -> Result<()> {
        let io = io_err(&self.path);
        if !header.is_empty() {
            writeln!(self.w, "{header}").map_err(&io)?;
        }
        for (step, name, v) in rows {
            writeln!(self.w, "{step},{name},{v}").map_err(&io)?;
        }
        self.w.flush().map_err(&io)
    }
}

/// What an observer of [`train_observed`] sees when a training episode ends.
#[derive(Debug, Clone, Copy)]
pub struct EpisodeProgress<'a> {
    /// Env steps so far.
    pub global_step: usize,
    /// Training episodes ended so far, this one included.
    pub episodes: u64,
    /// The return of the episode that just ended.
    pub episode_return: f64,
    /// Gradient updates so far.
    pub updates: u64,
    /// The latest evaluation during training, if any.
    pub last_eval: Option<&'a EvalPoint>,
    /// The figures of the latest update (empty before the first).
    pub last_update: &'a [(&'static str, f64)],
}

/// Trains `learner` on `cfg.env` from `rng` (the stream of the loop's own draws:
/// minibatches, exploration, the sampler's noise). With `cfg.resume` and a
/// checkpoint in `cfg.dir`, the learner, buffer, RNG and counters are restored
/// first and the run continues to `cfg.total_steps`.
pub fn train<L: Learner + ?Sized>(
    learner: &mut L,
    cfg: &RunConfig,
    rng: &mut ChaCha8Rng,
) -> Result<TrainReport> {
    train_observed(learner, cfg, rng, &mut |_| ControlFlow::Continue(()))
}

/// [`train`], calling `observer` at the end of every training episode (after
/// that episode's checkpoint, if one is due). `ControlFlow::Break` ends the run
/// there: the final evaluation runs on the learner as it is, and the report's
/// `global_steps` says where it stopped. An observer that never breaks leaves
/// the run exactly as [`train`]'s.
pub fn train_observed<L: Learner + ?Sized>(
    learner: &mut L,
    cfg: &RunConfig,
    rng: &mut ChaCha8Rng,
    observer: &mut dyn FnMut(&EpisodeProgress) -> ControlFlow<()>,
) -> Result<TrainReport> {
    let mut env = registry::make(&cfg.env)?;
    let space = env.action_space().clone();
    let (obs_dim, act_dim) = env_dims(env.as_ref())?;
    if learner.dims() != (obs_dim, act_dim) {
        return Err(SqlError::Shape {
            context: "train (learner vs env)",
            expected: format!("states {obs_dim}, actions {act_dim} ({})", cfg.env),
            got: format!("{:?}", learner.dims()),
        });
    }
    let qp = learner.q_params().clone();
    qp.check()?;
    let mut buffer = ReplayBuffer::new(obs_dim, act_dim, qp.replay_capacity)?;

    let ck_path = cfg.dir.as_ref().map(|d| d.join("checkpoint.safetensors"));
    let state_path = cfg.dir.as_ref().map(|d| d.join("state.json"));
    let mut st = LoopState {
        env: cfg.env.clone(),
        seed: cfg.seed,
        global_step: 0,
        episode: 0,
        updates: 0,
        rng_seed: Vec::new(),
        rng_stream: 0,
        rng_word_pos: String::new(),
        episodes: Vec::new(),
        evals: Vec::new(),
    };
    let mut resumed = false;
    if let (true, Some(ck_path), Some(state_path)) = (cfg.resume, &ck_path, &state_path) {
        if ck_path.exists() && state_path.exists() {
            let bad = |reason: String| SqlError::Resume {
                path: state_path.display().to_string(),
                reason,
            };
            let text = std::fs::read_to_string(state_path).map_err(io_err(state_path))?;
            let saved: LoopState = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
            if saved.env != cfg.env || saved.seed != cfg.seed {
                return Err(bad(format!(
                    "saved run is {} seed {}, asked for {} seed {}",
                    saved.env, saved.seed, cfg.env, cfg.seed
                )));
            }
            let ck = Checkpoint::load(ck_path, &Device::Cpu)?;
            let step = ck.tensor_shaped("loop.global_step", &[1])?;
            let step = step.to_dtype(candle_core::DType::F64)?.to_vec1::<f64>()?[0];
            if step != saved.global_step as f64 {
                return Err(bad(format!(
                    "checkpoint at step {step}, state.json at step {}",
                    saved.global_step
                )));
            }
            learner.restore(&ck)?;
            buffer.restore_from(&ck, "replay")?;
            let seed: [u8; 32] = saved
                .rng_seed
                .clone()
                .try_into()
                .map_err(|_| bad("the RNG seed is not 32 bytes".into()))?;
            let pos: u128 = saved
                .rng_word_pos
                .parse()
                .map_err(|_| bad("the RNG position is not a number".into()))?;
            *rng = ChaCha8Rng::from_seed(seed);
            rng.set_stream(saved.rng_stream);
            rng.set_word_pos(pos);
            st = saved;
            resumed = true;
        }
    }
    let mut csv = match &cfg.dir {
        Some(d) => {
            std::fs::create_dir_all(d).map_err(io_err(d))?;
            Some(Csv::open(&d.join("metrics.csv"), resumed)?)
        }
        None => None,
    };

    let mut obs = vec![0.0f32; obs_dim];
    let mut next_obs = vec![0.0f32; obs_dim];
    let mut env_a = Vec::with_capacity(act_dim);
    env.reset_into(Some(episode_seed(cfg.seed, st.episode)), &mut obs)?;
    let mut ep_return = 0.0f64;
    let mut sums: Vec<(&'static str, f64)> = Vec::new();
    let mut sum_count = 0usize;
    let mut last_update: Vec<(&'static str, f64)> = Vec::new();
    // The first multiple of `checkpoint_every` after a step (never when 0).
    let after = |step: usize| {
        step.checked_div(cfg.checkpoint_every)
            .map_or(usize::MAX, |k| (k + 1) * cfg.checkpoint_every)
    };
    let mut next_checkpoint = after(st.global_step);

    while st.global_step < cfg.total_steps {
        let a = if st.global_step < qp.learning_starts {
            (0..act_dim)
                .map(|_| rng.random_range(-1.0f32..1.0))
                .collect()
        } else {
            learner.explore(&obs, rng)?
        };
        to_env_action(&space, &a, &mut env_a);
        let info = env.step_into(Action::Continuous(&env_a), &mut next_obs)?;
        buffer.push(&obs, &a, info.reward as f32, &next_obs, info.terminated)?;
        ep_return += info.reward;
        st.global_step += 1;
        std::mem::swap(&mut obs, &mut next_obs);

        if st.global_step >= qp.learning_starts && st.global_step.is_multiple_of(qp.train_every) {
            for _ in 0..qp.gradient_steps {
                let batch = buffer.sample(qp.batch_size, rng)?;
                last_update = learner.learn(&batch, rng)?;
                st.updates += 1;
                if sums.is_empty() {
                    sums = last_update.iter().map(|(k, _)| (*k, 0.0)).collect();
                }
                for (s, (_, v)) in sums.iter_mut().zip(&last_update) {
                    s.1 += v;
                }
                sum_count += 1;
            }
        }
        if let Some(c) = &mut csv {
            if cfg.log_every > 0 && st.global_step.is_multiple_of(cfg.log_every) && sum_count > 0 {
                let rows: Vec<(usize, &str, f64)> = sums
                    .iter()
                    .map(|(k, v)| (st.global_step, *k, v / sum_count as f64))
                    .collect();
                c.rows(&rows, "")?;
                sums.iter_mut().for_each(|s| s.1 = 0.0);
                sum_count = 0;
            }
        }
        if cfg.eval_every > 0
            && st.global_step.is_multiple_of(cfg.eval_every)
            && st.global_step < cfg.total_steps
        {
            let eps = evaluate(learner, &cfg.env, &cfg.eval, rng)?;
            let mean = eps.iter().map(|e| e.ret).sum::<f64>() / eps.len().max(1) as f64;
            st.evals.push(EvalPoint {
                global_step: st.global_step,
                mean_return: mean,
            });
            if let Some(c) = &mut csv {
                c.rows(&[(st.global_step, "eval/mean_return", mean)], "")?;
            }
        }
        if info.done() {
            st.episodes.push((st.global_step, ep_return));
            if let Some(c) = &mut csv {
                c.rows(&[(st.global_step, "charts/episodic_return", ep_return)], "")?;
            }
            ep_return = 0.0;
            st.episode += 1;
            env.reset_into(Some(episode_seed(cfg.seed, st.episode)), &mut obs)?;
            if st.global_step >= next_checkpoint && st.global_step < cfg.total_steps {
                if let (Some(ck_path), Some(state_path)) = (&ck_path, &state_path) {
                    let mut ck = Checkpoint::new();
                    learner.save(&mut ck)?;
                    buffer.save_to(&mut ck, "replay")?;
                    let step = candle_core::Tensor::new(&[st.global_step as f64], &Device::Cpu)?;
                    ck.add_tensor("loop.global_step", &step);
                    ck.save(ck_path)?;
                    st.rng_seed = rng.get_seed().to_vec();
                    st.rng_stream = rng.get_stream();
                    st.rng_word_pos = rng.get_word_pos().to_string();
                    let json = serde_json::to_string(&st).map_err(|e| SqlError::Resume {
                        path: state_path.display().to_string(),
                        reason: e.to_string(),
                    })?;
                    stein_nn::write_atomic(state_path, json.as_bytes())
                        .map_err(io_err(state_path))?;
                }
                next_checkpoint = after(st.global_step);
            }
            let progress = EpisodeProgress {
                global_step: st.global_step,
                episodes: st.episode,
                episode_return: st.episodes.last().map_or(f64::NAN, |e| e.1),
                updates: st.updates,
                last_eval: st.evals.last(),
                last_update: &last_update,
            };
            if observer(&progress).is_break() {
                break;
            }
        }
    }

    let final_eval = evaluate(learner, &cfg.env, &cfg.eval, rng)?;
    let report = TrainReport {
        global_steps: st.global_step,
        updates: st.updates,
        episodes: st.episodes,
        evals: st.evals,
        final_eval,
        resumed,
    };
    if let Some(c) = &mut csv {
        c.rows(
            &[(
                report.global_steps,
                "eval/mean_return",
                report.final_return(),
            )],
            "",
        )?;
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loop_state_round_trips_returns_exactly() {
        // A value serde_json's reader reads back one unit off unless its
        // float_roundtrip feature is on (the workspace turns it on).
        let x = -1.7258402206900239f64;
        let st = LoopState {
            env: "MultiGoal-v0".into(),
            seed: 3,
            global_step: 10,
            episode: 2,
            updates: 5,
            rng_seed: vec![1, 2],
            rng_stream: 0,
            rng_word_pos: "7".into(),
            episodes: vec![(4, x), (9, 0.1 + 0.2)],
            evals: vec![EvalPoint {
                global_step: 10,
                mean_return: x,
            }],
        };
        let back: LoopState = serde_json::from_str(&serde_json::to_string(&st).unwrap()).unwrap();
        let bits =
            |v: &[(usize, f64)]| v.iter().map(|&(t, r)| (t, r.to_bits())).collect::<Vec<_>>();
        assert_eq!(bits(&back.episodes), bits(&st.episodes));
        assert_eq!(back.evals, st.evals);
        assert_eq!(back.evals[0].mean_return.to_bits(), x.to_bits());
    }
}
