//! A run resumed from a checkpoint takes exactly the steps of an uninterrupted
//! one, and checkpoints refuse what they cannot honour.

use stein_pg::A2cParams;
use stein_svpg::{IterationStats, Method, Sampling, Svpg, SvpgParams};

fn params() -> SvpgParams {
    SvpgParams {
        method: Method::Svpg,
        sampling: Sampling::FreshEpisodes,
        num_steps: 16,
        ..SvpgParams::small()
    }
}

fn a2c() -> stein_pg::ValidA2cParams {
    A2cParams::default().check().unwrap()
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

fn temp_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("stein-svpg-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn resumed_run_matches_uninterrupted_bit_for_bit() {
    for sampling in [
        Sampling::FreshEpisodes,
        Sampling::CompletePaths,
        Sampling::WholePaths { min_samples: 40 },
    ] {
        resumes_bit_for_bit(sampling);
    }
}

fn resumes_bit_for_bit(sampling: Sampling) {
    let p = SvpgParams {
        sampling,
        ..params()
    }
    .check()
    .unwrap();
    let mut whole = Svpg::new("CartPole-v1", &p, a2c(), 7).unwrap();
    whole.run(6, None).unwrap();

    let dir = temp_dir(&format!("resume-{sampling:?}"));
    let ck = dir.join("run.safetensors");
    let mut first = Svpg::new("CartPole-v1", &p, a2c(), 7).unwrap();
    first.run_resumable(3, &ck, 2).unwrap();
    drop(first);
    // A fresh process would build the run anew from the same seed and load.
    let mut resumed = Svpg::new("CartPole-v1", &p, a2c(), 7).unwrap();
    let history = resumed.run_resumable(6, &ck, 2).unwrap().to_vec();

    assert_eq!(history.len(), 6);
    assert_eq!(reproducible(&history), reproducible(whole.history()));
    assert_eq!(
        resumed.agent().actor.to_flat().unwrap(),
        whole.agent().actor.to_flat().unwrap()
    );
    let critic = |s: &Svpg<_>| s.agent().critic.as_ref().unwrap().to_flat().unwrap();
    assert_eq!(critic(&resumed), critic(&whole));
    assert_eq!(resumed.global_step(), whole.global_step());
    // One step more still agrees: the optimizers' moments and the RNG resumed too.
    let a = resumed.step().unwrap();
    let b = whole.step().unwrap();
    assert_eq!(reproducible(&[a]), reproducible(&[b]));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn checkpoint_refuses_other_settings_and_continuing_runs() {
    let dir = temp_dir("refuse");
    let ck = dir.join("run.safetensors");
    let p = params().check().unwrap();
    let mut run = Svpg::new("CartPole-v1", &p, a2c(), 0).unwrap();
    run.step().unwrap();
    run.save_checkpoint(&ck).unwrap();

    let mut other = params();
    other.num_steps = 8;
    let mut different = Svpg::new("CartPole-v1", &other.check().unwrap(), a2c(), 0).unwrap();
    let err = different.load_checkpoint(&ck).unwrap_err().to_string();
    assert!(err.contains("other settings"), "{err}");
    // Nothing was restored into the refused run.
    assert_eq!(different.iteration(), 0);

    let continuing = SvpgParams::small().check().unwrap();
    let c = Svpg::new("CartPole-v1", &continuing, a2c(), 0).unwrap();
    let err = c.save_checkpoint(dir.join("c.safetensors")).unwrap_err();
    assert!(err.to_string().contains("fresh episodes"), "{err}");
    assert!(Svpg::new("CartPole-v1", &p, a2c(), 0)
        .unwrap()
        .load_checkpoint(dir.join("missing.safetensors"))
        .is_err());
    std::fs::remove_dir_all(&dir).ok();
}
