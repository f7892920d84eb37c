//! MLP architectures and their flat parameter layout.

use candle_core::Tensor;

use crate::error::{NnError, Result};
use crate::init::Init;

/// A pointwise nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    Identity,
    Tanh,
    Relu,
}

impl Activation {
    /// Applies the activation.
    pub fn apply(&self, x: &Tensor) -> Result<Tensor> {
        Ok(match self {
            Activation::Identity => x.clone(),
            Activation::Tanh => x.tanh()?,
            Activation::Relu => x.relu()?,
        })
    }
}

/// How a layer's biases start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BiasInit {
    /// Every bias equal to the value (CleanRL's 0).
    Constant(f64),
    /// `U(-1/sqrt(fan_in), 1/sqrt(fan_in))`, drawn after the layer's weights
    /// (PyTorch's `nn.Linear` default; Lillicrap et al. 2016's DDPG). Unlike
    /// zero biases it breaks the positive homogeneity of a ReLU network at the
    /// origin: with zero biases `f(c s) = c f(s)` for `c > 0`, so inputs near 0
    /// map to outputs whose direction depends only on the input's direction.
    FanInUniform,
}

/// An MLP: `input -> hidden[0] -> ... -> output`, with `activation` after every
/// hidden layer and `output_activation` after the last, plus `extra` free
/// parameters appended to every particle's flat vector (e.g. a state-independent
/// log-std), initialised to `extra_init`.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpSpec {
    pub input: usize,
    pub hidden: Vec<usize>,
    pub output: usize,
    pub activation: Activation,
    pub output_activation: Activation,
    /// Initialisation of the hidden layers' weights.
    pub hidden_init: Init,
    /// Initialisation of the output layer's weights.
    pub output_init: Init,
    /// Initialisation of every layer's biases.
    pub bias_init: BiasInit,
    /// Free parameters after the MLP's (not used by the forward pass).
    pub extra: usize,
    /// Their initial value.
    pub extra_init: f64,
}

impl MlpSpec {
    /// An MLP with tanh hidden layers, CleanRL's orthogonal initialisation
    /// (gain sqrt(2) hidden, 1 at the output), zero biases and no extra parameters.
    pub fn new(input: usize, hidden: &[usize], output: usize) -> Self {
        Self {
            input,
            hidden: hidden.to_vec(),
            output,
            activation: Activation::Tanh,
            output_activation: Activation::Identity,
            hidden_init: Init::Orthogonal {
                gain: std::f64::consts::SQRT_2,
            },
            output_init: Init::Orthogonal { gain: 1.0 },
            bias_init: BiasInit::Constant(0.0),
            extra: 0,
            extra_init: 0.0,
        }
    }

    /// Sets the hidden activation.
    pub fn activation(mut self, a: Activation) -> Self {
        self.activation = a;
        self
    }

    /// Sets the output activation.
    pub fn output_activation(mut self, a: Activation) -> Self {
        self.output_activation = a;
        self
    }

    /// Sets the hidden and output weight initialisations.
    pub fn init(mut self, hidden: Init, output: Init) -> Self {
        self.hidden_init = hidden;
        self.output_init = output;
        self
    }

    /// Sets the biases' initialisation.
    pub fn bias_init(mut self, b: BiasInit) -> Self {
        self.bias_init = b;
        self
    }

    /// Appends `n` free parameters initialised to `value`.
    pub fn extra(mut self, n: usize, value: f64) -> Self {
        self.extra = n;
        self.extra_init = value;
        self
    }

    /// Validates the spec and computes its layout.
    pub fn layout(&self) -> Result<Layout> {
        if self.input == 0 || self.output == 0 || self.hidden.contains(&0) {
            return Err(NnError::InvalidParam {
                name: "MlpSpec",
                reason: format!(
                    "all widths must be positive (input {}, hidden {:?}, output {})",
                    self.input, self.hidden, self.output
                ),
            });
        }
        self.hidden_init.check()?;
        self.output_init.check()?;
        let bias_finite = match self.bias_init {
            BiasInit::Constant(b) => b.is_finite(),
            BiasInit::FanInUniform => true,
        };
        if !bias_finite || !self.extra_init.is_finite() {
            return Err(NnError::InvalidParam {
                name: "MlpSpec",
                reason: "bias_init and extra_init must be finite".into(),
            });
        }
        let mut widths = vec![self.input];
        widths.extend(&self.hidden);
        widths.push(self.output);
        let mut layers = Vec::with_capacity(widths.len() - 1);
        let mut off = 0;
        for w in widths.windows(2) {
            let (fan_in, fan_out) = (w[0], w[1]);
            layers.push(LayerLayout {
                weight: off,
                bias: off + fan_in * fan_out,
                fan_in,
                fan_out,
            });
            off += fan_in * fan_out + fan_out;
        }
        Ok(Layout {
            layers,
            extra: off,
            extra_len: self.extra,
            len: off + self.extra,
        })
    }
}

/// Where one layer's parameters sit in the flat vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayerLayout {
    /// Offset of the `[fan_in, fan_out]` row-major weight.
    pub weight: usize,
    /// Offset of the `[fan_out]` bias.
    pub bias: usize,
    pub fan_in: usize,
    pub fan_out: usize,
}

/// The flat layout of one particle's parameters: layer by layer weight then
/// bias, then the extra parameters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    pub layers: Vec<LayerLayout>,
    /// Offset of the extra parameters.
    pub extra: usize,
    /// Number of extra parameters.
    pub extra_len: usize,
    /// Parameters per particle, `P`.
    pub len: usize,
}
