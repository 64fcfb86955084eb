//! The DiT block's adaLN parts: the parameter-free layer norm with its shift and scale, and the gated
//! residual. The conditioning vectors are per sample ([B, 1, W]), so their gradients are sums over the
//! sample's tokens, which each sample's piece of work adds up in token order.

use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Tensor};

use super::{
    Modulated, check_len, f32_slices, for_each_piece, for_each_sample, fused_here, unpack,
};

/// Mean and 1 / sqrt(var + eps) of one row.
fn row_stats(row: &[f32], eps: f32) -> (f32, f32) {
    let n = row.len() as f32;
    let mean = row.iter().sum::<f32>() / n;
    let var = row.iter().map(|&v| (v - mean) * (v - mean)).sum::<f32>() / n;
    (mean, 1.0 / (var + eps).sqrt())
}

/// `LN(x) * (1 + scale) + shift`, over [B, S, W] with per-sample shift and scale.
struct LayerNormModulate {
    eps: f32,
}

impl CustomOp3 for LayerNormModulate {
    fn name(&self) -> &'static str {
        "fused-layer-norm-modulate"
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
        let [x, shift, scale] = f32_slices(op, [(s1, l1), (s2, l2), (s3, l3)])?;
        let m = Modulated::of(op, l1, l2)?;
        check_len(op, "scale", scale.len(), shift.len())?;
        let w = m.width;
        let mut y = vec![0f32; x.len()];
        for_each_piece(&mut y, w, |r, out| {
            let b = m.sample_of_row(r);
            let row = &x[r * w..(r + 1) * w];
            let (sh, sc) = (m.piece(shift, b), m.piece(scale, b));
            let (mean, inv) = row_stats(row, self.eps);
            for j in 0..w {
                out[j] = (row[j] - mean) * inv * (1.0 + sc[j]) + sh[j];
            }
        });
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        shift: &Tensor,
        scale: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let packed = x.apply_op3_no_bwd(
            scale,
            &grad.contiguous()?,
            &LayerNormModulateGrad { eps: self.eps },
        )?;
        let [dx, dshift, dscale] = unpack(&packed, [x.shape(), shift.shape(), scale.shape()])?;
        Ok((Some(dx), Some(dshift), Some(dscale)))
    }
}

/// The gradients of [`LayerNormModulate`] from (x, scale, output gradient), packed as dx, d shift, d scale.
///
/// With y = xhat * (1 + scale) + shift and xhat = (x - mean) * inv per row: d shift = sum of g over the
/// tokens, d scale = sum of g * xhat, and with gh = g * (1 + scale),
/// dx = inv * (gh - mean(gh) - xhat * mean(gh * xhat)).
struct LayerNormModulateGrad {
    eps: f32,
}

impl CustomOp3 for LayerNormModulateGrad {
    fn name(&self) -> &'static str {
        "fused-layer-norm-modulate-grad"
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
        let [x, scale, g] = f32_slices(op, [(s1, l1), (s2, l2), (s3, l3)])?;
        let m = Modulated::of(op, l1, l2)?;
        check_len(op, "the gradient", g.len(), x.len())?;
        let w = m.width;
        let mut packed = vec![0f32; m.len() + 2 * m.samples * w];
        for_each_sample(&mut packed, m, 2, |b, dx, pieces| {
            let sc = m.piece(scale, b);
            let base = b * m.sample_len;
            let mut gh = vec![0f32; w];
            for (t, out) in dx.chunks_mut(w).enumerate() {
                let row = &x[base + t * w..base + (t + 1) * w];
                let gr = &g[base + t * w..base + (t + 1) * w];
                let (mean, inv) = row_stats(row, self.eps);
                let (mut sg, mut sgy) = (0f32, 0f32);
                for j in 0..w {
                    let xhat = (row[j] - mean) * inv;
                    pieces[0][j] += gr[j];
                    pieces[1][j] += gr[j] * xhat;
                    gh[j] = gr[j] * (1.0 + sc[j]);
                    sg += gh[j];
                    sgy += gh[j] * xhat;
                }
                let (mg, mgy) = (sg / w as f32, sgy / w as f32);
                for j in 0..w {
                    let xhat = (row[j] - mean) * inv;
                    out[j] = inv * (gh[j] - mg - xhat * mgy);
                }
            }
        });
        Ok((
            CpuStorage::F32(packed),
            Shape::from(m.len() + 2 * m.samples * w),
        ))
    }
}

/// `LN(x) * (1 + scale) + shift` (adaLN): the parameter-free layer norm over the last dimension of
/// `x` [B, S, W] (or its rows [B * S, W]), then the per-sample `shift` and `scale` [B, 1, W] (or [B, W]). Fused on CPU for f32 tensors (one
/// pass each way); elsewhere composed from candle ops (the same function).
pub fn layer_norm_modulate(
    x: &Tensor,
    shift: &Tensor,
    scale: &Tensor,
    eps: f64,
) -> candle_core::Result<Tensor> {
    if fused_here(x) {
        x.contiguous()?.apply_op3(
            &shift.contiguous()?,
            &scale.contiguous()?,
            LayerNormModulate { eps: eps as f32 },
        )
    } else {
        let (xs, shift, scale) = (
            per_sample(x, shift)?,
            per_sample_vector(shift)?,
            per_sample_vector(scale)?,
        );
        let xn = crate::model::nn::layer_norm_composed(&xs, eps)?;
        xn.broadcast_mul(&(scale + 1.0)?)?
            .broadcast_add(&shift)?
            .reshape(x.shape())
    }
}

/// `x + gate * h`, over [B, S, W] with a per-sample gate.
struct GatedResidual;

impl CustomOp3 for GatedResidual {
    fn name(&self) -> &'static str {
        "fused-gated-residual"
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
        let [x, gate, h] = f32_slices(op, [(s1, l1), (s2, l2), (s3, l3)])?;
        let m = Modulated::of(op, l1, l2)?;
        check_len(op, "h", h.len(), x.len())?;
        let w = m.width;
        let mut y = vec![0f32; x.len()];
        for_each_piece(&mut y, w, |r, out| {
            let gt = m.piece(gate, m.sample_of_row(r));
            let (xr, hr) = (&x[r * w..(r + 1) * w], &h[r * w..(r + 1) * w]);
            for j in 0..w {
                out[j] = xr[j] + gt[j] * hr[j];
            }
        });
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        _x: &Tensor,
        gate: &Tensor,
        h: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        let packed = h.apply_op3_no_bwd(gate, &grad, &GatedResidualGrad)?;
        let [dh, dgate] = unpack(&packed, [h.shape(), gate.shape()])?;
        Ok((Some(grad), Some(dgate), Some(dh)))
    }
}

/// The gradients of [`GatedResidual`] for h and the gate, from (h, gate, output gradient), packed as
/// dh = g * gate, then d gate = the sum of g * h over the tokens.
struct GatedResidualGrad;

impl CustomOp3 for GatedResidualGrad {
    fn name(&self) -> &'static str {
        "fused-gated-residual-grad"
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
        let [h, gate, g] = f32_slices(op, [(s1, l1), (s2, l2), (s3, l3)])?;
        let m = Modulated::of(op, l1, l2)?;
        check_len(op, "the gradient", g.len(), h.len())?;
        let w = m.width;
        let mut packed = vec![0f32; m.len() + m.samples * w];
        for_each_sample(&mut packed, m, 1, |b, dh, pieces| {
            let gt = m.piece(gate, b);
            let base = b * m.sample_len;
            for (t, out) in dh.chunks_mut(w).enumerate() {
                let (hr, gr) = (
                    &h[base + t * w..base + (t + 1) * w],
                    &g[base + t * w..base + (t + 1) * w],
                );
                for j in 0..w {
                    out[j] = gr[j] * gt[j];
                    pieces[0][j] += gr[j] * hr[j];
                }
            }
        });
        Ok((
            CpuStorage::F32(packed),
            Shape::from(m.len() + m.samples * w),
        ))
    }
}

/// `x + gate * h` (the DiT's gated residual): `x` and `h` [B, S, W] (or their rows [B * S, W]), `gate`
/// [B, 1, W] (or [B, W]) per sample. Fused on
/// CPU for f32 tensors; elsewhere candle's broadcast ops (the same function).
pub fn gated_residual(x: &Tensor, gate: &Tensor, h: &Tensor) -> candle_core::Result<Tensor> {
    if fused_here(x) {
        x.contiguous()?
            .apply_op3(&gate.contiguous()?, &h.contiguous()?, GatedResidual)
    } else {
        let gated = per_sample_vector(gate)?.broadcast_mul(&per_sample(h, gate)?)?;
        x + gated.reshape(x.shape())?
    }
}

/// `x` [B, S, W] or [B * S, W] as [B, S, W], B read from the conditioning vector `c` (composed path).
fn per_sample(x: &Tensor, c: &Tensor) -> candle_core::Result<Tensor> {
    let w = x.dims().last().copied().unwrap_or(1).max(1);
    let samples = (c.elem_count() / w).max(1);
    x.reshape((samples, x.elem_count() / w / samples, w))
}

/// A conditioning vector [B, W] or [B, 1, W] as [B, 1, W] (composed path).
fn per_sample_vector(c: &Tensor) -> candle_core::Result<Tensor> {
    let w = c.dims().last().copied().unwrap_or(1).max(1);
    c.reshape((c.elem_count() / w, 1, w))
}
