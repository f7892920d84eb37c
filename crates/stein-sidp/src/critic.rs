//! A critic of a reward other than the environment's: the self-imitation
//! critic of `r_SI` and the JS kernel's auxiliary critics of the repulsion
//! rewards. One [`Ensemble`] holds every particle's critic.
//!
//! Its targets are stein-pg's GAE ([`stein_pg::gae`]) on the rollout with the
//! other reward; the values it needs are its own on the rollout's observations.
//! At a truncation the rollout keeps the critic's value of `final_obs` only for
//! the environment critic, so this critic bootstraps there from the value of
//! the truncated step's own observation (one step off; truncations are the
//! time limits, a few per thousand steps).

use candle_core::{Device, Tensor, D};
use rand::seq::SliceRandom;
use rand::Rng;
use stein_nn::{clip_grad_norm_rows, Adam, Ensemble, MlpSpec};
use stein_pg::{gae, Rollout};

use crate::episodes::{obs_tensor, time_major};
use crate::error::{Result, SidpError};
use crate::params::CriticParams;

/// Value networks of one reward for `n` particles, with their Adam.
#[derive(Debug, Clone)]
pub struct ValueHead {
    pub net: Ensemble,
    pub opt: Adam,
    params: CriticParams,
}

impl ValueHead {
    /// `n` critics of `obs_dim`-observations (orthogonal init, gain sqrt 2 /
    /// 1 as stein-pg's agents).
    pub fn new<R: Rng + ?Sized>(
        params: &CriticParams,
        obs_dim: usize,
        n: usize,
        rng: &mut R,
        dev: &Device,
    ) -> Result<Self> {
        params.check()?;
        // MlpSpec's defaults: tanh, orthogonal init with gain sqrt 2, 1 at the output.
        let spec = MlpSpec::new(obs_dim, &params.hidden, 1);
        let net = Ensemble::new(spec, n, rng, dev)?;
        let opt = Adam::new(net.var(), params.adam.check()?)?;
        Ok(Self {
            net,
            opt,
            params: params.clone(),
        })
    }

    /// Values `[n, B]` of observations `[n, B, obs_dim]`.
    pub fn values(&self, obs: &Tensor) -> Result<Tensor> {
        Ok(self.net.forward(obs)?.squeeze(D::Minus1)?)
    }

    /// GAE advantages and value targets, time-major `[T, n * E]`, of `rewards`
    /// (time-major) on the rollout `r`; `last_obs` (`[n * E * obs_dim]`) is
    /// what the copies observe after the rollout's last step (if unknown, an
    /// unfinished episode bootstraps from the value of its last step's own
    /// observation).
    pub fn targets(
        &self,
        r: &Rollout,
        rewards: &[f32],
        last_obs: Option<&[f32]>,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        let nc = r.num_copies();
        let last_len = last_obs.map_or(nc * r.obs_dim, <[f32]>::len);
        if r.steps == 0 || rewards.len() != r.steps * nc || last_len != nc * r.obs_dim {
            return Err(SidpError::Shape {
                context: "ValueHead::targets",
                expected: format!("{} rewards, {} last observations", r.steps * nc, nc),
                got: format!("{}, {}", rewards.len(), last_len / r.obs_dim.max(1)),
            });
        }
        let dev = self.net.device();
        let v = self.values(&obs_tensor(r, dev)?)?.detach();
        let values = time_major(r, &v.flatten_all()?.to_vec1::<f32>()?)?;
        let last = match last_obs {
            Some(o) => {
                let t = Tensor::from_slice(o, (r.n, r.envs_per_particle, r.obs_dim), dev)?;
                self.values(&t)?.flatten_all()?.to_vec1::<f32>()?
            }
            None => values[(r.steps - 1) * nc..].to_vec(),
        };
        let mut next = vec![0.0f32; values.len()];
        for t in 0..r.steps {
            for (c, last_c) in last.iter().enumerate() {
                let i = t * nc + c;
                next[i] = if r.terminated[i] {
                    0.0
                } else if r.truncated[i] {
                    values[i]
                } else if t + 1 < r.steps {
                    values[i + nc]
                } else {
                    *last_c
                };
            }
        }
        Ok(gae(
            rewards,
            &values,
            &next,
            &r.terminated,
            &r.truncated,
            nc,
            self.params.gamma,
            self.params.gae_lambda,
        )?)
    }

    /// Regresses the critics on `returns` (`[n, M]`) at `obs` (`[n, M,
    /// obs_dim]`): `epochs` passes of `minibatches` Adam steps on `0.5 mean((V -
    /// R)^2)`, each particle's gradient clipped to norm 0.5. Returns the mean
    /// loss.
    pub fn fit<R: Rng + ?Sized>(
        &mut self,
        obs: &Tensor,
        returns: &Tensor,
        rng: &mut R,
    ) -> Result<f64> {
        let m = obs.dim(1)?;
        if returns.dims() != [obs.dim(0)?, m] {
            return Err(SidpError::Shape {
                context: "ValueHead::fit",
                expected: format!("returns [{}, {m}]", obs.dim(0)?),
                got: format!("{:?}", returns.dims()),
            });
        }
        let k = self.params.minibatches.clamp(1, m.max(1));
        let mut idx: Vec<u32> = (0..m as u32).collect();
        let (mut total, mut count) = (0.0, 0usize);
        for _ in 0..self.params.epochs {
            idx.shuffle(rng);
            for j in 0..k {
                let (lo, hi) = (j * m / k, (j + 1) * m / k);
                let (o, ret) = if k == 1 {
                    (obs.clone(), returns.clone())
                } else {
                    let t = Tensor::from_slice(&idx[lo..hi], hi - lo, obs.device())?;
                    (obs.index_select(&t, 1)?, returns.index_select(&t, 1)?)
                };
                let loss = ((self.values(&o)? - ret)?.sqr()?.mean(D::Minus1)? * 0.5)?.sum_all()?;
                let l = loss.to_scalar::<f32>()?;
                if !l.is_finite() {
                    return Err(SidpError::NonFinite(format!("critic loss ({l})")));
                }
                let grads = loss.backward()?;
                let g = match grads.get(self.net.params()) {
                    Some(g) => g.clone(),
                    None => self.net.params().zeros_like()?,
                };
                let (g, _) = clip_grad_norm_rows(&[&g], 0.5)?;
                self.opt.step(self.net.var(), &g[0])?;
                total += l as f64 / obs.dim(0)? as f64;
                count += 1;
            }
        }
        Ok(total / count.max(1) as f64)
    }
}
