//! Every kernel quantity against finite differences of the pointwise kernel, in f64
//! (relative error <= 1e-6), on random inputs.

use candle_core::{DType, Device, Tensor};
use proptest::prelude::*;
use stein_kernels::{Bandwidth, Imq, Kernel, MedianHeuristic, MedianPairs, Rbf, SteinKernel};

const TOL: f64 = 1e-6;

fn close(got: f64, want: f64, scale: f64) -> bool {
    (got - want).abs() <= TOL * want.abs().max(scale)
}

fn tensor(v: &[f64], n: usize, d: usize) -> Tensor {
    Tensor::from_slice(v, (n, d), &Device::Cpu).unwrap()
}

/// `d/dx_j[a]` of `k(x_j, y)` by central differences.
fn grad_first(k: &dyn SteinKernel, xj: &[f64], y: &[f64], h: f64) -> Vec<f64> {
    // Steps scale with the kernel's length scale sqrt(h).
    let eps = 1e-5 * h.sqrt();
    (0..xj.len())
        .map(|a| {
            let (mut p, mut m) = (xj.to_vec(), xj.to_vec());
            p[a] += eps;
            m[a] -= eps;
            (k.value(&p, y, h) - k.value(&m, y, h)) / (2.0 * eps)
        })
        .collect()
}

/// `u_p(x, y)` with every derivative of `k` taken by finite differences.
fn stein_fd(k: &dyn SteinKernel, x: &[f64], y: &[f64], sx: &[f64], sy: &[f64], h: f64) -> f64 {
    let d = x.len();
    let gx = grad_first(k, x, y, h);
    let gy: Vec<f64> = {
        let eps = 1e-5 * h.sqrt();
        (0..d)
            .map(|a| {
                let (mut p, mut m) = (y.to_vec(), y.to_vec());
                p[a] += eps;
                m[a] -= eps;
                (k.value(x, &p, h) - k.value(x, &m, h)) / (2.0 * eps)
            })
            .collect()
    };
    // Mixed second differences, Richardson-extrapolated (error O(eps^4)).
    let mixed = |a: usize, eps: f64| {
        let shift = |v: &[f64], s: f64| {
            let mut w = v.to_vec();
            w[a] += s;
            w
        };
        (k.value(&shift(x, eps), &shift(y, eps), h)
            - k.value(&shift(x, eps), &shift(y, -eps), h)
            - k.value(&shift(x, -eps), &shift(y, eps), h)
            + k.value(&shift(x, -eps), &shift(y, -eps), h))
            / (4.0 * eps * eps)
    };
    let eps = 1e-3 * h.sqrt();
    let trace: f64 = (0..d)
        .map(|a| (4.0 * mixed(a, eps / 2.0) - mixed(a, eps)) / 3.0)
        .sum();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>();
    k.value(x, y, h) * dot(sx, sy) + dot(sx, &gy) + dot(sy, &gx) + trace
}

/// Checks `km` (between `fixed` and `updated` rows of `d` values) against the
/// pointwise kernel and central differences of it; `Err` names the first mismatch.
fn check_matrices(
    k: &dyn SteinKernel,
    km: &stein_kernels::KernelMatrices,
    fixed: &[f64],
    updated: &[f64],
    d: usize,
) -> Result<(), String> {
    let h = km.bandwidth[0];
    let gram = km.gram.to_vec2::<f64>().unwrap();
    let rep = km.repulsion.to_vec2::<f64>().unwrap();
    for (i, yi) in updated.chunks(d).enumerate() {
        let mut want = vec![0.0; d];
        for (j, xj) in fixed.chunks(d).enumerate() {
            if !close(gram[i][j], k.value(xj, yi, h), 1e-3) {
                return Err(format!("{} gram[{i}][{j}]", k.name()));
            }
            for (w, g) in want.iter_mut().zip(grad_first(k, xj, yi, h)) {
                *w += g;
            }
        }
        let scale = want.iter().fold(1e-2f64, |m, v| m.max(v.abs()));
        for a in 0..d {
            if !close(rep[i][a], want[a], scale) {
                return Err(format!(
                    "{} rep[{i}][{a}] = {} vs fd {}",
                    k.name(),
                    rep[i][a],
                    want[a]
                ));
            }
        }
    }
    Ok(())
}

fn kernels(h: f64) -> Vec<Box<dyn SteinKernel>> {
    let off = Bandwidth::Median(MedianHeuristic {
        pairs: MedianPairs::OffDiagonal,
        ..Default::default()
    });
    vec![
        Box::new(Rbf::new(Bandwidth::fixed(h).unwrap()).unwrap()),
        Box::new(Rbf::new(Bandwidth::median()).unwrap()),
        Box::new(Rbf::new(off).unwrap()),
        Box::new(Imq::default()),
        Box::new(Imq::new(0.7, -0.3, Bandwidth::fixed(h).unwrap()).unwrap()),
        Box::new(Imq::new(1.3, -0.8, Bandwidth::median()).unwrap()),
    ]
}

fn points() -> impl Strategy<Value = (usize, usize, Vec<f64>, Vec<f64>, f64)> {
    (2usize..6, 1usize..4).prop_flat_map(|(n, d)| {
        (
            Just(n),
            Just(d),
            prop::collection::vec(-2.0f64..2.0, n * d),
            prop::collection::vec(-3.0f64..3.0, n * d),
            0.3f64..3.0,
        )
    })
}

proptest! {
    // A fixed seed: the same cases on every run.
    #![proptest_config(ProptestConfig {
        cases: 48,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20261212),
        ..ProptestConfig::default()
    })]

    #[test]
    fn gram_and_repulsion_match_finite_differences((n, d, x, _s, h) in points()) {
        for k in kernels(h) {
            let km = k.evaluate(&tensor(&x, n, d)).unwrap();
            prop_assert_eq!(check_matrices(k.as_ref(), &km, &x, &x, d), Ok(()));
        }
    }

    #[test]
    fn cross_form_matches_finite_differences((n, d, x, y, h) in points()) {
        // Fixed particles x, updated particles y (here with a different count).
        let m = n;
        let n_upd = n + 1;
        let y: Vec<f64> = y.iter().chain(&x[..d]).map(|v| v * 0.7).collect();
        for k in kernels(h) {
            let km = k.cross(&tensor(&x, m, d), &tensor(&y, n_upd, d)).unwrap();
            prop_assert_eq!(km.gram.dims(), &[n_upd, m]);
            prop_assert_eq!(check_matrices(k.as_ref(), &km, &x, &y, d), Ok(()));
        }
    }

    #[test]
    fn stein_kernel_matches_finite_differences((n, d, x, s, h) in points()) {
        for k in kernels(h) {
            let (u, hs) = k.stein_matrix(&tensor(&x, n, d), &tensor(&s, n, d)).unwrap();
            let u = u.to_vec2::<f64>().unwrap();
            for i in 0..n {
                for j in 0..n {
                    let (xi, xj) = (&x[i * d..(i + 1) * d], &x[j * d..(j + 1) * d]);
                    let (si, sj) = (&s[i * d..(i + 1) * d], &s[j * d..(j + 1) * d]);
                    let want = stein_fd(k.as_ref(), xi, xj, si, sj, hs[0]);
                    prop_assert!(close(u[i][j], want, 1e-1),
                        "{} u[{i}][{j}] = {} vs fd {}", k.name(), u[i][j], want);
                }
            }
        }
    }

    #[test]
    fn batches_equal_their_elements((n, d, x, s, h) in points()) {
        let b = 2;
        let xb: Vec<f64> = x.iter().chain(&s).copied().collect();
        let batched = Tensor::from_slice(&xb, (b, n, d), &Device::Cpu).unwrap();
        for k in kernels(h) {
            let km = k.evaluate(&batched).unwrap();
            for (e, part) in [&x, &s].into_iter().enumerate() {
                let one = k.evaluate(&tensor(part, n, d)).unwrap();
                prop_assert_eq!(km.bandwidth[e], one.bandwidth[0]);
                let g = km.gram.get(e).unwrap().to_vec2::<f64>().unwrap();
                prop_assert_eq!(g, one.gram.to_vec2::<f64>().unwrap());
                let r = km.repulsion.get(e).unwrap().to_vec2::<f64>().unwrap();
                let r1 = one.repulsion.to_vec2::<f64>().unwrap();
                for (a, c) in r.iter().flatten().zip(r1.iter().flatten()) {
                    prop_assert!((a - c).abs() <= 1e-12 * (1.0 + c.abs()));
                }
            }
        }
    }

    #[test]
    fn f32_agrees_with_f64((n, d, x, _s, h) in points()) {
        for k in kernels(h) {
            let t64 = tensor(&x, n, d);
            let k64 = k.evaluate(&t64).unwrap();
            let k32 = k.evaluate(&t64.to_dtype(DType::F32).unwrap()).unwrap();
            prop_assert_eq!(k32.gram.dtype(), DType::F32);
            let a = k32.repulsion.to_dtype(DType::F64).unwrap().flatten_all().unwrap().to_vec1::<f64>().unwrap();
            let b = k64.repulsion.flatten_all().unwrap().to_vec1::<f64>().unwrap();
            for (p, q) in a.iter().zip(&b) {
                prop_assert!((p - q).abs() <= 1e-4 * (1.0 + q.abs()));
            }
        }
    }
}

#[test]
fn bad_inputs_are_typed_errors() {
    use stein_kernels::KernelError;
    let k = Rbf::default();
    let dev = Device::Cpu;
    let x1 = Tensor::zeros(5, DType::F64, &dev).unwrap();
    assert!(matches!(k.evaluate(&x1), Err(KernelError::Shape { .. })));
    let one = Tensor::zeros((1, 3), DType::F64, &dev).unwrap();
    assert!(matches!(
        k.evaluate(&one),
        Err(KernelError::TooFewParticles { .. })
    ));
    let nan = Tensor::new(&[[0.0f64], [f64::NAN]], &dev).unwrap();
    assert!(matches!(
        k.evaluate(&nan),
        Err(KernelError::NonFinite { particle: 1, .. })
    ));
    let ints = Tensor::new(&[[0u32], [1]], &dev).unwrap();
    assert!(matches!(k.evaluate(&ints), Err(KernelError::DType { .. })));
    let a = Tensor::zeros((3, 2), DType::F64, &dev).unwrap();
    let b = Tensor::zeros((3, 3), DType::F64, &dev).unwrap();
    assert!(matches!(k.cross(&a, &b), Err(KernelError::Shape { .. })));
    assert!(matches!(
        k.stein_matrix(&a, &b),
        Err(KernelError::Shape { .. })
    ));
    let b32 = Tensor::zeros((3, 2), DType::F32, &dev).unwrap();
    assert!(matches!(
        k.cross(&a, &b32),
        Err(KernelError::DTypeMismatch { .. })
    ));
    assert!(Imq::new(1.0, 0.5, Bandwidth::median()).is_err());
    assert!(Imq::new(-1.0, -0.5, Bandwidth::median()).is_err());
}

/// Wide particles take the matrix-product path for distances; it must agree with
/// the pointwise kernel and its finite-difference gradient too.
#[test]
fn wide_particles_match_the_pointwise_kernel() {
    let (n, d) = (12usize, 40usize);
    let mut s = 7u64;
    let x: Vec<f64> = (0..n * d)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        })
        .collect();
    for k in kernels(5.0) {
        let km = k.evaluate(&tensor(&x, n, d)).unwrap();
        assert_eq!(check_matrices(k.as_ref(), &km, &x, &x, d), Ok(()));
    }
}
