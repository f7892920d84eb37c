//! Whole trajectories out of rollouts, and the layout helpers between a
//! rollout's time-major arrays and particle-major tensors.
//!
//! A [`stein_pg::Collector`] keeps its env copies running across rollouts, so
//! an episode can span several of them; [`EpisodeAssembler`] keeps each copy's
//! episode so far and hands out every episode that ends as a
//! [`stein_nn::Trajectory`] of its particle.

use candle_core::{Device, Tensor};
use stein_nn::Trajectory;
use stein_pg::Rollout;

use crate::error::{Result, SidpError};

/// Each env copy's episode so far (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct EpisodeAssembler {
    open: Vec<Trajectory>,
}

impl EpisodeAssembler {
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a rollout's steps; returns `(particle, trajectory)` for every
    /// episode that ended in it (terminated or truncated), in time order. The
    /// stored actions are the rollout's (unclipped samples).
    pub fn push(&mut self, r: &Rollout) -> Result<Vec<(usize, Trajectory)>> {
        let nc = r.num_copies();
        let (d, ad) = (r.obs_dim, r.act_dim);
        let len = r.steps * nc;
        let ok = r.obs.len() == len * d
            && r.actions.len() == len * ad
            && r.rewards.len() == len
            && r.terminated.len() == len
            && r.truncated.len() == len;
        if !ok {
            return Err(SidpError::Shape {
                context: "EpisodeAssembler::push",
                expected: format!("{} steps x {nc} copies", r.steps),
                got: format!("obs {}, rewards {}", r.obs.len(), r.rewards.len()),
            });
        }
        if self.open.len() != nc {
            self.open = vec![Trajectory::new(Vec::new(), Vec::new(), Vec::new()); nc];
        }
        let mut done = Vec::new();
        for t in 0..r.steps {
            for c in 0..nc {
                let i = t * nc + c;
                let tr = &mut self.open[c];
                tr.obs.extend_from_slice(&r.obs[i * d..(i + 1) * d]);
                tr.actions
                    .extend_from_slice(&r.actions[i * ad..(i + 1) * ad]);
                tr.rewards.push(r.rewards[i]);
                if r.terminated[i] || r.truncated[i] {
                    let mut finished =
                        std::mem::replace(tr, Trajectory::new(Vec::new(), Vec::new(), Vec::new()));
                    finished.ret = finished.rewards.iter().map(|x| *x as f64).sum();
                    done.push((c / r.envs_per_particle, finished));
                }
            }
        }
        Ok(done)
    }
}

/// The inverse of [`Rollout::particle_major`] for one value per row: `[n, T *
/// E]` (row `t * E + j` of particle `i`) back to time-major `[T, n * E]`.
pub fn time_major(r: &Rollout, particle_major: &[f32]) -> Result<Vec<f32>> {
    let (n, e, t) = (r.n, r.envs_per_particle, r.steps);
    if particle_major.len() != n * e * t {
        return Err(SidpError::Shape {
            context: "time_major",
            expected: (n * e * t).to_string(),
            got: particle_major.len().to_string(),
        });
    }
    let mut out = vec![0.0f32; n * e * t];
    for i in 0..n {
        for s in 0..t {
            for j in 0..e {
                out[s * n * e + i * e + j] = particle_major[i * t * e + s * e + j];
            }
        }
    }
    Ok(out)
}

/// The rollout's observations as a particle-major tensor `[n, T * E, obs_dim]`.
pub fn obs_tensor(r: &Rollout, dev: &Device) -> Result<Tensor> {
    let m = r.rows_per_particle();
    Ok(Tensor::from_vec(
        r.particle_major(&r.obs, r.obs_dim)?,
        (r.n, m, r.obs_dim),
        dev,
    )?)
}

/// The rollout's state-action pairs `[n, T * E, obs_dim + act_dim]`, actions
/// clipped to `[low, high]` when bounds are given (the pairs the env saw).
pub fn state_actions(
    r: &Rollout,
    bounds: Option<(&[f32], &[f32])>,
    dev: &Device,
) -> Result<Tensor> {
    let m = r.rows_per_particle();
    let obs = r.particle_major(&r.obs, r.obs_dim)?;
    let mut act = r.particle_major(&r.actions, r.act_dim)?;
    if let Some((lo, hi)) = bounds {
        if lo.len() == r.act_dim && hi.len() == r.act_dim {
            for (k, a) in act.iter_mut().enumerate() {
                let j = k % r.act_dim;
                *a = a.clamp(lo[j], hi[j]);
            }
        }
    }
    let w = r.obs_dim + r.act_dim;
    let mut x = Vec::with_capacity(r.n * m * w);
    for row in 0..r.n * m {
        x.extend_from_slice(&obs[row * r.obs_dim..(row + 1) * r.obs_dim]);
        x.extend_from_slice(&act[row * r.act_dim..(row + 1) * r.act_dim]);
    }
    Ok(Tensor::from_vec(x, (r.n, m, w), dev)?)
}

/// Concatenated observation and action of each step of a trajectory, `[len *
/// (obs_dim + act_dim)]`.
pub fn trajectory_pairs(t: &Trajectory, obs_dim: usize, act_dim: usize) -> Vec<f32> {
    let mut x = Vec::with_capacity(t.len() * (obs_dim + act_dim));
    for s in 0..t.len() {
        x.extend_from_slice(&t.obs[s * obs_dim..(s + 1) * obs_dim]);
        x.extend_from_slice(&t.actions[s * act_dim..(s + 1) * act_dim]);
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rollout(steps: usize, n: usize, e: usize) -> Rollout {
        let nc = n * e;
        let len = steps * nc;
        let mut terminated = vec![false; len];
        // Copy 0 ends at step 1, copy 1 at step 2.
        terminated[nc] = true;
        terminated[2 * nc + 1] = true;
        Rollout {
            n,
            envs_per_particle: e,
            steps,
            obs_dim: 1,
            act_dim: 1,
            obs: (0..len).map(|i| i as f32).collect(),
            actions: (0..len).map(|i| -(i as f32)).collect(),
            log_probs: vec![0.0; len],
            rewards: (0..len).map(|i| (i % nc) as f32 + 1.0).collect(),
            values: vec![0.0; len],
            next_values: vec![0.0; len],
            terminated,
            truncated: vec![false; len],
            episodes: Vec::new(),
            weights: None,
        }
    }

    #[test]
    fn episodes_span_rollouts_and_layouts_invert() -> Result<()> {
        let r = rollout(3, 2, 1);
        let mut a = EpisodeAssembler::new();
        let done = a.push(&r)?;
        assert_eq!(done.len(), 2);
        assert_eq!(done[0].0, 0);
        assert_eq!(done[0].1.obs, [0.0, 2.0]);
        assert_eq!(done[0].1.ret, 2.0);
        assert_eq!(done[1].0, 1);
        assert_eq!(done[1].1.len(), 3);
        assert_eq!(done[1].1.ret, 6.0);
        // Copy 0's next episode started at step 2 and continues.
        let done = a.push(&r)?;
        assert_eq!(done[0].1.obs, [4.0, 0.0, 2.0]);
        let pm = r.particle_major(&r.obs, 1)?;
        assert_eq!(time_major(&r, &pm)?, r.obs);
        let x = state_actions(&r, None, &Device::Cpu)?;
        assert_eq!(x.dims(), [2, 3, 2]);
        let v = x.to_vec3::<f32>()?;
        assert_eq!(v[1][2], [5.0, -5.0]);
        Ok(())
    }
}
