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
