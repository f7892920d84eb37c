//! Particle ensembles: `n` MLPs of one architecture as one `[n, P]` parameter
//! tensor.
//!
//! Every layer's weights are `narrow`/`reshape` views of the flat rows, and the
//! forward pass is a batched matmul over the particle dimension, so the backward
//! of any loss summed over particles gives every particle's gradient as a row of
//! the `[n, P]` gradient. A single network is an ensemble with `n = 1`.

use candle_core::{CpuStorage, DType, Device, Storage, Tensor, Var, D};
use rand::Rng;

use crate::error::{NnError, Result};
use crate::fused::{dense_layers, forward_all, Dense, ForwardTape, InferBuffers, KeptTape, MlpOp};
use crate::init::Init;
use crate::mlp::{BiasInit, Layout, MlpSpec};

/// `n` networks of one architecture (see the module docs).
#[derive(Debug, Clone)]
pub struct Ensemble {
    spec: MlpSpec,
    layout: Layout,
    /// The layers as the fused forward runs them.
    dense: Vec<Dense>,
    n: usize,
    params: Var,
    /// The last complete [`ForwardTape`] handed to [`Ensemble::keep_tape`].
    kept: KeptTape,
}

impl Ensemble {
    /// `n` networks, particle after particle drawn from `rng` as the spec's
    /// initialisation says.
    pub fn new<R: Rng + ?Sized>(
        spec: MlpSpec,
        n: usize,
        rng: &mut R,
        device: &Device,
    ) -> Result<Self> {
        let layout = spec.layout()?;
        let mut flat = Vec::with_capacity(n * layout.len);
        for _ in 0..n {
            let last = layout.layers.len() - 1;
            for (l, layer) in layout.layers.iter().enumerate() {
                let init = if l == last {
                    spec.output_init
                } else {
                    spec.hidden_init
                };
                flat.extend(init.sample(layer.fan_in, layer.fan_out, rng));
                match spec.bias_init {
                    BiasInit::Constant(b) => {
                        flat.extend(std::iter::repeat_n(b as f32, layer.fan_out))
                    }
                    BiasInit::FanInUniform => {
                        let b = 1.0 / (layer.fan_in.max(1) as f64).sqrt();
                        flat.extend(Init::Uniform { bound: b }.sample(1, layer.fan_out, rng))
                    }
                }
            }
            flat.extend(std::iter::repeat_n(spec.extra_init as f32, spec.extra));
        }
        Self::from_flat(spec, n, &flat, device)
    }

    /// `n` networks with the given flat parameters `[n * P]` (particle-major).
    pub fn from_flat(spec: MlpSpec, n: usize, flat: &[f32], device: &Device) -> Result<Self> {
        let layout = spec.layout()?;
        if n == 0 {
            return Err(NnError::InvalidParam {
                name: "n",
                reason: "an ensemble needs at least one particle".into(),
            });
        }
        if flat.len() != n * layout.len {
            return Err(NnError::Shape {
                context: "Ensemble::from_flat",
                expected: format!("{} = {n} x {}", n * layout.len, layout.len),
                got: flat.len().to_string(),
            });
        }
        check_finite(flat, "Ensemble::from_flat")?;
        let t = Tensor::from_slice(flat, (n, layout.len), device)?;
        Ok(Self {
            dense: dense_layers(&spec, &layout),
            spec,
            layout,
            n,
            params: Var::from_tensor(&t)?,
            kept: KeptTape::default(),
        })
    }

    /// The architecture.
    pub fn spec(&self) -> &MlpSpec {
        &self.spec
    }

    /// The flat layout of one particle.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Number of particles `n`.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Parameters per particle `P`.
    pub fn num_params(&self) -> usize {
        self.layout.len
    }

    /// The `[n, P]` parameter variable (its gradient is the per-particle gradient).
    pub fn var(&self) -> &Var {
        &self.params
    }

    /// The `[n, P]` parameters as a tensor that tracks gradients.
    pub fn params(&self) -> &Tensor {
        self.params.as_tensor()
    }

    /// The device the parameters live on.
    pub fn device(&self) -> &Device {
        self.params.device()
    }

    /// Forward pass on `x` `[n, B, input]`, giving `[n, B, output]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.forward_with(self.params(), x)
    }

    /// Forward pass on the same `x` `[B, input]` for every particle, giving
    /// `[n, B, output]`.
    pub fn forward_shared(&self, x: &Tensor) -> Result<Tensor> {
        let x = x
            .unsqueeze(0)?
            .broadcast_as((self.n, x.dim(0)?, x.dim(1)?))?
            .contiguous()?;
        self.forward(&x)
    }

    /// Forward pass with other parameters `[n, P]` (e.g. perturbed particles), so
    /// gradients flow into whatever `params` depends on.
    pub fn forward_with(&self, params: &Tensor, x: &Tensor) -> Result<Tensor> {
        let n = self.n;
        if params.dims() != [n, self.layout.len] {
            return Err(NnError::Shape {
                context: "Ensemble::forward_with (params)",
                expected: format!("[{n}, {}]", self.layout.len),
                got: format!("{:?}", params.dims()),
            });
        }
        match x.dims() {
            [xn, _, xi] if *xn == n && *xi == self.spec.input => {}
            d => {
                return Err(NnError::Shape {
                    context: "Ensemble::forward (input)",
                    expected: format!("[{n}, B, {}]", self.spec.input),
                    got: format!("{d:?}"),
                })
            }
        }
        if params.dtype() == DType::F32 && x.dtype() == DType::F32 && x.device().is_cpu() {
            let op = MlpOp::new(
                self.dense.clone(),
                n,
                x.dim(1)?,
                self.layout.len,
                Some(self.kept.clone()),
            );
            return Ok(x.contiguous()?.apply_op2(&params.contiguous()?, op)?);
        }
        self.forward_unfused(params, x)
    }

    /// The forward of [`Ensemble::forward_with`] as a chain of candle ops (batched
    /// matmul, bias, activation): what runs off the CPU or for other dtypes, and
    /// the reference the fused op is tested against.
    pub fn forward_unfused(&self, params: &Tensor, x: &Tensor) -> Result<Tensor> {
        let n = self.n;
        let last = self.layout.layers.len() - 1;
        let mut h = x.clone();
        for (l, layer) in self.layout.layers.iter().enumerate() {
            let w = params
                .narrow(1, layer.weight, layer.fan_in * layer.fan_out)?
                .reshape((n, layer.fan_in, layer.fan_out))?;
            let b = params
                .narrow(1, layer.bias, layer.fan_out)?
                .reshape((n, 1, layer.fan_out))?;
            h = h.matmul(&w)?.broadcast_add(&b)?;
            let act = if l == last {
                self.spec.output_activation
            } else {
                self.spec.activation
            };
            h = act.apply(&h)?;
        }
        Ok(h)
    }

    /// The forward without autograd on plain buffers: `x` is `[n, rows, input]`
    /// particle-major, the result `[n, rows, output]` lives in `bufs` (reused
    /// across calls, so a rollout's steps allocate nothing once warm). Every
    /// particle's layers run as one task on the current rayon pool, each GEMM on
    /// one thread, so the result is the same for any thread count, and the same
    /// bits as [`Ensemble::forward`]'s.
    pub fn infer<'b>(
        &self,
        x: &[f32],
        rows: usize,
        bufs: &'b mut InferBuffers,
    ) -> Result<&'b [f32]> {
        self.check_rows_input(x, rows, "Ensemble::infer")?;
        let (dense, p, n) = (&self.dense, self.layout.len, self.n);
        self.with_host_params(|theta| forward_all(dense, p, theta, x, n, rows, &mut bufs.layers))?;
        Ok(bufs.layers.last().map_or(&[][..], |v| v.as_slice()))
    }

    /// Starts recording a forward of `rows` rows per particle, a block at a
    /// time ([`Ensemble::tape_step`]), with the parameters as they are now.
    /// Handed back complete with [`Ensemble::keep_tape`], the tape lets the
    /// next differentiable forward ([`Ensemble::forward`]) on the same
    /// parameters and the whole recorded input take its layer outputs instead
    /// of computing them: a rollout's acting forwards are then the first half
    /// of the update's forward and backward. The match is checked bit for bit
    /// on parameters and input, so a changed network or another batch simply
    /// computes afresh. Recorded and recomputed outputs agree to rounding (the
    /// GEMMs run on other row blocks).
    pub fn start_tape(&self, rows: usize) -> Result<ForwardTape> {
        let (dense, p, n) = (&self.dense, self.layout.len, self.n);
        self.with_host_params(|theta| ForwardTape::new(dense, p, theta, n, rows))
    }

    /// Records the forward of the next `rows` rows `x` `[n, rows, input]` on
    /// `tape` and gives the network's outputs `[n, rows, output]` (as
    /// [`Ensemble::infer`], with the parameters the tape started from).
    pub fn tape_step<'t>(
        &self,
        tape: &'t mut ForwardTape,
        x: &[f32],
        rows: usize,
    ) -> Result<&'t [f32]> {
        self.check_tape(tape, "Ensemble::tape_step")?;
        self.check_rows_input(x, rows, "Ensemble::tape_step")?;
        if tape.filled() + rows > tape.rows() {
            return Err(NnError::Shape {
                context: "Ensemble::tape_step",
                expected: format!("at most {} more rows", tape.rows() - tape.filled()),
                got: format!("{rows} rows"),
            });
        }
        Ok(tape.step(x, rows))
    }

    /// Keeps a complete tape for the next forward (replacing any kept one).
    pub fn keep_tape(&self, tape: ForwardTape) -> Result<()> {
        self.check_tape(&tape, "Ensemble::keep_tape")?;
        if tape.filled() != tape.rows() {
            return Err(NnError::InvalidParam {
                name: "tape",
                reason: format!("{} of its {} rows recorded", tape.filled(), tape.rows()),
            });
        }
        let mut kept = self.kept.lock().map_err(|_| NnError::InvalidParam {
            name: "tape",
            reason: "the ensemble's kept tape was poisoned by a panic".into(),
        })?;
        *kept = Some(tape);
        Ok(())
    }

    /// Whether a kept tape waits for its forward (it is used up by the first
    /// forward that matches it).
    pub fn has_kept_tape(&self) -> bool {
        self.kept.lock().map(|k| k.is_some()).unwrap_or(false)
    }

    /// That `x` holds `[n, rows, input]` entries.
    fn check_rows_input(&self, x: &[f32], rows: usize, context: &'static str) -> Result<()> {
        let expected = self.n * rows * self.spec.input;
        if x.len() != expected {
            return Err(NnError::Shape {
                context,
                expected: format!("{expected} = {} x {rows} x {}", self.n, self.spec.input),
                got: x.len().to_string(),
            });
        }
        Ok(())
    }

    fn check_tape(&self, tape: &ForwardTape, context: &'static str) -> Result<()> {
        if tape.layers != self.dense || tape.n != self.n || tape.p != self.layout.len {
            return Err(NnError::Shape {
                context,
                expected: format!("a tape of this ensemble ({} particles)", self.n),
                got: format!("{tape:?}"),
            });
        }
        Ok(())
    }

    /// Calls `f` with the flat parameters `[n * P]` as they sit in memory (no
    /// copy, no tensor).
    pub fn with_host_params<T>(&self, f: impl FnOnce(&[f32]) -> T) -> Result<T> {
        let params = self.params.as_tensor();
        let (storage, layout) = params.storage_and_layout();
        match (&*storage, layout.contiguous_offsets()) {
            (Storage::Cpu(CpuStorage::F32(v)), Some((a, b))) => Ok(f(&v[a..b])),
            _ => Err(NnError::InvalidParam {
                name: "Ensemble parameters",
                reason: "host access needs contiguous f32 parameters on the CPU".into(),
            }),
        }
    }

    /// The extra parameters `[n, extra]` (tracking gradients).
    pub fn extra(&self) -> Result<Tensor> {
        self.extra_of(self.params())
    }

    /// The extra parameters of other parameters `[n, P]`.
    pub fn extra_of(&self, params: &Tensor) -> Result<Tensor> {
        if self.layout.extra_len == 0 {
            return Err(NnError::InvalidParam {
                name: "extra",
                reason: "this ensemble's spec has no extra parameters".into(),
            });
        }
        Ok(params.narrow(D::Minus1, self.layout.extra, self.layout.extra_len)?)
    }

    /// All parameters, particle-major `[n * P]`.
    pub fn to_flat(&self) -> Result<Vec<f32>> {
        Ok(self
            .params()
            .flatten_all()?
            .to_dtype(DType::F32)?
            .to_vec1()?)
    }

    /// Replaces all parameters with `flat` `[n * P]`.
    pub fn set_flat(&self, flat: &[f32]) -> Result<()> {
        if flat.len() != self.n * self.layout.len {
            return Err(NnError::Shape {
                context: "Ensemble::set_flat",
                expected: (self.n * self.layout.len).to_string(),
                got: flat.len().to_string(),
            });
        }
        check_finite(flat, "Ensemble::set_flat")?;
        let t = Tensor::from_slice(flat, (self.n, self.layout.len), self.device())?;
        Ok(self.params.set(&t)?)
    }

    /// Replaces all parameters with the `[n, P]` tensor `t`.
    pub fn set_params(&self, t: &Tensor) -> Result<()> {
        if t.dims() != [self.n, self.layout.len] {
            return Err(NnError::Shape {
                context: "Ensemble::set_params",
                expected: format!("[{}, {}]", self.n, self.layout.len),
                got: format!("{:?}", t.dims()),
            });
        }
        Ok(self.params.set(&t.detach())?)
    }

    /// Particle `i`'s flat parameter vector `[P]`.
    pub fn particle(&self, i: usize) -> Result<Vec<f32>> {
        self.check_index(i)?;
        Ok(self.params().get(i)?.to_vec1()?)
    }

    /// Overwrites particle `i`'s flat parameter vector.
    pub fn set_particle(&self, i: usize, values: &[f32]) -> Result<()> {
        self.check_index(i)?;
        if values.len() != self.layout.len {
            return Err(NnError::Shape {
                context: "Ensemble::set_particle",
                expected: self.layout.len.to_string(),
                got: values.len().to_string(),
            });
        }
        let mut flat = self.to_flat()?;
        let p = self.layout.len;
        flat[i * p..(i + 1) * p].copy_from_slice(values);
        self.set_flat(&flat)
    }

    /// Ensemble of the particles `indices` (copies, in that order).
    pub fn select(&self, indices: &[usize]) -> Result<Self> {
        let flat = self.to_flat()?;
        let p = self.layout.len;
        let mut out = Vec::with_capacity(indices.len() * p);
        for &i in indices {
            self.check_index(i)?;
            out.extend_from_slice(&flat[i * p..(i + 1) * p]);
        }
        Self::from_flat(self.spec.clone(), indices.len(), &out, self.device())
    }

    fn check_index(&self, i: usize) -> Result<()> {
        if i < self.n {
            Ok(())
        } else {
            Err(NnError::Index {
                context: "Ensemble particle",
                index: i,
                len: self.n,
            })
        }
    }
}

/// Checks that every value is finite.
pub(crate) fn check_finite(x: &[f32], context: &str) -> Result<()> {
    match x.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(NnError::NonFinite {
            context: format!("{context} (entry {i})"),
        }),
    }
}
