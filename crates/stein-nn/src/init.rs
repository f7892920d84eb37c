//! Seeded weight initialisation.
//!
//! candle's CPU RNG cannot be seeded, so every initial weight is drawn here from
//! the caller's `rand` RNG and only then becomes a tensor. Weights are laid out
//! `[fan_in, fan_out]` row-major (a layer computes `x @ W + b`).

use nalgebra::DMatrix;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{NnError, Result};

/// How a weight matrix is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Init {
    /// A (semi-)orthogonal matrix times `gain` (Saxe et al. 2014; PyTorch's
    /// `orthogonal_`, as CleanRL's `layer_init`).
    Orthogonal { gain: f64 },
    /// `U(-b, b)` with `b = gain * sqrt(3 / fan_in)` (He et al. 2015).
    KaimingUniform { gain: f64 },
    /// `N(0, (gain / sqrt(fan_in))^2)` (He et al. 2015; gain sqrt(2) for relu).
    KaimingNormal { gain: f64 },
    /// `U(-b, b)` with `b = gain * sqrt(6 / (fan_in + fan_out))` (Glorot & Bengio 2010).
    XavierUniform { gain: f64 },
    /// `N(0, gain^2 * 2 / (fan_in + fan_out))` (Glorot & Bengio 2010).
    XavierNormal { gain: f64 },
    /// PyTorch's `nn.Linear` default: `U(-1/sqrt(fan_in), 1/sqrt(fan_in))`.
    TorchDefault,
    /// `U(-bound, bound)` whatever the fan.
    Uniform { bound: f64 },
    /// Every entry equal to the value.
    Constant(f64),
}

impl Init {
    /// Checks the gain is finite.
    pub fn check(&self) -> Result<()> {
        let g = match *self {
            Init::Orthogonal { gain }
            | Init::KaimingUniform { gain }
            | Init::KaimingNormal { gain }
            | Init::XavierUniform { gain }
            | Init::XavierNormal { gain } => gain,
            Init::Constant(v) => v,
            Init::TorchDefault => 0.0,
            Init::Uniform { bound } if bound < 0.0 => {
                return Err(NnError::InvalidParam {
                    name: "init",
                    reason: format!("{self:?}: the bound must be non-negative"),
                })
            }
            Init::Uniform { bound } => bound,
        };
        if g.is_finite() {
            Ok(())
        } else {
            Err(NnError::InvalidParam {
                name: "init",
                reason: format!("{self:?} is not finite"),
            })
        }
    }

    /// Draws a `[fan_in, fan_out]` row-major weight matrix.
    pub fn sample<R: Rng + ?Sized>(&self, fan_in: usize, fan_out: usize, rng: &mut R) -> Vec<f32> {
        let len = fan_in * fan_out;
        let uniform = |b: f64, rng: &mut R| -> Vec<f32> {
            (0..len)
                .map(|_| (rng.random::<f64>() * 2.0 - 1.0) * b)
                .map(|x| x as f32)
                .collect()
        };
        let normal = |s: f64, rng: &mut R| -> Vec<f32> {
            (0..len)
                .map(|_| {
                    let z: f64 = StandardNormal.sample(rng);
                    (z * s) as f32
                })
                .collect()
        };
        let (fi, fo) = (fan_in.max(1) as f64, fan_out.max(1) as f64);
        match *self {
            Init::Orthogonal { gain } => orthogonal(fan_in, fan_out, gain, rng),
            Init::KaimingUniform { gain } => uniform(gain * (3.0 / fi).sqrt(), rng),
            Init::KaimingNormal { gain } => normal(gain / fi.sqrt(), rng),
            Init::XavierUniform { gain } => uniform(gain * (6.0 / (fi + fo)).sqrt(), rng),
            Init::XavierNormal { gain } => normal(gain * (2.0 / (fi + fo)).sqrt(), rng),
            Init::TorchDefault => uniform(1.0 / fi.sqrt(), rng),
            Init::Uniform { bound } => uniform(bound, rng),
            Init::Constant(v) => vec![v as f32; len],
        }
    }
}

/// A `[rows, cols]` row-major matrix whose rows (if `rows <= cols`) or columns
/// (otherwise) are orthonormal, times `gain`, as PyTorch's `orthogonal_` makes
/// it: the Q factor of the QR decomposition of a Gaussian matrix, with each
/// column's sign fixed so that R has a positive diagonal (`q *= sign(diag(r))`),
/// which makes Q unique. The `min(rows, cols)` Gaussian vectors of length
/// `max(rows, cols)` are drawn one after the other from `rng`, and the QR is
/// nalgebra's (Householder, in f64).
pub fn orthogonal<R: Rng + ?Sized>(rows: usize, cols: usize, gain: f64, rng: &mut R) -> Vec<f32> {
    let (k, m) = if rows <= cols {
        (rows, cols)
    } else {
        (cols, rows)
    };
    if k == 0 {
        return Vec::new();
    }
    // k Gaussian vectors of length m, as the columns of an m x k matrix.
    let draws: Vec<f64> = (0..k * m).map(|_| StandardNormal.sample(rng)).collect();
    let qr = DMatrix::from_column_slice(m, k, &draws).qr();
    let mut q = qr.q();
    let r = qr.r();
    for (i, mut col) in q.column_iter_mut().enumerate() {
        if r[(i, i)] < 0.0 {
            col.neg_mut();
        }
    }
    let mut out = vec![0.0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            // Vector i is column i of q.
            let x = if rows <= cols { q[(c, r)] } else { q[(r, c)] };
            out[r * cols + c] = (gain * x) as f32;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn orthogonal_is_orthonormal() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for (r, c) in [(4, 7), (7, 4), (5, 5)] {
            let w = orthogonal(r, c, 2.0, &mut rng);
            let (k, tall) = (r.min(c), r > c);
            for a in 0..k {
                for b in 0..k {
                    let dot: f64 = if tall {
                        (0..r)
                            .map(|i| w[i * c + a] as f64 * w[i * c + b] as f64)
                            .sum()
                    } else {
                        (0..c)
                            .map(|j| w[a * c + j] as f64 * w[b * c + j] as f64)
                            .sum()
                    };
                    let want = if a == b { 4.0 } else { 0.0 };
                    assert!((dot - want).abs() < 1e-5, "{r}x{c} ({a},{b}): {dot}");
                }
            }
        }
    }

    /// PyTorch's convention: `W = Q` (up to the gain) where `G = Q R` with
    /// `diag(R) > 0`, `G` being the Gaussian vectors drawn from the same seed;
    /// so `Q' G = R` is upper triangular with a positive diagonal.
    #[test]
    fn orthogonal_is_the_q_of_the_draws_with_r_positive() {
        for (rows, cols) in [(3, 6), (6, 3), (4, 4)] {
            let w = orthogonal(rows, cols, 1.0, &mut ChaCha8Rng::seed_from_u64(9));
            let (k, m) = (rows.min(cols), rows.max(cols));
            let mut rng = ChaCha8Rng::seed_from_u64(9);
            let g: Vec<Vec<f64>> = (0..k)
                .map(|_| (0..m).map(|_| StandardNormal.sample(&mut rng)).collect())
                .collect();
            // Vector i of the result (a row if wide, a column if tall).
            let q = |i: usize, t: usize| -> f64 {
                if rows <= cols {
                    w[i * cols + t] as f64
                } else {
                    w[t * cols + i] as f64
                }
            };
            for i in 0..k {
                for (j, gj) in g.iter().enumerate() {
                    let rij: f64 = (0..m).map(|t| q(i, t) * gj[t]).sum();
                    if i > j {
                        assert!(rij.abs() < 1e-5, "{rows}x{cols} R[{i}][{j}] = {rij}");
                    }
                    if i == j {
                        assert!(rij > 0.0, "{rows}x{cols} R[{i}][{i}] = {rij}");
                    }
                }
            }
        }
        assert!(orthogonal(0, 5, 1.0, &mut ChaCha8Rng::seed_from_u64(0)).is_empty());
    }

    #[test]
    fn same_seed_same_weights_and_scales() {
        let draw = |init: Init| init.sample(64, 32, &mut ChaCha8Rng::seed_from_u64(3));
        for init in [
            Init::Orthogonal { gain: 1.0 },
            Init::KaimingUniform { gain: 1.0 },
            Init::KaimingNormal { gain: 2f64.sqrt() },
            Init::XavierUniform { gain: 1.0 },
            Init::XavierNormal { gain: 1.0 },
            Init::TorchDefault,
        ] {
            assert_eq!(draw(init), draw(init));
        }
        let w = draw(Init::KaimingNormal { gain: 2f64.sqrt() });
        let var = w.iter().map(|x| (*x as f64).powi(2)).sum::<f64>() / w.len() as f64;
        assert!((var - 2.0 / 64.0).abs() < 0.2 * 2.0 / 64.0, "{var}");
        let b = (6.0f64 / 96.0).sqrt() as f32;
        assert!(draw(Init::XavierUniform { gain: 1.0 })
            .iter()
            .all(|x| x.abs() <= b));
        // U(-b, b): within the bound, variance b^2 / 3.
        let w = draw(Init::Uniform { bound: 3e-3 });
        assert!(w.iter().all(|x| x.abs() <= 3e-3));
        let var = w.iter().map(|x| (*x as f64).powi(2)).sum::<f64>() / w.len() as f64;
        assert!((var - 3e-6).abs() < 0.1 * 3e-6, "{var}");
    }

    #[test]
    fn bad_init_is_an_error() {
        assert!(Init::Uniform { bound: -1.0 }.check().is_err());
        assert!(Init::Uniform { bound: f64::NAN }.check().is_err());
        assert!(Init::XavierUniform {
            gain: f64::INFINITY
        }
        .check()
        .is_err());
        assert!(Init::Uniform { bound: 0.0 }.check().is_ok());
    }
}
