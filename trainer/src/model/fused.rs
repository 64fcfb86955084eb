//! Fused CPU kernels with their own backward pass: the tanh-approximated GELU, ReLU and the parameter-free
//! layer norm of the DiT. candle composes both from a dozen element-wise tensor ops (and as many again in the
//! backward pass, each a fresh allocation); here each direction is one pass over the data. Other devices
//! (CUDA) use candle's composed versions, which compute the same functions.

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp1, CustomOp2, Layout, Shape, Tensor};
use rayon::prelude::*;

/// Elements below which an element-wise kernel stays on the calling thread; above, rayon splits it into
/// pieces of at least this many (each element's result is the same either way).
const PARALLEL_MIN: usize = 1 << 15;

/// sqrt(2 / pi), the tanh-GELU's scale.
const GELU_C: f32 = 0.797_884_6;
/// The tanh-GELU's cubic coefficient.
const GELU_A: f32 = 0.044_715;

fn f32_slice<'a>(
    s: &'a CpuStorage,
    l: &Layout,
    op: &'static str,
) -> candle_core::Result<&'a [f32]> {
    let CpuStorage::F32(v) = s else {
        candle_core::bail!("{op}: expected f32 data, got {:?}", s.dtype())
    };
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => candle_core::bail!("{op}: expected a contiguous tensor"),
    }
}

fn gelu_value(x: f32) -> f32 {
    0.5 * x * (1.0 + (GELU_C * (x + GELU_A * x * x * x)).tanh())
}

fn gelu_derivative(x: f32) -> f32 {
    let t = (GELU_C * (x + GELU_A * x * x * x)).tanh();
    0.5 * (1.0 + t) + 0.5 * x * (1.0 - t * t) * GELU_C * (1.0 + 3.0 * GELU_A * x * x)
}

/// An element-wise f32 activation and its gradient, each one pass over the data on CPU.
#[derive(Clone, Copy)]
struct Activation {
    /// The forward op's name.
    forward_op: &'static str,
    /// The backward op's name.
    backward_op: &'static str,
    /// f(x).
    value: fn(f32) -> f32,
    /// The gradient with respect to x, given x and the output's gradient.
    grad: fn(f32, f32) -> f32,
}

/// The tanh-approximated GELU.
const GELU: Activation = Activation {
    forward_op: "fused-gelu",
    backward_op: "fused-gelu-grad",
    value: gelu_value,
    grad: |x, g| g * gelu_derivative(x),
};

/// ReLU, with gradient 1 at 0 as candle's.
const RELU: Activation = Activation {
    forward_op: "fused-relu",
    backward_op: "fused-relu-grad",
    value: |x| x.max(0.0),
    grad: |x, g| if x >= 0.0 { g } else { 0.0 },
};

impl CustomOp1 for Activation {
    fn name(&self) -> &'static str {
        self.forward_op
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = f32_slice(s, l, self.forward_op)?;
        let f = self.value;
        let y: Vec<f32> = if x.len() < PARALLEL_MIN {
            x.iter().map(|&v| f(v)).collect()
        } else {
            x.par_iter()
                .with_min_len(PARALLEL_MIN)
                .map(|&v| f(v))
                .collect()
        };
        Ok((CpuStorage::F32(y), l.shape().clone()))
    }

    fn bwd(
        &self,
        arg: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        Ok(Some(arg.contiguous()?.apply_op2_no_bwd(
            &grad.contiguous()?,
            &ActivationGrad(*self),
        )?))
    }
}

/// The backward pass of an [`Activation`] (input first, output gradient second).
struct ActivationGrad(Activation);

impl CustomOp2 for ActivationGrad {
    fn name(&self) -> &'static str {
        self.0.backward_op
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let name = self.0.backward_op;
        let (x, g) = (f32_slice(s1, l1, name)?, f32_slice(s2, l2, name)?);
        if x.len() != g.len() {
            candle_core::bail!("{name}: {} values and {} gradients", x.len(), g.len());
        }
        let grad = self.0.grad;
        let out: Vec<f32> = if x.len() < PARALLEL_MIN {
            x.iter().zip(g).map(|(&x, &g)| grad(x, g)).collect()
        } else {
            x.par_iter()
                .zip(g)
                .with_min_len(PARALLEL_MIN)
                .map(|(&x, &g)| grad(x, g))
                .collect()
        };
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }
}

/// The tanh-approximated GELU (candle's `gelu`), fused on CPU for f32 tensors.
pub fn gelu(x: &Tensor) -> candle_core::Result<Tensor> {
    if x.device().is_cpu() && x.dtype() == candle_core::DType::F32 {
        x.contiguous()?.apply_op1(GELU)
    } else {
        x.gelu()
    }
}

/// ReLU, fused on CPU for f32 tensors (gradient 1 at 0, as candle's).
pub fn relu(x: &Tensor) -> candle_core::Result<Tensor> {
    if x.device().is_cpu() && x.dtype() == candle_core::DType::F32 {
        x.contiguous()?.apply_op1(RELU)
    } else {
        x.relu()
    }
}

/// Per-row mean and 1 / sqrt(var + eps) of a row of the last dimension.
fn row_stats(row: &[f32], eps: f32) -> (f32, f32) {
    let n = row.len() as f32;
    let mean = row.iter().sum::<f32>() / n;
    let var = row.iter().map(|&v| (v - mean) * (v - mean)).sum::<f32>() / n;
    (mean, 1.0 / (var + eps).sqrt())
}

struct LayerNorm {
    eps: f32,
}

impl CustomOp1 for LayerNorm {
    fn name(&self) -> &'static str {
        "fused-layer-norm"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = f32_slice(s, l, self.name())?;
        let n = l.dims().last().copied().unwrap_or(1).max(1);
        let mut y = vec![0f32; x.len()];
        for (row, out) in x.chunks(n).zip(y.chunks_mut(n)) {
            let (mean, inv) = row_stats(row, self.eps);
            for (o, &v) in out.iter_mut().zip(row) {
                *o = (v - mean) * inv;
            }
        }
        Ok((CpuStorage::F32(y), l.shape().clone()))
    }

    fn bwd(
        &self,
        arg: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        Ok(Some(arg.contiguous()?.apply_op2_no_bwd(
            &grad.contiguous()?,
            &LayerNormGrad { eps: self.eps },
        )?))
    }
}

/// The layer norm's input gradient: with y = (x - mean) * inv per row,
/// dx = inv * (g - mean(g) - y * mean(g * y)).
struct LayerNormGrad {
    eps: f32,
}

impl CustomOp2 for LayerNormGrad {
    fn name(&self) -> &'static str {
        "fused-layer-norm-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (x, g) = (
            f32_slice(s1, l1, self.name())?,
            f32_slice(s2, l2, self.name())?,
        );
        if x.len() != g.len() {
            candle_core::bail!(
                "{}: {} values and {} gradients",
                self.name(),
                x.len(),
                g.len()
            );
        }
        let n = l1.dims().last().copied().unwrap_or(1).max(1);
        let nf = n as f32;
        let mut dx = vec![0f32; x.len()];
        for ((row, gr), out) in x.chunks(n).zip(g.chunks(n)).zip(dx.chunks_mut(n)) {
            let (mean, inv) = row_stats(row, self.eps);
            let (mut sg, mut sgy) = (0f32, 0f32);
            for (&v, &gv) in row.iter().zip(gr) {
                sg += gv;
                sgy += gv * (v - mean) * inv;
            }
            let (mg, mgy) = (sg / nf, sgy / nf);
            for ((o, &v), &gv) in out.iter_mut().zip(row).zip(gr) {
                *o = inv * (gv - mg - (v - mean) * inv * mgy);
            }
        }
        Ok((CpuStorage::F32(dx), l1.shape().clone()))
    }
}

/// Layer norm over the last dimension without learned scale or shift, fused on CPU for f32 tensors
/// (elsewhere composed from candle ops: the same function).
pub fn layer_norm(x: &Tensor, eps: f64) -> candle_core::Result<Tensor> {
    if x.device().is_cpu() && x.dtype() == candle_core::DType::F32 {
        x.contiguous()?.apply_op1(LayerNorm { eps: eps as f32 })
    } else {
        super::nn::layer_norm_composed(x, eps)
    }
}
