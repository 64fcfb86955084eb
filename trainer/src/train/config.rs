//! A run's configuration file: `[model]` ([`SatConfig`]) and `[train]` ([`TrainConfig`]).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::TrainError;
use super::ema::EmaParams;
use super::optim::AdamWParams;
use crate::model::{SatConfig, TauDistribution};

/// Training hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Samples per batch.
    pub batch_size: usize,
    /// Optimizer steps of the whole schedule.
    pub steps: u64,
    /// Linear warm-up steps.
    pub warmup: u64,
    /// Peak learning rate (the paper: 1e-4).
    pub lr: f64,
    /// Learning rate at the end of the cosine decay (the paper: 1e-6).
    pub min_lr: f64,
    /// Peak learning rate of a fine-tune run started from a checkpoint (the paper: 1e-5).
    pub finetune_lr: f64,
    /// Gradient clipping: largest global L2 norm (0 = off).
    pub grad_clip: f64,
    /// Seed of initialisation, noise, flow times, shuffles and the held-out split.
    pub seed: u64,
    /// Steps between checkpoints.
    pub checkpoint_every: u64,
    /// Steps between `metrics.jsonl` lines.
    pub log_every: u64,
    /// Share of episodes held out for evaluation.
    pub heldout: f64,
    /// Euler steps K of the sampler (the paper's default 10).
    pub sample_steps: usize,
    /// Scale of the sampler's starting noise A_0: 1 (the default) draws it from N(0, I) as in training, 0
    /// starts at the noise mean (a deterministic sampler; not in the paper).
    #[serde(default = "unit_noise")]
    pub sample_noise: f32,
    /// Distribution of the flow time tau in training and in `eval`'s flow loss (`uniform`, the default,
    /// or pi0's `beta`).
    #[serde(default)]
    pub tau_distribution: TauDistribution,
    /// AdamW settings.
    #[serde(default)]
    pub adamw: AdamWParams,
    /// The moving average of the weights that `eval` and `predict` use (`[train.ema]`).
    #[serde(default)]
    pub ema: EmaParams,
    /// Validation during training (`[train.validation]`).
    #[serde(default)]
    pub validation: ValidationParams,
}

/// Validation during training: the held-out flow loss and one-step sampled error on a fixed set of
/// held-out batches, written to `metrics.jsonl` beside the training loss.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValidationParams {
    /// Steps between validations (0: none).
    pub every: u64,
    /// Held-out batches each validation reads: the first ones of the held-out episodes, the same at
    /// every validation.
    pub batches: usize,
}

impl Default for ValidationParams {
    fn default() -> Self {
        ValidationParams {
            every: 0,
            batches: 4,
        }
    }
}

fn unit_noise() -> f32 {
    1.0
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            batch_size: 64,
            steps: 100_000,
            warmup: 10_000,
            lr: 1e-4,
            min_lr: 1e-6,
            finetune_lr: 1e-5,
            grad_clip: 1.0,
            seed: 0,
            checkpoint_every: 1000,
            log_every: 10,
            heldout: 0.1,
            sample_steps: 10,
            sample_noise: 1.0,
            tau_distribution: TauDistribution::Uniform,
            adamw: AdamWParams::default(),
            ema: EmaParams::default(),
            validation: ValidationParams::default(),
        }
    }
}

/// The whole configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Model sizes.
    pub model: SatConfig,
    /// Training settings.
    #[serde(default)]
    pub train: TrainConfig,
}

impl RunConfig {
    /// Reads a TOML config file.
    pub fn read(path: &Path) -> Result<RunConfig, TrainError> {
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        let cfg: RunConfig = toml::from_str(&text).map_err(|e| TrainError::Config {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        cfg.model.validate().map_err(|e| TrainError::Config {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Ok(cfg)
    }

    /// The TOML text of this config.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}
