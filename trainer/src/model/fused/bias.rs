//! A linear layer's bias: `x + b` over the last dimension, whose backward pass sums the output gradient
//! over every row.

use candle_core::{CpuStorage, CustomOp1, CustomOp2, Layout, Shape, Tensor};
use rayon::prelude::*;

use super::{PARALLEL_MIN, check_len, f32_slice, f32_slices, for_each_piece, fused_here};

/// Rows summed in one piece of the bias gradient. The pieces' sums are added in order, so the total does
/// not depend on how rayon splits the pieces.
const ROWS_PER_PIECE: usize = 64;

/// `out[i] = f(x[i] + bias[i % cols])` over rows of `cols` values. Generic over `f`, so each caller's loop
/// (the bias alone, or an activation after it) is compiled on its own, inlined and vectorized.
pub(super) fn map_rows(
    x: &[f32],
    bias: &[f32],
    cols: usize,
    f: impl Fn(f32) -> f32 + Sync + Send,
) -> Vec<f32> {
    let mut y = vec![0f32; x.len()];
    for_each_piece(&mut y, cols, |i, row| {
        let xs = &x[i * cols..(i + 1) * cols];
        for ((o, &v), &b) in row.iter_mut().zip(xs).zip(bias) {
            *o = f(v + b);
        }
    });
    y
}

/// `out[i] = d(x[i] + bias[i % cols], g[i])` over rows of `cols` values (see [`map_rows`]).
pub(super) fn map_rows_grad(
    x: &[f32],
    bias: &[f32],
    g: &[f32],
    cols: usize,
    d: impl Fn(f32, f32) -> f32 + Sync + Send,
) -> Vec<f32> {
    let mut dz = vec![0f32; x.len()];
    for_each_piece(&mut dz, cols, |i, row| {
        let (xs, gs) = (&x[i * cols..(i + 1) * cols], &g[i * cols..(i + 1) * cols]);
        for (((o, &v), &b), &gv) in row.iter_mut().zip(xs).zip(bias).zip(gs) {
            *o = d(v + b, gv);
        }
    });
    dz
}

/// `x + bias`, the bias broadcast over every row of the last dimension.
struct AddBias;

impl CustomOp2 for AddBias {
    fn name(&self) -> &'static str {
        "fused-add-bias"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let [x, bias] = f32_slices(self.name(), [(s1, l1), (s2, l2)])?;
        let cols = l1.dims().last().copied().unwrap_or(1);
        check_len(self.name(), "the bias", bias.len(), cols)?;
        Ok((
            CpuStorage::F32(map_rows(x, bias, cols, |v| v)),
            l1.shape().clone(),
        ))
    }

    fn bwd(
        &self,
        _x: &Tensor,
        bias: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        let bias_grad = grad.apply_op1_no_bwd(&ColumnSum)?.reshape(bias.shape())?;
        Ok((Some(grad), Some(bias_grad)))
    }
}

/// The sum over all rows of the last dimension: [..., C] -> [C].
struct ColumnSum;

impl CustomOp1 for ColumnSum {
    fn name(&self) -> &'static str {
        "fused-column-sum"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = f32_slice(s, l, self.name())?;
        let cols = l.dims().last().copied().unwrap_or(1).max(1);
        let piece = ROWS_PER_PIECE * cols;
        let sum_piece = |rows: &[f32]| {
            let mut acc = vec![0f32; cols];
            for row in rows.chunks(cols) {
                for (a, &v) in acc.iter_mut().zip(row) {
                    *a += v;
                }
            }
            acc
        };
        let pieces: Vec<Vec<f32>> = if x.len() < PARALLEL_MIN {
            x.chunks(piece).map(sum_piece).collect()
        } else {
            x.par_chunks(piece).map(sum_piece).collect()
        };
        let mut total = vec![0f32; cols];
        for p in &pieces {
            for (t, &v) in total.iter_mut().zip(p) {
                *t += v;
            }
        }
        Ok((CpuStorage::F32(total), Shape::from(cols)))
    }
}

/// The sum over all rows of the last dimension of a contiguous f32 CPU tensor: [..., C] -> [C], in a fixed
/// order (pieces of [`ROWS_PER_PIECE`] rows).
pub(super) fn column_sum(x: &Tensor) -> candle_core::Result<Tensor> {
    x.apply_op1_no_bwd(&ColumnSum)
}

/// `x + bias` with `bias` [C] broadcast over the rows of `x` [..., C], fused on CPU for f32 tensors (the
/// bias gradient is one parallel pass); elsewhere candle's `broadcast_add`.
pub fn add_bias(x: &Tensor, bias: &Tensor) -> candle_core::Result<Tensor> {
    if fused_here(x) {
        x.contiguous()?.apply_op2(&bias.contiguous()?, AddBias)
    } else {
        x.broadcast_add(bias)
    }
}
