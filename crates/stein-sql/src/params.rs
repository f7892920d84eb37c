//! Hyperparameters with their sources, checked when built
//! (`SqlParams::check() -> Result<ValidSqlParams>`).
//!
//! Two named presets of soft Q-learning (Haarnoja, Tang, Abbeel & Levine 2017,
//! arXiv 1702.08165):
//! * [`SqlParams::paper`]: the paper's appendix (2 x 200 hidden units, Adam 1e-3
//!   for Q and 1e-4 for the sampler, 32 kernel particles, 50 value particles);
//! * [`SqlParams::code`]: the authors' public code (`softqlearning`: 2 x 128
//!   ReLU, Adam 3e-4 for both, 16 kernel and 16 value particles).
//!
//! [`SqlParams::multigoal`] applies the paper's multigoal settings to either.
//! Every field's doc says where its value comes from; "ours" marks a value the
//! paper and the code leave open. [`QParams`] holds what soft Q-learning, the
//! DDPG baseline and soft actor-critic share (the Q network, the buffer, the
//! Bellman target). [`SacParams::paper`] is soft actor-critic's Table 1
//! (Haarnoja et al. 2018, arXiv 1812.05905), as Stable-Baselines3's defaults.

use stein_nn::AdamParams;

use crate::error::{Result, SqlError};

fn bad<T>(name: &'static str, reason: impl Into<String>) -> Result<T> {
    Err(SqlError::InvalidParam {
        name,
        reason: reason.into(),
    })
}

/// How the target Q network follows the trained one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TargetUpdate {
    /// Copy the weights every `interval` gradient updates (the SQL code's
    /// `td_target_update_interval`, 1000).
    Hard { interval: usize },
    /// `target <- tau * online + (1 - tau) * target` after every update (DDPG,
    /// Lillicrap et al. 2016: tau = 0.001).
    Polyak { tau: f64 },
}

/// What the soft Q-learner and the DDPG baseline share: the Q network `Q(s, a)`,
/// the replay buffer and the Bellman target `y = reward_scale * r + (1 - terminated)
/// gamma V'(s')`.
#[derive(Debug, Clone, PartialEq)]
pub struct QParams {
    /// Hidden widths of the Q network (ReLU), also used for the policy network.
    pub hidden: Vec<usize>,
    /// Adam on the Bellman loss `0.5 mean (y - Q)^2`.
    pub q_adam: AdamParams,
    /// Transitions kept (paper and code: 1e6).
    pub replay_capacity: usize,
    /// Transitions per gradient update.
    pub batch_size: usize,
    /// Discount gamma (paper and code: 0.99).
    pub discount: f64,
    /// Multiplies the reward; the effective temperature is `1 / reward_scale`
    /// (Haarnoja et al. 2017, section 3: the reward scale stands in for `1 / alpha`).
    /// Per task in the code; 1 unless a task says.
    pub reward_scale: f64,
    pub target_update: TargetUpdate,
    /// Environment steps with uniform random actions before the first update
    /// (the code's `min_pool_size`).
    pub learning_starts: usize,
    /// Environment steps between rounds of updates (1: every step).
    pub train_every: usize,
    /// Gradient updates per round (the code's `n_train_repeat`, 1).
    pub gradient_steps: usize,
}

/// Soft Q-learning's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SqlParams {
    pub q: QParams,
    /// Adam on the sampler's amortized SVGD surrogate.
    pub policy_adam: AdamParams,
    /// Uniform action samples `M` per next state in the soft value's importance
    /// sampling estimate.
    pub value_particles: usize,
    /// Actions `K` sampled per state in the policy update.
    pub kernel_particles: usize,
    /// Share of the `K` actions that are "updated" (the rest are "fixed" and
    /// drive the SVGD direction); the code's `kernel_update_ratio`, 0.5.
    pub kernel_update_ratio: f64,
    /// Lower bound of the kernel's median bandwidth
    /// `h = max(med / log K_fixed, floor)` (the code's `h_min`, 1e-3).
    pub bandwidth_floor: f64,
}

impl SqlParams {
    /// The paper's appendix D values (Haarnoja et al. 2017, arXiv 1702.08165).
    pub fn paper() -> Self {
        SqlParams {
            q: QParams {
                // Paper: two hidden layers of 200 units.
                hidden: vec![200, 200],
                // Paper: Adam, Q learning rate 1e-3.
                q_adam: AdamParams::with_lr(1e-3),
                // Paper and code: replay pool of 1e6 transitions.
                replay_capacity: 1_000_000,
                // Paper: batch 128 (64 on multigoal).
                batch_size: 128,
                // Paper and code: discount 0.99.
                discount: 0.99,
                // Paper: per task (0.1 on multigoal); 1 here until a task sets it.
                reward_scale: 1.0,
                // Paper and code: target network copied every 1000 updates.
                target_update: TargetUpdate::Hard { interval: 1000 },
                // Paper and code: training starts after 1000 steps (100 on multigoal).
                learning_starts: 1000,
                // Paper and code: one gradient update per environment step.
                train_every: 1,
                gradient_steps: 1,
            },
            // Paper: sampler learning rate 1e-4.
            policy_adam: AdamParams::with_lr(1e-4),
            // Paper: 50 value particles.
            value_particles: 50,
            // Paper: 32 kernel particles (100 on multigoal).
            kernel_particles: 32,
            // Code: kernel_update_ratio 0.5 (the paper describes the split, not its share).
            kernel_update_ratio: 0.5,
            // Code: h_min 1e-3.
            bandwidth_floor: 1e-3,
        }
    }

    /// The authors' code (`softqlearning`, `examples/mujoco_all_sql.py`).
    pub fn code() -> Self {
        let paper = Self::paper();
        SqlParams {
            q: QParams {
                // Code: layer_size 128, two hidden ReLU layers.
                hidden: vec![128, 128],
                // Code: qf_lr 3e-4.
                q_adam: AdamParams::with_lr(3e-4),
                // Code: batch_size 128, max_pool_size 1e6, discount 0.99,
                // td_target_update_interval 1000, min_pool_size 1000,
                // n_train_repeat 1 (as the paper).
                ..paper.q
            },
            // Code: policy_lr 3e-4.
            policy_adam: AdamParams::with_lr(3e-4),
            // Code: value_n_particles 16.
            value_particles: 16,
            // Code: kernel_particles 16.
            kernel_particles: 16,
            // Code: kernel_update_ratio 0.5, h_min 1e-3.
            kernel_update_ratio: 0.5,
            bandwidth_floor: 1e-3,
        }
    }

    /// The multigoal settings on top of a preset (Haarnoja et al. 2017, appendix
    /// D, and the authors' `examples/multigoal_sql.py`): reward scale 0.1
    /// (alpha = 10), batch 64, training from step 100, 100 kernel particles (the
    /// paper's), and two hidden layers of 100
    /// units. The width is our choice for this 2-D task, not a published
    /// figure: the authors' multigoal example keeps the code's 128 and the
    /// paper's appendix gives 200.
    pub fn multigoal(mut self) -> Self {
        self.q.reward_scale = 0.1;
        self.q.batch_size = 64;
        self.q.learning_starts = 100;
        self.q.hidden = vec![100, 100];
        self.kernel_particles = 100;
        self
    }

    /// Fixed and updated actions per state: `(K - K_upd, K_upd)` with
    /// `K_upd = round(K * kernel_update_ratio)`.
    pub fn kernel_split(&self) -> (usize, usize) {
        let k = self.kernel_particles;
        let upd = ((k as f64) * self.kernel_update_ratio).round() as usize;
        (k - upd, upd)
    }

    /// Checks every setting.
    pub fn check(&self) -> Result<ValidSqlParams> {
        self.q.check()?;
        self.policy_adam.check()?;
        if self.value_particles == 0 {
            return bad("value_particles", "must be positive");
        }
        if !(self.kernel_update_ratio > 0.0 && self.kernel_update_ratio < 1.0) {
            return bad(
                "kernel_update_ratio",
                format!("must lie in (0, 1), got {}", self.kernel_update_ratio),
            );
        }
        let (fixed, updated) = self.kernel_split();
        // log K_fixed divides the median: two fixed actions at least.
        if fixed < 2 || updated < 1 {
            return bad(
                "kernel_particles",
                format!(
                    "{} particles split into {fixed} fixed and {updated} updated; need >= 2 fixed and >= 1 updated",
                    self.kernel_particles
                ),
            );
        }
        if !(self.bandwidth_floor.is_finite() && self.bandwidth_floor > 0.0) {
            return bad(
                "bandwidth_floor",
                format!("must be positive, got {}", self.bandwidth_floor),
            );
        }
        Ok(ValidSqlParams(self.clone()))
    }
}

impl QParams {
    /// Checks the shared settings.
    pub fn check(&self) -> Result<()> {
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(
                "hidden",
                format!("needs positive widths, got {:?}", self.hidden),
            );
        }
        self.q_adam.check()?;
        if self.replay_capacity == 0 || self.batch_size == 0 {
            return bad("replay_capacity/batch_size", "must be positive");
        }
        if !(self.discount >= 0.0 && self.discount <= 1.0) {
            return bad(
                "discount",
                format!("must lie in [0, 1], got {}", self.discount),
            );
        }
        if !(self.reward_scale.is_finite() && self.reward_scale > 0.0) {
            return bad(
                "reward_scale",
                format!("must be positive, got {}", self.reward_scale),
            );
        }
        match self.target_update {
            TargetUpdate::Hard { interval: 0 } => {
                return bad("target_update", "a hard copy interval must be positive")
            }
            TargetUpdate::Polyak { tau } if !(tau > 0.0 && tau <= 1.0) => {
                return bad(
                    "target_update",
                    format!("tau must lie in (0, 1], got {tau}"),
                )
            }
            _ => {}
        }
        if self.train_every == 0 || self.gradient_steps == 0 {
            return bad("train_every/gradient_steps", "must be positive");
        }
        Ok(())
    }
}

/// Validated [`SqlParams`].
#[derive(Debug, Clone, PartialEq)]
pub struct ValidSqlParams(SqlParams);

impl ValidSqlParams {
    pub fn get(&self) -> &SqlParams {
        &self.0
    }
}

/// The DDPG baseline's settings (Lillicrap et al. 2016; the SQL paper's
/// comparison): a deterministic actor `mu(s) = tanh(f(s))` with Gaussian
/// exploration noise, on the same [`QParams`] as soft Q-learning.
#[derive(Debug, Clone, PartialEq)]
pub struct DdpgParams {
    pub q: QParams,
    /// Adam on `-mean Q(s, mu(s))` (Lillicrap et al.: 1e-4).
    pub actor_adam: AdamParams,
    /// Standard deviation of the Gaussian noise added to `mu(s)` while
    /// collecting, in the `[-1, 1]` action units (0.1, as TD3's DDPG, whose
    /// Gaussian noise does as well as Ornstein-Uhlenbeck's; Fujimoto et al. 2018).
    pub exploration_std: f64,
    /// How the actor's target follows it (Lillicrap et al.: Polyak 0.001).
    pub actor_target_update: TargetUpdate,
}

impl DdpgParams {
    /// DDPG on soft Q-learning's shared settings (same Q network, buffer, batch,
    /// discount, reward scale and target schedule), the actor's learning rate
    /// taken from the SQL sampler's.
    pub fn sharing(sql: &SqlParams) -> Self {
        DdpgParams {
            q: sql.q.clone(),
            actor_adam: sql.policy_adam,
            exploration_std: 0.1,
            actor_target_update: sql.q.target_update,
        }
    }

    /// Checks every setting.
    pub fn check(&self) -> Result<ValidDdpgParams> {
        self.q.check()?;
        self.actor_adam.check()?;
        if !(self.exploration_std.is_finite() && self.exploration_std >= 0.0) {
            return bad(
                "exploration_std",
                format!("must be non-negative, got {}", self.exploration_std),
            );
        }
        let q = QParams {
            target_update: self.actor_target_update,
            ..self.q.clone()
        };
        q.check()?;
        Ok(ValidDdpgParams(self.clone()))
    }
}

/// Validated [`DdpgParams`].
#[derive(Debug, Clone, PartialEq)]
pub struct ValidDdpgParams(DdpgParams);

impl ValidDdpgParams {
    pub fn get(&self) -> &DdpgParams {
        &self.0
    }
}

/// Soft actor-critic's settings (Haarnoja, Zhou, Hartikainen, Tucker, Ha, Tan,
/// Kumar, Zhu, Gupta, Abbeel & Levine 2018, "Soft Actor-Critic Algorithms and
/// Applications", arXiv 1812.05905): twin critics on [`QParams`], a
/// tanh-Gaussian actor and a learned temperature.
#[derive(Debug, Clone, PartialEq)]
pub struct SacParams {
    /// Each of the two critics, the buffer and the schedule. `reward_scale` is
    /// 1: SAC keeps the temperature alpha explicit instead of folding it into
    /// the reward.
    pub q: QParams,
    /// Adam on the actor's objective `mean(alpha log pi - min_j Q_j)`.
    pub actor_adam: AdamParams,
    /// Adam on the temperature loss `J(alpha)`, stepped in `log alpha`.
    pub alpha_adam: AdamParams,
    /// alpha before the first update (Stable-Baselines3's `ent_coef="auto"`
    /// starts at 1).
    pub initial_alpha: f64,
    /// The entropy the temperature steers towards; `None`: `-|A|`, the paper's
    /// (Table 1, "entropy target -dim(A)").
    pub target_entropy: Option<f64>,
    /// The actor's log-std is clamped to this range (Stable-Baselines3's
    /// `LOG_STD_MIN`, `LOG_STD_MAX`: -20 and 2).
    pub log_std_bounds: (f64, f64),
}

impl SacParams {
    /// The paper's Table 1 (appendix D), which Stable-Baselines3's `SAC`
    /// defaults repeat, and Stable-Baselines3 for what the table leaves open
    /// (the start of learning, alpha's first value, the log-std range).
    pub fn paper() -> Self {
        SacParams {
            q: QParams {
                // Table 1: 2 hidden layers of 256 units, ReLU (actor and critics).
                hidden: vec![256, 256],
                // Table 1: Adam, learning rate 3e-4 (for every network and alpha).
                q_adam: AdamParams::with_lr(3e-4),
                // Table 1: replay buffer of 1e6 transitions.
                replay_capacity: 1_000_000,
                // Table 1: 256 samples per minibatch.
                batch_size: 256,
                // Table 1: discount 0.99.
                discount: 0.99,
                // The temperature is alpha, not a reward scale.
                reward_scale: 1.0,
                // Table 1: target smoothing tau 0.005, target update interval 1.
                target_update: TargetUpdate::Polyak { tau: 0.005 },
                // Stable-Baselines3: learning_starts 100 (uniform actions before).
                learning_starts: 100,
                // Table 1: 1 gradient step per environment step (SB3's
                // train_freq 1, gradient_steps 1).
                train_every: 1,
                gradient_steps: 1,
            },
            actor_adam: AdamParams::with_lr(3e-4),
            alpha_adam: AdamParams::with_lr(3e-4),
            // Stable-Baselines3: ent_coef "auto" starts at alpha = 1.
            initial_alpha: 1.0,
            // Table 1: entropy target -dim(A).
            target_entropy: None,
            // Stable-Baselines3: log-std clamped to [-20, 2].
            log_std_bounds: (-20.0, 2.0),
        }
    }

    /// Sets one learning rate for the critics, the actor and alpha, as
    /// Stable-Baselines3's `learning_rate` does.
    pub fn with_learning_rate(mut self, lr: f64) -> Self {
        self.q.q_adam.lr = lr;
        self.actor_adam.lr = lr;
        self.alpha_adam.lr = lr;
        self
    }

    /// The entropy target for actions of `act_dim` dimensions.
    pub fn target_entropy_for(&self, act_dim: usize) -> f64 {
        self.target_entropy.unwrap_or(-(act_dim as f64))
    }

    /// Checks every setting.
    pub fn check(&self) -> Result<ValidSacParams> {
        self.q.check()?;
        self.actor_adam.check()?;
        self.alpha_adam.check()?;
        if !(self.initial_alpha.is_finite() && self.initial_alpha > 0.0) {
            return bad(
                "initial_alpha",
                format!("must be positive and finite, got {}", self.initial_alpha),
            );
        }
        if let Some(h) = self.target_entropy {
            if !h.is_finite() {
                return bad("target_entropy", format!("must be finite, got {h}"));
            }
        }
        let (lo, hi) = self.log_std_bounds;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return bad(
                "log_std_bounds",
                format!("need finite low < high, got ({lo}, {hi})"),
            );
        }
        Ok(ValidSacParams(self.clone()))
    }
}

impl Default for SacParams {
    fn default() -> Self {
        Self::paper()
    }
}

/// Validated [`SacParams`].
#[derive(Debug, Clone, PartialEq)]
pub struct ValidSacParams(SacParams);

impl ValidSacParams {
    pub fn get(&self) -> &SacParams {
        &self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_check_and_bad_values_are_errors() {
        assert!(SqlParams::paper().check().is_ok());
        assert!(SqlParams::code().check().is_ok());
        assert!(SqlParams::code().multigoal().check().is_ok());
        assert_eq!(SqlParams::paper().kernel_split(), (16, 16));
        let mut p = SqlParams::code();
        p.kernel_particles = 2;
        assert!(p.check().is_err());
        let mut p = SqlParams::code();
        p.q.reward_scale = f64::NAN;
        assert!(p.check().is_err());
        let mut p = SqlParams::code();
        p.q.target_update = TargetUpdate::Polyak { tau: 0.0 };
        assert!(p.check().is_err());
        let mut d = DdpgParams::sharing(&SqlParams::code());
        assert!(d.check().is_ok());
        d.exploration_std = -1.0;
        assert!(d.check().is_err());
    }

    #[test]
    fn sac_presets_check_and_bad_values_are_named() {
        let p = SacParams::paper();
        assert!(p.check().is_ok());
        assert_eq!(p.target_entropy_for(3), -3.0);
        let lr = p.clone().with_learning_rate(1e-3);
        assert_eq!(
            (lr.q.q_adam.lr, lr.actor_adam.lr, lr.alpha_adam.lr),
            (1e-3, 1e-3, 1e-3)
        );
        let named = |p: SacParams| match p.check() {
            Err(SqlError::InvalidParam { name, .. }) => name,
            other => panic!("expected an invalid parameter, got {other:?}"),
        };
        let mut q = SacParams::paper();
        q.initial_alpha = 0.0;
        assert_eq!(named(q), "initial_alpha");
        let mut q = SacParams::paper();
        q.initial_alpha = f64::NAN;
        assert_eq!(named(q), "initial_alpha");
        let mut q = SacParams::paper();
        q.target_entropy = Some(f64::INFINITY);
        assert_eq!(named(q), "target_entropy");
        let mut q = SacParams::paper();
        q.log_std_bounds = (2.0, -20.0);
        assert_eq!(named(q), "log_std_bounds");
        let mut q = SacParams::paper();
        q.q.batch_size = 0;
        assert_eq!(named(q), "replay_capacity/batch_size");
        let mut q = SacParams::paper();
        q.q.target_update = TargetUpdate::Polyak { tau: 1.5 };
        assert_eq!(named(q), "target_update");
        let mut q = SacParams::paper();
        q.alpha_adam.lr = -1.0;
        assert!(matches!(q.check(), Err(SqlError::Nn(_))));
    }
}
