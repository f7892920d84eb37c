//! Tensors drawn from the caller's seeded RNG (candle's CPU RNG cannot be seeded).

use crate::error::Result;
use candle_core::{DType, Device, Tensor};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Standard normal draws of the given shape, in f64, cast to `dtype`.
pub fn randn(rng: &mut impl Rng, shape: &[usize], dtype: DType, device: &Device) -> Result<Tensor> {
    let count: usize = shape.iter().product();
    let v: Vec<f64> = (0..count).map(|_| StandardNormal.sample(rng)).collect();
    Ok(Tensor::from_vec(v, shape, device)?.to_dtype(dtype)?)
}

/// Normal draws with mean `mean` and standard deviation `std`.
pub fn normal(
    rng: &mut impl Rng,
    shape: &[usize],
    mean: f64,
    std: f64,
    dtype: DType,
    device: &Device,
) -> Result<Tensor> {
    Ok(randn(rng, shape, dtype, device)?.affine(std, mean)?)
}
