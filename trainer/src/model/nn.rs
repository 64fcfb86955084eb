//! Building blocks: MLPs, parameter-free layer norm, deterministic initialisation of a `VarMap`.

use candle_core::{D, Tensor};
use candle_nn::{Module, VarBuilder, VarMap};

use super::ModelError;
use super::config::Activation;
use super::rng::Rng;

/// A linear layer `y = x W^T + b` over the last dimension (weight `[out, in]`, bias `[out]`, named as
/// candle-nn's). The input's leading dimensions are flattened into one product, and the bias is added by
/// [`fused::add_bias`](super::fused::add_bias).
#[derive(Debug, Clone)]
pub struct Linear {
    weight: Tensor,
    bias: Tensor,
}

impl Module for Linear {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        super::fused::add_bias(&self.product(x)?, &self.bias)
    }
}

impl Linear {
    /// `x W^T` without the bias: [..., in] -> [..., out], the leading dimensions flattened into one
    /// matrix product.
    pub fn product(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let rank = x.rank();
        if rank <= 2 {
            return x.matmul(&self.weight.t()?);
        }
        let mut out = x.dims().to_vec();
        out[rank - 1] = self.weight.dims()[0];
        x.flatten_to(rank - 2)?
            .matmul(&self.weight.t()?)?
            .reshape(out)
    }

    /// The bias [out].
    pub fn bias(&self) -> &Tensor {
        &self.bias
    }

    /// `activation(x W^T + b)`, the bias and the activation fused in one pass.
    pub fn forward_activated(
        &self,
        x: &Tensor,
        activation: Activation,
    ) -> candle_core::Result<Tensor> {
        let y = self.product(x)?;
        match activation {
            Activation::Gelu => super::fused::bias_gelu(&y, &self.bias),
            Activation::Relu => super::fused::bias_relu(&y, &self.bias),
        }
    }

    /// The layer restricted to outputs `start..start + len` (views of the same weights, so gradients
    /// reach them).
    pub fn rows(&self, start: usize, len: usize) -> candle_core::Result<Linear> {
        Ok(Linear {
            weight: self.weight.narrow(0, start, len)?,
            bias: self.bias.narrow(0, start, len)?,
        })
    }
}

/// A [`Linear`] layer `in -> out` created as zeros: [`init_vars`] sets every value afterwards (cheaper
/// than drawing candle's default initialisation first).
pub fn linear(inp: usize, out: usize, vb: VarBuilder) -> candle_core::Result<Linear> {
    let weight = vb.get_with_hints((out, inp), "weight", candle_nn::Init::Const(0.0))?;
    let bias = vb.get_with_hints(out, "bias", candle_nn::Init::Const(0.0))?;
    Ok(Linear { weight, bias })
}

/// An embedding table `[n, d]` created as zeros (see [`linear`]).
pub fn embedding(n: usize, d: usize, vb: VarBuilder) -> candle_core::Result<candle_nn::Embedding> {
    let e = vb.get_with_hints((n, d), "embeddings", candle_nn::Init::Const(0.0))?;
    Ok(candle_nn::Embedding::new(e, d))
}

/// Point-wise MLP with GELU (or another [`Activation`]) between layers (none after the last).
#[derive(Debug, Clone)]
pub struct Mlp {
    layers: Vec<Linear>,
    activation: Activation,
}

impl Mlp {
    /// Layers of widths `widths[0] -> widths[1] -> ...`, named `prefix.0`, `prefix.1`, ..., GELU between.
    pub fn new(widths: &[usize], vb: VarBuilder) -> Result<Mlp, ModelError> {
        Mlp::with_activation(widths, Activation::Gelu, vb)
    }

    /// The same with `activation` between the layers.
    pub fn with_activation(
        widths: &[usize],
        activation: Activation,
        vb: VarBuilder,
    ) -> Result<Mlp, ModelError> {
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(i, w)| linear(w[0], w[1], vb.pp(i.to_string())))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Mlp { layers, activation })
    }
}

impl Module for Mlp {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let mut h = x.clone();
        for (i, l) in self.layers.iter().enumerate() {
            h = if i + 1 < self.layers.len() {
                l.forward_activated(&h, self.activation)?
            } else {
                l.forward(&h)?
            };
        }
        Ok(h)
    }
}

/// Layer norm over the last dimension without learned scale or shift (adaLN supplies them), composed from
/// candle tensor ops: other devices use it, and it is the fused kernel's reference
/// ([`fused::layer_norm_modulate`](super::fused::layer_norm_modulate)).
pub fn layer_norm_composed(x: &Tensor, eps: f64) -> candle_core::Result<Tensor> {
    let mean = x.mean_keepdim(D::Minus1)?;
    let xc = x.broadcast_sub(&mean)?;
    let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
    xc.broadcast_div(&(var + eps)?.sqrt()?)
}

/// Which initialisation a parameter gets, by name.
fn rule(name: &str) -> Init {
    if name.ends_with(".bias") {
        Init::Zeros
    } else if name.contains(".ada.") || name.starts_with("final.out.") {
        // adaLN-Zero (DiT, Peebles & Xie 2023): modulations and the output layer start at zero, so every
        // block starts as the identity.
        Init::Zeros
    } else if name.ends_with(".embeddings") {
        Init::Normal(0.02)
    } else {
        Init::Xavier
    }
}

enum Init {
    Zeros,
    Normal(f64),
    Xavier,
}

/// Overwrites every variable of `varmap` (in name order) from a seeded generator, so that a seed gives the
/// same model on every run and backend: biases and adaLN-Zero layers 0, embedding tables N(0, 0.02),
/// weights Xavier-uniform.
pub fn init_vars(varmap: &VarMap, seed: u64) -> Result<(), ModelError> {
    let mut rng = Rng::derive(seed, 1);
    let data = varmap.data().lock().map_err(|_| ModelError::Poisoned)?;
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let shape = var.shape().clone();
        let n = shape.elem_count();
        let values: Vec<f32> = match rule(name) {
            Init::Zeros => vec![0.0; n],
            Init::Normal(std) => (0..n).map(|_| (rng.normal() * std) as f32).collect(),
            Init::Xavier => {
                let dims = shape.dims();
                let (fan_out, fan_in) = match dims {
                    [o, i] => (*o, *i),
                    _ => (n, 1),
                };
                let a = (6.0 / (fan_in + fan_out) as f64).sqrt();
                (0..n)
                    .map(|_| ((rng.uniform() * 2.0 - 1.0) * a) as f32)
                    .collect()
            }
        };
        var.set(&Tensor::from_vec(values, shape, var.device())?)?;
    }
    Ok(())
}

/// Variables of `varmap` sorted by name.
pub fn sorted_vars(varmap: &VarMap) -> Result<Vec<(String, candle_core::Var)>, ModelError> {
    let data = varmap.data().lock().map_err(|_| ModelError::Poisoned)?;
    let mut v: Vec<(String, candle_core::Var)> =
        data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(v)
}
