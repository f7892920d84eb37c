//! The user-experiment example (examples/own_estimator.rs) run through the
//! engine's command line at a tiny scale: a sweep, then the same sweep resumed,
//! which reuses every cell and writes the same report.

// The example's `main` runs only as the example binary.
#[allow(dead_code)]
#[path = "../examples/own_estimator.rs"]
mod own_estimator;

use stein_sweep::cli::{execute, Command};
use stein_sweep::{Profile, SeedSet};

fn reproduce(out: &std::path::Path, resume: bool) -> stein_sweep::Result<()> {
    let command = Command::Reproduce {
        names: Vec::new(),
        profile: Some(Profile::Quick),
        seeds: Some(SeedSet::count(1).unwrap()),
        out: out.to_path_buf(),
        config: None,
        resume,
        fresh: false,
        shard: None,
        strict: false,
    };
    execute(&own_estimator::registry(), &command)
}

#[test]
fn the_example_runs_and_resumes_through_the_engine() {
    let out = std::env::temp_dir().join(format!("own-estimator-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    reproduce(&out, false).unwrap();
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("a2c_cartpole") && report.contains("rank_a2c_cartpole"));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("rank-a2c/summary.json")).unwrap()).unwrap();
    for key in ["a2c_cartpole", "rank_a2c_cartpole"] {
        let r = summary["metrics"][key].as_f64().unwrap();
        // CartPole-v1's returns lie in [1, 500]: a NaN or a 0 is a broken run.
        assert!((1.0..=500.0).contains(&r), "{key} = {r}");
    }
    // A second run without --resume refuses to touch the stored cells.
    assert!(reproduce(&out, false).is_err());
    let cells = std::fs::read_dir(out.join("cells")).unwrap().count();
    assert_eq!(cells, 2);
    reproduce(&out, true).unwrap();
    assert_eq!(
        std::fs::read_to_string(out.join("report.md")).unwrap(),
        report
    );
    std::fs::remove_dir_all(&out).unwrap();
}
