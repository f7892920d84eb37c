//! Runs the env checker over every registered env, with and without its time limit.

use stein_envs::checker::check_env;
use stein_envs::registry::{self, REGISTRY};

#[test]
fn every_registered_env_passes_the_checker() {
    assert!(!REGISTRY.is_empty());
    for spec in REGISTRY {
        for seed in [0, 12345] {
            let mut env = spec.make().unwrap();
            let report = check_env(&mut *env, seed).unwrap_or_else(|e| panic!("{e}"));
            // With the time limit every episode ends within the check.
            if spec.max_episode_steps.is_some() {
                assert!(report.terminations + report.truncations > 0, "{report:?}");
            }
            eprintln!("{report:?}");
        }
    }
}

#[test]
fn every_raw_env_passes_the_checker() {
    for name in registry::registered() {
        let mut env = registry::make_raw(name).unwrap();
        check_env(&mut *env, 7).unwrap_or_else(|e| panic!("{e}"));
    }
}
