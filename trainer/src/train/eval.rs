//! Evaluation on held-out samples (flow loss, sampled-action MSE against two baselines) and prediction.

use std::collections::{BTreeMap, HashMap};

use serde::Serialize;

use super::TrainError;
use super::interim_data::{Normalizer, Record};
use crate::model::batch::stack;
use crate::model::{HostBatch, ModelBatch, Rng, Sat};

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
    /// All held-out samples.
    pub overall: Metrics,
    /// By embodiment name.
    pub per_embodiment: BTreeMap<String, Metrics>,
    /// By domain.
    pub per_domain: BTreeMap<String, Metrics>,
}

/// Mean normalized chunk per (embodiment, joint index, step) over training records (the baseline).
#[derive(Debug, Clone, Default)]
pub struct MeanChunk {
    sums: HashMap<(u16, u16), (Vec<f64>, Vec<f64>)>,
}

impl MeanChunk {
    /// Averages the valid steps of `records`.
    pub fn fit(records: &[&Record]) -> MeanChunk {
        let mut m = MeanChunk::default();
        for r in records {
            let t = r.input.horizon;
            for (j, &ji) in r.joint_index.iter().enumerate() {
                let e = r.input.ids[j * 3];
                let (s, c) = m
                    .sums
                    .entry((e, ji))
                    .or_insert_with(|| (vec![0.0; t], vec![0.0; t]));
                for k in 0..t {
                    if r.input.action_mask[k] {
                        s[k] += r.input.actions[j * t + k] as f64;
                        c[k] += 1.0;
                    }
                }
            }
        }
        m
    }

    /// The mean of step `k` of a joint (0 when unseen).
    pub fn get(&self, e: u16, joint: u16, k: usize) -> f32 {
        self.sums
            .get(&(e, joint))
            .and_then(|(s, c)| (c[k] > 0.0).then(|| (s[k] / c[k]) as f32))
            .unwrap_or(0.0)
    }
}

/// Sampled chunks in normalized units, one `[D_a * T]` vector per record, `batch_size` records at a time.
pub fn sample_records(
    model: &Sat,
    records: &[&Record],
    steps: usize,
    batch_size: usize,
    seed: u64,
) -> Result<Vec<Vec<f32>>, TrainError> {
    let mut rng = Rng::derive(seed, 3);
    let mut out = Vec::with_capacity(records.len());
    for chunk in records.chunks(batch_size.max(1)) {
        let parts: Vec<&HostBatch> = chunk.iter().map(|r| &r.input).collect();
        let batch = stack(&parts)?;
        let mb = ModelBatch::from_host(&batch, model.cfg.points, model.device())?;
        let a = model.sample(&mb, steps, &mut rng)?.to_vec3::<f32>()?;
        for (i, r) in chunk.iter().enumerate() {
            let d = r.joint_index.len();
            out.push(a[i][..d].iter().flatten().copied().collect());
        }
    }
    Ok(out)
}

/// Evaluates `model` on `heldout`, with the mean-chunk baseline fitted on `train`.
pub fn evaluate(
    model: &Sat,
    heldout: &[&Record],
    train: &[&Record],
    norm: &Normalizer,
    steps: usize,
    batch_size: usize,
    seed: u64,
) -> Result<EvalReport, TrainError> {
    let mean = MeanChunk::fit(train);
    let sampled = sample_records(model, heldout, steps, batch_size, seed)?;
    let mut rng = Rng::derive(seed, 4);
    let mut flows = Vec::with_capacity(heldout.len());
    for chunk in heldout.chunks(batch_size.max(1)) {
        let parts: Vec<&HostBatch> = chunk.iter().map(|r| &r.input).collect();
        let batch = stack(&parts)?;
        let mb = ModelBatch::from_host(&batch, model.cfg.points, model.device())?;
        let noise = rng.normals(batch.batch_size * batch.d_max * batch.horizon);
        let tau: Vec<f32> = (0..batch.batch_size)
            .map(|_| rng.uniform() as f32)
            .collect();
        let fl = model.flow_loss(&mb, &noise, &tau, None)?;
        flows.extend(fl.per_sample.to_vec1::<f32>()?);
    }
    let (mut all, mut by_e, mut by_d) = (
        Acc::default(),
        BTreeMap::<String, Acc>::new(),
        BTreeMap::<String, Acc>::new(),
    );
    for (i, r) in heldout.iter().enumerate() {
        let t = r.input.horizon;
        let mut acc = Acc {
            samples: 1,
            flow: flows[i] as f64,
            ..Acc::default()
        };
        for (j, &ji) in r.joint_index.iter().enumerate() {
            let e = r.input.ids[j * 3];
            let state = r.input.state[j];
            for k in 0..t {
                if !r.input.action_mask[k] {
                    continue;
                }
                let truth = r.input.actions[j * t + k];
                let preds = [sampled[i][j * t + k], state, mean.get(e, ji, k)];
                let raw = r.raw_actions[j * t + k];
                for (p, &y) in preds.iter().enumerate() {
                    acc.sq[p] += ((y - truth) as f64).powi(2);
                    let yj = norm.denormalize(e, ji, y).unwrap_or(y);
                    acc.sq[3 + p] += ((yj - raw) as f64).powi(2);
                }
                acc.n += 1.0;
            }
        }
        for target in [
            &mut all,
            by_e.entry(r.embodiment.clone()).or_default(),
            by_d.entry(r.domain.clone()).or_default(),
        ] {
            target.samples += acc.samples;
            target.flow += acc.flow;
            target.n += acc.n;
            for k in 0..6 {
                target.sq[k] += acc.sq[k];
            }
        }
    }
    Ok(EvalReport {
        sample_steps: steps,
        overall: all.metrics(),
        per_embodiment: by_e.into_iter().map(|(k, v)| (k, v.metrics())).collect(),
        per_domain: by_d.into_iter().map(|(k, v)| (k, v.metrics())).collect(),
    })
}
