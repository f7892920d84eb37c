//! The combined gradient, the priority buffer's order, and the pieces running
//! inside their algorithms.

use candle_core::Device;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stein_envs::VecEnv;
use stein_nn::{Trajectory, TrajectoryBuffer};
use stein_pg::{particle_policy_gradients, Agent, Collector, PolicyGradient, Targets};
use stein_sidp::{
    mix_advantages, EpisodeAssembler, JsParams, JsRepulsion, Mixed, OmegaSchedule, SelfImitation,
    SelfImitationParams, Sil, SilParams,
};
use stein_svpg::{Method, Repulsion, RepulsionInput, Svpg, SvpgParams};

#[test]
fn combined_gradient_is_nu_and_one_minus_nu_times_the_two_gradients() -> stein_sidp::Result<()> {
    let params = SelfImitationParams::default().check()?;
    let ppo = params.ppo();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let venv = VecEnv::make("Pendulum-v1", 2)?;
    let (d, space) = (venv.obs_dim(), venv.action_space().clone());
    let agent = Agent::new(&ppo.get().run.agent, d, &space, 2, &mut rng, &Device::Cpu)?;
    let mut col = Collector::from_vec_env(venv, 2, 1, 0, &Device::Cpu)?;
    let r = col.collect(&agent, 64, &mut rng)?;
    let env = ppo.targets(&r)?;
    let si: Vec<f32> = (0..env.advantages.len())
        .map(|_| rng.random::<f32>() * 4.0 - 1.0)
        .collect();
    let grad = |nu: f64| -> stein_sidp::Result<Vec<Vec<f32>>> {
        let est = Mixed {
            inner: ppo,
            targets: Targets {
                advantages: mix_advantages(&r, &env.advantages, &si, &[nu, nu])?,
                returns: env.returns.clone(),
            },
        };
        let g = particle_policy_gradients(&agent, &est, &r)?;
        Ok(g.policy_ascent.to_vec2::<f32>()?)
    };
    let (g_mix, g_si, g_env) = (grad(0.8)?, grad(1.0)?, grad(0.0)?);
    let mut worst = 0.0f32;
    let mut scale = 0.0f32;
    for i in 0..2 {
        for k in 0..g_mix[i].len() {
            let want = 0.8 * g_si[i][k] + 0.2 * g_env[i][k];
            worst = worst.max((g_mix[i][k] - want).abs());
            scale = scale.max(want.abs());
        }
    }
    assert!(scale > 1e-3, "gradients vanish ({scale})");
    assert!(
        worst <= 1e-5 * scale.max(1.0),
        "max deviation {worst} (scale {scale})"
    );
    // The two streams really differ, so the check is not vacuous.
    let diff: f32 = g_si[0]
        .iter()
        .zip(&g_env[0])
        .map(|(a, b)| (a - b).abs())
        .sum();
    assert!(diff > 1e-3);
    assert!(mix_advantages(&r, &env.advantages, &si, &[0.5]).is_err());
    Ok(())
}

fn traj(ret: f32, len: usize) -> Trajectory {
    let mut r = vec![0.0; len];
    if let Some(x) = r.last_mut() {
        *x = ret;
    }
    Trajectory::new(vec![0.0; len], vec![0.0; len], r)
}

#[test]
fn priority_buffer_keeps_the_best_in_the_papers_order() -> stein_nn::Result<()> {
    let mut b = TrajectoryBuffer::new(3)?;
    // (return, length): (4, 40) is dominated by (5, 50); (6, 20) beats (5, 50)
    // on return per step; (1, 100) loses to all on return per step.
    for (r, l) in [(4.0, 40), (5.0, 50), (1.0, 100), (6.0, 20), (0.5, 10)] {
        b.offer(traj(r, l));
    }
    let mut kept: Vec<(f64, usize)> = b.trajectories().iter().map(|t| (t.ret, t.len())).collect();
    kept.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert_eq!(kept, [(4.0, 40), (5.0, 50), (6.0, 20)]);
    // Dominance beats return per step: (8, 200) has 0.04 per step but is both
    // longer and higher than (6, 20).
    assert!(traj(8.0, 200).beats(&traj(6.0, 20)));
    assert!(b.offer(traj(8.0, 200)));
    assert!(!b.trajectories().iter().any(|t| t.ret == 4.0));
    Ok(())
}

#[test]
fn self_imitation_fills_its_buffer_and_trains() -> stein_sidp::Result<()> {
    let mut p = SelfImitationParams::default();
    p.ppo.run.num_steps = 256;
    p.ppo.num_minibatches = 4;
    p.ppo.update_epochs = 2;
    p.ppo.run.agent.actor_hidden = vec![32];
    p.ppo.run.agent.critic_hidden = vec![32];
    p.si_critic.hidden = vec![32];
    p.si_critic.minibatches = 4;
    p.discriminator.hidden = vec![32];
    p.buffer_capacity = 2;
    let params = p.check()?;
    let mut si = SelfImitation::new("Pendulum-v1", &params, 0)?;
    let stats = si.run(256 * 3)?;
    assert_eq!(stats.len(), 3);
    // Pendulum's 200-step episodes: one ends in the first rollout, then
    // self-imitation is on.
    assert_eq!(si.buffers()[0].len(), 2);
    assert_eq!(stats[0].nu, 0.8);
    assert!(stats[2].disc_loss.is_finite() && stats[2].si_reward > 0.0);
    let best = stats[2].buffer_return;
    let all: Vec<f64> = si.episodes().iter().map(|e| e.ret).collect();
    assert!(best >= all.iter().sum::<f64>() / all.len() as f64);
    Ok(())
}

#[test]
fn sil_stores_only_positive_episodes() -> stein_sidp::Result<()> {
    let mut p = SilParams {
        batch: 32,
        ..Default::default()
    };
    p.a2c.run.agent.actor_hidden = vec![32];
    p.a2c.run.agent.critic_hidden = vec![32];
    let params = p.check()?;
    // CartPole pays +1 per step: every episode is stored.
    let mut sil = Sil::new("CartPole-v1", &params, 0)?;
    let stats = sil.run(40 * 20)?;
    let stored: usize = sil.episodes().iter().map(|e| e.len).sum();
    assert_eq!(sil.buffers()[0].len(), stored);
    assert!(stats.iter().any(|s| s.sil_policy_loss.is_finite()));
    // Pendulum's returns are negative: nothing is stored, no SIL step runs.
    let mut sil = Sil::new("Pendulum-v1", &params, 0)?;
    let stats = sil.run(40 * 6)?;
    assert!(sil.buffers()[0].is_empty());
    assert!(stats.iter().all(|s| s.sil_policy_loss.is_nan()));
    Ok(())
}

#[test]
fn assembler_hands_whole_episodes_to_the_buffer() -> stein_sidp::Result<()> {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let venv = VecEnv::make("CartPole-v1", 2)?;
    let (d, space) = (venv.obs_dim(), venv.action_space().clone());
    let spec = stein_pg::AgentSpec::default();
    let agent = Agent::new(&spec, d, &space, 1, &mut rng, &Device::Cpu)?;
    let mut col = Collector::from_vec_env(venv, 1, 2, 0, &Device::Cpu)?;
    let mut asm = EpisodeAssembler::new();
    let mut lens = Vec::new();
    let mut recorded = Vec::new();
    for _ in 0..4 {
        let r = col.collect(&agent, 30, &mut rng)?;
        lens.extend(asm.push(&r)?.into_iter().map(|(_, t)| (t.len(), t.ret)));
        recorded.extend(r.episodes.iter().map(|e| (e.len, e.ret)));
    }
    assert!(!lens.is_empty());
    // The same episodes, lengths and returns as the collector's records.
    let mut a = lens.clone();
    let mut b = recorded.clone();
    a.sort_by(|x, y| x.partial_cmp(y).unwrap_or(std::cmp::Ordering::Equal));
    b.sort_by(|x, y| x.partial_cmp(y).unwrap_or(std::cmp::Ordering::Equal));
    assert_eq!(a, b);
    Ok(())
}

#[test]
fn svpg_runs_with_the_js_kernel() -> stein_sidp::Result<()> {
    let mut p = SvpgParams::small();
    p.method = Method::Svpg;
    p.num_particles = 3;
    p.num_envs = 2;
    p.num_steps = 50;
    p.agent.actor_hidden = vec![16];
    p.agent.critic_hidden = vec![16];
    let params = p.check()?;
    let venv = VecEnv::make("TwoRouteMazeDense-v0", 1)?;
    let js = JsParams {
        steps: 5,
        omega: OmegaSchedule::Linear { iterations: 4 },
        ..Default::default()
    }
    .check()?;
    let rep = JsRepulsion::new(&js, &p.agent, venv.obs_dim(), venv.action_space(), 3, 7)?;
    let a2c = stein_pg::A2cParams::default().check()?;
    let mut svpg = Svpg::with_repulsion("TwoRouteMazeDense-v0", &params, a2c, rep, 0)?;
    let stats = svpg.run(3, None)?;
    assert_eq!(stats.len(), 3);
    assert!(stats
        .iter()
        .all(|s| s.mean_kernel > 0.2 && s.mean_kernel <= 1.0));
    let terms = svpg.kernel_terms()?;
    assert_eq!(terms.gram.dims(), [3, 3]);
    // Without a rollout the repulsion is zero and the Gram matrix the raw kernel.
    assert_eq!(terms.repulsion.abs()?.sum_all()?.to_scalar::<f32>()?, 0.0);
    // A fresh repulsion has no estimate to give.
    let mut fresh = JsRepulsion::new(&js, &p.agent, 2, venv.action_space(), 3, 7)?;
    let theta = svpg.agent().actor.params().detach();
    let input = RepulsionInput {
        policy_params: &theta,
        rollout: None,
    };
    assert!(fresh.terms(&input).is_err());
    Ok(())
}

#[test]
fn explore_gradient_is_clipped_per_particle_to_max_explore_norm() -> stein_sidp::Result<()> {
    let spec = stein_pg::AgentSpec {
        actor_hidden: vec![16],
        critic_hidden: vec![16],
        ..Default::default()
    };
    let n = 3;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let venv = VecEnv::make("TwoRouteMazeDense-v0", n)?;
    let (d, space) = (venv.obs_dim(), venv.action_space().clone());
    let agent = Agent::new(&spec, d, &space, n, &mut rng, &Device::Cpu)?;
    let mut col = Collector::from_vec_env(venv, n, 1, 0, &Device::Cpu)?;
    let r = col.collect(&agent, 40, &mut rng)?;
    let theta = agent.actor.params().detach();
    let input = RepulsionInput {
        policy_params: &theta,
        rollout: Some(&r),
    };
    // omega = 1: the repulsion row is explore_i * n / rowsum_i.
    let terms = |clip: Option<f64>| -> stein_sidp::Result<Vec<Vec<f32>>> {
        let js = JsParams {
            steps: 2,
            batch: 16,
            omega: OmegaSchedule::Constant(1.0),
            max_explore_norm: clip,
            ..Default::default()
        }
        .check()?;
        let mut rep = JsRepulsion::new(&js, &spec, d, &space, n, 11)?;
        Ok(rep.terms(&input)?.repulsion.to_vec2::<f32>()?)
    };
    let free = terms(None)?;
    let mx = 1e-4;
    let clipped = terms(Some(mx))?;
    let norm = |v: &[f32]| v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
    for (f, c) in free.iter().zip(&clipped) {
        let (nf, nc) = (norm(f), norm(c));
        assert!(nf > n as f64 * mx, "unclipped norm {nf} too small to test");
        // rowsum >= 1, so the clipped row is at most n * mx long ...
        assert!(nc <= n as f64 * mx * 1.001, "{nc}");
        // ... and points the same way as the unclipped one.
        let dot: f64 = f.iter().zip(c).map(|(a, b)| *a as f64 * *b as f64).sum();
        assert!(dot / (nf * nc) > 0.999, "cosine {}", dot / (nf * nc));
    }
    assert!(JsParams {
        max_explore_norm: Some(0.0),
        ..Default::default()
    }
    .check()
    .is_err());
    Ok(())
}
