use candle_core::{DType, Device, Tensor, D};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stein_nn::*;

type R = std::result::Result<(), Box<dyn std::error::Error>>;

fn spec(act: Activation) -> MlpSpec {
    MlpSpec::new(3, &[5, 4], 2).activation(act).extra(2, -0.5)
}

/// A plain-Rust forward pass of one particle's flat vector.
fn reference_forward(spec: &MlpSpec, p: &[f32], x: &[f32]) -> Vec<f32> {
    let layout = spec.layout().unwrap_or_else(|e| panic!("{e}"));
    let mut h: Vec<f64> = x.iter().map(|v| *v as f64).collect();
    let last = layout.layers.len() - 1;
    for (l, ly) in layout.layers.iter().enumerate() {
        let mut out = vec![0.0f64; ly.fan_out];
        for (j, o) in out.iter_mut().enumerate() {
            *o = p[ly.bias + j] as f64;
            for (i, hi) in h.iter().enumerate() {
                *o += hi * p[ly.weight + i * ly.fan_out + j] as f64;
            }
        }
        let act = if l == last {
            spec.output_activation
        } else {
            spec.activation
        };
        h = out
            .into_iter()
            .map(|v| match act {
                Activation::Tanh => v.tanh(),
                Activation::Relu => v.max(0.0),
                Activation::Identity => v,
            })
            .collect();
    }
    h.into_iter().map(|v| v as f32).collect()
}

#[test]
fn batched_forward_and_gradients_equal_separate_networks() -> R {
    let dev = Device::Cpu;
    for act in [Activation::Tanh, Activation::Relu] {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (n, b) = (4, 6);
        let ens = Ensemble::new(spec(act), n, &mut rng, &dev)?;
        assert_eq!(ens.num_params(), 3 * 5 + 5 + 5 * 4 + 4 + 4 * 2 + 2 + 2);
        let xs: Vec<f32> = (0..n * b * 3)
            .map(|_| rng.random::<f32>() * 2.0 - 1.0)
            .collect();
        let cs: Vec<f32> = (0..n * b * 2).map(|_| rng.random::<f32>() - 0.5).collect();
        let x = Tensor::from_slice(&xs, (n, b, 3), &dev)?;
        let c = Tensor::from_slice(&cs, (n, b, 2), &dev)?;
        let y = ens.forward(&x)?;
        // A loss that also touches the extra parameters.
        let loss = ((&y * &c)?.sum_all()? + ens.extra()?.sqr()?.sum_all()?)?;
        let grads = loss.backward()?;
        let g = grads.get(ens.params()).ok_or("no grad")?.to_vec2::<f32>()?;
        let yv = y.to_vec3::<f32>()?;
        for i in 0..n {
            let p = ens.particle(i)?;
            let single = Ensemble::from_flat(spec(act), 1, &p, &dev)?;
            let xi = x.narrow(0, i, 1)?;
            let yi = single.forward(&xi)?;
            let li =
                ((&yi * c.narrow(0, i, 1)?)?.sum_all()? + single.extra()?.sqr()?.sum_all()?)?;
            let gi = li.backward()?;
            let gi = gi.get(single.params()).ok_or("no grad")?.to_vec2::<f32>()?;
            for (a, bb) in g[i].iter().zip(&gi[0]) {
                assert!((a - bb).abs() < 1e-5, "particle {i}: {a} vs {bb}");
            }
            let yi = yi.to_vec3::<f32>()?;
            for r in 0..b {
                let want =
                    reference_forward(&spec(act), &p, &xs[(i * b + r) * 3..(i * b + r + 1) * 3]);
                for k in 0..2 {
                    assert!((yv[i][r][k] - want[k]).abs() < 1e-5);
                    assert!((yi[0][r][k] - want[k]).abs() < 1e-5);
                }
            }
            // The extra parameters' gradient is 2 * extra.
            let last = g[i].len() - 1;
            assert!((g[i][last] - 2.0 * p[last]).abs() < 1e-6);
        }
    }
    Ok(())
}

#[test]
fn particle_views_and_shapes() -> R {
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let ens = Ensemble::new(spec(Activation::Tanh), 3, &mut rng, &dev)?;
    let p1 = ens.particle(1)?;
    let new: Vec<f32> = p1.iter().map(|v| v + 1.0).collect();
    ens.set_particle(2, &new)?;
    assert_eq!(ens.particle(2)?, new);
    assert_eq!(ens.particle(1)?, p1);
    assert!(ens.particle(3).is_err());
    assert!(ens.set_particle(0, &[1.0]).is_err());
    assert!(ens
        .set_particle(0, &vec![f32::NAN; ens.num_params()])
        .is_err());
    let bad = Tensor::zeros((2, 5, 3), DType::F32, &dev)?;
    assert!(ens.forward(&bad).is_err());
    let shared = Tensor::ones((5, 3), DType::F32, &dev)?;
    assert_eq!(ens.forward_shared(&shared)?.dims(), [3, 5, 2]);
    assert_eq!(ens.extra()?.to_vec2::<f32>()?[0], [-0.5, -0.5]);
    // Same seed, same parameters.
    let again = Ensemble::new(
        spec(Activation::Tanh),
        3,
        &mut ChaCha8Rng::seed_from_u64(1),
        &dev,
    )?;
    let first = Ensemble::new(
        spec(Activation::Tanh),
        3,
        &mut ChaCha8Rng::seed_from_u64(1),
        &dev,
    )?;
    assert_eq!(again.to_flat()?, first.to_flat()?);
    assert!(Ensemble::new(MlpSpec::new(0, &[4], 1), 1, &mut rng, &dev).is_err());
    assert!(Ensemble::new(spec(Activation::Tanh), 0, &mut rng, &dev).is_err());
    let sel = ens.select(&[2, 0])?;
    assert_eq!(sel.particle(0)?, new);
    let _ = D::Minus1;
    Ok(())
}

#[test]
fn fan_in_biases_are_drawn_within_their_bound_and_constant_ones_stay() -> R {
    let dev = Device::Cpu;
    let base = MlpSpec::new(4, &[16], 3).activation(Activation::Relu);
    let drawn = Ensemble::new(
        base.clone().bias_init(BiasInit::FanInUniform),
        2,
        &mut ChaCha8Rng::seed_from_u64(4),
        &dev,
    )?;
    for l in &drawn.layout().layers {
        let bound = 1.0 / (l.fan_in as f32).sqrt();
        for particle in 0..2 {
            let p = drawn.particle(particle)?;
            let b = &p[l.bias..l.bias + l.fan_out];
            assert!(b.iter().all(|v| v.abs() <= bound), "{b:?} beyond {bound}");
            // Drawn, not constant: the biases differ from one another.
            assert!(b.iter().any(|v| (v - b[0]).abs() > 1e-4), "{b:?}");
        }
    }
    let constant = Ensemble::new(
        base.bias_init(BiasInit::Constant(0.25)),
        1,
        &mut ChaCha8Rng::seed_from_u64(4),
        &dev,
    )?;
    let p = constant.particle(0)?;
    for l in &constant.layout().layers {
        assert!(p[l.bias..l.bias + l.fan_out].iter().all(|v| *v == 0.25));
    }
    let bad = MlpSpec::new(4, &[16], 3).bias_init(BiasInit::Constant(f32::NAN as f64));
    assert!(Ensemble::new(bad, 1, &mut ChaCha8Rng::seed_from_u64(4), &dev).is_err());
    Ok(())
}
