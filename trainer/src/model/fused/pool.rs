//! The PointNet's max-pool: the maximum over the points of a group (the second-to-last dimension).

use candle_core::{CpuStorage, CustomOp1, CustomOp3, Layout, Shape, Tensor};

use super::{check_len, f32_slice, f32_slices, for_each_piece, fused_here};

/// [..., K, C] -> [..., C], the maximum over K.
struct MaxPool;

/// (N, K, C) of a [..., K, C] tensor, and the pooled shape [..., C].
fn pool_dims(op: &'static str, l: &Layout) -> candle_core::Result<(usize, usize, usize, Shape)> {
    let dims = l.dims();
    if dims.len() < 2 {
        candle_core::bail!("{op}: expected at least [K, C], got {dims:?}");
    }
    let (k, c) = (dims[dims.len() - 2], dims[dims.len() - 1]);
    let n = dims[..dims.len() - 2].iter().product();
    let mut pooled = dims[..dims.len() - 2].to_vec();
    pooled.push(c);
    Ok((n, k, c, Shape::from(pooled)))
}

impl CustomOp1 for MaxPool {
    fn name(&self) -> &'static str {
        "fused-max-pool"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let x = f32_slice(s, l, self.name())?;
        let (n, k, c, pooled) = pool_dims(self.name(), l)?;
        if k == 0 {
            candle_core::bail!("{}: nothing to pool over (K = 0)", self.name());
        }
        let mut y = vec![0f32; n * c];
        for_each_piece(&mut y, c, |i, out| {
            let group = &x[i * k * c..(i + 1) * k * c];
            out.copy_from_slice(&group[..c]);
            for point in group.chunks(c).skip(1) {
                for (o, &v) in out.iter_mut().zip(point) {
                    *o = o.max(v);
                }
            }
        });
        Ok((CpuStorage::F32(y), pooled))
    }

    fn bwd(
        &self,
        arg: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        Ok(Some(arg.apply_op3_no_bwd(
            res,
            &grad.contiguous()?,
            &MaxPoolGrad,
        )?))
    }
}

/// The max-pool's input gradient from (x, the maxima, their gradient): each maximum's gradient goes to the
/// first point that attains it (a subgradient; candle's `max` gives it to every tied point).
struct MaxPoolGrad;

impl CustomOp3 for MaxPoolGrad {
    fn name(&self) -> &'static str {
        "fused-max-pool-grad"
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
        let [x, max, g] = f32_slices(op, [(s1, l1), (s2, l2), (s3, l3)])?;
        let (n, k, c, _) = pool_dims(op, l1)?;
        check_len(op, "the maxima", max.len(), n * c)?;
        check_len(op, "the gradient", g.len(), n * c)?;
        let mut dx = vec![0f32; x.len()];
        for_each_piece(&mut dx, k * c, |i, out| {
            let group = &x[i * k * c..(i + 1) * k * c];
            let (mx, gr) = (&max[i * c..(i + 1) * c], &g[i * c..(i + 1) * c]);
            let mut taken = vec![false; c];
            for (point, o) in group.chunks(c).zip(out.chunks_mut(c)) {
                for j in 0..c {
                    if !taken[j] && point[j] == mx[j] {
                        o[j] = gr[j];
                        taken[j] = true;
                    }
                }
            }
        });
        Ok((CpuStorage::F32(dx), l1.shape().clone()))
    }
}

/// The maximum over the second-to-last dimension: [..., K, C] -> [..., C]. Fused on CPU for f32 tensors
/// (the gradient goes to the first point that attains each maximum); elsewhere candle's `max`.
pub fn max_pool(x: &Tensor) -> candle_core::Result<Tensor> {
    if fused_here(x) {
        x.contiguous()?.apply_op1(MaxPool)
    } else {
        x.max(x.rank().saturating_sub(2))
    }
}
