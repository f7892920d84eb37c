//! Scores `grad log p(x)` on batches of points, and log densities written with
//! candle ops whose score comes from autodiff.

use crate::error::{check_finite, OpsError, Result};
use candle_core::{Tensor, Var};

/// `grad_x log p(x)` at a batch of points `[n, d]`, returning `[n, d]`.
pub trait Score {
    fn score(&self, x: &Tensor) -> Result<Tensor>;
}

/// A log density (up to a constant) written with candle ops: `[n, d] -> [n]`.
/// Every `LogDensity` is a [`Score`] through autodiff.
pub trait LogDensity {
    /// Dimension `d` of a point.
    fn dim(&self) -> usize;
    /// `log p(x_i)` for each row of `x`, as a differentiable candle expression.
    fn log_prob(&self, x: &Tensor) -> candle_core::Result<Tensor>;
}

/// Checks that `x` is `[n, dim]`.
pub fn check_points(x: &Tensor, dim: usize, what: &'static str) -> Result<()> {
    match *x.dims() {
        [_, d] if d == dim => Ok(()),
        _ => Err(OpsError::Shape {
            what,
            expected: format!("[n, {dim}]"),
            got: x.dims().to_vec(),
        }),
    }
}

/// The score of a log density by reverse-mode autodiff: the gradient of
/// `sum_i log p(x_i)` with respect to `x` (rows are independent).
pub fn autodiff_score<L: LogDensity + ?Sized>(target: &L, x: &Tensor) -> Result<Tensor> {
    check_points(x, target.dim(), "points")?;
    let var = Var::from_tensor(&x.detach())?;
    let logp = target.log_prob(var.as_tensor())?;
    check_finite(&logp, "log density")?;
    let grads = logp.sum_all()?.backward()?;
    let g = grads
        .get(var.as_tensor())
        .ok_or_else(|| OpsError::Data("log density does not depend on its input".into()))?
        .clone();
    check_finite(&g, "score")?;
    Ok(g)
}

impl<L: LogDensity + ?Sized> Score for L {
    fn score(&self, x: &Tensor) -> Result<Tensor> {
        autodiff_score(self, x)
    }
}
