//! Language tokens: a frozen T5 encoder (candle-transformers) projected to the transformer width, or, offline,
//! a learned embedding per instruction id.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use candle_core::{DType, Device, Tensor};
use candle_nn::{Embedding, Module, VarBuilder};
use candle_transformers::models::t5;

use super::ModelError;
use super::config::SatConfig;
use super::nn::{Linear, embedding, linear};

/// The encoder of instructions.
pub enum Language {
    /// Offline fallback: one learned token per dataset-stable instruction id (0 = no instruction).
    Table(Embedding),
    /// A frozen T5 encoder, its outputs cached per instruction, projected by a learned linear layer.
    T5(Box<T5Language>),
}

/// A loaded T5 encoder with its tokenizer.
pub struct T5Language {
    encoder: Mutex<t5::T5EncoderModel>,
    tokenizer: tokenizers::Tokenizer,
    proj: Linear,
    d_model: usize,
    max_tokens: usize,
    pad_id: u32,
    cache: Mutex<HashMap<String, Vec<f32>>>,
    device: Device,
}

impl std::fmt::Debug for Language {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Language::Table(_) => write!(f, "Language::Table"),
            Language::T5(t) => write!(f, "Language::T5(d_model {})", t.d_model),
        }
    }
}

/// Language tokens of a batch.
#[derive(Debug, Clone)]
pub struct LanguageTokens {
    /// [B, L, width].
    pub tokens: Tensor,
    /// [B * L]: false for padding after a short instruction.
    pub valid: Vec<bool>,
    /// L.
    pub len: usize,
}

/// Files of a T5 directory: `config.json`, `model.safetensors` and `tokenizer.json`.
pub fn t5_files(dir: &Path) -> [PathBuf; 3] {
    [
        dir.join("config.json"),
        dir.join("model.safetensors"),
        dir.join("tokenizer.json"),
    ]
}

impl Language {
    /// The offline table, under `vb`.
    pub fn table(cfg: &SatConfig, vb: VarBuilder) -> Result<Language, ModelError> {
        Ok(Language::Table(embedding(
            cfg.instructions,
            cfg.width(),
            vb.pp("instruction"),
        )?))
    }

    /// A T5 encoder read from `dir` (frozen; its weights stay outside `vb`), with a learned projection
    /// d_model -> width under `vb`.
    pub fn t5(
        cfg: &SatConfig,
        dir: &Path,
        vb: VarBuilder,
        device: &Device,
    ) -> Result<Language, ModelError> {
        let [config, weights, tokenizer] = t5_files(dir);
        let read = |p: &Path| {
            std::fs::read(p).map_err(|e| ModelError::T5 {
                path: p.to_path_buf(),
                message: e.to_string(),
            })
        };
        let t5cfg: t5::Config =
            serde_json::from_slice(&read(&config)?).map_err(|e| ModelError::T5 {
                path: config.clone(),
                message: format!("not a T5 config: {e}"),
            })?;
        let vbt = VarBuilder::from_buffered_safetensors(read(&weights)?, DType::F32, device)
            .map_err(|e| ModelError::T5 {
                path: weights.clone(),
                message: e.to_string(),
            })?;
        let encoder = t5::T5EncoderModel::load(vbt, &t5cfg).map_err(|e| ModelError::T5 {
            path: weights.clone(),
            message: format!("does not hold the encoder the config describes: {e}"),
        })?;
        let tok = tokenizers::Tokenizer::from_file(&tokenizer).map_err(|e| ModelError::T5 {
            path: tokenizer.clone(),
            message: e.to_string(),
        })?;
        Ok(Language::T5(Box::new(T5Language {
            encoder: Mutex::new(encoder),
            tokenizer: tok,
            proj: linear(t5cfg.d_model, cfg.width(), vb.pp("t5_proj"))?,
            d_model: t5cfg.d_model,
            max_tokens: cfg.language_tokens.max(1),
            pad_id: t5cfg.pad_token_id as u32,
            cache: Mutex::new(HashMap::new()),
            device: device.clone(),
        })))
    }

    /// Language tokens of a batch.
    pub fn forward(
        &self,
        ids: &[u32],
        ids_tensor: &Tensor,
        strings: Option<&[Option<String>]>,
    ) -> Result<LanguageTokens, ModelError> {
        match self {
            Language::Table(table) => {
                let rows = table.embeddings().dims()[0];
                if let Some(&bad) = ids.iter().find(|&&i| i as usize >= rows) {
                    return Err(ModelError::Id {
                        table: "instruction",
                        id: bad as usize,
                        size: rows,
                    });
                }
                let tokens = table.forward(ids_tensor)?.unsqueeze(1)?;
                Ok(LanguageTokens {
                    tokens,
                    valid: vec![true; ids.len()],
                    len: 1,
                })
            }
            Language::T5(t) => {
                let b = ids.len();
                let empty = vec![None; b];
                let strings = strings.unwrap_or(&empty);
                let encoded = strings
                    .iter()
                    .map(|s| t.encode(s.as_deref().unwrap_or("")))
                    .collect::<Result<Vec<_>, _>>()?;
                let len = encoded
                    .iter()
                    .map(|e| e.len() / t.d_model)
                    .max()
                    .unwrap_or(1)
                    .max(1);
                let mut data = vec![0f32; b * len * t.d_model];
                let mut valid = vec![false; b * len];
                for (i, e) in encoded.iter().enumerate() {
                    let n = e.len() / t.d_model;
                    data[i * len * t.d_model..i * len * t.d_model + e.len()].copy_from_slice(e);
                    valid[i * len..i * len + n]
                        .iter_mut()
                        .for_each(|v| *v = true);
                }
                let x = Tensor::from_vec(data, (b, len, t.d_model), &t.device)?;
                Ok(LanguageTokens {
                    tokens: t.proj.forward(&x)?,
                    valid,
                    len,
                })
            }
        }
    }
}

impl T5Language {
    /// The encoder's output for one instruction, [n, d_model] flattened (cached).
    fn encode(&self, text: &str) -> Result<Vec<f32>, ModelError> {
        let cache = self.cache.lock().map_err(|_| ModelError::Poisoned)?;
        if let Some(v) = cache.get(text) {
            return Ok(v.clone());
        }
        drop(cache);
        let enc = self
            .tokenizer
            .encode(text, true)
            .map_err(|e| ModelError::Tokenize {
                text: text.into(),
                message: e.to_string(),
            })?;
        let mut ids: Vec<u32> = enc
            .get_ids()
            .iter()
            .copied()
            .take(self.max_tokens)
            .collect();
        if ids.is_empty() {
            ids.push(self.pad_id);
        }
        let n = ids.len();
        let input = Tensor::from_vec(ids, (1, n), &self.device)?;
        let out = {
            let mut enc = self.encoder.lock().map_err(|_| ModelError::Poisoned)?;
            enc.forward(&input)?
        };
        let v = out.flatten_all()?.to_vec1::<f32>()?;
        self.cache
            .lock()
            .map_err(|_| ModelError::Poisoned)?
            .insert(text.to_string(), v.clone());
        Ok(v)
    }
}
