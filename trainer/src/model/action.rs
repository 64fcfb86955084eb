//! Structural action tokenizer: each joint's T-step trajectory through a shared MLP T -> d_feat, plus the
//! sum of the three codebook tables indexed by (e, f, r), plus an embedding of the joint's current state.

use candle_core::Tensor;
use candle_nn::{Embedding, Module, VarBuilder};

use super::ModelError;
use super::config::SatConfig;
use super::nn::{Linear, Mlp, embedding, linear};

/// Action tokens of width d_feat.
#[derive(Debug, Clone)]
pub struct ActionTokenizer {
    mlp: Mlp,
    tables: [Embedding; 3],
    state: Linear,
}

const TABLES: [&str; 3] = ["embodiment", "function", "rotation"];

impl ActionTokenizer {
    /// Builds the tokenizer's layers under `vb`.
    pub fn new(cfg: &SatConfig, vb: VarBuilder) -> Result<ActionTokenizer, ModelError> {
        let d = cfg.d_feat;
        let sizes = [cfg.embodiments, cfg.functions, cfg.rotations];
        let t = |i: usize| embedding(sizes[i], d, vb.pp(TABLES[i]));
        Ok(ActionTokenizer {
            mlp: Mlp::new(&[cfg.horizon, cfg.action_hidden, d], vb.pp("traj"))?,
            tables: [t(0)?, t(1)?, t(2)?],
            state: linear(1, d, vb.pp("state"))?,
        })
    }

    /// [B, D, T] noisy trajectories, [B, D, 3] ids, [B, D] state -> [B, D, d_feat].
    pub fn forward(
        &self,
        traj: &Tensor,
        ids: &Tensor,
        state: &Tensor,
    ) -> Result<Tensor, ModelError> {
        let (b, d, _) = traj.dims3()?;
        let mut x = self.mlp.forward(traj)?;
        for (k, table) in self.tables.iter().enumerate() {
            let rows = table.embeddings().dims()[0];
            let col = ids.narrow(2, k, 1)?.flatten_all()?;
            let max = col.max(0)?.to_scalar::<u32>()? as usize;
            if max >= rows {
                return Err(ModelError::Id {
                    table: TABLES[k],
                    id: max,
                    size: rows,
                });
            }
            x = (x + table.forward(&col)?.reshape((b, d, ()))?)?;
        }
        let s = self.state.forward(&state.reshape((b, d, 1))?)?;
        Ok((x + s)?)
    }
}
