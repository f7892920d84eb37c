//! An SVPG-JS run resumed from a checkpoint takes exactly the steps of an
//! uninterrupted one: the JS repulsion's networks, optimizers, iteration,
//! input statistics and RNG all travel in the checkpoint.

use stein_envs::Space;
use stein_sidp::{JsParams, JsRepulsion, OmegaSchedule};
use stein_svpg::{IterationStats, Method, Sampling, Svpg, SvpgParams};

const ENV: &str = "TwoRouteMazeDense-v0";

fn run() -> stein_sidp::Result<Svpg<stein_pg::ValidA2cParams, JsRepulsion>> {
    let mut p = SvpgParams::small();
    p.method = Method::Svpg;
    p.sampling = Sampling::FreshEpisodes;
    p.num_particles = 3;
    p.num_envs = 2;
    p.num_steps = 20;
    p.agent.actor_hidden = vec![16];
    p.agent.critic_hidden = vec![16];
    let params = p.check()?;
    let js = JsParams {
        steps: 2,
        batch: 16,
        omega: OmegaSchedule::Linear { iterations: 4 },
        ..Default::default()
    }
    .check()?;
    let rep = JsRepulsion::new(&js, &p.agent, 2, &Space::uniform_box(2, -1.0, 1.0), 3, 5)?;
    let a2c = stein_pg::A2cParams::default().check()?;
    Ok(Svpg::with_repulsion(ENV, &params, a2c, rep, 9)?)
}

/// Every field but the wall-clock `sps`, as bits.
fn reproducible(h: &[IterationStats]) -> Vec<Vec<u64>> {
    h.iter()
        .map(|s| {
            let s = IterationStats {
                sps: 0.0,
                ..s.clone()
            };
            s.to_row().iter().map(|v| v.to_bits()).collect()
        })
        .collect()
}

#[test]
fn resumed_svpg_js_run_matches_uninterrupted_bit_for_bit() -> stein_sidp::Result<()> {
    let mut whole = run()?;
    whole.run(5, None)?;

    let dir = std::env::temp_dir().join(format!("stein-sidp-resume-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| stein_sidp::SidpError::NonFinite(e.to_string()))?;
    let ck = dir.join("run.safetensors");
    let mut first = run()?;
    first.run_resumable(3, &ck, 3)?;
    drop(first);
    let mut resumed = run()?;
    let history = resumed.run_resumable(5, &ck, 3)?.to_vec();
    std::fs::remove_dir_all(&dir).ok();

    assert_eq!(history.len(), 5);
    assert_eq!(reproducible(&history), reproducible(whole.history()));
    assert_eq!(
        resumed.agent().actor.to_flat()?,
        whole.agent().actor.to_flat()?
    );
    // The JS kernel of the last rollout agrees too.
    let (a, b) = (resumed.kernel_terms()?, whole.kernel_terms()?);
    assert_eq!(
        a.gram.flatten_all()?.to_vec1::<f32>()?,
        b.gram.flatten_all()?.to_vec1::<f32>()?
    );
    Ok(())
}
