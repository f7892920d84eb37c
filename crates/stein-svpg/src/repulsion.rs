//! The interaction between particles, behind the [`Repulsion`] trait.
//!
//! SVPG needs, for the particles' flat policy parameters `theta` (`[n, P]`), the
//! kernel matrix `k_ij = k(theta_j, theta_i)` that weights the driving term and
//! the repulsive term `sum_j grad_{theta_j} k(theta_j, theta_i)` (`[n, P]`).
//! [`KernelRepulsion`] gets both in closed form from a stein-kernels [`Kernel`]
//! (the RBF by default); a kernel between policies that is estimated from
//! behaviour (SIDP's JS kernel) implements the trait with its estimate, for which
//! it is given the iteration's rollout.

use candle_core::{DType, Tensor};
use stein_kernels::{Kernel, Rbf};
use stein_nn::Checkpoint;
use stein_pg::Rollout;

use crate::error::{Result, SvpgError};

/// What a repulsion is given: the particles' flat policy parameters (never the
/// critics') and, during training, the rollout they were just evaluated on.
#[derive(Debug, Clone, Copy)]
pub struct RepulsionInput<'a> {
    /// `[n, P]` policy parameters, detached.
    pub policy_params: &'a Tensor,
    /// The iteration's rollout (`None` outside training, e.g. in tests).
    pub rollout: Option<&'a Rollout>,
}

/// The kernel's matrices on the particles.
#[derive(Debug, Clone)]
pub struct RepulsionTerms {
    /// `[n, n]`: `gram[i][j] = k(theta_j, theta_i)`.
    pub gram: Tensor,
    /// `[n, P]`: `sum_j grad_{theta_j} k(theta_j, theta_i)` (not divided by `n`).
    pub repulsion: Tensor,
    /// The bandwidth used (NaN where it means nothing).
    pub bandwidth: f64,
    /// Mean off-diagonal kernel value (near 1: particles collapsed; near 0: far
    /// apart).
    pub mean_kernel: f64,
}

/// Kernel matrix and repulsive term of policy particles (see the module docs).
pub trait Repulsion {
    /// A short name for reports.
    fn name(&self) -> &'static str;
    /// The kernel terms of the particles in `input`.
    fn terms(&mut self, input: &RepulsionInput<'_>) -> Result<RepulsionTerms>;
    /// Adds whatever the repulsion learns between iterations (an estimated
    /// kernel's networks) to an SVPG checkpoint; closed-form kernels hold none.
    fn save_state(&self, _checkpoint: &mut Checkpoint) -> Result<()> {
        Ok(())
    }
    /// Restores what [`Repulsion::save_state`] wrote.
    fn load_state(&mut self, _checkpoint: &Checkpoint) -> Result<()> {
        Ok(())
    }
}

/// A closed-form stein-kernels [`Kernel`] on the flattened policy parameters.
#[derive(Debug, Clone)]
pub struct KernelRepulsion<K: Kernel = Rbf> {
    kernel: K,
}

impl<K: Kernel> KernelRepulsion<K> {
    pub fn new(kernel: K) -> Self {
        Self { kernel }
    }

    pub fn kernel(&self) -> &K {
        &self.kernel
    }
}

impl<K: Kernel> Repulsion for KernelRepulsion<K> {
    fn name(&self) -> &'static str {
        self.kernel.name()
    }

    fn terms(&mut self, input: &RepulsionInput<'_>) -> Result<RepulsionTerms> {
        let x = check_particles(input.policy_params)?;
        let km = self.kernel.evaluate(&x)?;
        Ok(RepulsionTerms {
            gram: km.gram,
            repulsion: km.repulsion,
            bandwidth: km.bandwidth.first().copied().unwrap_or(f64::NAN),
            mean_kernel: km.mean_value.first().copied().unwrap_or(0.0),
        })
    }
}

/// The "zero kernel": `k_ij = 1` if `i == j` else 0, no repulsion. With it SVPG
/// is independent gradient ascent on `grad J / (n alpha)` (a test and an
/// ablation).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoInteraction;

impl Repulsion for NoInteraction {
    fn name(&self) -> &'static str {
        "none"
    }

    fn terms(&mut self, input: &RepulsionInput<'_>) -> Result<RepulsionTerms> {
        let x = check_particles(input.policy_params)?;
        let n = x.dim(0)?;
        Ok(RepulsionTerms {
            gram: Tensor::eye(n, x.dtype(), x.device())?,
            repulsion: x.zeros_like()?,
            bandwidth: f64::NAN,
            mean_kernel: 0.0,
        })
    }
}

fn check_particles(x: &Tensor) -> Result<Tensor> {
    if x.rank() != 2 || x.dim(0)? == 0 {
        return Err(SvpgError::Shape {
            context: "Repulsion (policy parameters)",
            expected: "[n, P] with n >= 1".into(),
            got: format!("{:?}", x.dims()),
        });
    }
    match x.dtype() {
        DType::F32 | DType::F64 => Ok(x.detach()),
        d => Err(SvpgError::InvalidParam {
            name: "policy_params",
            reason: format!("dtype {d:?} (use f32 or f64)"),
        }),
    }
}
