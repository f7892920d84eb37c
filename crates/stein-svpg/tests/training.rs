//! SVPG training: the critic stays out of the kernel, the baselines come from
//! the same code, runs are reproducible, and a small run learns.

use std::time::Instant;

use stein_kernels::{Bandwidth, MedianHeuristic, Rbf};
use stein_ops::Schedule;
use stein_pg::{A2cParams, ReinforceParams};
use stein_svpg::{KernelRepulsion, Method, Objective, Sampling, Svpg, SvpgParams};

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn a2c() -> stein_pg::ValidA2cParams {
    A2cParams::default().check().unwrap()
}

fn small(method: Method) -> SvpgParams {
    SvpgParams {
        method,
        ..SvpgParams::small()
    }
}

#[test]
fn critic_never_enters_the_kernel() {
    let params = small(Method::Svpg).check().unwrap();
    let mut svpg = Svpg::new("CartPole-v1", &params, a2c(), 0).unwrap();
    svpg.run(2, None).unwrap();
    let before = svpg.kernel_terms().unwrap();
    let critic = svpg.agent().critic.clone().unwrap();
    let flat: Vec<f32> = critic
        .to_flat()
        .unwrap()
        .iter()
        .map(|v| v * 3.0 + 1.0)
        .collect();
    critic.set_flat(&flat).unwrap();
    let after = svpg.kernel_terms().unwrap();
    assert_eq!(
        before.gram.to_vec2::<f32>().unwrap(),
        after.gram.to_vec2::<f32>().unwrap()
    );
    assert_eq!(
        before.repulsion.to_vec2::<f32>().unwrap(),
        after.repulsion.to_vec2::<f32>().unwrap()
    );
    assert_eq!(before.bandwidth, after.bandwidth);
    // ...while the actor does.
    let actor = svpg.agent().actor.clone();
    let mut a = actor.to_flat().unwrap();
    a[0] += 1.0;
    actor.set_flat(&a).unwrap();
    let moved = svpg.kernel_terms().unwrap();
    assert_ne!(
        before.gram.to_vec2::<f32>().unwrap(),
        moved.gram.to_vec2::<f32>().unwrap()
    );
    // The repulsion's particles are exactly the actor's [n, P] rows.
    assert_eq!(moved.repulsion.dims(), actor.params().dims());
}

#[test]
fn vanishing_kernel_reduces_to_independent() {
    // A vanishing bandwidth makes K = I and the repulsion 0; with alpha = T/n
    // the direction is exactly the estimator's gradient, so SVPG and Independent take the same
    // Adam steps on the same rollouts, bit for bit.
    // grad J is T times the per-sample gradient (Objective::Return), so alpha =
    // T / n; T = 4 and n = 4 keep every scaling exact in floating point.
    let mut p = small(Method::Svpg);
    p.num_steps = 4;
    p.alpha = Schedule::Constant(p.num_steps as f64 / p.num_particles as f64);
    let svpg_params = p.check().unwrap();
    let rep = KernelRepulsion::new(Rbf::new(Bandwidth::Fixed(1e-30)).unwrap());
    let mut svpg = Svpg::with_repulsion("CartPole-v1", &svpg_params, a2c(), rep, 5).unwrap();
    let ind_params = SvpgParams {
        num_steps: 4,
        ..small(Method::Independent)
    }
    .check()
    .unwrap();
    let mut ind = Svpg::new("CartPole-v1", &ind_params, a2c(), 5).unwrap();
    for _ in 0..10 {
        let a = svpg.step().unwrap();
        let b = ind.step().unwrap();
        assert_eq!(bits(&a.returns), bits(&b.returns));
        assert_eq!(a.mean_kernel, 0.0);
    }
    assert_eq!(
        svpg.agent().actor.to_flat().unwrap(),
        ind.agent().actor.to_flat().unwrap()
    );
}

#[test]
fn the_authors_code_scale_is_return_at_a_num_steps_times_higher_alpha() {
    // `SvpgParams::code()` divides the per-sample gradient by alpha; under
    // Objective::Return grad J is T times that, so code() at alpha is Return
    // at alpha * T with the same bandwidth: the same steps, bit for bit
    // (T = 4 keeps the scaling exact).
    let code = SvpgParams::code();
    assert_eq!(code.objective, Objective::PerSample);
    assert_eq!(
        code.bandwidth,
        Bandwidth::Median(MedianHeuristic {
            scale: 0.5,
            ..MedianHeuristic::default()
        })
    );
    let base = SvpgParams {
        num_steps: 4,
        bandwidth: code.bandwidth,
        ..small(Method::Svpg)
    };
    let run = |objective, alpha| {
        let params = SvpgParams {
            objective,
            alpha: Schedule::Constant(alpha),
            ..base.clone()
        }
        .check()
        .unwrap();
        let mut s = Svpg::new("CartPole-v1", &params, a2c(), 3).unwrap();
        s.run(5, None).unwrap();
        s.agent().actor.to_flat().unwrap()
    };
    let per_sample = run(Objective::PerSample, 2.5);
    assert_eq!(per_sample, run(Objective::Return, 10.0));
    // ...and the scale matters: Return at the same alpha moves elsewhere.
    assert_ne!(per_sample, run(Objective::Return, 2.5));
}

#[test]
fn same_seed_same_run() {
    let params = small(Method::Svpg).check().unwrap();
    let run = |seed| {
        let mut s = Svpg::new("CartPole-v1", &params, a2c(), seed).unwrap();
        let h = s.run(8, None).unwrap();
        let rows: Vec<_> = h
            .iter()
            .map(|r| {
                (
                    bits(&r.returns),
                    bits(&[r.bandwidth, r.mean_kernel, r.policy_loss, r.phi_norm]),
                )
            })
            .collect();
        (rows, s.agent().actor.to_flat().unwrap())
    };
    let (a, pa) = run(1);
    let (b, pb) = run(1);
    let (_, pc) = run(2);
    assert_eq!(a, b);
    assert_eq!(pa, pb);
    assert_ne!(pa, pc);
}

#[test]
fn baselines_share_the_budget() {
    let reinforce = ReinforceParams::default().check().unwrap();
    for method in [Method::Svpg, Method::Independent, Method::Joint] {
        let params = small(method).check().unwrap();
        let mut s = Svpg::new("CartPole-v1", &params, reinforce.clone(), 0).unwrap();
        let stats = s.step().unwrap();
        assert_eq!(stats.global_step, params.steps_per_iteration());
        let agents = if method == Method::Joint { 1 } else { 4 };
        assert_eq!(s.agent().n(), agents);
        assert_eq!(stats.returns.len(), agents);
        assert_eq!(stats.bandwidth.is_finite(), method == Method::Svpg);
    }
}

/// The baselines' budget rule: under every sampler, the samples that carry
/// weight in Joint's loss equal the sum over Independent's and SVPG's agents
/// (the SVPG authors' Joint is one policy on `batch_size * num_of_agents`
/// samples). Pendulum-v1 never terminates and its 200-step limit lies beyond
/// the 20 steps run, so every path has the same length and whole-path batches
/// of 40 samples hold exactly two paths: the counts are equal, not only
/// close, whatever the policies do.
#[test]
fn baselines_weigh_the_same_samples_in_their_losses() {
    let reinforce = ReinforceParams::default().check().unwrap();
    for sampling in [
        Sampling::FreshEpisodes,
        Sampling::CompletePaths,
        Sampling::WholePaths { min_samples: 40 },
        Sampling::Continuing,
    ] {
        let counts: Vec<usize> = [Method::Svpg, Method::Independent, Method::Joint]
            .into_iter()
            .map(|method| {
                let params = SvpgParams {
                    method,
                    num_envs: 4,
                    num_steps: 20,
                    sampling,
                    ..SvpgParams::small()
                }
                .check()
                .unwrap();
                let mut s = Svpg::new("Pendulum-v1", &params, reinforce.clone(), 3).unwrap();
                s.step().unwrap().samples
            })
            .collect();
        let expected = match sampling {
            // 4 agents x 2 whole paths of 20 steps.
            Sampling::WholePaths { .. } => 4 * 40,
            // 4 agents x 4 copies x 20 steps, all of them.
            _ => 4 * 4 * 20,
        };
        assert_eq!(
            counts,
            vec![expected; 3],
            "{sampling:?}: loss-weighted samples of SVPG, Independent, Joint"
        );
    }
}

#[test]
fn bad_params_are_errors() {
    let mut p = small(Method::Svpg);
    p.num_particles = 1;
    assert!(p.check().is_err());
    p.method = Method::Independent;
    assert!(p.check().is_ok());
    let mut p = small(Method::Svpg);
    p.alpha = Schedule::Constant(0.0);
    assert!(p.check().is_err());
    let mut p = small(Method::Svpg);
    p.prior = stein_svpg::Prior::Gaussian { std: -1.0 };
    assert!(p.check().is_err());
    let mut p = small(Method::Svpg);
    p.max_grad_norm = Some(f64::NAN);
    assert!(p.check().is_err());
    let params = small(Method::Svpg).check().unwrap();
    assert!(Svpg::new("NoSuchEnv-v0", &params, a2c(), 0).is_err());
}

#[test]
fn svpg_a2c_learns_cartpole() {
    let t0 = Instant::now();
    let params = small(Method::Svpg).check().unwrap();
    let mut svpg = Svpg::new("CartPole-v1", &params, a2c(), 0).unwrap();
    let dir = std::env::temp_dir().join(format!("stein-svpg-learn-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("metrics.csv");
    let history = svpg.run(400, Some(&csv)).unwrap();
    let first = &history[20];
    let best = history
        .iter()
        .map(|s| s.best_return)
        .fold(f64::NEG_INFINITY, f64::max);
    let last = history.last().unwrap();
    eprintln!(
        "start best {:.1}; best-agent return over the run {best:.1}; last best {:.1} mean {:.1}; \
         bandwidth {:.3} mean kernel {:.3}; {} steps in {:.1} s",
        first.best_return,
        last.best_return,
        last.mean_return,
        last.bandwidth,
        last.mean_kernel,
        last.global_step,
        t0.elapsed().as_secs_f64()
    );
    assert!(best > 150.0, "best agent only reached {best}");
    assert!(last.mean_kernel > 0.0 && last.mean_kernel < 1.0);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(text.lines().count(), 401);
    assert!(text.starts_with("iteration,global_step,alpha,best_return"));
    std::fs::remove_dir_all(&dir).ok();
}
