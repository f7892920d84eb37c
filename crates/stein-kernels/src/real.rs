//! Host-side floating point for the kernels' fused loops (f32 and f64), and the
//! conversion of candle tensors to and from flat host buffers.

use crate::error::{KernelError, Result};
use candle_core::{DType, Device, Tensor, WithDType};

/// The float types the kernels compute in.
pub trait Real: WithDType + num_like::Float {
    /// `v <- exp(-v)` over a slice of non-negative values.
    fn neg_exp_in_place(v: &mut [Self]);
    /// The bit pattern of the value rounded to f32: for non-negative values a
    /// monotone (non-decreasing) integer key, which the median's histogram uses.
    fn f32_bits(self) -> u32;
    /// This thread's scratch buffer for large per-call work (taken out, so a
    /// nested call gets a fresh one; `put_scratch` gives it back). Reusing it
    /// saves the page faults of a fresh allocation under glibc's malloc.
    fn take_scratch() -> Vec<Self>;
    fn put_scratch(v: Vec<Self>);
}

thread_local! {
    static SCRATCH_F32: std::cell::Cell<Vec<f32>> = const { std::cell::Cell::new(Vec::new()) };
    static SCRATCH_F64: std::cell::Cell<Vec<f64>> = const { std::cell::Cell::new(Vec::new()) };
}

impl Real for f64 {
    /// A branch-free `exp` (as for f32, with a degree-13 polynomial, about 1 ulp)
    /// that the compiler vectorises; libm's `exp` is a call per element.
    #[inline(always)]
    fn neg_exp_in_place(v: &mut [Self]) {
        v.iter_mut().for_each(|x| *x = exp_f64(-*x));
    }
    #[inline(always)]
    fn f32_bits(self) -> u32 {
        (self as f32).to_bits()
    }
    fn take_scratch() -> Vec<Self> {
        SCRATCH_F64.with(|s| s.take())
    }
    fn put_scratch(v: Vec<Self>) {
        SCRATCH_F64.with(|s| s.set(v))
    }
}

impl Real for f32 {
    /// A branch-free `exp` (Cody-Waite reduction, degree-6 polynomial, about 2 ulp)
    /// that the compiler vectorises; libm's `expf` is a call per element.
    #[inline(always)]
    fn neg_exp_in_place(v: &mut [Self]) {
        v.iter_mut().for_each(|x| *x = exp_f32(-*x));
    }
    #[inline(always)]
    fn f32_bits(self) -> u32 {
        self.to_bits()
    }
    fn take_scratch() -> Vec<Self> {
        SCRATCH_F32.with(|s| s.take())
    }
    fn put_scratch(v: Vec<Self>) {
        SCRATCH_F32.with(|s| s.set(v))
    }
}

/// `exp(x)` for f32, flushing to 0 below `-87.3` (where `exp` underflows anyway).
#[inline(always)]
pub fn exp_f32(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    let underflow = x < -87.3;
    let x = x.clamp(-87.3, 88.0);
    // Round to nearest by adding 1.5 * 2^23: the integer then sits in the low
    // mantissa bits, read without a float-to-int conversion. (`f32::round` is a
    // libm call on baseline x86_64 and a saturating `as i32` blocks vectorising.)
    const ROUND: f32 = 12_582_912.0;
    let shifted = x * LOG2E + ROUND;
    let k = shifted - ROUND;
    let ki = shifted.to_bits() as i32 - ROUND.to_bits() as i32;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // exp(r) on |r| <= ln2 / 2 by its Taylor polynomial (Horner).
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    let scale = f32::from_bits(((ki + 127) as u32) << 23);
    if underflow {
        0.0
    } else {
        p * scale
    }
}

/// `exp(x)` for f64, flushing to 0 below `-708` (where `exp` turns subnormal):
/// `x = k ln 2 + r` with `|r| <= ln 2 / 2` (Cody-Waite, `ln 2` in two parts), then
/// `exp(r)` by its Taylor polynomial to degree 13 (truncation below 2e-17) and
/// `2^k` built in the exponent bits.
#[inline(always)]
pub fn exp_f64(x: f64) -> f64 {
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    // fdlibm's split: LN2_HI has 32 trailing zero bits, so k * LN2_HI is exact.
    const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
    let underflow = x < -708.0;
    let x = x.clamp(-708.0, 709.0);
    // Round to nearest by adding 1.5 * 2^52 (see exp_f32).
    const ROUND: f64 = 6_755_399_441_055_744.0;
    let shifted = x * LOG2E + ROUND;
    let k = shifted - ROUND;
    let ki = shifted.to_bits() as i64 - ROUND.to_bits() as i64;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    const C: [f64; 14] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5_040.0,
        1.0 / 40_320.0,
        1.0 / 362_880.0,
        1.0 / 3_628_800.0,
        1.0 / 39_916_800.0,
        1.0 / 479_001_600.0,
        1.0 / 6_227_020_800.0,
    ];
    let mut p = C[13];
    for c in C[..13].iter().rev() {
        p = p * r + c;
    }
    let scale = f64::from_bits(((ki + 1023) as u64) << 52);
    if underflow {
        0.0
    } else {
        p * scale
    }
}

/// The few transcendental functions the kernels need, for f32 and f64.
pub mod num_like {
    pub trait Float: Copy {
        fn exp(self) -> Self;
        fn powf(self, p: Self) -> Self;
        fn is_finite(self) -> bool;
        /// `self * a + b` with one rounding (a call into libm unless the
        /// `fma` target feature is enabled).
        fn mul_add(self, a: Self, b: Self) -> Self;
    }
    macro_rules! impl_float {
        ($t:ty) => {
            impl Float for $t {
                #[inline]
                fn exp(self) -> Self {
                    <$t>::exp(self)
                }
                #[inline]
                fn powf(self, p: Self) -> Self {
                    <$t>::powf(self, p)
                }
                #[inline]
                fn is_finite(self) -> bool {
                    <$t>::is_finite(self)
                }
                #[inline(always)]
                fn mul_add(self, a: Self, b: Self) -> Self {
                    <$t>::mul_add(self, a, b)
                }
            }
        };
    }
    impl_float!(f32);
    impl_float!(f64);
}

/// A batch of point sets `[b, n, d]` as one flat row-major host buffer.
/// A tensor of rank 2 is read as a batch of one; `batched` remembers which.
#[derive(Debug, Clone)]
pub struct Points<T> {
    pub b: usize,
    pub n: usize,
    pub d: usize,
    pub batched: bool,
    pub data: Vec<T>,
}

impl<T: Real> Points<T> {
    /// Reads `[n, d]` or `[b, n, d]`, rejecting non-finite entries.
    pub fn from_tensor(t: &Tensor, what: &'static str) -> Result<Self> {
        let (b, n, d, batched) = match *t.dims() {
            [n, d] => (1, n, d, false),
            [b, n, d] => (b, n, d, true),
            _ => {
                return Err(KernelError::Shape {
                    what,
                    expected: "[n, d] or [b, n, d]".into(),
                    got: t.dims().to_vec(),
                })
            }
        };
        if d == 0 {
            return Err(KernelError::Shape {
                what,
                expected: "d >= 1".into(),
                got: t.dims().to_vec(),
            });
        }
        let data = t.flatten_all()?.to_vec1::<T>()?;
        if let Some(pos) = data.iter().position(|v| !v.is_finite()) {
            return Err(KernelError::NonFinite {
                what,
                batch: pos / (n * d),
                particle: (pos / d) % n,
            });
        }
        Ok(Points {
            b,
            n,
            d,
            batched,
            data,
        })
    }

    /// The point set of batch element `k`, as `n * d` values.
    pub fn block(&self, k: usize) -> &[T] {
        let len = self.n * self.d;
        &self.data[k * len..(k + 1) * len]
    }
}

/// Builds a tensor `[.., rows, cols]` from a flat host buffer, dropping the
/// batch dimension when the input had none.
pub fn to_tensor<T: Real>(
    data: Vec<T>,
    b: usize,
    rows: usize,
    cols: usize,
    batched: bool,
    device: &Device,
) -> Result<Tensor> {
    let t = if batched {
        Tensor::from_vec(data, (b, rows, cols), device)?
    } else {
        Tensor::from_vec(data, (rows, cols), device)?
    };
    Ok(t)
}

/// Checks that a dtype is one the kernels compute in.
pub fn check_dtype(dtype: DType, what: &'static str) -> Result<()> {
    match dtype {
        DType::F32 | DType::F64 => Ok(()),
        dtype => Err(KernelError::DType { what, dtype }),
    }
}

#[cfg(test)]
mod tests {
    use super::{exp_f32, exp_f64};

    #[test]
    fn fast_exp_f64_matches_libm_within_a_few_ulp() {
        let mut worst = 0.0f64;
        let mut x = -720.0f64;
        while x <= 0.0 {
            let (got, want) = (exp_f64(x), x.exp());
            if x >= -708.0 {
                worst = worst.max(((got - want) / want).abs());
            } else {
                assert!(got <= 1e-307, "exp({x}) = {got}");
            }
            x += 0.000_731;
        }
        assert!(worst < 4.0 * f64::EPSILON, "worst relative error {worst}");
        assert_eq!(exp_f64(0.0), 1.0);
    }

    #[test]
    fn fast_exp_matches_libm_within_a_few_ulp() {
        let mut worst = 0.0f64;
        let mut x = -90.0f32;
        while x <= 0.0 {
            let (got, want) = (exp_f32(x) as f64, (x as f64).exp());
            if want > 1e-37 {
                worst = worst.max(((got - want) / want).abs());
            } else {
                assert!(got <= 2e-37, "exp({x}) = {got}");
            }
            x += 0.001_3;
        }
        assert!(
            worst < 4.0 * f32::EPSILON as f64,
            "worst relative error {worst}"
        );
        assert_eq!(exp_f32(0.0), 1.0);
    }
}
