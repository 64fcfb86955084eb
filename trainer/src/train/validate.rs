//! Validation during training, as Diffusion Policy's `val_loss` and DP3's validation: every
//! `[train.validation] every` steps, the flow loss and the one-step sampled error (K = 1, the point
//! prediction) on a fixed set of held-out batches, with the weights `eval` uses. The noise and flow times
//! are drawn from the run's seed afresh for each validation, so every validation sees the same draws and
//! the curve moves only with the weights. It draws nothing from the training generator, so a run with
//! validation trains exactly as one without.

use serde::{Deserialize, Serialize};

use super::TrainError;
use super::data::host_batch;
use crate::loader::Loader;
use crate::model::{HostBatch, ModelBatch, Rng, Sat, TauDistribution};

/// Stream labels of [`Rng::derive`] for the validation's flow draws and sampling noise (`eval` uses 3
/// and 4).
const FLOW_STREAM: u64 = 5;
const SAMPLE_STREAM: u64 = 6;

/// What one validation measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeldoutScore {
    /// Held-out samples it read.
    pub samples: usize,
    /// Mean per-sample flow loss.
    pub flow_loss: f64,
    /// Mean squared error of the one-step sampled chunk against the truth, over the real joints and
    /// steps (normalized units).
    pub mse: f64,
}

/// A fixed set of held-out batches and the draws that score a model on them.
#[derive(Debug)]
pub struct Validation {
    batches: Vec<HostBatch>,
    seed: u64,
    tau_distribution: TauDistribution,
}

impl Validation {
    /// Validation on `batches`, drawing its noise and flow times from `seed`.
    pub fn new(
        batches: Vec<HostBatch>,
        seed: u64,
        tau_distribution: TauDistribution,
    ) -> Validation {
        Validation {
            batches,
            seed,
            tau_distribution,
        }
    }

    /// Validation on the first `max_batches` batches of `loader` (the held-out episodes, in the loader's
    /// seeded order); none when the loader has no batch.
    pub fn from_loader(
        loader: &mut Loader,
        instruction_table: usize,
        max_batches: usize,
        seed: u64,
        tau_distribution: TauDistribution,
    ) -> Result<Option<Validation>, TrainError> {
        let mut batches = Vec::new();
        while batches.len() < max_batches {
            let Some(b) = loader.next_batch()? else { break };
            batches.push(host_batch(&b, instruction_table, loader.normalizers())?);
        }
        Ok((!batches.is_empty()).then(|| Validation::new(batches, seed, tau_distribution)))
    }

    /// Scores `model` on the batches.
    pub fn measure(&self, model: &Sat) -> Result<HeldoutScore, TrainError> {
        let mut flow_rng = Rng::derive(self.seed, FLOW_STREAM);
        let mut sample_rng = Rng::derive(self.seed, SAMPLE_STREAM);
        let (mut samples, mut flow, mut sq, mut n) = (0usize, 0f64, 0f64, 0f64);
        for b in &self.batches {
            let mb = ModelBatch::from_host(b, model.cfg.points, model.device())?;
            let noise = flow_rng.normals(b.batch_size * b.d_max * b.horizon);
            let tau: Vec<f32> = (0..b.batch_size)
                .map(|_| self.tau_distribution.draw(&mut flow_rng))
                .collect();
            let per_sample = model
                .flow_loss(&mb, &noise, &tau, None)?
                .per_sample
                .to_vec1::<f32>()?;
            flow += per_sample.iter().map(|&l| l as f64).sum::<f64>();
            samples += b.batch_size;
            let sampled = model
                .sample(&mb, 1, 1.0, &mut sample_rng)?
                .flatten_all()?
                .to_vec1::<f32>()?;
            let (d, t) = (b.d_max, b.horizon);
            for i in 0..b.batch_size {
                for k in 0..d {
                    if !b.token_mask[i * d + k] {
                        continue;
                    }
                    for s in 0..t {
                        if !b.action_mask[i * t + s] {
                            continue;
                        }
                        let at = (i * d + k) * t + s;
                        sq += ((sampled[at] - b.actions[at]) as f64).powi(2);
                        n += 1.0;
                    }
                }
            }
        }
        Ok(HeldoutScore {
            samples,
            flow_loss: flow / samples.max(1) as f64,
            mse: sq / n.max(1.0),
        })
    }
}
