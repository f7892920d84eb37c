//! The recipes the experiments run, each defined once: the task-specific
//! settings on top of [`SqlParams::paper`], [`SqlParams::code`] and
//! [`SacParams::paper`], at the published size or a small one for quick runs.
//! `steps` is the run's length; the replay buffer holds all of it.

use crate::params::{DdpgParams, QParams, SacParams, SqlParams, TargetUpdate};
use stein_nn::AdamParams;

/// The networks' and particle sets' size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Size {
    /// The published settings.
    Paper,
    /// Smaller batches and particle sets for runs of minutes.
    Small,
}

/// The multigoal task (Haarnoja et al. 2017, Fig. 1): [`SqlParams::multigoal`].
/// Small: the code's multigoal example's 32 kernel and 16 value particles
/// (`kernel_n_particles=32`, `value_n_particles=16` in
/// `examples/multigoal_sql.py`) instead of the paper's 100 and 50 (the
/// sampler update's cost grows with them). The target network keeps the
/// paper's and the code's hard copy every 1000 updates: copying every 100 let
/// the critic bootstrap its own extrapolation into rarely visited goals'
/// basins ten times as often, and the soft Q at the origin settled with one or
/// two goals 5+ nats below the others, so those goals were never visited
/// again.
pub fn multigoal(size: Size, steps: usize) -> SqlParams {
    let mut p = SqlParams::paper().multigoal();
    if size == Size::Small {
        p.kernel_particles = 32;
        p.value_particles = 16;
    }
    p.q.replay_capacity = steps;
    p
}

/// DDPG beside soft Q-learning on a task (multigoal, the swimmer): SQL's Q
/// network, buffer, batch and update schedule ([`DdpgParams::sharing`]) with
/// DDPG's own target rule, Polyak averaging at tau 0.001 for critic and actor
/// (Lillicrap et al. 2016).
pub fn ddpg_beside(sql: &SqlParams) -> DdpgParams {
    let mut ddpg = DdpgParams::sharing(sql);
    ddpg.q.target_update = TargetUpdate::Polyak { tau: 0.001 };
    ddpg.actor_target_update = TargetUpdate::Polyak { tau: 0.001 };
    ddpg
}

/// Soft actor-critic beside soft Q-learning on a task (multigoal, the
/// swimmer): SQL's Q network widths, buffer, batch, discount and update
/// schedule, with SAC's own rules from [`SacParams::paper`]: twin critics with
/// Polyak targets at tau 0.005, Adam at 3e-4, and the temperature learned
/// towards `-|A|` in place of SQL's reward scale (so `reward_scale` is 1).
pub fn sac_beside(sql: &SqlParams) -> SacParams {
    let mut p = SacParams::paper();
    p.q = QParams {
        q_adam: p.q.q_adam,
        reward_scale: 1.0,
        target_update: p.q.target_update,
        ..sql.q.clone()
    };
    p
}

/// DDPG on Pendulum-v1 as rl-baselines3-zoo tunes it (`hyperparams/ddpg.yml`,
/// `Pendulum-v1`: 400-300 networks, learning rate 1e-3, gamma 0.98, 10,000
/// random steps before learning, Gaussian noise 0.1, and training once per
/// episode for as many gradient steps as the episode had, which for
/// Pendulum's 200-step episodes is 200 updates every 200 steps; the rest
/// Stable-Baselines3's DDPG defaults: batch 256, tau 0.005 for critic and
/// actor). The buffer holds the whole run (rl-zoo's holds 200,000). Small
/// (ours, for quick runs): 64-64 networks and batch 128, as
/// [`sac_pendulum`]'s.
pub fn ddpg_pendulum(size: Size, steps: usize) -> DdpgParams {
    let tau = TargetUpdate::Polyak { tau: 0.005 };
    let mut p = DdpgParams {
        q: QParams {
            hidden: vec![400, 300],
            q_adam: AdamParams::with_lr(1e-3),
            replay_capacity: steps,
            batch_size: 256,
            discount: 0.98,
            reward_scale: 1.0,
            target_update: tau,
            learning_starts: 10_000,
            train_every: 200,
            gradient_steps: 200,
        },
        actor_adam: AdamParams::with_lr(1e-3),
        exploration_std: 0.1,
        actor_target_update: tau,
    };
    if size == Size::Small {
        p.q.hidden = vec![64, 64];
        p.q.batch_size = 128;
    }
    p
}

/// Pendulum-v1 (ours; the papers do not run it): [`SqlParams::code`] with
/// reward scale 5 (Pendulum's rewards lie in [-16.3, 0]; temperature 0.2,
/// SAC's usual alpha, keeps the policy close to greedy), 64-64 networks, and
/// Polyak targets at SAC's tau 0.005 instead of the code's hard copy every
/// 1000 updates, which leaves only 29 copies in 30,000 steps. Small: batch 64
/// and 8 kernel and value particles.
pub fn pendulum(size: Size, steps: usize) -> SqlParams {
    let mut p = SqlParams::code();
    p.q.reward_scale = 5.0;
    p.q.hidden = vec![64, 64];
    p.q.replay_capacity = steps;
    p.q.target_update = TargetUpdate::Polyak { tau: 0.005 };
    if size == Size::Small {
        shrink(&mut p);
    }
    p
}

/// The rapier swimmer: [`SqlParams::code`] with the code's swimmer reward
/// scale 30 (`examples/mujoco_all_sql.py` of haarnoja/softqlearning). Small:
/// 64-64 networks, batch 64 and 8 kernel and value particles.
pub fn swimmer(size: Size, steps: usize) -> SqlParams {
    let mut p = SqlParams::code();
    p.q.reward_scale = 30.0;
    p.q.replay_capacity = steps;
    if size == Size::Small {
        p.q.hidden = vec![64, 64];
        shrink(&mut p);
    }
    p
}

/// Batch 64 and 8 kernel and value particles.
fn shrink(p: &mut SqlParams) {
    p.q.batch_size = 64;
    p.kernel_particles = 8;
    p.value_particles = 8;
}

/// Soft actor-critic on Pendulum-v1 as rl-baselines3-zoo tunes it
/// (`hyperparams/sac.yml`, `Pendulum-v1`: `n_timesteps: 20000`,
/// `policy: 'MlpPolicy'`, `learning_rate: 1e-3`; everything else
/// Stable-Baselines3's SAC defaults, which are [`SacParams::paper`]). rl-zoo's
/// run is 20,000 steps. The buffer holds the whole run, as rl-zoo's 1e6 does.
/// Small (ours, for the test): 64-64 networks and batch 128, about 15 times
/// cheaper per update, chosen on seeds 100 to 117 (docs/stein-sql.md).
pub fn sac_pendulum(size: Size, steps: usize) -> SacParams {
    let mut p = SacParams::paper().with_learning_rate(1e-3);
    p.q.replay_capacity = steps;
    if size == Size::Small {
        p.q.hidden = vec![64, 64];
        p.q.batch_size = 128;
    }
    p
}
