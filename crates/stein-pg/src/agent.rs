//! Actor-critic agents over particle ensembles.
//!
//! The actor is one [`Ensemble`] of `n` policies; for a continuous action space
//! its rows end with the state-independent log-std (the ensemble's "extra"
//! parameters), so a particle's whole policy is one row of the `[n, P]` tensor and
//! one backward gives every particle's policy gradient as a row. The critic (if
//! any) is a separate `[n, P_v]` ensemble, so kernels over policies can leave it
//! out.

use candle_core::{DType, Device, Tensor, D};
use rand::Rng;
use stein_envs::Space;
use stein_nn::dist::host;
use stein_nn::{
    Activation, Categorical, DiagGaussian, Ensemble, ForwardTape, InferBuffers, Init, MlpSpec,
};

use crate::error::{PgError, Result};

/// What kind of actions the actor produces.
#[derive(Debug, Clone, PartialEq)]
pub enum ActionKind {
    /// `k` categories, logits from the actor.
    Discrete(usize),
    /// A diagonal Gaussian of dimension `low.len()`; actions sent to the env are
    /// clipped to `[low, high]`, log-probabilities are of the unclipped sample
    /// (as CleanRL's `ppo_continuous_action`).
    Gaussian { low: Vec<f32>, high: Vec<f32> },
}

impl ActionKind {
    /// From an env's action space.
    pub fn from_space(space: &Space) -> Result<Self> {
        match space {
            Space::Discrete(k) if *k > 0 => Ok(ActionKind::Discrete(*k)),
            Space::Box { low, high } if !low.is_empty() => Ok(ActionKind::Gaussian {
                low: low.clone(),
                high: high.clone(),
            }),
            s => Err(PgError::InvalidParam {
                name: "action_space",
                reason: format!("unsupported action space {s}"),
            }),
        }
    }

    /// Entries per action in flat buffers (1 for discrete).
    pub fn act_dim(&self) -> usize {
        match self {
            ActionKind::Discrete(_) => 1,
            ActionKind::Gaussian { low, .. } => low.len(),
        }
    }

    /// Width of the actor's output.
    pub fn output_dim(&self) -> usize {
        match self {
            ActionKind::Discrete(k) => *k,
            ActionKind::Gaussian { low, .. } => low.len(),
        }
    }
}

/// Architecture of an agent (CleanRL's PPO agent by default: 64-64 tanh actor
/// and critic, orthogonal init with gain sqrt(2), actor output gain 0.01, critic
/// output gain 1, log-std initialised to 0, identity output: an unbounded
/// Gaussian mean).
#[derive(Debug, Clone, PartialEq)]
pub struct AgentSpec {
    pub actor_hidden: Vec<usize>,
    pub critic_hidden: Vec<usize>,
    pub activation: Activation,
    /// Whether the agent has a critic.
    pub critic: bool,
    pub log_std_init: f64,
    pub actor_output_gain: f64,
    /// Applied to the actor's output (the Gaussian mean or the logits):
    /// `Tanh` keeps a Gaussian mean inside `[-1, 1]`.
    pub actor_output_activation: Activation,
    /// A soft bound on a Gaussian mean, added to every estimator's loss
    /// (`None`: no bound).
    pub mean_bound: Option<MeanBound>,
    /// How the weight matrices are drawn.
    pub weight_init: WeightInit,
}

/// How an agent's weight matrices are drawn (biases start at 0 either way).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WeightInit {
    /// CleanRL's `layer_init`: orthogonal, gain sqrt(2) on the hidden layers,
    /// `actor_output_gain` on the actor's output and 1 on the critic's.
    #[default]
    Orthogonal,
    /// rllab's MLP (Duan et al. 2016; lasagne's `GlorotUniform`, which the SVPG
    /// authors' policies use): Glorot-uniform on every layer, gain 1 on the
    /// hidden layers and the critic's output, `actor_output_gain` on the
    /// actor's output (1 in rllab).
    GlorotUniform,
}

impl WeightInit {
    /// The hidden layers' and the actor's and critic's output layers' draws.
    fn draws(self, actor_output_gain: f64) -> (Init, Init, Init) {
        match self {
            WeightInit::Orthogonal => (
                Init::Orthogonal {
                    gain: std::f64::consts::SQRT_2,
                },
                Init::Orthogonal {
                    gain: actor_output_gain,
                },
                Init::Orthogonal { gain: 1.0 },
            ),
            WeightInit::GlorotUniform => (
                Init::XavierUniform { gain: 1.0 },
                Init::XavierUniform {
                    gain: actor_output_gain,
                },
                Init::XavierUniform { gain: 1.0 },
            ),
        }
    }
}

/// The penalty `coef * mean(relu(mu - bound)^2 + relu(-bound - mu)^2)` on a
/// Gaussian mean `mu` (the bound loss of rl_games' PPO, Makoviychuk et al.
/// 2021, Isaac Gym, whose default bound is 1.1). With an unbounded mean it keeps
/// the mean near the action box while its gradient stays whole: a tanh mean
/// at 0.99 passes 2% of the policy gradient (`1 - 0.99^2`), so a saturated
/// action is all but frozen (docs/stein-sidp.md, the maze's upper route).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanBound {
    pub bound: f64,
    pub coef: f64,
}

impl Default for AgentSpec {
    fn default() -> Self {
        Self {
            actor_hidden: vec![64, 64],
            critic_hidden: vec![64, 64],
            activation: Activation::Tanh,
            critic: true,
            log_std_init: 0.0,
            actor_output_gain: 0.01,
            actor_output_activation: Activation::Identity,
            mean_bound: None,
            weight_init: WeightInit::Orthogonal,
        }
    }
}

/// Outputs of the policy (and critic) on a batch, each `[n, M]`.
#[derive(Debug, Clone)]
pub struct PolicyOutputs {
    pub log_probs: Tensor,
    pub entropy: Tensor,
    pub values: Option<Tensor>,
    /// The [`MeanBound`] penalty per particle `[n]` (its coefficient
    /// included), where the agent has one.
    pub mean_penalty: Option<Tensor>,
}

/// Reusable buffers for [`Agent::act_rows`]: the actor's layer outputs, a
/// scratch row set, and the last call's actions and log-probabilities.
#[derive(Debug, Default)]
pub struct ActBuffers {
    actor: InferBuffers,
    /// If set, the actor's forwards are recorded here instead (a rollout's
    /// steps, for the update to reuse; see [`Ensemble::start_tape`]).
    pub tape: Option<ForwardTape>,
    scratch: Vec<f32>,
    /// Flat actions `[n * rows * act_dim]` of the last call.
    pub actions: Vec<f32>,
    /// Their log-probabilities `[n * rows]`.
    pub log_probs: Vec<f32>,
}

/// `n` actor-critic agents.
#[derive(Debug, Clone)]
pub struct Agent {
    pub actor: Ensemble,
    pub critic: Option<Ensemble>,
    pub kind: ActionKind,
    pub obs_dim: usize,
    /// The soft bound on a Gaussian mean ([`AgentSpec::mean_bound`]).
    pub mean_bound: Option<MeanBound>,
}

impl Agent {
    /// `n` agents for observations of `obs_dim` entries and `action_space`; the
    /// actor's particles are drawn first, then the critic's.
    pub fn new<R: Rng + ?Sized>(
        spec: &AgentSpec,
        obs_dim: usize,
        action_space: &Space,
        n: usize,
        rng: &mut R,
        device: &Device,
    ) -> Result<Self> {
        let kind = ActionKind::from_space(action_space)?;
        if let Some(b) = spec.mean_bound {
            if !(b.bound.is_finite() && b.bound > 0.0 && b.coef.is_finite() && b.coef >= 0.0) {
                return Err(PgError::InvalidParam {
                    name: "mean_bound",
                    reason: format!("needs a positive bound and a coefficient >= 0, got {b:?}"),
                });
            }
        }
        let (hidden_init, actor_output_init, critic_output_init) =
            spec.weight_init.draws(spec.actor_output_gain);
        let extra = match kind {
            ActionKind::Discrete(_) => 0,
            ActionKind::Gaussian { .. } => kind.act_dim(),
        };
        let actor_spec = MlpSpec::new(obs_dim, &spec.actor_hidden, kind.output_dim())
            .activation(spec.activation)
            .output_activation(spec.actor_output_activation)
            .init(hidden_init, actor_output_init)
            .extra(extra, spec.log_std_init);
        let actor = Ensemble::new(actor_spec, n, rng, device)?;
        let critic = if spec.critic {
            let s = MlpSpec::new(obs_dim, &spec.critic_hidden, 1)
                .activation(spec.activation)
                .init(hidden_init, critic_output_init);
            Some(Ensemble::new(s, n, rng, device)?)
        } else {
            None
        };
        Ok(Self {
            actor,
            critic,
            kind,
            obs_dim,
            mean_bound: spec.mean_bound,
        })
    }

    /// Number of particles.
    pub fn n(&self) -> usize {
        self.actor.n()
    }

    /// Critic values `[n, B]` of observations `[n, B, obs_dim]`.
    pub fn values(&self, obs: &Tensor) -> Result<Option<Tensor>> {
        match &self.critic {
            Some(c) => Ok(Some(c.forward(obs)?.squeeze(D::Minus1)?)),
            None => Ok(None),
        }
    }

    /// Log-probabilities and entropies `[n, B]` of `actions` (`[n, B]` u32 for
    /// discrete, `[n, B, act_dim]` f32 for Gaussian) and the values, all with
    /// gradients.
    pub fn evaluate(&self, obs: &Tensor, actions: &Tensor) -> Result<PolicyOutputs> {
        let out = self.actor.forward(obs)?;
        let (log_probs, entropy, mean_penalty) = match &self.kind {
            ActionKind::Discrete(_) => {
                let d = Categorical::new(&out)?;
                (d.log_prob(actions)?, d.entropy()?, None)
            }
            ActionKind::Gaussian { .. } => {
                let d = self.gaussian(&out)?;
                let penalty = match self.mean_bound {
                    Some(b) => Some(mean_bound_penalty(&out, b)?),
                    None => None,
                };
                (d.log_prob(actions)?, d.entropy()?, penalty)
            }
        };
        Ok(PolicyOutputs {
            log_probs,
            entropy,
            values: self.values(obs)?,
            mean_penalty,
        })
    }

    fn gaussian(&self, mean: &Tensor) -> Result<DiagGaussian> {
        let log_std = self.actor.extra()?.unsqueeze(1)?;
        Ok(DiagGaussian::new(mean, &log_std)?)
    }

    /// Samples actions for observations `[n, B, obs_dim]`: the flat actions
    /// `[n * B * act_dim]` (indices as f32 for discrete, unclipped samples for
    /// Gaussian) and their log-probabilities `[n * B]`. With `deterministic`, the
    /// mode (argmax or mean) and no noise. (A tensor wrapper of
    /// [`Agent::act_rows`].)
    pub fn act<R: Rng + ?Sized>(
        &self,
        obs: &Tensor,
        rng: &mut R,
        deterministic: bool,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        let b = match obs.dims() {
            [n, b, d] if *n == self.n() && *d == self.obs_dim => *b,
            d => {
                return Err(PgError::Shape {
                    context: "Agent::act",
                    expected: format!("[{}, B, {}]", self.n(), self.obs_dim),
                    got: format!("{d:?}"),
                })
            }
        };
        let flat: Vec<f32> = obs.flatten_all()?.to_dtype(DType::F32)?.to_vec1()?;
        let mut bufs = ActBuffers::default();
        self.act_rows(&flat, b, rng, deterministic, &mut bufs)?;
        Ok((bufs.actions, bufs.log_probs))
    }

    /// [`Agent::act`] on plain buffers: `obs` is `[n, rows, obs_dim]`
    /// particle-major; the actions and log-probabilities are left in `bufs`
    /// (reused across calls, so a rollout's steps allocate nothing once warm).
    /// The actor runs [`Ensemble::infer`] (or [`Ensemble::tape_step`] on
    /// `bufs.tape`); the noise is drawn row by row as the
    /// tensor distributions draw it.
    pub fn act_rows<R: Rng + ?Sized>(
        &self,
        obs: &[f32],
        rows: usize,
        rng: &mut R,
        deterministic: bool,
        bufs: &mut ActBuffers,
    ) -> Result<()> {
        let out = match bufs.tape.as_mut() {
            Some(tape) => self.actor.tape_step(tape, obs, rows)?,
            None => self.actor.infer(obs, rows, &mut bufs.actor)?,
        };
        bufs.actions.clear();
        bufs.log_probs.clear();
        match &self.kind {
            ActionKind::Discrete(k) => {
                bufs.scratch.clear();
                bufs.scratch.extend_from_slice(out);
                host::log_softmax_rows(&mut bufs.scratch, *k);
                host::categorical(
                    &bufs.scratch,
                    *k,
                    rng,
                    deterministic,
                    (&mut bufs.actions, &mut bufs.log_probs),
                )?;
            }
            ActionKind::Gaussian { .. } => {
                let layout = self.actor.layout();
                let (p, off, d) = (layout.len, layout.extra, layout.extra_len);
                let log_std = &mut bufs.scratch;
                log_std.clear();
                self.actor.with_host_params(|theta| {
                    for row in theta.chunks_exact(p) {
                        log_std.extend_from_slice(&row[off..off + d]);
                    }
                })?;
                host::diag_gaussian(
                    out,
                    log_std,
                    d,
                    rows,
                    rng,
                    deterministic,
                    (&mut bufs.actions, &mut bufs.log_probs),
                )?;
            }
        }
        Ok(())
    }

    /// Critic values `[n * rows]` of observations `[n, rows, obs_dim]` on plain
    /// buffers ([`Ensemble::infer`]), `None` without a critic.
    pub fn values_rows<'b>(
        &self,
        obs: &[f32],
        rows: usize,
        bufs: &'b mut InferBuffers,
    ) -> Result<Option<&'b [f32]>> {
        match &self.critic {
            Some(c) => Ok(Some(c.infer(obs, rows, bufs)?)),
            None => Ok(None),
        }
    }

    /// The actions tensor [`Agent::evaluate`] expects, from flat actions of `n * B`
    /// rows.
    pub fn actions_tensor(&self, flat: &[f32], b: usize) -> Result<Tensor> {
        let dev = self.actor.device();
        let n = self.n();
        match &self.kind {
            ActionKind::Discrete(_) => {
                let idx: Vec<u32> = flat.iter().map(|a| *a as u32).collect();
                Ok(Tensor::from_vec(idx, (n, b), dev)?)
            }
            ActionKind::Gaussian { .. } => {
                Ok(Tensor::from_slice(flat, (n, b, self.kind.act_dim()), dev)?
                    .to_dtype(DType::F32)?)
            }
        }
    }
}

/// [`MeanBound`]'s penalty of a Gaussian mean `[n, M, act_dim]`, per particle `[n]`.
pub fn mean_bound_penalty(mean: &Tensor, b: MeanBound) -> Result<Tensor> {
    let above = (mean - b.bound)?.relu()?.sqr()?;
    let below = (mean.neg()? - b.bound)?.relu()?.sqr()?;
    let per_row = (above + below)?.mean(D::Minus1)?;
    Ok((per_row.mean(D::Minus1)? * b.coef)?)
}
