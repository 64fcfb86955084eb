//! The attention heads' layout: a projection's rows [B * S, W] (plus its bias) to per-head matrices
//! [B, H, S, W / H], and back. candle does each as a reshape, a transpose and a copy, three graph nodes
//! whose gradients its backward pass zeroes and adds one by one; here each is one node and one pass.

use candle_core::{CpuStorage, CustomOp1, CustomOp2, Layout, Shape, Tensor};

use super::bias::column_sum;
use super::{check_len, f32_slice, f32_slices, for_each_piece, fused_here};

/// Sizes of a [B * S, W] <-> [B, H, S, hd] change of layout.
#[derive(Clone, Copy)]
struct Heads {
    samples: usize,
    heads: usize,
    tokens: usize,
    head_dim: usize,
}

impl Heads {
    fn width(&self) -> usize {
        self.heads * self.head_dim
    }

    fn len(&self) -> usize {
        self.samples * self.tokens * self.width()
    }

    /// The per-head shape [B, H, S, hd].
    fn split_shape(&self) -> Shape {
        Shape::from((self.samples, self.heads, self.tokens, self.head_dim))
    }

    /// Rows [B * S, W] to heads [B, H, S, hd], adding `bias` [W] when given.
    fn split(&self, rows: &[f32], bias: Option<&[f32]>) -> Vec<f32> {
        let (h, s, hd, w) = (self.heads, self.tokens, self.head_dim, self.width());
        let mut out = vec![0f32; self.len()];
        for_each_piece(&mut out, hd, |r, piece| {
            // r = (b * H + head) * S + token.
            let (b, head, token) = (r / (h * s), r / s % h, r % s);
            let start = (b * s + token) * w + head * hd;
            piece.copy_from_slice(&rows[start..start + hd]);
            if let Some(bias) = bias {
                for (o, &v) in piece.iter_mut().zip(&bias[head * hd..(head + 1) * hd]) {
                    *o += v;
                }
            }
        });
        out
    }

    /// Heads [B, H, S, hd] to rows [B * S, W].
    fn merge(&self, heads: &[f32]) -> Vec<f32> {
        let (h, s, hd, w) = (self.heads, self.tokens, self.head_dim, self.width());
        let mut out = vec![0f32; self.len()];
        for_each_piece(&mut out, w, |r, row| {
            // r = b * S + token.
            let (b, token) = (r / s, r % s);
            for (head, piece) in row.chunks_mut(hd).enumerate() {
                let start = ((b * h + head) * s + token) * hd;
                piece.copy_from_slice(&heads[start..start + hd]);
            }
        });
        out
    }

    /// Reads the sizes of [B * S, W] rows (or [B, S, W]) split into `heads` heads for `samples` samples.
    fn of_rows(
        op: &'static str,
        l: &Layout,
        samples: usize,
        heads: usize,
    ) -> candle_core::Result<Heads> {
        let w = l.dims().last().copied().unwrap_or(0);
        let rows = l.shape().elem_count() / w.max(1);
        if heads == 0 || !w.is_multiple_of(heads) || samples == 0 || !rows.is_multiple_of(samples) {
            candle_core::bail!(
                "{op}: rows of {:?} do not split into {heads} heads for {samples} samples",
                l.dims()
            );
        }
        Ok(Heads {
            samples,
            heads,
            tokens: rows / samples,
            head_dim: w / heads,
        })
    }

    /// Reads the sizes of [B, H, S, hd] heads.
    fn of_heads(op: &'static str, l: &Layout) -> candle_core::Result<Heads> {
        let dims = l.dims();
        let [samples, heads, tokens, head_dim] = dims else {
            candle_core::bail!("{op}: expected [B, H, S, hd] heads, got {dims:?}")
        };
        Ok(Heads {
            samples: *samples,
            heads: *heads,
            tokens: *tokens,
            head_dim: *head_dim,
        })
    }
}

/// Rows plus bias to heads, with its backward pass.
struct SplitHeads {
    samples: usize,
    heads: usize,
}

impl CustomOp2 for SplitHeads {
    fn name(&self) -> &'static str {
        "fused-split-heads"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let op = self.name();
        let [rows, bias] = f32_slices(op, [(s1, l1), (s2, l2)])?;
        let heads = Heads::of_rows(op, l1, self.samples, self.heads)?;
        check_len(op, "the bias", bias.len(), heads.width())?;
        Ok((
            CpuStorage::F32(heads.split(rows, Some(bias))),
            heads.split_shape(),
        ))
    }

    fn bwd(
        &self,
        rows: &Tensor,
        bias: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let d_rows = grad
            .contiguous()?
            .apply_op1_no_bwd(&HeadLayout { to_heads: None })?;
        let d_bias = column_sum(&d_rows)?.reshape(bias.shape())?;
        Ok((Some(d_rows.reshape(rows.shape())?), Some(d_bias)))
    }
}

/// Heads to rows, with its backward pass.
struct MergeHeads;

impl CustomOp1 for MergeHeads {
    fn name(&self) -> &'static str {
        "fused-merge-heads"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        HeadLayout { to_heads: None }.cpu_fwd(s, l)
    }

    fn bwd(
        &self,
        arg: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        let (samples, heads) = (arg.dims()[0], arg.dims()[1]);
        Ok(Some(grad.contiguous()?.apply_op1_no_bwd(&HeadLayout {
            to_heads: Some((samples, heads)),
        })?))
    }
}

/// The change of layout alone (no backward pass): rows to heads when `to_heads` gives (B, H), else heads
/// to rows.
struct HeadLayout {
    to_heads: Option<(usize, usize)>,
}

impl CustomOp1 for HeadLayout {
    fn name(&self) -> &'static str {
        "fused-head-layout"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let op = self.name();
        let x = f32_slice(s, l, op)?;
        match self.to_heads {
            Some((samples, heads)) => {
                let h = Heads::of_rows(op, l, samples, heads)?;
                Ok((CpuStorage::F32(h.split(x, None)), h.split_shape()))
            }
            None => {
                let h = Heads::of_heads(op, l)?;
                let rows = Shape::from((h.samples * h.tokens, h.width()));
                Ok((CpuStorage::F32(h.merge(x)), rows))
            }
        }
    }
}

/// `rows + bias` as attention heads: `rows` [B * S, W] (or [B, S, W]) and `bias` [W] to [B, H, S, W / H]
/// for `samples` = B and `heads` = H. Fused on CPU for f32 tensors; elsewhere candle's broadcast, reshape,
/// transpose and copy.
pub fn split_heads(
    rows: &Tensor,
    bias: &Tensor,
    samples: usize,
    heads: usize,
) -> candle_core::Result<Tensor> {
    if fused_here(rows) {
        rows.contiguous()?
            .apply_op2(&bias.contiguous()?, SplitHeads { samples, heads })
    } else {
        let w = rows.dims().last().copied().unwrap_or(0);
        let tokens = rows.elem_count() / w.max(1) / samples.max(1);
        rows.broadcast_add(bias)?
            .reshape((samples, tokens, heads, w / heads.max(1)))?
            .transpose(1, 2)?
            .contiguous()
    }
}

/// Attention heads [B, H, S, hd] back to rows [B * S, H * hd]. Fused on CPU for f32 tensors; elsewhere
/// candle's transpose and reshape.
pub fn merge_heads(heads: &Tensor) -> candle_core::Result<Tensor> {
    if fused_here(heads) {
        heads.contiguous()?.apply_op1(MergeHeads)
    } else {
        let (b, h, s, hd) = heads.dims4()?;
        heads.transpose(1, 2)?.reshape((b * s, h * hd))
    }
}
