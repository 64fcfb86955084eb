//! The policy speed benchmark (`satdata-trainer policy-bench`, `cargo bench --bench policy`): training
//! samples/s of a config at a batch of mixed D_a, its achieved FLOP/s beside candle's f32 matmul peak measured
//! in the same run, and the sampling latency per chunk for K = 10 and K = 1.

use std::collections::BTreeMap;
use std::time::Instant;

use candle_core::{Device, Tensor};
use serde::Serialize;

use super::{RunConfig, TrainError, Trainer};
use crate::model::batch::stack;
use crate::model::flops::forward_flops;
use crate::model::{HostBatch, ModelBatch, Rng, SatConfig};

/// What [`run`] measured.
#[derive(Debug, Clone, Serialize)]
pub struct SpeedReport {
    /// Parameters of the model (T5 excluded).
    pub parameters: usize,
    /// Samples per training batch.
    pub batch_size: usize,
    /// D_max of the batch.
    pub d_max: usize,
    /// Seconds per training step (forward, backward, clip, AdamW).
    pub train_step_s: f64,
    /// Training samples per second.
    pub train_samples_per_s: f64,
    /// Estimated FLOPs of a step (3x the forward's, from the layer shapes).
    pub train_gflop_per_step: f64,
    /// Achieved GFLOP/s.
    pub achieved_gflop_s: f64,
    /// candle's f32 matmul peak in the same run (best 1024 x 1024 product), GFLOP/s.
    pub matmul_peak_gflop_s: f64,
    /// achieved / peak.
    pub fraction_of_peak: f64,
    /// Sampling latency of one chunk (D_a 24), ms, by K.
    pub sample_latency_ms: BTreeMap<String, f64>,
    /// Cores available.
    pub threads: usize,
}

fn sample(rng: &mut Rng, cfg: &SatConfig, d: usize) -> HostBatch {
    let (t, to, m) = (cfg.horizon, cfg.obs_horizon, cfg.points);
    HostBatch {
        batch_size: 1,
        d_max: d,
        horizon: t,
        obs_horizon: to,
        points_per_cloud: m,
        actions: (0..d * t)
            .map(|_| rng.uniform() as f32 * 2.0 - 1.0)
            .collect(),
        token_mask: vec![true; d],
        ids: (0..d)
            .flat_map(|j| [3u16, 1 + (j % 40) as u16, 1 + (j % 6) as u16])
            .collect(),
        action_mask: vec![true; t],
        state: (0..d).map(|_| rng.uniform() as f32 - 0.5).collect(),
        hold: (0..d).map(|_| rng.uniform() as f32 - 0.5).collect(),
        points: (0..to * m * 3)
            .map(|_| rng.uniform() as f32 * 0.4)
            .collect(),
        point_counts: vec![m as u32; to],
        instruction: vec![None],
        instruction_id: vec![1],
        embodiment: vec![3],
        domain: vec!["sim".into()],
        sample_id: vec![0],
    }
}

/// f32 GEMM peak of candle's CPU matmul: the best of `reps` n x n products, FLOP/s.
pub fn matmul_peak(n: usize, reps: usize) -> Result<f64, TrainError> {
    let dev = Device::Cpu;
    let a = Tensor::randn(0f32, 1.0, (n, n), &dev)?;
    let b = Tensor::randn(0f32, 1.0, (n, n), &dev)?;
    let mut best = 0f64;
    for _ in 0..reps {
        let t = Instant::now();
        let c = a.matmul(&b)?;
        let _ = c.sum_all()?.to_scalar::<f32>()?;
        best = best.max(2.0 * (n * n * n) as f64 / t.elapsed().as_secs_f64());
    }
    Ok(best)
}

/// Measures `cfg` at `batch_size` (D_a 12 / 24 / 38 / 54 mixed, as in a cross-embodiment mixture):
/// `steps` timed training steps after one warm-up step, `reps` timed samplings per K.
pub fn run(
    cfg: &RunConfig,
    batch_size: usize,
    steps: usize,
    reps: usize,
) -> Result<SpeedReport, TrainError> {
    let dev = Device::Cpu;
    let peak = matmul_peak(1024, reps.max(3))?;
    let mut trainer = Trainer::new(cfg.clone(), None, &dev, "")?;
    let mut rng = Rng::new(0);
    // D_a of a heterogeneous mixture: xHand (12), Shadow (24), the SAT rig (38), bimanual hands (54).
    let sizes = [12usize, 24, 38, 54];
    let parts: Vec<HostBatch> = (0..batch_size)
        .map(|i| sample(&mut rng, &cfg.model, sizes[i % 4]))
        .collect();
    let refs: Vec<&HostBatch> = parts.iter().collect();
    let batch = stack(&refs)?;
    trainer.train_step(&batch)?;
    let t = Instant::now();
    for _ in 0..steps.max(1) {
        trainer.train_step(&batch)?;
    }
    let step_s = t.elapsed().as_secs_f64() / steps.max(1) as f64;
    // Training ~ 3x the forward work (forward, and the backward's two products per layer).
    let flops = 3.0 * forward_flops(&cfg.model, batch_size, batch.d_max, 1);
    let achieved = flops / step_s;
    let one = sample(&mut rng, &cfg.model, 24);
    let mb = ModelBatch::from_host(&one, cfg.model.points, &dev)?;
    let mut latency = BTreeMap::new();
    for k in [10usize, 1] {
        trainer.model.sample(&mb, k, &mut rng)?;
        let t = Instant::now();
        for _ in 0..reps.max(1) {
            trainer.model.sample(&mb, k, &mut rng)?;
        }
        latency.insert(
            format!("K={k}"),
            t.elapsed().as_secs_f64() / reps.max(1) as f64 * 1e3,
        );
    }
    Ok(SpeedReport {
        parameters: trainer.model.parameter_count(),
        batch_size,
        d_max: batch.d_max,
        train_step_s: step_s,
        train_samples_per_s: batch_size as f64 / step_s,
        train_gflop_per_step: flops / 1e9,
        achieved_gflop_s: achieved / 1e9,
        matmul_peak_gflop_s: peak / 1e9,
        fraction_of_peak: achieved / peak,
        sample_latency_ms: latency,
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
    })
}
