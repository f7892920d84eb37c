//! VecEnv: same-step autoreset against single envs, bit-identical across thread counts.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stein_envs::{registry, Action, EnvError, VecActions, VecEnv};

/// Everything the vector env produced over `steps` random steps.
#[derive(Debug, PartialEq)]
struct Record {
    obs: Vec<u32>,
    final_obs: Vec<u32>,
    rewards: Vec<u32>,
    flags: Vec<(bool, bool)>,
}

fn run(name: &str, n: usize, threads: Option<usize>, steps: usize, seed: u64) -> Record {
    let mut venv = VecEnv::make(name, n).unwrap().with_min_chunk(1);
    if let Some(t) = threads {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap();
        venv = venv.with_pool(Arc::new(pool));
    }
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let out = venv.reset(Some(seed)).unwrap();
    let mut rec = Record {
        obs: bits(out.obs),
        final_obs: bits(out.final_obs),
        rewards: vec![],
        flags: vec![],
    };
    let discrete = venv.action_space().clone();
    for _ in 0..steps {
        let out = match discrete {
            stein_envs::Space::Discrete(k) => {
                let a: Vec<usize> = (0..n).map(|_| rng.random_range(0..k)).collect();
                venv.step(VecActions::Discrete(&a)).unwrap()
            }
            _ => {
                let a: Vec<f32> = (0..n * venv.act_dim())
                    .map(|_| rng.random_range(-2.5..2.5))
                    .collect();
                venv.step(VecActions::Continuous(&a)).unwrap()
            }
        };
        rec.obs.extend(bits(out.obs));
        rec.final_obs.extend(bits(out.final_obs));
        rec.rewards.extend(bits(out.rewards));
        rec.flags.extend(
            out.terminated
                .iter()
                .zip(out.truncated)
                .map(|(a, b)| (*a, *b)),
        );
    }
    rec
}

#[test]
fn bit_identical_whatever_the_thread_count() {
    for (name, steps) in [
        ("CartPole-v1", 300),
        ("Pendulum-v1", 450),
        ("Acrobot-v1", 520),
    ] {
        let seq = run(name, 13, None, steps, 5);
        assert!(
            seq.flags.iter().any(|(a, b)| *a || *b),
            "{name}: no episode ended"
        );
        for t in [1, 2, 4] {
            assert!(
                seq == run(name, 13, Some(t), steps, 5),
                "{name} with {t} threads differs"
            );
        }
        assert!(
            seq != run(name, 13, None, steps, 6),
            "{name}: the seed has no effect"
        );
    }
}

#[test]
fn matches_single_envs_with_same_step_autoreset() {
    let (n, seed, steps) = (5usize, 40u64, 260usize);
    for name in ["CartPole-v1", "Pendulum-v1"] {
        let mut venv = VecEnv::make(name, n).unwrap();
        let mut singles: Vec<_> = (0..n).map(|_| registry::make(name).unwrap()).collect();
        let d = venv.obs_dim();
        let first = venv.reset(Some(seed)).unwrap().obs.to_vec();
        for (i, e) in singles.iter_mut().enumerate() {
            assert_eq!(
                e.reset(Some(seed + i as u64)).unwrap(),
                first[i * d..(i + 1) * d]
            );
        }
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut ends = 0;
        for _ in 0..steps {
            let disc: Vec<usize> = (0..n).map(|_| rng.random_range(0..2)).collect();
            let cont: Vec<f32> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
            let out = if name == "CartPole-v1" {
                venv.step(VecActions::Discrete(&disc)).unwrap()
            } else {
                venv.step(VecActions::Continuous(&cont)).unwrap()
            };
            for (i, e) in singles.iter_mut().enumerate() {
                let a = if name == "CartPole-v1" {
                    Action::Discrete(disc[i])
                } else {
                    Action::Continuous(&cont[i..i + 1])
                };
                let t = e.step(a).unwrap();
                assert_eq!(out.final_obs[i * d..(i + 1) * d], t.obs[..]);
                assert_eq!(out.rewards[i], t.reward as f32);
                assert_eq!(
                    (out.terminated[i], out.truncated[i]),
                    (t.terminated, t.truncated)
                );
                if t.terminated || t.truncated {
                    ends += 1;
                    let o = e.reset(None).unwrap();
                    assert_eq!(out.obs[i * d..(i + 1) * d], o[..]);
                } else {
                    assert_eq!(out.obs[i * d..(i + 1) * d], t.obs[..]);
                }
            }
        }
        assert!(ends > 0);
        // Pendulum: every copy truncated on step 200, final obs kept for bootstrapping.
        let finished = venv.take_finished();
        assert_eq!(finished.len(), ends);
        if name == "Pendulum-v1" {
            assert!(finished.iter().all(|(_, r)| r.len == 200 && !r.terminated));
        } else {
            assert!(finished
                .iter()
                .all(|(_, r)| r.terminated && r.ret == r.len as f64));
        }
    }
}

#[test]
fn bad_actions_are_errors() {
    let mut venv = VecEnv::make("CartPole-v1", 4).unwrap();
    venv.reset(Some(0)).unwrap();
    assert!(matches!(
        venv.step(VecActions::Discrete(&[0, 1, 0])),
        Err(EnvError::ActionShape { .. })
    ));
    assert!(matches!(
        venv.step(VecActions::Continuous(&[0.0; 4])),
        Err(EnvError::ActionKind { .. })
    ));
    match venv.step(VecActions::Discrete(&[0, 1, 7, 9])) {
        Err(EnvError::VecCopy { index, source }) => {
            assert_eq!(index, 2);
            assert!(matches!(*source, EnvError::InvalidAction { .. }));
        }
        other => panic!("{other:?}"),
    }
    let mut p = VecEnv::make("Pendulum-v1", 2).unwrap();
    p.reset(None).unwrap();
    assert!(matches!(
        p.step(VecActions::Continuous(&[0.0; 3])),
        Err(EnvError::ActionShape { .. })
    ));
    assert!(matches!(
        p.step(VecActions::Continuous(&[0.0, f32::NAN])),
        Err(EnvError::VecCopy { index: 1, .. })
    ));
    assert!(VecEnv::new(vec![]).is_err());
    let mixed = vec![
        registry::make("CartPole-v1").unwrap(),
        registry::make("Acrobot-v1").unwrap(),
    ];
    assert!(VecEnv::new(mixed).is_err());
    assert!(VecEnv::make("Nope", 2).is_err());
}
