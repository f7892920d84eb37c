//! A2C learns CartPole-v1: the mean of 10 consecutive training episodes reaches
//! 150 within 50,000 env steps at a fixed seed (about a second in the test
//! profile with RAYON_NUM_THREADS=1).
use stein_pg::{evaluate, train_a2c, A2cParams};

#[test]
fn a2c_reaches_150_on_cartpole_within_50k_steps() -> Result<(), Box<dyn std::error::Error>> {
    let params = A2cParams::default().check()?;
    let report = train_a2c("CartPole-v1", &params, 0, 50_000, None)?;
    let reached = report.first_step_reaching(150.0, 10);
    eprintln!(
        "A2C CartPole seed 0: reached 150 at {reached:?}, {} steps in {:.1}s ({:.0} SPS)",
        report.global_steps, report.wall_s, report.sps
    );
    assert!(
        reached.is_some_and(|s| s <= 50_000),
        "never reached 150: {reached:?}"
    );
    assert!(report
        .metrics
        .iter()
        .any(|m| m.name == "charts/episodic_return"));
    let eval = evaluate(&report.agent, "CartPole-v1", 3, 123, true)?;
    assert!(eval[0].is_finite() && eval[0] > 9.0);
    Ok(())
}

#[test]
fn ppo_and_reinforce_learn_cartpole_and_agents_checkpoint() -> Result<(), Box<dyn std::error::Error>>
{
    use stein_pg::{
        load_agent_into, save_agent, train_ppo, train_reinforce, PpoParams, ReinforceParams,
    };
    let ppo = train_ppo(
        "CartPole-v1",
        &PpoParams::default().check()?,
        0,
        30_000,
        None,
    )?;
    let reached = ppo.first_step_reaching(150.0, 10);
    eprintln!(
        "PPO CartPole seed 0: 150 at {reached:?} ({:.1}s)",
        ppo.wall_s
    );
    assert!(reached.is_some_and(|s| s <= 30_000));
    assert!(ppo.metrics.iter().any(|m| m.name == "losses/clipfrac"));
    let rf = train_reinforce(
        "CartPole-v1",
        &ReinforceParams::default().check()?,
        0,
        150_000,
        None,
    )?;
    let reached = rf.first_step_reaching(150.0, 10);
    eprintln!(
        "REINFORCE CartPole seed 0: 150 at {reached:?} ({:.1}s)",
        rf.wall_s
    );
    assert!(reached.is_some_and(|s| s <= 150_000));

    // A checkpoint of the PPO agent restores the same evaluation.
    let dir = std::env::temp_dir().join(format!("stein-pg-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("agent.safetensors");
    save_agent(&path, &ppo.agent, None)?;
    let other = rf.agent.clone();
    assert!(load_agent_into(&path, &other, None).is_ok());
    assert_eq!(other.actor.to_flat()?, ppo.agent.actor.to_flat()?);
    let a = evaluate(&ppo.agent, "CartPole-v1", 2, 5, true)?;
    let b = evaluate(&other, "CartPole-v1", 2, 5, true)?;
    assert_eq!(a, b);
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}
