//! The `PolicyGradient` trait and its REINFORCE, A2C and PPO implementations.
//!
//! An estimator turns a rollout into advantages and value targets, and a batch
//! with the policy's outputs into per-particle surrogate losses whose gradient
//! is minus the policy-gradient estimate (minimise them). Every tensor is `[n, M]`
//! (particles x rows); losses are means over each particle's rows, `[n]`, so the
//! backward of their sum gives each particle its own gradient in its row.

use candle_core::Tensor;

use crate::agent::PolicyOutputs;
use crate::error::{PgError, Result};
use crate::params::{ValidA2cParams, ValidPpoParams, ValidReinforceParams};
use crate::returns::{discounted_returns, gae};
use crate::rollout::Rollout;

/// Advantages and value targets, time-major `[T, n * E]` as the rollout.
#[derive(Debug, Clone, PartialEq)]
pub struct Targets {
    pub advantages: Vec<f32>,
    pub returns: Vec<f32>,
}

/// A (mini)batch, every tensor `[n, M]`.
#[derive(Debug, Clone)]
pub struct Batch {
    pub advantages: Tensor,
    pub returns: Tensor,
    /// Log-probabilities of the actions under the policy that collected them.
    pub old_log_probs: Tensor,
    /// Critic values when collected.
    pub old_values: Tensor,
    /// Sample weights (`None`: all 1): every mean over a particle's rows, the
    /// advantages' standardisation included, weighs row `j` by `weights[i][j]`
    /// ([`crate::Rollout::keep_first_episodes`] gives 0/1 weights). The agent's
    /// mean-bound penalty stays a plain mean.
    pub weights: Option<Tensor>,
}

/// Per-particle losses `[n]` and the scalar to backpropagate.
#[derive(Debug, Clone)]
pub struct Losses {
    /// Policy surrogate (without the entropy bonus).
    pub policy: Tensor,
    /// Critic loss, if the estimator trains one.
    pub value: Option<Tensor>,
    /// Mean entropy.
    pub entropy: Tensor,
    /// `sum_i (policy_i - ent_coef * entropy_i + vf_coef * value_i)`.
    pub total: Tensor,
    /// PPO's diagnostics (CleanRL's `approx_kl` and `clipfrac`), mean over particles.
    pub approx_kl: Option<f32>,
    pub clipfrac: Option<f32>,
}

/// A policy-gradient estimator (see the module docs).
pub trait PolicyGradient {
    /// Short name (`"a2c"`).
    fn name(&self) -> &'static str;
    /// Whether it needs a critic.
    fn needs_critic(&self) -> bool;
    /// Advantages and value targets of a rollout.
    fn targets(&self, rollout: &Rollout) -> Result<Targets>;
    /// Passes over each rollout.
    fn epochs(&self) -> usize {
        1
    }
    /// Minibatches per pass.
    fn minibatches(&self) -> usize {
        1
    }
    /// Early stop of the epochs when the approximate KL exceeds this.
    fn target_kl(&self) -> Option<f64> {
        None
    }
    /// The losses on a batch given the current policy's outputs on it.
    fn loss(&self, batch: &Batch, out: &PolicyOutputs) -> Result<Losses>;
}

/// Standardises each row of `[n, M]`: `(x - mean) / (std + 1e-8)` with the
/// unbiased std (as PyTorch's `.std()`); rows of one entry are only centred.
pub fn normalize_rows(x: &Tensor) -> Result<Tensor> {
    let m = x.dim(1)?;
    let centred = x.broadcast_sub(&x.mean_keepdim(1)?)?;
    if m < 2 {
        return Ok(centred);
    }
    let std = (centred.sqr()?.sum_keepdim(1)? / (m - 1) as f64)?.sqrt()?;
    Ok(centred.broadcast_div(&(std + 1e-8)?)?)
}

/// [`normalize_rows`] with sample weights `[n, M]` (`None`: exactly
/// `normalize_rows`). With 0/1 weights it standardises each row by the mean
/// and unbiased std of its entries of weight 1 (`sum w - 1` in the variance);
/// rows whose weights sum to 1 or less are only centred.
pub fn normalize_rows_weighted(x: &Tensor, weights: Option<&Tensor>) -> Result<Tensor> {
    let Some(w) = weights else {
        return normalize_rows(x);
    };
    let count = w.sum_keepdim(1)?;
    let centred = x.broadcast_sub(&(x * w)?.sum_keepdim(1)?.div(&count)?)?;
    let dof = (&count - 1.0)?.maximum(1.0)?;
    let std = (centred.sqr()? * w)?.sum_keepdim(1)?.div(&dof)?.sqrt()?;
    let single = count.le(1.0)?;
    let scale = single.where_cond(&std.ones_like()?, &(std + 1e-8)?)?;
    Ok(centred.broadcast_div(&scale)?)
}

/// Mean over each particle's rows `[n, M] -> [n, 1]`, weighted if given.
fn mean_rows_keepdim(x: &Tensor, weights: Option<&Tensor>) -> Result<Tensor> {
    Ok(match weights {
        None => x.mean_keepdim(1)?,
        Some(w) => (x * w)?.sum_keepdim(1)?.div(&w.sum_keepdim(1)?)?,
    })
}

/// Mean over each particle's rows `[n, M] -> [n]`, weighted if given.
fn mean_rows(x: &Tensor, weights: Option<&Tensor>) -> Result<Tensor> {
    Ok(mean_rows_keepdim(x, weights)?.squeeze(1)?)
}

fn values_of<'a>(out: &'a PolicyOutputs, who: &'static str) -> Result<&'a Tensor> {
    out.values.as_ref().ok_or(PgError::NoCritic(who))
}

/// `sum_i (policy_i - ent_coef * entropy_i + vf_coef * value_i + penalty_i)`,
/// the penalty being the agent's mean bound ([`crate::MeanBound`]) if it has one.
fn total(
    policy: &Tensor,
    entropy: &Tensor,
    value: Option<&Tensor>,
    mean_penalty: Option<&Tensor>,
    (ent_coef, vf_coef): (f64, f64),
) -> Result<Tensor> {
    let mut t = (policy - (entropy * ent_coef)?)?;
    if let Some(v) = value {
        t = (t + (v * vf_coef)?)?;
    }
    if let Some(m) = mean_penalty {
        t = (t + m)?;
    }
    Ok(t.sum_all()?)
}

/// Vanilla policy-gradient surrogate `-mean(A * log pi)`, the value loss
/// `coef * mean((V - R)^2)` and the mean entropy, each `[n]`.
/// GAE advantages and returns of a rollout (A2C and PPO).
fn gae_targets(r: &Rollout, gamma: f64, lambda: f64) -> Result<Targets> {
    let (advantages, returns) = gae(
        &r.rewards,
        &r.values,
        &r.next_values,
        &r.terminated,
        &r.truncated,
        r.num_copies(),
        gamma,
        lambda,
    )?;
    Ok(Targets {
        advantages,
        returns,
    })
}

/// The losses of an estimator without ratio clipping (REINFORCE, A2C).
fn unclipped_losses(
    policy: Tensor,
    value: Option<Tensor>,
    entropy: Tensor,
    out: &PolicyOutputs,
    coefs: (f64, f64),
) -> Result<Losses> {
    let total = total(
        &policy,
        &entropy,
        value.as_ref(),
        out.mean_penalty.as_ref(),
        coefs,
    )?;
    Ok(Losses {
        policy,
        value,
        entropy,
        total,
        approx_kl: None,
        clipfrac: None,
    })
}

fn vanilla(
    batch: &Batch,
    out: &PolicyOutputs,
    normalize: bool,
    value_half: bool,
) -> Result<(Tensor, Option<Tensor>, Tensor)> {
    let w = batch.weights.as_ref();
    let adv = if normalize {
        normalize_rows_weighted(&batch.advantages, w)?
    } else {
        batch.advantages.clone()
    };
    let policy = mean_rows(&(adv.detach() * &out.log_probs)?, w)?.neg()?;
    let value = match &out.values {
        Some(v) => {
            let l = mean_rows(&(v - &batch.returns)?.sqr()?, w)?;
            Some(if value_half { (l * 0.5)? } else { l })
        }
        None => None,
    };
    Ok((policy, value, mean_rows(&out.entropy, w)?))
}

impl PolicyGradient for ValidReinforceParams {
    fn name(&self) -> &'static str {
        "reinforce"
    }
    fn needs_critic(&self) -> bool {
        self.0.baseline
    }
    /// Monte-Carlo returns (bootstrapped only where an episode is cut by a time
    /// limit or by the end of the rollout, and only with a critic); advantages are
    /// the returns minus the baseline.
    fn targets(&self, r: &Rollout) -> Result<Targets> {
        let returns = discounted_returns(
            &r.rewards,
            &r.next_values,
            &r.terminated,
            &r.truncated,
            r.num_copies(),
            self.0.gamma,
        )?;
        let advantages = if self.0.baseline {
            returns.iter().zip(&r.values).map(|(g, v)| g - v).collect()
        } else {
            returns.clone()
        };
        Ok(Targets {
            advantages,
            returns,
        })
    }
    fn loss(&self, batch: &Batch, out: &PolicyOutputs) -> Result<Losses> {
        if self.0.baseline {
            values_of(out, "REINFORCE with a baseline")?;
        }
        let (policy, value, entropy) = vanilla(batch, out, self.0.normalize_advantage, true)?;
        let value = if self.0.baseline { value } else { None };
        let coefs = (self.0.ent_coef, self.0.vf_coef);
        unclipped_losses(policy, value, entropy, out, coefs)
    }
}

impl PolicyGradient for ValidA2cParams {
    fn name(&self) -> &'static str {
        "a2c"
    }
    fn needs_critic(&self) -> bool {
        true
    }
    /// GAE with the configured lambda (1: n-step returns `R_t`, advantages `R_t -
    /// V(s_t)`, Mnih et al. 2016, Algorithm S3).
    fn targets(&self, r: &Rollout) -> Result<Targets> {
        gae_targets(r, self.0.gamma, self.0.gae_lambda)
    }
    /// `-mean(A log pi) - ent_coef H + vf_coef mean((R - V)^2)` (SB3's A2C loss).
    fn loss(&self, batch: &Batch, out: &PolicyOutputs) -> Result<Losses> {
        values_of(out, "A2C")?;
        let (policy, value, entropy) = vanilla(batch, out, self.0.normalize_advantage, false)?;
        let coefs = (self.0.ent_coef, self.0.vf_coef);
        unclipped_losses(policy, value, entropy, out, coefs)
    }
}

impl PolicyGradient for ValidPpoParams {
    fn name(&self) -> &'static str {
        "ppo"
    }
    fn needs_critic(&self) -> bool {
        true
    }
    fn targets(&self, r: &Rollout) -> Result<Targets> {
        gae_targets(r, self.0.gamma, self.0.gae_lambda)
    }
    fn epochs(&self) -> usize {
        self.0.update_epochs
    }
    fn minibatches(&self) -> usize {
        self.0.num_minibatches
    }
    fn target_kl(&self) -> Option<f64> {
        self.0.target_kl
    }
    /// CleanRL's `ppo.py` loss: `max(-A r, -A clip(r, 1 - c, 1 + c))` with `r =
    /// exp(log pi - log pi_old)` (Schulman et al. 2017, eq. 7), value loss `0.5
    /// max((V - R)^2, (V_old + clip(V - V_old, -c, c) - R)^2)`.
    fn loss(&self, batch: &Batch, out: &PolicyOutputs) -> Result<Losses> {
        let p = &self.0;
        let v = values_of(out, "PPO")?;
        let w = batch.weights.as_ref();
        let adv = if p.normalize_advantage {
            normalize_rows_weighted(&batch.advantages, w)?
        } else {
            batch.advantages.clone()
        }
        .detach();
        let logratio = (&out.log_probs - &batch.old_log_probs)?;
        let ratio = logratio.exp()?;
        let c = p.clip_coef;
        let pg1 = (adv.neg()? * &ratio)?;
        let pg2 = (adv.neg()? * ratio.clamp(1.0 - c, 1.0 + c)?)?;
        let policy = mean_rows(&pg1.maximum(&pg2)?, w)?;
        let unclipped = (v - &batch.returns)?.sqr()?;
        let value = if p.clip_vloss {
            let dv = (v - &batch.old_values)?.clamp(-c, c)?;
            let clipped = ((&batch.old_values + dv)? - &batch.returns)?.sqr()?;
            (mean_rows(&unclipped.maximum(&clipped)?, w)? * 0.5)?
        } else {
            (mean_rows(&unclipped, w)? * 0.5)?
        };
        let entropy = mean_rows(&out.entropy, w)?;
        let total = total(
            &policy,
            &entropy,
            Some(&value),
            out.mean_penalty.as_ref(),
            (p.ent_coef, p.vf_coef),
        )?;
        let r = ratio.detach();
        let approx_kl = mean_rows(&((&r - 1.0)? - logratio.detach())?, w)?
            .mean_all()?
            .to_scalar::<f32>()?;
        let clipped = (&r - 1.0)?
            .abs()?
            .gt(c)?
            .to_dtype(candle_core::DType::F32)?;
        let clipfrac = mean_rows(&clipped, w)?.mean_all()?.to_scalar::<f32>()?;
        Ok(Losses {
            policy,
            value: Some(value),
            entropy,
            total,
            approx_kl: Some(approx_kl),
            clipfrac: Some(clipfrac),
        })
    }
}
