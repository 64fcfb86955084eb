//! The attention's softmax over the keys of `scale * scores + bias`, where the additive bias is the
//! structural mask (0 or -1e9) shared by all heads.
//!
//! candle-nn's `softmax_last_dim` is a forward-only op (`apply_op1_no_bwd`): used in training, it cuts the
//! gradient to the queries and keys, so their weights never learn. This op has its backward pass.

use candle_core::{CpuStorage, CustomOp2, D, Layout, Shape, Tensor};

use super::{check_len, f32_slices, for_each_piece, fused_here};

/// `softmax(scale * scores + bias)` over the last dimension: scores [B, H, Q, K], bias [B, 1, Q, K].
struct MaskedSoftmax {
    scale: f32,
}

/// [B, H, Q, K] of the scores, checked against the bias' [B, 1, Q, K].
fn score_dims(op: &'static str, scores: &Layout, bias: &Layout) -> candle_core::Result<[usize; 4]> {
    let dims = scores.dims();
    let [b, h, q, k] = dims else {
        candle_core::bail!("{op}: expected [B, H, Q, K] scores, got {dims:?}")
    };
    let want = [*b, 1, *q, *k];
    if bias.dims() != want {
        candle_core::bail!("{op}: expected a {want:?} bias, got {:?}", bias.dims());
    }
    Ok([*b, *h, *q, *k])
}

impl CustomOp2 for MaskedSoftmax {
    fn name(&self) -> &'static str {
        "fused-masked-softmax"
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
        let [_, h, q, k] = score_dims(op, l1, l2)?;
        let mut y = vec![0f32; x.len()];
        for_each_piece(&mut y, k, |r, out| {
            let (b, qi) = (r / (h * q), r % q);
            let bias_row = &bias[(b * q + qi) * k..(b * q + qi + 1) * k];
            let row = &x[r * k..(r + 1) * k];
            let mut max = f32::NEG_INFINITY;
            for j in 0..k {
                out[j] = self.scale * row[j] + bias_row[j];
                max = max.max(out[j]);
            }
            let mut sum = 0f32;
            for o in out.iter_mut() {
                *o = (*o - max).exp();
                sum += *o;
            }
            let inv = 1.0 / sum;
            for o in out.iter_mut() {
                *o *= inv;
            }
        });
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        _scores: &Tensor,
        _bias: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let dx = res.apply_op2_no_bwd(&grad.contiguous()?, &SoftmaxGrad { scale: self.scale })?;
        Ok((Some(dx), None))
    }
}

/// The softmax's input gradient from its output y and the output gradient g, per row:
/// dx = scale * y * (g - sum(g * y)).
struct SoftmaxGrad {
    scale: f32,
}

impl CustomOp2 for SoftmaxGrad {
    fn name(&self) -> &'static str {
        "fused-masked-softmax-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let op = self.name();
        let [y, g] = f32_slices(op, [(s1, l1), (s2, l2)])?;
        check_len(op, "the gradient", g.len(), y.len())?;
        let k = l1.dims().last().copied().unwrap_or(1).max(1);
        let mut dx = vec![0f32; y.len()];
        for_each_piece(&mut dx, k, |r, out| {
            let (yr, gr) = (&y[r * k..(r + 1) * k], &g[r * k..(r + 1) * k]);
            let dot: f32 = yr.iter().zip(gr).map(|(a, b)| a * b).sum();
            for j in 0..k {
                out[j] = self.scale * yr[j] * (gr[j] - dot);
            }
        });
        Ok((CpuStorage::F32(dx), l1.shape().clone()))
    }
}

/// `softmax(scale * scores + bias)` over the keys, differentiable in `scores` [B, H, Q, K]; `bias`
/// [B, 1, Q, K] is a constant additive mask shared by the heads. Fused on CPU for f32 tensors; elsewhere
/// candle-nn's composed (differentiable) softmax.
pub fn masked_softmax(scores: &Tensor, bias: &Tensor, scale: f64) -> candle_core::Result<Tensor> {
    if fused_here(scores) {
        scores.contiguous()?.apply_op2(
            &bias.contiguous()?,
            MaskedSoftmax {
                scale: scale as f32,
            },
        )
    } else {
        candle_nn::ops::softmax(&(scores * scale)?.broadcast_add(bias)?, D::Minus1)
    }
}
