//! Bandwidth strategies: a fixed `h`, or the median heuristic and its variants.
//!
//! With `med` the median of the squared pairwise distances, the median heuristic sets
//! `h = max(scale * med / log_term, floor)`. The SVGD authors' choice (the default) is
//! the full `n x n` matrix (its zero diagonal included), `log_term = log(n + 1)`,
//! scale 1 (Liu & Wang 2016, arXiv 1608.04471, section 5, as the authors' code
//! `svgd.py` computes it). The SVPG authors' code uses scale
//! 0.5; soft Q-learning uses `log n` of the fixed particles and floor `1e-3`.

use crate::error::{KernelError, Result};
use crate::real::Real;

/// Which squared distances enter the median.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MedianPairs {
    /// All `n^2` entries of the distance matrix, its zero diagonal included
    /// (numpy's `median` of the full matrix, as in the SVGD authors' code).
    #[default]
    Full,
    /// Only the `n (n - 1)` off-diagonal entries.
    OffDiagonal,
}

/// The logarithm that divides the median.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LogTerm {
    /// `log(n + 1)` (SVGD authors).
    #[default]
    NPlusOne,
    /// `log n` (soft Q-learning; `n` is the number of fixed particles).
    N,
    /// No division: `h = scale * med`.
    One,
}

/// The median heuristic's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MedianHeuristic {
    pub pairs: MedianPairs,
    pub log_term: LogTerm,
    /// Multiplies `med / log_term`.
    pub scale: f64,
    /// Lower bound on `h` (0: none; a bandwidth of 0 is an error).
    pub floor: f64,
}

impl Default for MedianHeuristic {
    fn default() -> Self {
        MedianHeuristic {
            pairs: MedianPairs::Full,
            log_term: LogTerm::NPlusOne,
            scale: 1.0,
            floor: 0.0,
        }
    }
}

/// How a kernel chooses its bandwidth `h` (the kernels use `r^2 / h`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bandwidth {
    /// A fixed positive `h`.
    Fixed(f64),
    /// Recomputed from the particles at every evaluation.
    Median(MedianHeuristic),
}

impl Default for Bandwidth {
    fn default() -> Self {
        Bandwidth::Median(MedianHeuristic::default())
    }
}

impl Bandwidth {
    /// A fixed bandwidth, checked to be positive and finite.
    pub fn fixed(h: f64) -> Result<Self> {
        check_h(h, "fixed bandwidth")?;
        Ok(Bandwidth::Fixed(h))
    }

    /// The SVGD authors' median heuristic `med / log(n + 1)`.
    pub fn median() -> Self {
        Bandwidth::default()
    }

    /// Checks the strategy's parameters.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Bandwidth::Fixed(h) => check_h(h, "fixed bandwidth"),
            Bandwidth::Median(m) => {
                if !(m.scale.is_finite() && m.scale > 0.0) {
                    return Err(KernelError::InvalidParam {
                        name: "scale",
                        reason: format!("must be positive and finite, got {}", m.scale),
                    });
                }
                if !(m.floor.is_finite() && m.floor >= 0.0) {
                    return Err(KernelError::InvalidParam {
                        name: "floor",
                        reason: format!("must be non-negative and finite, got {}", m.floor),
                    });
                }
                Ok(())
            }
        }
    }

    /// The bandwidth for `n` particles among themselves, given their `n x n`
    /// matrix of squared distances (row-major; only the strict upper triangle is read).
    pub fn from_self_distances<T: Real>(&self, n: usize, sq: &[T]) -> Result<f64> {
        if sq.len() != n * n {
            return Err(KernelError::Shape {
                what: "squared distances",
                expected: format!("{n} x {n}"),
                got: vec![sq.len()],
            });
        }
        let upper = || (0..n).flat_map(move |i| sq[i * n + i + 1..(i + 1) * n].iter().copied());
        self.with_upper_ranks(n, |ranks| select_ranks(upper, ranks))
    }

    /// The bandwidth for `n` particles among themselves, given `select(ranks)`: the
    /// values at those 0-based ranks among the `n (n - 1) / 2` upper-triangle
    /// squared distances (called only for a median).
    pub(crate) fn with_upper_ranks(
        &self,
        n: usize,
        select: impl FnOnce(&[usize]) -> Vec<f64>,
    ) -> Result<f64> {
        self.validate()?;
        let m = match *self {
            Bandwidth::Fixed(h) => return Ok(h),
            Bandwidth::Median(m) => m,
        };
        if n < 2 {
            return Err(KernelError::TooFewParticles { n, needed: 2 });
        }
        // Sorted, the full matrix is n zeros then every off-diagonal value twice;
        // the off-diagonal entries alone are every value twice. Map each wanted rank
        // of that multiset to a rank among the upper-triangle values.
        let (count, zeros) = match m.pairs {
            MedianPairs::Full => (n * n, n),
            MedianPairs::OffDiagonal => (n * (n - 1), 0),
        };
        let ranks = middle_ranks(count);
        let upper_ranks: Vec<usize> = ranks
            .iter()
            .filter(|&&r| r >= zeros)
            .map(|&r| (r - zeros) / 2)
            .collect();
        let mut found = select(&upper_ranks).into_iter();
        let values: Vec<f64> = ranks
            .iter()
            .map(|&r| {
                if r < zeros {
                    0.0
                } else {
                    found.next().unwrap_or(0.0)
                }
            })
            .collect();
        let med = values.iter().sum::<f64>() / values.len() as f64;
        finish(m, med, n)
    }

    /// The bandwidth for the cross form, from the `n * m` squared distances between
    /// the updated and the `m` fixed particles.
    pub fn from_cross_distances<T: Real>(&self, n_fixed: usize, all: &[T]) -> Result<f64> {
        self.validate()?;
        let m = match *self {
            Bandwidth::Fixed(h) => return Ok(h),
            Bandwidth::Median(m) => m,
        };
        if n_fixed < 1 || all.len() < 2 {
            return Err(KernelError::TooFewParticles {
                n: all.len(),
                needed: 2,
            });
        }
        let count = all.len();
        let found = select_ranks(|| all.iter().copied(), &middle_ranks(count));
        let med = found.iter().sum::<f64>() / found.len() as f64;
        finish(m, med, n_fixed)
    }
}

fn check_h(h: f64, detail: &str) -> Result<()> {
    if h.is_finite() && h > 0.0 {
        Ok(())
    } else {
        Err(KernelError::NonPositiveBandwidth {
            h,
            detail: detail.to_string(),
        })
    }
}

fn finish(m: MedianHeuristic, med: f64, n: usize) -> Result<f64> {
    let log_term = match m.log_term {
        LogTerm::NPlusOne => ((n + 1) as f64).ln(),
        LogTerm::N => (n as f64).ln(),
        LogTerm::One => 1.0,
    };
    if log_term <= 0.0 {
        return Err(KernelError::TooFewParticles { n, needed: 2 });
    }
    let h = (m.scale * med / log_term).max(m.floor);
    check_h(
        h,
        &format!("median heuristic: median squared distance {med}, all particles coincide?"),
    )?;
    Ok(h)
}

/// The 0-based ranks whose mean is numpy's median of `count` values: the middle
/// one, or the two middle ones when `count` is even.
fn middle_ranks(count: usize) -> Vec<usize> {
    if count % 2 == 1 {
        vec![count / 2]
    } else {
        vec![count / 2 - 1, count / 2]
    }
}

/// Buckets of the median's histogram.
const BUCKETS: usize = 1 << 13;

/// The histogram bucket of a non-negative value: the 13 bits below the sign of
/// its f32 pattern (8 exponent and 5 mantissa bits, so a bucket spans at most
/// 1/32 of an octave), monotone in the value.
#[inline(always)]
fn bucket<T: Real>(v: T) -> usize {
    (v.f32_bits() >> 18) as usize
}

/// Up to this many values are selected directly: below it, zeroing and
/// scanning the histogram costs more than ordering the values themselves
/// (soft Q-learning's batched cross kernel takes 128 medians of 256 values
/// per update; the histogram was 8% of the update's time).
const DIRECT_SELECT_MAX: usize = 4096;

/// The values at the given 0-based ranks among non-negative finite values, by
/// selection: one histogram pass ([`bucket`]) finds the bucket of each rank; each
/// such bucket's values are gathered in one more pass and partially ordered
/// (`select_nth_unstable`). No sort of all `n^2` values. Few values (an exact
/// count of at most [`DIRECT_SELECT_MAX`]) are gathered and selected at once;
/// the order statistics, hence the result, are the same.
pub(crate) fn select_ranks<T: Real, I: Iterator<Item = T>>(
    values: impl Fn() -> I,
    ranks: &[usize],
) -> Vec<f64> {
    let (low, high) = values().size_hint();
    if high == Some(low) && low <= DIRECT_SELECT_MAX {
        let mut all: Vec<f64> = values().map(|v| v.to_f64()).collect();
        return ranks
            .iter()
            .map(|&k| *all.select_nth_unstable_by(k, f64::total_cmp).1)
            .collect();
    }
    let mut hist = vec![0u32; BUCKETS];
    values().for_each(|v| hist[bucket(v)] += 1);
    select_in_histogram(&hist, ranks, |b| {
        values()
            .filter(|&v| bucket(v) == b)
            .map(|v| v.to_f64())
            .collect()
    })
}

/// The values at 0-based `ranks` given the [`bucket`] histogram of all values and
/// `gather(b)`, the values of bucket `b` (in any order).
fn select_in_histogram(
    hist: &[u32],
    ranks: &[usize],
    mut gather: impl FnMut(usize) -> Vec<f64>,
) -> Vec<f64> {
    let (mut gathered_bucket, mut vals) = (usize::MAX, Vec::new());
    ranks
        .iter()
        .map(|&k| {
            let (mut below, mut b) = (0usize, 0usize);
            while below + hist[b] as usize <= k {
                below += hist[b] as usize;
                b += 1;
            }
            if gathered_bucket != b {
                vals = gather(b);
                gathered_bucket = b;
            }
            *vals.select_nth_unstable_by(k - below, f64::total_cmp).1
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn numpy_median(mut v: Vec<f64>) -> f64 {
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let c = v.len();
        if c % 2 == 1 {
            v[c / 2]
        } else {
            0.5 * (v[c / 2 - 1] + v[c / 2])
        }
    }

    /// Full matrix, upper triangle and off-diagonal values of random points.
    fn distances(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let x: Vec<f64> = (0..n).map(|_| next() * 3.0).collect();
        let (mut full, mut upper, mut off) = (vec![], vec![], vec![]);
        for i in 0..n {
            for j in 0..n {
                let d = (x[i] - x[j]).powi(2);
                full.push(d);
                if i != j {
                    off.push(d);
                }
                if j > i {
                    upper.push(d);
                }
            }
        }
        (full, upper, off)
    }

    #[test]
    fn median_variants_match_sorting_the_matrix() {
        // Up to 33 points every variant selects directly; 70 points (4900
        // values) take the histogram.
        for n in [2, 3, 4, 7, 10, 33, 70] {
            let (full, upper, off) = distances(n, n as u64);
            assert_eq!(upper.len(), n * (n - 1) / 2);
            let med_full = numpy_median(full.clone());
            let med_off = numpy_median(off);
            let ln1 = ((n + 1) as f64).ln();
            let h = Bandwidth::median().from_self_distances(n, &full).unwrap();
            assert!((h - med_full / ln1).abs() <= 1e-12 * (1.0 + h), "n={n}");
            let bw = Bandwidth::Median(MedianHeuristic {
                pairs: MedianPairs::OffDiagonal,
                log_term: LogTerm::N,
                scale: 0.5,
                floor: 0.0,
            });
            let h = bw.from_self_distances(n, &full).unwrap();
            let want = 0.5 * med_off / (n as f64).ln();
            assert!((h - want).abs() <= 1e-12 * (1.0 + h), "n={n}");
        }
    }

    #[test]
    fn bad_bandwidths_are_errors() {
        assert!(matches!(
            Bandwidth::fixed(0.0),
            Err(KernelError::NonPositiveBandwidth { .. })
        ));
        assert!(Bandwidth::fixed(f64::NAN).is_err());
        let one: Vec<f64> = vec![0.0];
        assert!(matches!(
            Bandwidth::median().from_self_distances(1, &one),
            Err(KernelError::TooFewParticles { n: 1, .. })
        ));
        // Coincident particles give a zero median: an error unless floored.
        let zeros = vec![0.0f64; 9];
        assert!(matches!(
            Bandwidth::median().from_self_distances(3, &zeros),
            Err(KernelError::NonPositiveBandwidth { .. })
        ));
        let floored = Bandwidth::Median(MedianHeuristic {
            floor: 1e-3,
            ..Default::default()
        });
        assert_eq!(floored.from_self_distances(3, &zeros).unwrap(), 1e-3);
    }
}
