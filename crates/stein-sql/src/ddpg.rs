//! DDPG (Lillicrap et al. 2016), the soft Q-learning paper's unimodal baseline,
//! on the same Q network, Bellman step and replay buffer as [`crate::Sql`].
//!
//! One update on a minibatch `(s, a, r, s', terminated)`:
//! 1. `V(s') = Q_target(s', mu_target(s'))`;
//! 2. the shared Bellman step `y = reward_scale r + (1 - terminated) gamma V(s')`,
//!    `0.5 mean (y - Q(s, a))^2` ([`Critic::bellman_step`]);
//! 3. the deterministic policy gradient: descend `-mean_b Q(s_b, mu(s_b))` in the
//!    actor's parameters (Q's parameters held fixed), then the actor's target
//!    follows.
//!
//! Collection adds Gaussian noise `N(0, exploration_std^2)` to `mu(s)` and clips
//! to `[-1, 1]`; evaluation uses `mu(s)` itself.

use candle_core::{Device, Tensor};
use rand::Rng;
use rand_distr::StandardNormal;
use stein_nn::{Adam, Checkpoint, ReplaySample};

use crate::error::{Result, SqlError};
use crate::nets::{follow_target, ActionValue, Critic, Policy};
use crate::params::ValidDdpgParams;

/// What one DDPG update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DdpgStats {
    pub q_loss: f64,
    pub mean_q: f64,
    pub mean_target: f64,
    /// `-mean Q(s, mu(s))`.
    pub actor_loss: f64,
}

/// A DDPG learner: the shared critic, the actor and its target, the actor's Adam.
#[derive(Debug, Clone)]
pub struct Ddpg {
    params: ValidDdpgParams,
    critic: Critic,
    actor: Policy,
    actor_target: Policy,
    actor_adam: Adam,
}

impl Ddpg {
    /// A learner for states of `obs_dim` and actions in `[-1, 1]^act_dim`, its
    /// networks drawn from `rng` (Q first, then the actor).
    pub fn new<R: Rng + ?Sized>(
        obs_dim: usize,
        act_dim: usize,
        params: &ValidDdpgParams,
        rng: &mut R,
        device: &Device,
    ) -> Result<Self> {
        let p = params.get();
        let critic = Critic::new(obs_dim, act_dim, &p.q, rng, device)?;
        let actor = Policy::deterministic(obs_dim, act_dim, &p.q.hidden, rng, device)?;
        let actor_adam = Adam::new(actor.network().var(), p.actor_adam.check()?)?;
        Ok(Ddpg {
            actor_target: actor.copy()?,
            params: params.clone(),
            critic,
            actor,
            actor_adam,
        })
    }

    pub fn critic(&self) -> &Critic {
        &self.critic
    }

    /// The shared Q settings.
    pub fn params_q(&self) -> &crate::params::QParams {
        &self.params.get().q
    }

    pub fn actor(&self) -> &Policy {
        &self.actor
    }

    /// `mu(s)` `[D]` at one state, plus `N(0, exploration_std^2)` noise clipped to
    /// `[-1, 1]` when `explore`.
    pub fn action<R: Rng + ?Sized>(
        &self,
        obs: &[f32],
        explore: bool,
        rng: &mut R,
    ) -> Result<Vec<f32>> {
        let mut a: Vec<f32> = self
            .actor
            .actions(obs, 1, rng, false)?
            .flatten_all()?
            .to_vec1()?;
        if explore {
            let std = self.params.get().exploration_std as f32;
            for v in &mut a {
                *v = (*v + std * rng.sample::<f32, _>(StandardNormal)).clamp(-1.0, 1.0);
            }
        }
        Ok(a)
    }

    /// One update on a minibatch (see the module docs).
    pub fn update<R: Rng + ?Sized>(
        &mut self,
        batch: &ReplaySample,
        rng: &mut R,
    ) -> Result<DdpgStats> {
        let (stats, loss_grad) = self.critic_step_and_actor_gradient(batch, rng)?;
        self.step_actor(&loss_grad)?;
        Ok(stats)
    }

    /// Steps 1 and 2 of an update (the critic's Bellman step) and the
    /// gradient of step 3's actor loss `-mean_b Q(s_b, mu(s_b))` in the actor's
    /// flat parameters `[1, P]`, without stepping the actor: minus it is the
    /// deterministic policy gradient, the ascent direction of `mean Q`
    /// (Silver et al. 2014) that SVPG over DDPG particles moves by.
    pub fn critic_step_and_actor_gradient<R: Rng + ?Sized>(
        &mut self,
        batch: &ReplaySample,
        rng: &mut R,
    ) -> Result<(DdpgStats, Tensor)> {
        let b = batch.rewards.len();
        let (obs_dim, act_dim) = (self.critic.obs_dim(), self.critic.act_dim());
        let dev = self.critic.network().device().clone();

        // 1. V(s') = Q_target(s', mu_target(s')).
        let a_next = self.actor_target.actions(&batch.next_obs, 1, rng, false)?;
        let s_next = Tensor::from_slice(&batch.next_obs, (b, obs_dim), &dev)?;
        let sa = Tensor::cat(&[&s_next, &a_next.reshape((b, act_dim))?], 1)?;
        let v_next = self.critic.target_forward(&sa)?;

        // 2. The shared Bellman step.
        let bell = self.critic.bellman_step(batch, &v_next)?;

        // 3. Deterministic policy gradient: the gradient of -mean Q(s, mu(s)).
        let s = Tensor::from_slice(&batch.obs, (b, obs_dim), &dev)?;
        let a = self
            .actor
            .actions(&batch.obs, 1, rng, true)?
            .reshape((b, act_dim))?;
        let loss = self.critic.q_values(&s, &a)?.mean_all()?.neg()?;
        let loss_v = loss.to_scalar::<f32>()? as f64;
        if !loss_v.is_finite() {
            return Err(SqlError::NonFinite("DDPG actor loss".into()));
        }
        let grads = loss.backward()?;
        let g = grads
            .get(self.actor.network().params())
            .ok_or_else(|| SqlError::NonFinite("the actor loss has no gradient".into()))?
            .clone();
        let stats = DdpgStats {
            q_loss: bell.loss,
            mean_q: bell.mean_q,
            mean_target: bell.mean_target,
            actor_loss: loss_v,
        };
        Ok((stats, g))
    }

    /// Adam descends `loss_grad` `[1, P]` in the actor's parameters (the
    /// gradient of the actor loss, or minus any ascent direction), then the
    /// actor's target follows.
    pub fn step_actor(&mut self, loss_grad: &Tensor) -> Result<()> {
        let p = self.params.get();
        self.actor_adam
            .step(self.actor.network().var(), loss_grad)?;
        follow_target(
            self.actor.network(),
            self.actor_target.network(),
            p.actor_target_update,
            self.critic.updates(),
        )?;
        Ok(())
    }

    /// Adds every network and optimizer to a checkpoint.
    pub fn save(&self, ck: &mut Checkpoint) -> Result<()> {
        self.critic.save(ck, "critic")?;
        ck.add_ensemble("actor", self.actor.network());
        ck.add_ensemble("actor_target", self.actor_target.network());
        ck.add_adam("actor_opt", &self.actor_adam)?;
        Ok(())
    }

    /// Restores what [`Ddpg::save`] wrote.
    pub fn restore(&mut self, ck: &Checkpoint) -> Result<()> {
        self.critic.restore(ck, "critic")?;
        ck.restore_ensemble("actor", self.actor.network())?;
        ck.restore_ensemble("actor_target", self.actor_target.network())?;
        ck.restore_adam("actor_opt", &mut self.actor_adam)?;
        Ok(())
    }
}
