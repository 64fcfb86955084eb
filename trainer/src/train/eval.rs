//! Evaluation on held-out samples (flow loss, sampled-action MSE against two baselines) and sampling, over
//! the streaming loader's batches.

use std::collections::{BTreeMap, HashMap};

use serde::Serialize;

use super::TrainError;
use super::data::{domain_name, embodiment_names, host_batch};
use crate::loader::{Batch, Loader};
use crate::model::{HostBatch, ModelBatch, Rng, Sat, TauDistribution};

/// Errors of one group of samples.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Metrics {
    /// Samples.
    pub samples: usize,
    /// Flow-matching loss (normalized units).
    pub flow_loss: f64,
    /// MSE of the sampled chunks (normalized units).
    pub mse: f64,
    /// MSE of "hold the current state" (normalized units).
    pub hold_state_mse: f64,
    /// MSE of "predict the training mean chunk" (normalized units).
    pub mean_chunk_mse: f64,
    /// MSE of the sampled chunks in joint units (rad, m).
    pub mse_joint_units: f64,
    /// Hold-state MSE in joint units.
    pub hold_state_mse_joint_units: f64,
    /// Mean-chunk MSE in joint units.
    pub mean_chunk_mse_joint_units: f64,
}

#[derive(Debug, Clone, Default)]
struct Acc {
    samples: usize,
    flow: f64,
    n: f64,
    sq: [f64; 6],
}

impl Acc {
    fn metrics(&self) -> Metrics {
        let n = self.n.max(1.0);
        Metrics {
            samples: self.samples,
            flow_loss: self.flow / self.samples.max(1) as f64,
            mse: self.sq[0] / n,
            hold_state_mse: self.sq[1] / n,
            mean_chunk_mse: self.sq[2] / n,
            mse_joint_units: self.sq[3] / n,
            hold_state_mse_joint_units: self.sq[4] / n,
            mean_chunk_mse_joint_units: self.sq[5] / n,
        }
    }
}

/// The evaluation report (`eval --json` prints it).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct EvalReport {
    /// Euler steps used.
    pub sample_steps: usize,
    /// Scale of the starting noise used.
    pub sample_noise: f32,
    /// The checkpoint's weights sampled with (`ema` or `raw`; [`super::session::eval_run`] sets it).
    pub weights: super::Weights,
    /// All held-out samples.
    pub overall: Metrics,
    /// By embodiment name.
    pub per_embodiment: BTreeMap<String, Metrics>,
    /// By domain.
    pub per_domain: BTreeMap<String, Metrics>,
}

/// Mean normalized chunk per (embodiment, joint index, step) over training samples (the baseline).
#[derive(Debug, Clone, Default)]
pub struct MeanChunk {
    sums: HashMap<(u16, u16), (Vec<f64>, Vec<f64>)>,
}

impl MeanChunk {
    /// Averages the valid steps of one epoch of `loader` (normalized units).
    pub fn fit(loader: &mut Loader) -> Result<MeanChunk, TrainError> {
        let mut m = MeanChunk::default();
        while let Some(b) = loader.next_batch()? {
            m.add(&b);
        }
        Ok(m)
    }

    /// Adds the valid steps of a batch.
    pub fn add(&mut self, b: &Batch) {
        let (d, t) = (b.max_joints, b.horizon);
        for i in 0..b.size {
            let e = b.embodiment[i] as u16;
            for k in 0..d {
                let tok = i * d + k;
                if !b.token_mask[tok] {
                    continue;
                }
                let (s, c) = self
                    .sums
                    .entry((e, b.joint_index[tok] as u16))
                    .or_insert_with(|| (vec![0.0; t], vec![0.0; t]));
                for step in 0..t {
                    if b.action_mask[i * t + step] {
                        s[step] += b.actions[tok * t + step] as f64;
                        c[step] += 1.0;
                    }
                }
            }
        }
    }

    /// The mean of step `k` of a joint (0 when unseen).
    pub fn get(&self, e: u16, joint: u16, k: usize) -> f32 {
        self.sums
            .get(&(e, joint))
            .and_then(|(s, c)| {
                (c.get(k).copied().unwrap_or(0.0) > 0.0).then(|| (s[k] / c[k]) as f32)
            })
            .unwrap_or(0.0)
    }
}

/// Sampled chunks of a host batch in normalized units: [B][D_max * T].
pub fn sample_batch(
    model: &Sat,
    batch: &HostBatch,
    steps: usize,
    noise: f32,
    rng: &mut Rng,
) -> Result<Vec<Vec<f32>>, TrainError> {
    let mb = ModelBatch::from_host(batch, model.cfg.points, model.device())?;
    let a = model.sample(&mb, steps, noise, rng)?.to_vec3::<f32>()?;
    Ok(a.into_iter()
        .map(|rows| rows.into_iter().flatten().collect())
        .collect())
}

/// Evaluates `model` on one epoch of `heldout`, with the mean-chunk baseline fitted on one epoch of
/// `train` (both loaders normalize with the run's statistics), sampling with `steps` Euler steps from
/// noise scaled by `noise`.
pub fn evaluate(
    model: &Sat,
    heldout: &mut Loader,
    train: &mut Loader,
    steps: usize,
    noise: f32,
    seed: u64,
    tau_distribution: TauDistribution,
) -> Result<EvalReport, TrainError> {
    let mean = MeanChunk::fit(train)?;
    let names = embodiment_names(heldout);
    let table = model.cfg.instructions;
    let mut sample_rng = Rng::derive(seed, 3);
    let mut flow_rng = Rng::derive(seed, 4);
    let (mut all, mut by_e, mut by_d) = (
        Acc::default(),
        BTreeMap::<String, Acc>::new(),
        BTreeMap::<String, Acc>::new(),
    );
    while let Some(b) = heldout.next_batch()? {
        let host = host_batch(&b, table, heldout.normalizers())?;
        let mut raw = b.clone();
        heldout.denormalize(&mut raw)?;
        let sampled = sample_batch(model, &host, steps, noise, &mut sample_rng)?;
        let mb = ModelBatch::from_host(&host, model.cfg.points, model.device())?;
        let flow_noise = flow_rng.normals(host.batch_size * host.d_max * host.horizon);
        let tau: Vec<f32> = (0..host.batch_size)
            .map(|_| tau_distribution.draw(&mut flow_rng))
            .collect();
        let flows = model
            .flow_loss(&mb, &flow_noise, &tau, None)?
            .per_sample
            .to_vec1::<f32>()?;
        let normalizers = heldout.normalizers().unwrap_or_default();
        let (d, t) = (b.max_joints, b.horizon);
        for i in 0..b.size {
            let e = b.embodiment[i] as u16;
            let ds = b.dataset[i] as usize;
            let mut acc = Acc {
                samples: 1,
                flow: flows[i] as f64,
                ..Acc::default()
            };
            for k in 0..d {
                let tok = i * d + k;
                if !b.token_mask[tok] {
                    continue;
                }
                let j = b.joint_index[tok] as u16;
                let affine = match normalizers.get(ds) {
                    Some(n) => *n.action(e, j)?,
                    None => crate::loader::Affine {
                        center: 0.0,
                        scale: 1.0,
                    },
                };
                // Hold the state: the anchor position, in the action's normalization.
                let hold_raw = raw.state[tok];
                let hold = affine.apply(hold_raw);
                for s in 0..t {
                    if !b.action_mask[i * t + s] {
                        continue;
                    }
                    let truth = b.actions[tok * t + s];
                    let truth_raw = raw.actions[tok * t + s];
                    let preds = [sampled[i][k * t + s], hold, mean.get(e, j, s)];
                    for (p, &y) in preds.iter().enumerate() {
                        acc.sq[p] += ((y - truth) as f64).powi(2);
                        let yj = if p == 1 { hold_raw } else { affine.invert(y) };
                        acc.sq[3 + p] += ((yj - truth_raw) as f64).powi(2);
                    }
                    acc.n += 1.0;
                }
            }
            let name = names
                .get(&(ds, e))
                .cloned()
                .unwrap_or_else(|| format!("embodiment {e}"));
            for target in [
                &mut all,
                by_e.entry(name).or_default(),
                by_d.entry(domain_name(b.domain[i]).to_string())
                    .or_default(),
            ] {
                target.samples += acc.samples;
                target.flow += acc.flow;
                target.n += acc.n;
                for k in 0..6 {
                    target.sq[k] += acc.sq[k];
                }
            }
        }
    }
    if all.samples == 0 {
        return Err(TrainError::EmptySource);
    }
    Ok(EvalReport {
        sample_steps: steps,
        sample_noise: noise,
        weights: super::Weights::Raw,
        overall: all.metrics(),
        per_embodiment: by_e.into_iter().map(|(k, v)| (k, v.metrics())).collect(),
        per_domain: by_d.into_iter().map(|(k, v)| (k, v.metrics())).collect(),
    })
}
