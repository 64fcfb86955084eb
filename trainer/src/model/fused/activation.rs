//! A linear layer's bias followed by the tanh-approximated GELU or ReLU, `f(x + b)`, each direction one
//! pass over the data.

use candle_core::{CpuStorage, CustomOp2, CustomOp3, Layout, Shape, Tensor};

use super::bias::{column_sum, map_rows, map_rows_grad};
use super::{check_len, f32_slices, fused_here};

/// sqrt(2 / pi), the tanh-GELU's scale.
const GELU_C: f32 = 0.797_884_6;
/// The tanh-GELU's cubic coefficient.
const GELU_A: f32 = 0.044_715;

/// e^x for x clamped to [-87, 88], within about 2 ulp, in plain arithmetic that the compiler turns into
/// vector instructions (the libm call it replaces cannot be vectorized): x = n ln 2 + r with |r| <= ln 2 / 2,
/// e^r by its degree-7 Taylor polynomial, 2^n from the exponent bits.
#[inline(always)]
fn exp_approx(x: f32) -> f32 {
    const LOG2_E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split in two (Cody and Waite), so n * LN2_HI is exact.
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // 1.5 * 2^23: adding and subtracting it rounds to the nearest integer.
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let n = (x * LOG2_E + ROUND) - ROUND;
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0
                    + r * (1.0 / 24.0
                        + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r * (1.0 / 5040.0)))))));
    p * f32::from_bits(((n as i32 + 127) << 23) as u32)
}

/// tanh(u) = 1 - 2 / (e^(2u) + 1), within 2e-7 of the exact tanh (1.8e-7 over [-10, 10] in f32).
#[inline(always)]
fn tanh_approx(u: f32) -> f32 {
    1.0 - 2.0 / (exp_approx(2.0 * u) + 1.0)
}

#[inline(always)]
fn gelu_value(x: f32) -> f32 {
    0.5 * x * (1.0 + tanh_approx(GELU_C * (x + GELU_A * x * x * x)))
}

#[inline(always)]
fn gelu_derivative(x: f32) -> f32 {
    let t = tanh_approx(GELU_C * (x + GELU_A * x * x * x));
    0.5 * (1.0 + t) + 0.5 * x * (1.0 - t * t) * GELU_C * (1.0 + 3.0 * GELU_A * x * x)
}

/// An element-wise f32 activation after a bias.
#[derive(Clone, Copy)]
enum Activation {
    /// The tanh-approximated GELU.
    Gelu,
    /// ReLU, with gradient 1 at 0 as candle's.
    Relu,
}

impl Activation {
    fn forward_op(self) -> &'static str {
        match self {
            Activation::Gelu => "fused-bias-gelu",
            Activation::Relu => "fused-bias-relu",
        }
    }

    fn backward_op(self) -> &'static str {
        match self {
            Activation::Gelu => "fused-bias-gelu-grad",
            Activation::Relu => "fused-bias-relu-grad",
        }
    }
}

/// `f(x + bias)`, the bias broadcast over the rows of the last dimension.
struct BiasActivation(Activation);

impl CustomOp2 for BiasActivation {
    fn name(&self) -> &'static str {
        self.0.forward_op()
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let op = self.name();
        let [x, bias] = f32_slices(op, [(s1, l1), (s2, l2)])?;
        let cols = l1.dims().last().copied().unwrap_or(1);
        check_len(op, "the bias", bias.len(), cols)?;
        let y = match self.0 {
            Activation::Gelu => map_rows(x, bias, cols, gelu_value),
            Activation::Relu => map_rows(x, bias, cols, |v| v.max(0.0)),
        };
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        bias: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let dz = x.apply_op3_no_bwd(bias, &grad.contiguous()?, &BiasActivationGrad(self.0))?;
        let db = column_sum(&dz)?.reshape(bias.shape())?;
        Ok((Some(dz), Some(db)))
    }
}

/// The gradient of [`BiasActivation`] with respect to x (and, summed over the rows, the bias), from
/// (x, bias, output gradient).
struct BiasActivationGrad(Activation);

impl CustomOp3 for BiasActivationGrad {
    fn name(&self) -> &'static str {
        self.0.backward_op()
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let op = self.name();
        let [x, bias, g] = f32_slices(op, [(s1, l1), (s2, l2), (s3, l3)])?;
        let cols = l1.dims().last().copied().unwrap_or(1);
        check_len(op, "the bias", bias.len(), cols)?;
        check_len(op, "the gradient", g.len(), x.len())?;
        let dz = match self.0 {
            Activation::Gelu => map_rows_grad(x, bias, g, cols, |z, g| g * gelu_derivative(z)),
            Activation::Relu => {
                map_rows_grad(x, bias, g, cols, |z, g| if z >= 0.0 { g } else { 0.0 })
            }
        };
        Ok((CpuStorage::F32(dz), l1.shape().clone()))
    }
}

fn bias_activation(
    x: &Tensor,
    bias: &Tensor,
    activation: Activation,
    composed: fn(&Tensor) -> candle_core::Result<Tensor>,
) -> candle_core::Result<Tensor> {
    if fused_here(x) {
        x.contiguous()?
            .apply_op2(&bias.contiguous()?, BiasActivation(activation))
    } else {
        composed(&x.broadcast_add(bias)?)
    }
}

/// `gelu(x + bias)` (candle's tanh-approximated `gelu`) with `bias` [C] broadcast over the rows of `x`
/// [..., C], fused on CPU for f32 tensors.
pub fn bias_gelu(x: &Tensor, bias: &Tensor) -> candle_core::Result<Tensor> {
    bias_activation(x, bias, Activation::Gelu, Tensor::gelu)
}

/// `relu(x + bias)` (gradient 1 at 0, as candle's), fused on CPU for f32 tensors.
pub fn bias_relu(x: &Tensor, bias: &Tensor) -> candle_core::Result<Tensor> {
    bias_activation(x, bias, Activation::Relu, Tensor::relu)
}

#[cfg(test)]
mod tests {
    use super::{exp_approx, tanh_approx};

    /// The approximations against f64's `exp` and `tanh` over a dense grid of their ranges.
    #[test]
    fn exp_and_tanh_approximations_are_within_their_stated_error() {
        for i in 0..=350_000 {
            let x = (-87.0 + i as f64 * 0.0005).min(88.0) as f32;
            let want = (x as f64).exp();
            let ulp = (want as f32).to_bits();
            let step = (f32::from_bits(ulp + 1) - want as f32) as f64;
            let err = (exp_approx(x) as f64 - want).abs() / step;
            assert!(err <= 2.0, "e^{x}: {} ulp", err);
        }
        for i in 0..=200_000 {
            let u = (-10.0 + i as f64 * 1e-4) as f32;
            let err = (tanh_approx(u) as f64 - (u as f64).tanh()).abs();
            assert!(err < 2e-7, "tanh({u}): error {err}");
        }
    }
}
