//! The fused MLP op against the chain of candle ops it replaces, against finite
//! differences, and the buffer-only forward against the tensor one.

use candle_core::{DType, Device, Tensor, Var};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use stein_nn::{Activation, Ensemble, InferBuffers, MlpSpec};

fn specs() -> Vec<MlpSpec> {
    vec![
        MlpSpec::new(5, &[100, 50, 25], 1),
        MlpSpec::new(3, &[16, 8], 2)
            .activation(Activation::Relu)
            .output_activation(Activation::Tanh),
        MlpSpec::new(4, &[7], 3).extra(2, -0.5),
        MlpSpec::new(2, &[], 2).output_activation(Activation::Tanh),
    ]
}

fn input(rng: &mut ChaCha8Rng, dims: &[usize]) -> candle_core::Result<Tensor> {
    let v: Vec<f32> = (0..dims.iter().product::<usize>())
        .map(|_| rand::Rng::random_range(rng, -2.0f32..2.0))
        .collect();
    Tensor::from_vec(v, dims, &Device::Cpu)
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

fn max_abs(a: &Tensor) -> f32 {
    a.abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// A loss that weighs every output differently, so a wrong gradient for any
/// output entry shows.
fn loss(y: &Tensor, w: &Tensor) -> candle_core::Result<Tensor> {
    (y * w)?.sum_all()
}

#[test]
fn fused_values_and_gradients_match_the_unfused_ops() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // 1100 rows take three of the fused op's row blocks, the last one short.
    for (spec, rows) in specs()
        .into_iter()
        .flat_map(|s| [(s.clone(), 37), (s, 1100)])
    {
        let n = 3;
        let ens = Ensemble::new(spec.clone(), n, &mut rng, &Device::Cpu)?;
        let x = Var::from_tensor(&input(&mut rng, &[n, rows, spec.input])?)?;
        let w = input(&mut rng, &[n, rows, spec.output])?;

        let fused = ens.forward(x.as_tensor())?;
        let plain = ens.forward_unfused(ens.params(), x.as_tensor())?;
        // The two differ only by the tanh (2 ulps) and the GEMMs' summation order.
        let scale = max_abs(&plain).max(1.0);
        assert!(
            max_abs_diff(&fused, &plain) <= 1e-5 * scale,
            "{spec:?}: values"
        );

        let gf = loss(&fused, &w)?.backward()?;
        let gp = loss(&plain, &w)?.backward()?;
        for (what, t) in [("params", ens.params()), ("input", x.as_tensor())] {
            let (a, b) = (
                gf.get(t).ok_or("no fused grad")?,
                gp.get(t).ok_or("no grad")?,
            );
            let scale = max_abs(b).max(1.0);
            assert!(
                max_abs_diff(a, b) <= 1e-4 * scale,
                "{spec:?}: {what} gradient differs by {}",
                max_abs_diff(a, b)
            );
        }
    }
    Ok(())
}

#[test]
fn fused_gradient_matches_finite_differences() -> Result<(), Box<dyn std::error::Error>> {
    // In f64 arithmetic around the f32 op: central differences of the fused
    // forward with step 1e-2 on a smooth (tanh) network.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let spec = MlpSpec::new(3, &[6, 4], 2).output_activation(Activation::Tanh);
    let n = 2;
    let ens = Ensemble::new(spec.clone(), n, &mut rng, &Device::Cpu)?;
    let x = input(&mut rng, &[n, 5, 3])?;
    let w = input(&mut rng, &[n, 5, 2])?;
    let g = loss(&ens.forward(&x)?, &w)?.backward()?;
    let g: Vec<f32> = g
        .get(ens.params())
        .ok_or("no grad")?
        .flatten_all()?
        .to_vec1()?;
    let theta = ens.to_flat()?;
    let eps = 1e-2f32;
    let eval = |flat: &[f32]| -> f64 {
        let e = Ensemble::from_flat(spec.clone(), n, flat, &Device::Cpu).unwrap();
        let y = e.forward(&x).unwrap().to_dtype(DType::F64).unwrap();
        let w = w.to_dtype(DType::F64).unwrap();
        loss(&y, &w).unwrap().to_scalar::<f64>().unwrap()
    };
    for k in 0..theta.len() {
        let (mut up, mut down) = (theta.clone(), theta.clone());
        up[k] += eps;
        down[k] -= eps;
        let fd = (eval(&up) - eval(&down)) / (2.0 * eps as f64);
        assert!(
            (fd - g[k] as f64).abs() <= 2e-3 * (1.0 + fd.abs()),
            "parameter {k}: finite difference {fd}, backward {}",
            g[k]
        );
    }
    Ok(())
}

#[test]
fn detached_parameters_get_no_gradient_but_the_input_does() -> Result<(), Box<dyn std::error::Error>>
{
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let spec = MlpSpec::new(2, &[8], 1).activation(Activation::Relu);
    let ens = Ensemble::new(spec, 1, &mut rng, &Device::Cpu)?;
    let x = Var::from_tensor(&input(&mut rng, &[1, 9, 2])?)?;
    let y = ens.forward_with(&ens.params().detach(), x.as_tensor())?;
    let g = y.sum_all()?.backward()?;
    assert!(g.get(ens.params()).is_none());
    let gx = g.get(x.as_tensor()).ok_or("no input gradient")?;
    let gp = ens
        .forward_unfused(&ens.params().detach(), x.as_tensor())?
        .sum_all()?
        .backward()?;
    assert!(max_abs_diff(gx, gp.get(x.as_tensor()).ok_or("none")?) <= 1e-5);
    Ok(())
}

#[test]
fn infer_gives_the_fused_forwards_bits_for_any_thread_count(
) -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let spec = MlpSpec::new(5, &[100, 50, 25], 2);
    let n = 6;
    let ens = Ensemble::new(spec, n, &mut rng, &Device::Cpu)?;
    let x = input(&mut rng, &[n, 40, 5])?;
    let want: Vec<f32> = ens.forward(&x)?.flatten_all()?.to_vec1()?;
    let xs: Vec<f32> = x.flatten_all()?.to_vec1()?;
    for threads in [1, 2, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        let mut bufs = InferBuffers::new();
        let got = pool.install(|| ens.infer(&xs, 40, &mut bufs).map(|y| y.to_vec()))?;
        assert!(
            got.iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{threads} threads"
        );
        // A second call reuses the buffers and gives the same.
        let again = pool.install(|| ens.infer(&xs, 40, &mut bufs).map(|y| y.to_vec()))?;
        assert_eq!(again, got);
    }
    assert!(ens.infer(&xs[1..], 40, &mut InferBuffers::new()).is_err());
    Ok(())
}

/// The op's gradients are the same bits on any pool: with fewer particles
/// than threads and several row blocks the backward spreads the blocks over
/// the threads (1 thread: per particle; n = 1 on 2 threads and n = 2 on 3:
/// per block), and the forward always does.
#[test]
fn gradients_are_the_same_bits_for_any_thread_count() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for n in [1usize, 2] {
        let spec = MlpSpec::new(5, &[100, 50, 25], 2);
        let ens = Ensemble::new(spec, n, &mut rng, &Device::Cpu)?;
        // 1100 rows: three blocks, the last one short.
        let x = Var::from_tensor(&input(&mut rng, &[n, 1100, 5])?)?;
        let w = input(&mut rng, &[n, 1100, 2])?;
        type Run = (Vec<f32>, Vec<f32>, Vec<f32>);
        let run = |threads: usize| -> Result<Run, Box<dyn std::error::Error>> {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()?;
            type SendError = Box<dyn std::error::Error + Send + Sync>;
            let got = pool.install(|| -> Result<Run, SendError> {
                let y = ens.forward(x.as_tensor())?;
                let g = loss(&y, &w)?.backward()?;
                let gp = g.get(ens.params()).ok_or("no parameter gradient")?;
                let gx = g.get(x.as_tensor()).ok_or("no input gradient")?;
                Ok((
                    y.flatten_all()?.to_vec1()?,
                    gp.flatten_all()?.to_vec1()?,
                    gx.flatten_all()?.to_vec1()?,
                ))
            });
            Ok(got.map_err(|e| e.to_string())?)
        };
        let bits = |v: &[f32]| v.iter().map(|a| a.to_bits()).collect::<Vec<u32>>();
        let want = run(1)?;
        assert!(want.1.iter().any(|g| *g != 0.0), "n={n}: zero gradient");
        for threads in [2, 3] {
            let got = run(threads)?;
            assert_eq!(
                bits(&got.0),
                bits(&want.0),
                "n={n}, {threads} threads: outputs"
            );
            assert_eq!(
                bits(&got.1),
                bits(&want.1),
                "n={n}, {threads} threads: dtheta"
            );
            assert_eq!(bits(&got.2), bits(&want.2), "n={n}, {threads} threads: dx");
        }
    }
    Ok(())
}

/// A forward recorded step by step and kept gives the same outputs and
/// gradients as computing it, is used up by the forward that matches it, and
/// is left alone by a forward on other input or other parameters.
#[test]
fn a_kept_tape_serves_the_matching_forward() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let spec = MlpSpec::new(5, &[100, 50, 25], 1).extra(1, 0.0);
    let (n, steps, per_step) = (3, 7, 20);
    let rows = steps * per_step;
    let ens = Ensemble::new(spec, n, &mut rng, &Device::Cpu)?;
    let x = input(&mut rng, &[n, rows, 5])?;
    let flat: Vec<f32> = x.flatten_all()?.to_vec1()?;

    // Rows [t * 20, (t + 1) * 20) of every particle, as a rollout's steps.
    let mut tape = ens.start_tape(rows)?;
    let mut step_outputs = vec![Vec::new(); n];
    for t in 0..steps {
        let mut step = Vec::new();
        for i in 0..n {
            let at = (i * rows + t * per_step) * 5;
            step.extend_from_slice(&flat[at..at + per_step * 5]);
        }
        let out = ens.tape_step(&mut tape, &step, per_step)?;
        for (i, o) in out.chunks_exact(per_step).enumerate() {
            step_outputs[i].extend_from_slice(o);
        }
    }
    assert!(
        ens.tape_step(&mut tape, &flat[..n * 5], 1).is_err(),
        "a full tape takes no more rows"
    );
    assert!(
        ens.tape_step(&mut tape, &[], 0)?.is_empty(),
        "zero rows record nothing (and do not panic)"
    );
    ens.keep_tape(tape)?;
    assert!(ens.has_kept_tape());

    // Another input: computed afresh, the tape stays.
    let other = input(&mut rng, &[n, rows, 5])?;
    ens.forward(&other)?;
    assert!(ens.has_kept_tape());

    let w = input(&mut rng, &[n, rows, 1])?;
    let taped = ens.forward(&x)?;
    assert!(
        !ens.has_kept_tape(),
        "the matching forward uses the tape up"
    );
    let recorded: Vec<f32> = step_outputs.concat();
    assert_eq!(taped.flatten_all()?.to_vec1::<f32>()?, recorded);
    let g_taped = loss(&taped, &w)?.backward()?;
    let computed = ens.forward(&x)?;
    let g_computed = loss(&computed, &w)?.backward()?;
    assert!(max_abs_diff(&taped, &computed) <= 1e-5 * max_abs(&computed).max(1.0));
    let (a, b) = (
        g_taped.get(ens.params()).unwrap(),
        g_computed.get(ens.params()).unwrap(),
    );
    assert!(max_abs_diff(a, b) <= 1e-4 * max_abs(b).max(1.0));

    // Parameters changed after recording: no match.
    let mut tape = ens.start_tape(rows)?;
    ens.tape_step(&mut tape, &flat, rows)?;
    ens.keep_tape(tape)?;
    ens.set_params(&(ens.params() * 1.5)?)?;
    let after = ens.forward(&x)?;
    assert!(ens.has_kept_tape());
    assert!(max_abs_diff(&after, &computed) > 1e-3);

    // A tape of another ensemble, or an unfinished one, is refused.
    let mut short = ens.start_tape(rows)?;
    ens.tape_step(&mut short, &flat[..n * per_step * 5], per_step)?;
    assert!(ens.keep_tape(short).is_err());
    let other_ens = Ensemble::new(MlpSpec::new(5, &[8], 1), n, &mut rng, &Device::Cpu)?;
    let mut foreign = other_ens.start_tape(1)?;
    assert!(ens.tape_step(&mut foreign, &flat[..n * 5], 1).is_err());
    Ok(())
}
