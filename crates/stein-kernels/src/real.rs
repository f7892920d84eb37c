//! Host-side floating point for the kernels' fused loops (f32 and f64), and the
//! conversion of candle tensors to and from flat host buffers.

use crate::error::{KernelError, Result};
use candle_core::{DType, Device, Tensor, WithDType};

/// The float types the kernels compute in.
pub trait Real: WithDType + num_like::Float {}
impl Real for f32 {}
impl Real for f64 {}

/// The few transcendental functions the kernels need, for f32 and f64.
pub mod num_like {
    pub trait Float: Copy {
        fn exp(self) -> Self;
        fn powf(self, p: Self) -> Self;
        fn is_finite(self) -> bool;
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
