//! A uniform replay buffer of transitions (a ring of fixed capacity).

use rand::Rng;

use crate::error::{NnError, Result};

/// A minibatch of transitions, each field flat and row-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReplaySample {
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// 1.0 where the transition terminated the episode (no bootstrap).
    pub terminated: Vec<f32>,
}

/// Transitions `(s, a, r, s', terminated)`; the oldest is overwritten when full.
#[derive(Debug, Clone)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    pos: usize,
    len: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
}

impl ReplayBuffer {
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Result<Self> {
        if obs_dim == 0 || act_dim == 0 || capacity == 0 {
            return Err(NnError::InvalidParam {
                name: "ReplayBuffer",
                reason: "dimensions and capacity must be positive".into(),
            });
        }
        Ok(Self {
            obs_dim,
            act_dim,
            capacity,
            pos: 0,
            len: 0,
            obs: vec![0.0; capacity * obs_dim],
            actions: vec![0.0; capacity * act_dim],
            rewards: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            terminated: vec![0.0; capacity],
        })
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Stores one transition.
    pub fn push(
        &mut self,
        obs: &[f32],
        action: &[f32],
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
    ) -> Result<()> {
        let (d, a) = (self.obs_dim, self.act_dim);
        if obs.len() != d || next_obs.len() != d || action.len() != a {
            return Err(NnError::Shape {
                context: "ReplayBuffer::push",
                expected: format!("obs {d}, action {a}"),
                got: format!(
                    "obs {}, next_obs {}, action {}",
                    obs.len(),
                    next_obs.len(),
                    action.len()
                ),
            });
        }
        let i = self.pos;
        self.obs[i * d..(i + 1) * d].copy_from_slice(obs);
        self.next_obs[i * d..(i + 1) * d].copy_from_slice(next_obs);
        self.actions[i * a..(i + 1) * a].copy_from_slice(action);
        self.rewards[i] = reward;
        self.terminated[i] = if terminated { 1.0 } else { 0.0 };
        self.pos = (self.pos + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        Ok(())
    }

    /// Adds the buffer (its arrays, write position and length) to a checkpoint as
    /// `{name}.obs`, `.actions`, `.rewards`, `.next_obs`, `.terminated` and
    /// `.ring` (`[pos, len]`, f64), so an off-policy run can resume exactly.
    pub fn save_to(&self, ck: &mut crate::Checkpoint, name: &str) -> Result<()> {
        let dev = candle_core::Device::Cpu;
        let (c, d, a) = (self.capacity, self.obs_dim, self.act_dim);
        let t = |v: &[f32], w: usize| candle_core::Tensor::from_slice(v, (c, w), &dev);
        ck.add_tensor(&format!("{name}.obs"), &t(&self.obs, d)?);
        ck.add_tensor(&format!("{name}.actions"), &t(&self.actions, a)?);
        ck.add_tensor(&format!("{name}.rewards"), &t(&self.rewards, 1)?);
        ck.add_tensor(&format!("{name}.next_obs"), &t(&self.next_obs, d)?);
        ck.add_tensor(&format!("{name}.terminated"), &t(&self.terminated, 1)?);
        let ring = candle_core::Tensor::new(&[self.pos as f64, self.len as f64], &dev)?;
        ck.add_tensor(&format!("{name}.ring"), &ring);
        Ok(())
    }

    /// Restores what [`ReplayBuffer::save_to`] wrote into a buffer of the same
    /// dimensions and capacity (another shape is [`NnError::CheckpointShape`]).
    pub fn restore_from(&mut self, ck: &crate::Checkpoint, name: &str) -> Result<()> {
        let (c, d, a) = (self.capacity, self.obs_dim, self.act_dim);
        let read = |entry: &str, w: usize| -> Result<Vec<f32>> {
            let t = ck.tensor_shaped(&format!("{name}.{entry}"), &[c, w])?;
            Ok(t.flatten_all()?.to_vec1::<f32>()?)
        };
        let (obs, actions, rewards) = (read("obs", d)?, read("actions", a)?, read("rewards", 1)?);
        let (next_obs, terminated) = (read("next_obs", d)?, read("terminated", 1)?);
        let ring = ck.tensor_shaped(&format!("{name}.ring"), &[2])?;
        let ring = ring.to_vec1::<f64>()?;
        let (pos, len) = (ring[0] as usize, ring[1] as usize);
        if pos >= c || len > c || ring.iter().any(|v| !v.is_finite() || *v < 0.0) {
            return Err(NnError::InvalidParam {
                name: "ReplayBuffer::restore_from",
                reason: format!(
                    "ring position {} / length {} outside capacity {c}",
                    ring[0], ring[1]
                ),
            });
        }
        (self.obs, self.actions, self.rewards) = (obs, actions, rewards);
        (self.next_obs, self.terminated) = (next_obs, terminated);
        (self.pos, self.len) = (pos, len);
        Ok(())
    }

    /// `batch` transitions drawn uniformly with replacement.
    pub fn sample<R: Rng + ?Sized>(&self, batch: usize, rng: &mut R) -> Result<ReplaySample> {
        if self.len == 0 {
            return Err(NnError::InvalidParam {
                name: "ReplayBuffer::sample",
                reason: "the buffer is empty".into(),
            });
        }
        let (d, a) = (self.obs_dim, self.act_dim);
        let mut s = ReplaySample::default();
        for _ in 0..batch {
            let i = rng.random_range(0..self.len);
            s.obs.extend_from_slice(&self.obs[i * d..(i + 1) * d]);
            s.next_obs
                .extend_from_slice(&self.next_obs[i * d..(i + 1) * d]);
            s.actions
                .extend_from_slice(&self.actions[i * a..(i + 1) * a]);
            s.rewards.push(self.rewards[i]);
            s.terminated.push(self.terminated[i]);
        }
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ring_overwrites_oldest() -> Result<()> {
        let mut b = ReplayBuffer::new(1, 1, 3)?;
        for i in 0..5 {
            b.push(&[i as f32], &[0.0], i as f32, &[i as f32 + 1.0], false)?;
        }
        assert_eq!(b.len(), 3);
        let s = b.sample(100, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0))?;
        assert!(s.rewards.iter().all(|r| *r >= 2.0));
        assert!(s.rewards.contains(&2.0) && s.rewards.contains(&4.0));
        assert!(b.push(&[0.0, 1.0], &[0.0], 0.0, &[0.0], true).is_err());
        Ok(())
    }
}
