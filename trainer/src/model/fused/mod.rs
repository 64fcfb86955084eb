//! Fused CPU kernels with their own backward pass, for the ops a training step spends its time in outside
//! the matrix products:
//! - a linear layer's bias ([`bias`]), or the bias and then the tanh-approximated GELU or ReLU
//!   ([`activation`]);
//! - the layer norm with its adaLN modulation, and the gated residual ([`norm`]);
//! - the attention heads' layout ([`heads`]);
//! - the attention's scaled, masked softmax ([`softmax`]);
//! - the PointNet's max-pool ([`pool`]).
//!
//! candle composes each of these from several element-wise ops, and its backward pass reduces every
//! broadcast operand over the broadcast dimensions on one thread, with a division per element. Here each
//! direction is one pass over the data, split over rayon's threads. Every value is computed in a fixed
//! order that does not depend on the number of threads, so a seed still gives bit-identical training.
//!
//! Other devices (CUDA) and other dtypes use candle's composed versions, which compute the same functions.

mod activation;
mod bias;
mod heads;
mod norm;
mod pool;
mod softmax;

pub use activation::{bias_gelu, bias_relu};
pub use bias::add_bias;
pub use heads::{merge_heads, split_heads};
pub use norm::{gated_residual, layer_norm_modulate};
pub use pool::max_pool;
pub use softmax::masked_softmax;

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, Layout, Shape, Tensor};
use rayon::prelude::*;

/// Elements below which a kernel stays on the calling thread; above, rayon splits it into pieces of at
/// least this many (each value is the same either way).
const PARALLEL_MIN: usize = 1 << 15;

/// Whether `x` takes the fused CPU path (an f32 tensor on the CPU).
fn fused_here(x: &Tensor) -> bool {
    x.device().is_cpu() && x.dtype() == candle_core::DType::F32
}

/// The f32 values of a contiguous CPU tensor.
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

/// The f32 values of several contiguous CPU tensors, each as [`f32_slice`] reads it.
fn f32_slices<'a, const N: usize>(
    op: &'static str,
    inputs: [(&'a CpuStorage, &Layout); N],
) -> candle_core::Result<[&'a [f32]; N]> {
    let mut out: [&[f32]; N] = [&[]; N];
    for (o, (s, l)) in out.iter_mut().zip(inputs) {
        *o = f32_slice(s, l, op)?;
    }
    Ok(out)
}

/// Fails unless `got` values were passed where `expected` were needed.
fn check_len(op: &'static str, what: &str, got: usize, expected: usize) -> candle_core::Result<()> {
    if got != expected {
        candle_core::bail!("{op}: {what} has {got} values, expected {expected}");
    }
    Ok(())
}

/// Runs `f(i, piece)` over the consecutive `width`-long pieces of `out`, split over rayon's threads when
/// `out` holds at least [`PARALLEL_MIN`] values. The pieces are independent, so the split changes no value.
fn for_each_piece(out: &mut [f32], width: usize, f: impl Fn(usize, &mut [f32]) + Sync + Send) {
    let width = width.max(1);
    if out.len() < PARALLEL_MIN {
        out.chunks_mut(width).enumerate().for_each(|(i, p)| f(i, p));
    } else {
        out.par_chunks_mut(width)
            .enumerate()
            .with_min_len((PARALLEL_MIN / width).max(1))
            .for_each(|(i, p)| f(i, p));
    }
}

/// Splits a packed result (one flat tensor, as a no-backward op returns it) into tensors of `shapes`.
fn unpack<const N: usize>(
    packed: &Tensor,
    shapes: [&Shape; N],
) -> candle_core::Result<[Tensor; N]> {
    let mut start = 0;
    let mut parts = Vec::with_capacity(N);
    for shape in shapes {
        let n = shape.elem_count();
        parts.push(packed.narrow(0, start, n)?.reshape(shape)?);
        start += n;
    }
    parts
        .try_into()
        .map_err(|_| candle_core::Error::Msg("unpack: one tensor per shape".into()))
}

/// The layout of a [B, S, W] activation (or the same as [B * S, W]) with its per-sample [B, 1, W] (or
/// [B, W]) conditioning vector.
#[derive(Clone, Copy)]
struct Modulated {
    /// B.
    samples: usize,
    /// S * W, the values of one sample.
    sample_len: usize,
    /// W.
    width: usize,
}

impl Modulated {
    /// Reads the layout from the activation `x` and the conditioning vector `c`.
    fn of(op: &'static str, x: &Layout, c: &Layout) -> candle_core::Result<Modulated> {
        let dims = x.dims();
        let (rows, width) = match dims {
            [samples, tokens, width] => (samples * tokens, *width),
            [rows, width] => (*rows, *width),
            _ => candle_core::bail!(
                "{op}: expected a [B, S, W] or [B * S, W] activation, got {dims:?}"
            ),
        };
        let samples = c.shape().elem_count() / width.max(1);
        if samples == 0
            || !rows.is_multiple_of(samples)
            || samples * width != c.shape().elem_count()
        {
            candle_core::bail!(
                "{op}: a conditioning vector of {:?} does not fit an activation of {dims:?}",
                c.dims()
            );
        }
        Ok(Modulated {
            samples,
            sample_len: rows / samples * width,
            width,
        })
    }

    fn len(&self) -> usize {
        self.samples * self.sample_len
    }

    /// The sample that the W-long row `r` of the activation belongs to.
    fn sample_of_row(&self, r: usize) -> usize {
        r * self.width / self.sample_len.max(1)
    }

    /// Sample `b`'s W-long piece of a per-sample conditioning vector.
    fn piece<'a>(&self, v: &'a [f32], b: usize) -> &'a [f32] {
        &v[b * self.width..(b + 1) * self.width]
    }
}

/// Runs `f(sample, values, pieces)` over the samples of a packed gradient: B pieces of S * W values, then
/// `per_sample` blocks of B pieces of W values (for example d shift, then d scale). `pieces` holds the
/// sample's W-long piece of each block. The work is split over rayon's threads by sample, and each
/// sample's sums run in token order, whatever the split.
fn for_each_sample(
    packed: &mut [f32],
    m: Modulated,
    per_sample: usize,
    f: impl Fn(usize, &mut [f32], &mut [&mut [f32]]) + Sync + Send,
) {
    let (values, mut rest) = packed.split_at_mut(m.len());
    let mut blocks = Vec::with_capacity(per_sample);
    for _ in 0..per_sample {
        let (block, tail) = std::mem::take(&mut rest).split_at_mut(m.samples * m.width);
        blocks.push(block.chunks_mut(m.width.max(1)));
        rest = tail;
    }
    let mut work: Vec<(&mut [f32], Vec<&mut [f32]>)> = values
        .chunks_mut(m.sample_len.max(1))
        .map(|v| {
            let pieces = blocks.iter_mut().filter_map(Iterator::next).collect();
            (v, pieces)
        })
        .collect();
    if m.len() < PARALLEL_MIN {
        work.iter_mut()
            .enumerate()
            .for_each(|(b, (v, p))| f(b, v, p));
    } else {
        work.par_iter_mut()
            .enumerate()
            .for_each(|(b, (v, p))| f(b, v, p));
    }
}
