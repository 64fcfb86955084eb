//! Observation tokenizer: FPS group centres, kNN groups, a shared PointNet, a centre-MLP positional
//! embedding and a global PointNet token per frame; the T_o frames concatenated along the features.

use candle_core::{D, DType, Tensor};
use candle_nn::{Module, VarBuilder};

use super::config::SatConfig;
use super::fused::max_pool;
use super::nn::{Linear, Mlp, linear};
use super::rng::Rng;
use super::{ModelBatch, ModelError};

/// The point-cloud half of the observation tokens: 1 global + M local tokens of width d_feat.
#[derive(Debug, Clone)]
pub struct PointTokenizer {
    local: Mlp,
    local_out: Linear,
    global: Mlp,
    global_out: Linear,
    centre: Mlp,
    groups: usize,
    group_size: usize,
    obs_horizon: usize,
    frame_feat: usize,
}

/// Point tokens and their validity.
#[derive(Debug, Clone)]
pub struct PointTokens {
    /// [B, 1 + M, d_feat]: the global token, then the M local tokens.
    pub tokens: Tensor,
    /// [B]: false where every frame of the sample is empty (its point tokens are masked).
    pub valid: Vec<bool>,
}

impl PointTokenizer {
    /// Builds the tokenizer's layers under `vb`.
    pub fn new(cfg: &SatConfig, vb: VarBuilder) -> Result<PointTokenizer, ModelError> {
        let mut widths = vec![3];
        widths.extend(&cfg.pointnet);
        let last = *widths.last().unwrap_or(&3);
        let ff = cfg.frame_feat();
        Ok(PointTokenizer {
            local: Mlp::with_activation(&widths, cfg.pointnet_activation, vb.pp("local"))?,
            local_out: linear(last, ff, vb.pp("local_out"))?,
            global: Mlp::with_activation(&widths, cfg.pointnet_activation, vb.pp("global"))?,
            global_out: linear(last, ff, vb.pp("global_out"))?,
            centre: Mlp::new(&[3, cfg.centre_hidden, ff], vb.pp("centre"))?,
            groups: cfg.groups,
            group_size: cfg.group_size,
            obs_horizon: cfg.obs_horizon,
            frame_feat: ff,
        })
    }

    /// Tokenizes the batch's clouds. With `shuffle`, the local tokens of every frame are permuted at random
    /// (training augmentation); frames are permuted independently, so the concatenation pairs differ.
    pub fn forward(
        &self,
        batch: &ModelBatch,
        shuffle: Option<&mut Rng>,
    ) -> Result<PointTokens, ModelError> {
        let (b, to, m, _) = batch.points.dims4()?;
        if to != self.obs_horizon {
            return Err(ModelError::Batch {
                field: "points".into(),
                expected: format!("T_o = {} frames", self.obs_horizon),
                got: to.to_string(),
            });
        }
        let (g, k, ff) = (self.groups, self.group_size, self.frame_feat);
        let bt = b * to;
        let dev = batch.points.device();
        let pts = batch.points.reshape((bt, m, 3))?;
        // The clouds are stored in FPS order, so their first M points are the FPS centres.
        let centres = pts.narrow(1, 0, g)?.contiguous()?;
        // kNN: squared distances from every centre to every point, K smallest.
        let c2 = centres.sqr()?.sum_keepdim(D::Minus1)?; // [bt, g, 1]
        let p2 = pts.sqr()?.sum_keepdim(D::Minus1)?.transpose(1, 2)?; // [bt, 1, m]
        let cp = centres.matmul(&pts.transpose(1, 2)?.contiguous()?)?; // [bt, g, m]
        let dist = c2.broadcast_add(&p2)?.broadcast_sub(&(cp * 2.0)?)?;
        let idx = dist.arg_sort_last_dim(true)?.narrow(2, 0, k)?; // [bt, g, k] u32
        let offsets: Vec<u32> = (0..bt).map(|i| (i * m) as u32).collect();
        let offsets = Tensor::from_vec(offsets, (bt, 1, 1), dev)?;
        let flat = idx.broadcast_add(&offsets)?.flatten_all()?;
        let grouped = pts
            .reshape((bt * m, 3))?
            .index_select(&flat, 0)?
            .reshape((bt, g, k, 3))?;
        let rel = grouped.broadcast_sub(&centres.unsqueeze(2)?)?;
        // Shared PointNet on each group (relative coordinates), max-pooled over its K points.
        let local = max_pool(&self.local.forward(&rel)?)?; // [bt, g, last]
        let local = self.local_out.forward(&local)?; // [bt, g, ff]
        let local = (local + self.centre.forward(&centres)?)?;
        // Global token: the same kind of PointNet over the whole cloud, no positional embedding.
        let global = max_pool(&self.global.forward(&pts)?)?;
        let global = self.global_out.forward(&global)?; // [bt, ff]

        // Empty frames are zeroed; a sample whose frames are all empty has its point tokens masked.
        let frame_on: Vec<f32> = batch
            .point_counts_host
            .iter()
            .map(|&c| if c > 0 { 1.0 } else { 0.0 })
            .collect();
        let valid = (0..b)
            .map(|i| {
                batch.point_counts_host[i * to..(i + 1) * to]
                    .iter()
                    .any(|&c| c > 0)
            })
            .collect();
        let on = Tensor::from_vec(frame_on, (bt, 1), dev)?;
        let global = global.broadcast_mul(&on)?;
        let mut local = local.broadcast_mul(&on.unsqueeze(2)?)?;
        if let Some(rng) = shuffle {
            let mut perm = Vec::with_capacity(bt * g);
            for f in 0..bt {
                let mut p: Vec<u32> = (0..g as u32).collect();
                rng.shuffle(&mut p);
                perm.extend(p.into_iter().map(|i| (f * g) as u32 + i));
            }
            let perm = Tensor::from_vec(perm, bt * g, dev)?;
            local = local
                .reshape((bt * g, ff))?
                .index_select(&perm, 0)?
                .reshape((bt, g, ff))?;
        }
        // tok_hist: concatenate the T_o frames along the features (oldest first).
        let local = local
            .reshape((b, to, g, ff))?
            .transpose(1, 2)?
            .reshape((b, g, to * ff))?;
        let global = global.reshape((b, 1, to * ff))?;
        let tokens = Tensor::cat(&[&global, &local], 1)?.to_dtype(DType::F32)?;
        Ok(PointTokens { tokens, valid })
    }
}
