//! The DiT: transformer blocks with adaLN-Zero conditioning on the flow time, over observation and action
//! tokens with the structural attention mask.

use candle_core::{D, Tensor};
use candle_nn::{Linear, Module, VarBuilder};

use super::ModelError;
use super::config::SatConfig;
use super::nn::{Mlp, layer_norm, linear};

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

    /// `x` [B, S, w], `c` = SiLU(cond) [B, C], `bias` [B, 1, S, S] additive attention mask.
    pub fn forward(&self, x: &Tensor, c: &Tensor, bias: &Tensor) -> Result<Tensor, ModelError> {
        let (b, s, w) = x.dims3()?;
        let m = self.ada.forward(c)?.unsqueeze(1)?.chunk(6, D::Minus1)?;
        let h = modulate(&layer_norm(x, EPS)?, &m[0], &m[1])?;
        let x = (x + m[2].broadcast_mul(&self.attention(&h, bias, b, s, w)?)?)?;
        let h = modulate(&layer_norm(&x, EPS)?, &m[3], &m[4])?;
        Ok((&x + m[5].broadcast_mul(&self.mlp.forward(&h)?)?)?)
    }

    fn attention(
        &self,
        h: &Tensor,
        bias: &Tensor,
        b: usize,
        s: usize,
        w: usize,
    ) -> Result<Tensor, ModelError> {
        let hd = w / self.heads;
        let qkv = self
            .qkv
            .forward(h)?
            .reshape((b, s, 3, self.heads, hd))?
            .permute((2, 0, 3, 1, 4))?; // [3, B, H, S, hd]
        let q = qkv.get(0)?.contiguous()?;
        let k = qkv.get(1)?.contiguous()?;
        let v = qkv.get(2)?.contiguous()?;
        let scores = (q.matmul(&k.t()?)? * (1.0 / (hd as f64).sqrt()))?.broadcast_add(bias)?;
        let p = candle_nn::ops::softmax_last_dim(&scores)?;
        let o = p.matmul(&v)?.transpose(1, 2)?.reshape((b, s, w))?;
        Ok(self.out.forward(&o)?)
    }
}

/// `x * (1 + scale) + shift`.
pub fn modulate(x: &Tensor, shift: &Tensor, scale: &Tensor) -> candle_core::Result<Tensor> {
    x.broadcast_mul(&(scale + 1.0)?)?.broadcast_add(shift)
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
