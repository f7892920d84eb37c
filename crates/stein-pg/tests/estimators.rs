//! Each estimator's gradient against a hand-derived value (vanilla policy
//! gradient) and central finite differences (every loss, entropy and critic
//! terms included) on a tiny problem: 2 particles, linear policies over 2
//! actions, 3 rows.
use candle_core::{Device, Tensor};
use stein_nn::{Ensemble, MlpSpec};
use stein_pg::*;

type R = std::result::Result<(), Box<dyn std::error::Error>>;

const X: [[f32; 2]; 3] = [[0.5, -1.0], [1.5, 0.2], [-0.3, 0.8]];
const ACTIONS: [[u32; 3]; 2] = [[0, 1, 1], [1, 0, 1]];
const ADV: [[f32; 3]; 2] = [[1.0, -0.5, 2.0], [0.3, 1.2, -0.7]];
const RET: [[f32; 3]; 2] = [[1.0, 0.5, -0.2], [2.0, -1.0, 0.4]];

fn agent(dev: &Device) -> Result<Agent, Box<dyn std::error::Error>> {
    // Actor: logits = x W + b, W [2, 2] then b [2]; critic: v = x w + c.
    let actor = Ensemble::from_flat(
        MlpSpec::new(2, &[], 2),
        2,
        &[
            0.3, -0.2, 0.1, 0.4, 0.05, -0.1, -0.5, 0.2, 0.3, 0.1, 0.0, 0.2,
        ],
        dev,
    )?;
    let critic = Ensemble::from_flat(
        MlpSpec::new(2, &[], 1),
        2,
        &[0.2, -0.1, 0.3, 0.5, 0.1, -0.2],
        dev,
    )?;
    Ok(Agent {
        actor,
        critic: Some(critic),
        kind: ActionKind::Discrete(2),
        obs_dim: 2,
        mean_bound: None,
    })
}

fn inputs(dev: &Device) -> Result<(Tensor, Tensor), Box<dyn std::error::Error>> {
    let obs: Vec<f32> = (0..2).flat_map(|_| X.iter().flatten().copied()).collect();
    Ok((
        Tensor::from_vec(obs, (2, 3, 2), dev)?,
        Tensor::new(&ACTIONS, dev)?,
    ))
}

fn batch(
    agent: &Agent,
    dev: &Device,
    old_shift: [[f32; 3]; 2],
    old_v_shift: f32,
) -> Result<Batch, Box<dyn std::error::Error>> {
    let (obs, act) = inputs(dev)?;
    let out = agent.evaluate(&obs, &act)?;
    let shift = Tensor::new(&old_shift, dev)?;
    let values = out.values.as_ref().ok_or("no values")?;
    Ok(Batch {
        advantages: Tensor::new(&ADV, dev)?,
        returns: Tensor::new(&RET, dev)?,
        old_log_probs: (out.log_probs.detach() + shift)?,
        old_values: (values.detach() + old_v_shift as f64)?,
        weights: None,
    })
}

fn loss_value<P: PolicyGradient>(
    est: &P,
    agent: &Agent,
    b: &Batch,
    dev: &Device,
) -> Result<f64, Box<dyn std::error::Error>> {
    let (obs, act) = inputs(dev)?;
    let out = agent.evaluate(&obs, &act)?;
    Ok(est.loss(b, &out)?.total.to_scalar::<f32>()? as f64)
}

/// Backprop gradients of the total loss (actor, critic), and their central
/// finite-difference estimates.
fn check_fd<P: PolicyGradient>(est: &P, b: &Batch, tol: f64) -> R {
    let dev = Device::Cpu;
    let agent = agent(&dev)?;
    let (obs, act) = inputs(&dev)?;
    let out = agent.evaluate(&obs, &act)?;
    let grads = est.loss(b, &out)?.total.backward()?;
    let critic = agent.critic.as_ref().ok_or("critic")?;
    for net in [&agent.actor, critic] {
        let g = grads
            .get(net.params())
            .ok_or("grad")?
            .flatten_all()?
            .to_vec1::<f32>()?;
        let base = net.to_flat()?;
        let eps = 2e-3f32;
        for j in 0..base.len() {
            let mut p = base.clone();
            p[j] += eps;
            net.set_flat(&p)?;
            let up = loss_value(est, &agent, b, &dev)?;
            p[j] -= 2.0 * eps;
            net.set_flat(&p)?;
            let down = loss_value(est, &agent, b, &dev)?;
            net.set_flat(&base)?;
            let fd = (up - down) / (2.0 * eps as f64);
            assert!(
                (fd - g[j] as f64).abs() < tol,
                "{}: param {j}: fd {fd} vs backprop {}",
                est.name(),
                g[j]
            );
        }
    }
    Ok(())
}

#[test]
fn a2c_gradient_equals_the_hand_derived_policy_gradient() -> R {
    let dev = Device::Cpu;
    let agent = agent(&dev)?;
    let est = A2cParams::default().check()?;
    let b = batch(&agent, &dev, [[0.0; 3]; 2], 0.0)?;
    let (obs, act) = inputs(&dev)?;
    let out = agent.evaluate(&obs, &act)?;
    let g = est.loss(&b, &out)?.total.backward()?;
    let ga = g
        .get(agent.actor.params())
        .ok_or("grad")?
        .to_vec2::<f32>()?;
    // d/dW[j,k] of -(1/M) sum_m A_m log pi(a_m | x_m) = -(1/M) sum_m A_m x_mj (1[k = a_m] - p_mk).
    for i in 0..2 {
        let p = agent.actor.particle(i)?;
        let mut want = [0.0f64; 6];
        for m in 0..3 {
            let x = [X[m][0] as f64, X[m][1] as f64, 1.0];
            let z: Vec<f64> = (0..2)
                .map(|k| x[0] * p[k] as f64 + x[1] * p[2 + k] as f64 + p[4 + k] as f64)
                .collect();
            let zmax = z[0].max(z[1]);
            let s: f64 = z.iter().map(|v| (v - zmax).exp()).sum();
            for k in 0..2 {
                let pk = (z[k] - zmax).exp() / s;
                let ind = if ACTIONS[i][m] as usize == k {
                    1.0
                } else {
                    0.0
                };
                for (j, xj) in x.iter().enumerate() {
                    want[j * 2 + k] -= ADV[i][m] as f64 * xj * (ind - pk) / 3.0;
                }
            }
        }
        for j in 0..6 {
            assert!(
                (ga[i][j] as f64 - want[j]).abs() < 1e-6,
                "particle {i} param {j}: {} vs {}",
                ga[i][j],
                want[j]
            );
        }
    }
    // The critic: d/dw of vf_coef * mean((V - R)^2) = vf_coef * (2/M) sum (V - R) x.
    let gc = g
        .get(agent.critic.as_ref().ok_or("critic")?.params())
        .ok_or("grad")?
        .to_vec2::<f32>()?;
    let cp = agent.critic.as_ref().ok_or("critic")?.to_flat()?;
    for i in 0..2 {
        let mut want = [0.0f64; 3];
        for m in 0..3 {
            let x = [X[m][0] as f64, X[m][1] as f64, 1.0];
            let v = x[0] * cp[i * 3] as f64 + x[1] * cp[i * 3 + 1] as f64 + cp[i * 3 + 2] as f64;
            for j in 0..3 {
                want[j] += 0.5 * 2.0 / 3.0 * (v - RET[i][m] as f64) * x[j];
            }
        }
        for j in 0..3 {
            assert!((gc[i][j] as f64 - want[j]).abs() < 1e-6);
        }
    }
    Ok(())
}

#[test]
fn reinforce_a2c_and_ppo_gradients_equal_finite_differences() -> R {
    let dev = Device::Cpu;
    let agent = agent(&dev)?;
    let b = batch(&agent, &dev, [[0.0; 3]; 2], 0.0)?;
    let mut rp = ReinforceParams {
        ent_coef: 0.05,
        ..ReinforceParams::default()
    };
    check_fd(&rp.check()?, &b, 2e-3)?;
    rp.normalize_advantage = false;
    check_fd(&rp.check()?, &b, 2e-3)?;
    check_fd(
        &A2cParams {
            ent_coef: 0.01,
            ..A2cParams::default()
        }
        .check()?,
        &b,
        2e-3,
    )?;
    // PPO off-policy: old log-probs shifted so that some ratios fall outside
    // [0.8, 1.2] (clipped, zero gradient there) and old values shifted so the
    // value clip is active for some rows.
    let shifted = batch(&agent, &dev, [[0.4, -0.05, -0.3], [0.1, 0.35, -0.02]], 0.5)?;
    for clip_vloss in [true, false] {
        for normalize_advantage in [true, false] {
            let p = PpoParams {
                clip_vloss,
                normalize_advantage,
                ..PpoParams::default()
            }
            .check()?;
            check_fd(&p, &shifted, 2e-3)?;
        }
    }
    Ok(())
}

#[test]
fn zero_weights_drop_rows_from_every_loss() -> R {
    // Particle 0 keeps rows 0 and 2, particle 1 rows 0 and 1: the weighted
    // losses on all three rows equal the plain losses on the kept rows.
    let dev = Device::Cpu;
    let agent = agent(&dev)?;
    let keep = [[0usize, 2], [0, 1]];
    let old_shift = [[0.4, -0.05, -0.3], [0.1, 0.35, -0.02]];
    let mut full = batch(&agent, &dev, old_shift, 0.5)?;
    full.weights = Some(Tensor::new(&[[1f32, 0.0, 1.0], [1.0, 1.0, 0.0]], &dev)?);
    let (obs, act) = inputs(&dev)?;
    let full_out = agent.evaluate(&obs, &act)?;
    // The kept rows as a batch of two rows per particle.
    let pick = |t: &Tensor| -> Result<Tensor, Box<dyn std::error::Error>> {
        let rows: Vec<Tensor> = (0..2)
            .map(|i| {
                let idx = Tensor::new(&[keep[i][0] as u32, keep[i][1] as u32], &dev)?;
                t.get(i)?.index_select(&idx, 0)?.unsqueeze(0)
            })
            .collect::<candle_core::Result<_>>()?;
        Ok(Tensor::cat(&rows, 0)?)
    };
    let kept = Batch {
        advantages: pick(&full.advantages)?,
        returns: pick(&full.returns)?,
        old_log_probs: pick(&full.old_log_probs)?,
        old_values: pick(&full.old_values)?,
        weights: None,
    };
    let kept_out = agent.evaluate(&pick(&obs)?, &pick(&act)?)?;
    let ests: Vec<Box<dyn PolicyGradient>> = vec![
        Box::new(ReinforceParams::default().check()?),
        Box::new(
            A2cParams {
                ent_coef: 0.01,
                normalize_advantage: true,
                ..A2cParams::default()
            }
            .check()?,
        ),
        Box::new(PpoParams::default().check()?),
    ];
    for est in &ests {
        let a = est.loss(&full, &full_out)?;
        let b = est.loss(&kept, &kept_out)?;
        let v = |t: &Tensor| t.to_vec1::<f32>();
        for (x, y) in [
            (v(&a.policy)?, v(&b.policy)?),
            (v(&a.entropy)?, v(&b.entropy)?),
            (
                v(a.value.as_ref().ok_or("value")?)?,
                v(b.value.as_ref().ok_or("value")?)?,
            ),
        ] {
            for (x, y) in x.iter().zip(&y) {
                assert!((x - y).abs() < 1e-6, "{}: {x} vs {y}", est.name());
            }
        }
        assert_eq!(a.clipfrac, b.clipfrac);
    }
    // The weighted standardisation is the plain one of the kept entries.
    let w = full.weights.as_ref().ok_or("weights")?;
    let got = normalize_rows_weighted(&full.advantages, Some(w))?;
    let want = normalize_rows(&kept.advantages)?;
    assert!((pick(&got)? - want)?.abs()?.max_all()?.to_scalar::<f32>()? < 1e-6);
    Ok(())
}

#[test]
fn ppo_on_policy_equals_a2c_policy_gradient() -> R {
    // At ratio 1 with no normalisation and no entropy, PPO's surrogate gradient is
    // the vanilla policy gradient.
    let dev = Device::Cpu;
    let agent = agent(&dev)?;
    let b = batch(&agent, &dev, [[0.0; 3]; 2], 0.0)?;
    let (obs, act) = inputs(&dev)?;
    let ppo = PpoParams {
        normalize_advantage: false,
        ent_coef: 0.0,
        ..PpoParams::default()
    }
    .check()?;
    let a2c = A2cParams::default().check()?;
    let g1 = ppo
        .loss(&b, &agent.evaluate(&obs, &act)?)?
        .total
        .backward()?;
    let g2 = a2c
        .loss(&b, &agent.evaluate(&obs, &act)?)?
        .total
        .backward()?;
    let a = g1
        .get(agent.actor.params())
        .ok_or("grad")?
        .flatten_all()?
        .to_vec1::<f32>()?;
    let c = g2
        .get(agent.actor.params())
        .ok_or("grad")?
        .flatten_all()?
        .to_vec1::<f32>()?;
    for (x, y) in a.iter().zip(&c) {
        assert!((x - y).abs() < 1e-6);
    }
    Ok(())
}

#[test]
fn params_are_checked() {
    assert!(A2cParams {
        gamma: 1.5,
        ..A2cParams::default()
    }
    .check()
    .is_err());
    assert!(PpoParams {
        clip_coef: 0.0,
        ..PpoParams::default()
    }
    .check()
    .is_err());
    let mut p = ReinforceParams::default();
    p.run.num_envs = 0;
    assert!(p.check().is_err());
    let mut p = PpoParams::default();
    p.run.max_grad_norm = Some(f64::NAN);
    assert!(p.check().is_err());
    assert!(PpoParams::continuous().check().is_ok());
}

#[test]
fn gaussian_policy_gradient_of_mean_and_log_std_by_hand() -> R {
    // One particle, linear mean mu = x w + b, log-std s: d/ds of
    // -(1/M) sum A log N(a; mu, e^{2s}) - c H = -(1/M) sum A ((a - mu)^2 e^{-2s} - 1) - c.
    let dev = Device::Cpu;
    let (w, b, s) = ([0.4f32, -0.3], 0.1f32, -0.2f32);
    let actor = Ensemble::from_flat(
        MlpSpec::new(2, &[], 1).extra(1, 0.0),
        1,
        &[w[0], w[1], b, s],
        &dev,
    )?;
    let critic = Ensemble::from_flat(MlpSpec::new(2, &[], 1), 1, &[0.0, 0.0, 0.0], &dev)?;
    let agent = Agent {
        actor,
        critic: Some(critic),
        kind: ActionKind::Gaussian {
            low: vec![-2.0],
            high: vec![2.0],
        },
        obs_dim: 2,
        mean_bound: None,
    };
    let acts = [0.7f32, -0.4, 1.1];
    let obs = Tensor::new(&[X], &dev)?;
    let act = agent.actions_tensor(&acts, 3)?;
    let out = agent.evaluate(&obs, &act)?;
    let c = 0.05;
    let est = A2cParams {
        ent_coef: c,
        ..A2cParams::default()
    }
    .check()?;
    let batch = Batch {
        advantages: Tensor::new(&[ADV[0]], &dev)?,
        returns: Tensor::new(&[RET[0]], &dev)?,
        old_log_probs: out.log_probs.detach(),
        old_values: out.values.as_ref().ok_or("values")?.detach(),
        weights: None,
    };
    let g = est.loss(&batch, &out)?.total.backward()?;
    let ga = g
        .get(agent.actor.params())
        .ok_or("grad")?
        .flatten_all()?
        .to_vec1::<f32>()?;
    let mut want = [0.0f64; 4];
    let sd2 = (2.0 * s as f64).exp();
    for m in 0..3 {
        let x = [X[m][0] as f64, X[m][1] as f64, 1.0];
        let mu = x[0] * w[0] as f64 + x[1] * w[1] as f64 + b as f64;
        let diff = acts[m] as f64 - mu;
        let a = ADV[0][m] as f64;
        for j in 0..3 {
            want[j] -= a * diff / sd2 * x[j] / 3.0;
        }
        want[3] -= a * (diff * diff / sd2 - 1.0) / 3.0;
    }
    want[3] -= c;
    for j in 0..4 {
        assert!(
            (ga[j] as f64 - want[j]).abs() < 1e-5,
            "param {j}: {} vs {}",
            ga[j],
            want[j]
        );
    }
    Ok(())
}

#[test]
fn mean_bound_adds_its_penalty_and_gradient_to_every_estimator() -> R {
    // One particle, linear mean mu = x w + b with rows' means 1.2, -0.95 and
    // 0.1 (above, inside and inside the bound 0.9 .. below it for -0.95):
    // the loss grows by coef * mean(relu(mu - k)^2 + relu(-k - mu)^2) and its
    // gradient by coef * (2/M) sum relu(|mu| - k) sign(mu) dmu/dtheta.
    let dev = Device::Cpu;
    let (bound, coef) = (0.9f64, 0.7f64);
    let x: [[f32; 2]; 3] = [[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]];
    let (w, b) = ([1.1f32, -1.05], 0.1f32);
    let make = |mean_bound| -> Result<Agent, Box<dyn std::error::Error>> {
        Ok(Agent {
            actor: Ensemble::from_flat(
                MlpSpec::new(2, &[], 1).extra(1, 0.0),
                1,
                &[w[0], w[1], b, -0.3],
                &dev,
            )?,
            critic: Some(Ensemble::from_flat(
                MlpSpec::new(2, &[], 1),
                1,
                &[0.2, -0.1, 0.0],
                &dev,
            )?),
            kind: ActionKind::Gaussian {
                low: vec![-1.0],
                high: vec![1.0],
            },
            obs_dim: 2,
            mean_bound,
        })
    };
    let plain = make(None)?;
    let bounded = make(Some(MeanBound { bound, coef }))?;
    let obs = Tensor::new(&[x], &dev)?;
    let act = plain.actions_tensor(&[0.3, -0.6, 0.9], 3)?;
    let mus: Vec<f64> = x
        .iter()
        .map(|r| (r[0] * w[0] + r[1] * w[1] + b) as f64)
        .collect();
    let penalty: f64 = mus
        .iter()
        .map(|m| ((m - bound).max(0.0)).powi(2) + ((-bound - m).max(0.0)).powi(2))
        .sum::<f64>()
        / 3.0
        * coef;
    assert!(penalty > 0.01, "the rows must cross the bound");
    let mut want_grad = [0.0f64; 3];
    for (r, m) in x.iter().zip(&mus) {
        let slope = 2.0 * ((m - bound).max(0.0) - (-bound - m).max(0.0)) / 3.0 * coef;
        for (j, xj) in [r[0] as f64, r[1] as f64, 1.0].iter().enumerate() {
            want_grad[j] += slope * xj;
        }
    }
    type LossFn<'a> = &'a dyn Fn(&Batch, &PolicyOutputs) -> stein_pg::Result<Losses>;
    let run =
        |agent: &Agent, est: LossFn<'_>| -> Result<(f64, Vec<f32>), Box<dyn std::error::Error>> {
            let out = agent.evaluate(&obs, &act)?;
            let batch = Batch {
                advantages: Tensor::new(&[[1.0f32, -0.5, 0.25]], &dev)?,
                returns: Tensor::new(&[[0.5f32, 0.1, -0.2]], &dev)?,
                old_log_probs: out.log_probs.detach(),
                old_values: out.values.as_ref().ok_or("values")?.detach(),
                weights: None,
            };
            let total = est(&batch, &out)?.total;
            let g = total.backward()?;
            let ga = g
                .get(agent.actor.params())
                .ok_or("grad")?
                .flatten_all()?
                .to_vec1::<f32>()?;
            Ok((total.to_scalar::<f32>()? as f64, ga))
        };
    let a2c = A2cParams::default().check()?;
    let ppo = PpoParams::default().check()?;
    let reinforce = ReinforceParams::default().check()?;
    let estimators: [(&str, LossFn<'_>); 3] = [
        ("a2c", &|b, o| a2c.loss(b, o)),
        ("ppo", &|b, o| ppo.loss(b, o)),
        ("reinforce", &|b, o| reinforce.loss(b, o)),
    ];
    for (name, est) in estimators {
        let (l0, g0) = run(&plain, est)?;
        let (l1, g1) = run(&bounded, est)?;
        assert!(
            (l1 - l0 - penalty).abs() < 1e-5,
            "{name}: loss {l1} - {l0} vs {penalty}"
        );
        for j in 0..3 {
            let got = (g1[j] - g0[j]) as f64;
            assert!(
                (got - want_grad[j]).abs() < 1e-5,
                "{name} param {j}: {got} vs {}",
                want_grad[j]
            );
        }
        // The log-std's gradient is untouched.
        assert!((g1[3] - g0[3]).abs() < 1e-6, "{name}: log-std");
    }
    let bad = AgentSpec {
        mean_bound: Some(MeanBound {
            bound: 0.0,
            coef: 1.0,
        }),
        ..AgentSpec::default()
    };
    let space = stein_envs::Space::uniform_box(1, -1.0, 1.0);
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    assert!(matches!(
        Agent::new(&bad, 2, &space, 1, &mut rng, &dev),
        Err(PgError::InvalidParam {
            name: "mean_bound",
            ..
        })
    ));
    Ok(())
}
