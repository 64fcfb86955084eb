//! The DiT: transformer blocks with adaLN-Zero conditioning on the flow time, over observation and action
//! tokens with the structural attention mask.

use candle_core::{D, Tensor};
use candle_nn::{Module, VarBuilder};

use super::ModelError;
use super::config::SatConfig;
use super::fused::{gated_residual, layer_norm_modulate, masked_softmax, merge_heads, split_heads};
use super::nn::{Linear, Mlp, linear};

const EPS: f64 = 1e-6;

/// One DiT block (attention + MLP, each with shift/scale/gate from the conditioning).
#[derive(Debug, Clone)]
pub struct Block {
    qkv: Linear,
    out: Linear,
    mlp: Mlp,
    ada: Linear,
    heads: usize,
}

impl Block {
    /// Block layers under `vb`.
    pub fn new(cfg: &SatConfig, vb: VarBuilder) -> Result<Block, ModelError> {
        let w = cfg.width();
        Ok(Block {
            qkv: linear(w, 3 * w, vb.pp("qkv"))?,
            out: linear(w, w, vb.pp("proj"))?,
            mlp: Mlp::new(&[w, cfg.mlp_ratio * w, w], vb.pp("mlp"))?,
            ada: linear(cfg.cond_dim, 6 * w, vb.pp("ada"))?,
            heads: cfg.heads,
        })
    }

    /// `x` [B * S, w] (the tokens of each sample in turn), `c` = SiLU(cond) [B, C], `bias` [B, 1, S, S]
    /// additive attention mask.
    pub fn forward(&self, x: &Tensor, c: &Tensor, bias: &Tensor) -> Result<Tensor, ModelError> {
        let m = self.ada.forward(c)?.chunk(6, D::Minus1)?;
        let h = layer_norm_modulate(x, &m[0], &m[1], EPS)?;
        let x = gated_residual(x, &m[2], &self.attention(&h, bias, c.dims()[0])?)?;
        let h = layer_norm_modulate(&x, &m[3], &m[4], EPS)?;
        Ok(gated_residual(&x, &m[5], &self.mlp.forward(&h)?)?)
    }

    /// Multi-head attention over the rows `h` [B * S, w] of `samples` = B samples.
    fn attention(&self, h: &Tensor, bias: &Tensor, samples: usize) -> Result<Tensor, ModelError> {
        let w = h.dims()[1];
        let hd = w / self.heads;
        // Queries, keys and values each from their rows of the qkv layer, as [B, H, S, hd]. Slicing the
        // weights rather than the [B * S, 3w] product keeps the backward pass from padding each slice's
        // gradient back to the product's size.
        let project = |part: usize| -> Result<Tensor, ModelError> {
            let layer = self.qkv.rows(part * w, w)?;
            Ok(split_heads(
                &layer.product(h)?,
                layer.bias(),
                samples,
                self.heads,
            )?)
        };
        let (q, k, v) = (project(0)?, project(1)?, project(2)?);
        let p = masked_softmax(&q.matmul(&k.t()?)?, bias, 1.0 / (hd as f64).sqrt())?;
        Ok(self.out.forward(&merge_heads(&p.matmul(&v)?)?)?)
    }
}

/// The attention mask as an additive bias [B, 1, S, S]: 0 where allowed, -1e9 elsewhere.
///
/// Tokens `0..n_obs` are observations, the rest actions. Query i may see key j when j is a real token and
/// either j is an observation or i is an action: observation tokens attend only to observation tokens, action
/// tokens attend to all observation tokens and all real action tokens. A padded query still sees the real
/// keys (so its row never is empty); its output is never used.
pub fn attention_allowed(valid: &[bool], n_obs: usize, s: usize, i: usize, j: usize) -> bool {
    let _ = s;
    valid[j] && (j < n_obs || i >= n_obs)
}

/// Builds the additive bias from per-token validity (`valid` is [B * S]).
pub fn attention_bias(
    valid: &[bool],
    b: usize,
    s: usize,
    n_obs: usize,
    device: &candle_core::Device,
) -> Result<Tensor, ModelError> {
    let mut v = vec![0f32; b * s * s];
    for bi in 0..b {
        let row = &valid[bi * s..(bi + 1) * s];
        for i in 0..s {
            for j in 0..s {
                if !attention_allowed(row, n_obs, s, i, j) {
                    v[(bi * s + i) * s + j] = -1e9;
                }
            }
        }
    }
    Ok(Tensor::from_vec(v, (b, 1, s, s), device)?)
}
