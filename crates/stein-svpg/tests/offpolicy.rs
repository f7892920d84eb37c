//! SVPG over DDPG particles: the Stein step against a direct evaluation of
//! its formula on fixed gradients, Joint's budget, and the repulsion's effect
//! on particles trained on a small task.

use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use stein_kernels::{Bandwidth, Rbf};
use stein_nn::AdamParams;
use stein_sql::{DdpgParams, QParams, TargetUpdate};
use stein_svpg::{Exploration, KernelRepulsion, Method, OffPolicyParams, OffPolicySvpg, Prior};

/// Small DDPG particles for Pendulum-v1 (16-16 networks, a short warm-up).
fn ddpg() -> DdpgParams {
    DdpgParams {
        q: QParams {
            hidden: vec![16, 16],
            q_adam: AdamParams::with_lr(1e-3),
            replay_capacity: 5000,
            batch_size: 32,
            discount: 0.99,
            reward_scale: 1.0,
            target_update: TargetUpdate::Polyak { tau: 0.005 },
            learning_starts: 50,
            train_every: 1,
            gradient_steps: 1,
        },
        actor_adam: AdamParams::with_lr(1e-3),
        exploration_std: 0.1,
        actor_target_update: TargetUpdate::Polyak { tau: 0.005 },
    }
}

fn params(method: Method, particles: usize, alpha: f64) -> stein_svpg::ValidOffPolicyParams {
    OffPolicyParams {
        method,
        particles,
        alpha,
        prior: Prior::Flat,
        ddpg: ddpg(),
        exploration: Exploration::Gaussian,
        unit_box_observations: false,
    }
    .check()
    .unwrap()
}

fn rows(t: &Tensor) -> Vec<Vec<f64>> {
    t.to_dtype(candle_core::DType::F64)
        .unwrap()
        .to_vec2::<f64>()
        .unwrap()
}

fn sq_dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum()
}

fn mean_pairwise_distance(theta: &[Vec<f64>]) -> f64 {
    let n = theta.len();
    let mut total = 0.0;
    for i in 0..n {
        for j in 0..i {
            total += sq_dist(&theta[i], &theta[j]).sqrt();
        }
    }
    total / (n * (n - 1) / 2) as f64
}

#[test]
fn the_stein_step_of_ddpg_particles_is_the_papers_direction() {
    let (n, alpha) = (3, 2.0);
    // A bandwidth near the particles' squared distances, so that every term counts.
    let probe = OffPolicySvpg::new("Pendulum-v1", &params(Method::Svpg, n, alpha), 7).unwrap();
    let theta = rows(&probe.actor_params().unwrap());
    let h = sq_dist(&theta[0], &theta[1]);
    let kernel = KernelRepulsion::new(Rbf::new(Bandwidth::Fixed(h)).unwrap());
    let p = params(Method::Svpg, n, alpha);
    let mut run = OffPolicySvpg::with_repulsion("Pendulum-v1", &p, 7, kernel).unwrap();
    let dim = theta[0].len();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let g: Vec<f32> = (0..n * dim).map(|_| rng.random_range(-1.0..1.0)).collect();
    let grads = Tensor::from_vec(g.clone(), (n, dim), &Device::Cpu).unwrap();
    let (phi, facts) = run.direction(grads.clone()).unwrap();
    assert_eq!(facts.bandwidth, h);
    let phi = rows(&phi);
    // phi_i = (1/n) sum_j [k(theta_j, theta_i) g_j / alpha + grad_{theta_j} k(theta_j, theta_i)],
    // k(x, y) = exp(-|x - y|^2 / h), grad_x k(x, y) = -2 (x - y) / h k(x, y).
    for i in 0..n {
        for d in 0..dim {
            let mut want = 0.0;
            for j in 0..n {
                let k = (-sq_dist(&theta[j], &theta[i]) / h).exp();
                want += k * g[j * dim + d] as f64 / alpha;
                want += -2.0 * (theta[j][d] - theta[i][d]) / h * k;
            }
            want /= n as f64;
            let got = phi[i][d];
            assert!(
                (got - want).abs() <= 1e-5 * (1.0 + want.abs()),
                "phi[{i}][{d}] = {got}, want {want}"
            );
        }
    }
    // Independent's direction is the gradient itself.
    let mut ind =
        OffPolicySvpg::new("Pendulum-v1", &params(Method::Independent, n, alpha), 7).unwrap();
    let (phi, _) = ind.direction(grads.clone()).unwrap();
    assert_eq!(rows(&phi), rows(&grads));
}

#[test]
fn joint_is_one_agent_with_every_particles_samples_and_updates() {
    let n = 3;
    let mut joint = OffPolicySvpg::new("Pendulum-v1", &params(Method::Joint, n, 1.0), 3).unwrap();
    let mut svpg = OffPolicySvpg::new("Pendulum-v1", &params(Method::Svpg, n, 1.0), 3).unwrap();
    for _ in 0..80 {
        joint.step().unwrap();
        svpg.step().unwrap();
    }
    assert_eq!(joint.learners().len(), 1);
    assert_eq!(svpg.learners().len(), n);
    // 80 steps of 3 copies; 31 rounds from step 50 on.
    assert_eq!(joint.buffers()[0].len(), n * 80);
    assert!(svpg.buffers().iter().all(|b| b.len() == 80));
    let updates = |r: &OffPolicySvpg| -> Vec<u64> {
        r.learners().iter().map(|l| l.critic().updates()).collect()
    };
    assert_eq!(updates(&svpg), vec![31; n]);
    assert_eq!(updates(&joint), vec![31 * n as u64]);
}

#[test]
fn the_repulsion_spreads_ddpg_particles_apart() {
    // The same particles (one seed) trained 300 steps with and without the
    // repulsion; at a large temperature SVPG's direction is almost all
    // repulsion, which moves the actors apart where Independent's gradients
    // leave their spread about where it was.
    let n = 4;
    let mut spread = Vec::new();
    for method in [Method::Independent, Method::Svpg] {
        let mut run = OffPolicySvpg::new("Pendulum-v1", &params(method, n, 100.0), 11).unwrap();
        let before = mean_pairwise_distance(&rows(&run.actor_params().unwrap()));
        for _ in 0..300 {
            run.step().unwrap();
        }
        let after = mean_pairwise_distance(&rows(&run.actor_params().unwrap()));
        spread.push((before, after));
    }
    let ((b_ind, a_ind), (b_svpg, a_svpg)) = (spread[0], spread[1]);
    assert_eq!(b_ind, b_svpg, "the same initial particles");
    assert!(a_svpg > b_svpg, "SVPG: {b_svpg} -> {a_svpg}");
    assert!(
        a_svpg - b_svpg > 2.0 * (a_ind - b_ind).abs(),
        "SVPG {b_svpg} -> {a_svpg}, Independent {b_ind} -> {a_ind}"
    );
}

/// Ornstein-Uhlenbeck exploration (Lillicrap et al. 2016, section 7): each
/// copy's noise follows `x_t = (1 - theta) x_{t-1} + sigma z_t` from 0 at
/// every episode start, so the residuals `x_t - (1 - theta) x_{t-1}` are
/// independent `N(0, sigma^2)` draws while `x` itself is correlated in time.
#[test]
fn ornstein_uhlenbeck_noise_follows_its_recursion() {
    let (theta, sigma) = (0.15, 0.2);
    let mut ddpg = ddpg();
    ddpg.q.learning_starts = 10_000;
    let params = OffPolicyParams {
        method: Method::Independent,
        particles: 2,
        alpha: 1.0,
        prior: Prior::Flat,
        ddpg,
        exploration: Exploration::OrnsteinUhlenbeck { theta, sigma },
        unit_box_observations: true,
    }
    .check()
    .unwrap();
    let mut run = OffPolicySvpg::new("Pendulum-v1", &params, 7).unwrap();
    let (mut residuals, mut pairs, mut other) = (Vec::new(), Vec::new(), Vec::new());
    let mut prev = run.exploration_noise()[0][0] as f64;
    for _ in 0..4000 {
        let episodes_before = run.episodes()[0].len();
        run.step().unwrap();
        let x = run.exploration_noise()[0][0] as f64;
        other.push(run.exploration_noise()[1][0] as f64);
        if run.episodes()[0].len() > episodes_before {
            // The episode ended on this step and the copy was reset: x is 0.
            assert_eq!(x, 0.0);
        } else {
            residuals.push(x - (1.0 - theta) * prev);
            pairs.push((prev, x));
        }
        prev = x;
    }
    let n = residuals.len() as f64;
    let mean = residuals.iter().sum::<f64>() / n;
    let sd = (residuals.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    assert!(mean.abs() < 0.02, "residual mean {mean}");
    assert!((sd - sigma).abs() < 0.01, "residual sd {sd}, sigma {sigma}");
    let lag1 = |v: &[(f64, f64)]| {
        let (sa, sb): (f64, f64) = v
            .iter()
            .fold((0.0, 0.0), |(a, b), p| (a + p.0 * p.0, b + p.0 * p.1));
        sb / sa
    };
    let phi = lag1(&pairs);
    assert!(
        (phi - (1.0 - theta)).abs() < 0.03,
        "x's lag-1 regression {phi}"
    );
    // The two copies draw their own noise.
    let same = pairs.iter().zip(&other).filter(|(p, o)| p.1 == **o).count();
    assert!(same < 300, "{same} of the copies' noise values agree");
    // Bad settings are errors.
    let mut bad = params.get().clone();
    bad.exploration = Exploration::OrnsteinUhlenbeck { theta: 1.5, sigma };
    assert!(bad.check().is_err());
    bad.exploration = Exploration::OrnsteinUhlenbeck { theta, sigma: -0.1 };
    assert!(bad.check().is_err());
}
