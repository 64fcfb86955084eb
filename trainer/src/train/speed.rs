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
use crate::model::synthetic::sample;
use crate::model::{HostBatch, ModelBatch, Rng};

/// What [`run`] measured.
#[derive(Debug, Clone, Serialize)]
pub struct SpeedReport {
    /// The device measured: `cpu` or `cuda`.
    pub device: String,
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
    /// candle's f32 matmul peak in the same run (the best 512^2 or 1024^2 product over at least
    /// [`PEAK_SECONDS`] at each size), GFLOP/s.
    pub matmul_peak_gflop_s: f64,
    /// achieved / peak.
    pub fraction_of_peak: f64,
    /// CPU seconds (user + system, every thread of the process) per training step: on a machine shared with
    /// other jobs the wall-clock time includes the waits for a core, this does not.
    pub train_cpu_s_per_step: f64,
    /// The matmul peak per CPU second (the best product's FLOPs over the CPU time it took), GFLOP/s.
    pub matmul_peak_gflop_per_cpu_s: f64,
    /// FLOPs per CPU second of a training step over the matmul's FLOPs per CPU second.
    pub fraction_of_peak_cpu: f64,
    /// Sampling latency of one chunk (D_a 24), ms, by K.
    pub sample_latency_ms: BTreeMap<String, f64>,
    /// Cores available.
    pub threads: usize,
}

/// CPU time (user + system) of this process so far, seconds (0 where `getrusage` is not available).
pub fn process_cpu_s() -> f64 {
    #[cfg(unix)]
    {
        // SAFETY: getrusage writes into the zero-initialised struct it is given.
        let mut u: libc::rusage = unsafe { std::mem::zeroed() };
        if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } == 0 {
            let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
            return tv(u.ru_utime) + tv(u.ru_stime);
        }
    }
    0.0
}

/// Shortest time each peak measurement runs: a best of a few products under-reads the peak (on these
/// 2 vCPUs the best of 3 products at 1024^2 read 90-124 GFLOP/s, the best of 20 read 189).
pub const PEAK_SECONDS: f64 = 2.0;

/// f32 GEMM peak of candle's CPU matmul per CPU second: the best run of 4 n x n products (long enough for
/// the kernel's CPU accounting) over at least `reps` runs and [`PEAK_SECONDS`], FLOPs per CPU second of the
/// process.
pub fn matmul_peak_cpu(dev: &Device, n: usize, reps: usize) -> Result<f64, TrainError> {
    best_matmul_rate(dev, n, reps, 4, process_cpu_s)
}

/// f32 GEMM peak of candle's CPU matmul: the best n x n product over at least `reps` products and
/// [`PEAK_SECONDS`], FLOP/s.
pub fn matmul_peak(dev: &Device, n: usize, reps: usize) -> Result<f64, TrainError> {
    let start = Instant::now();
    best_matmul_rate(dev, n, reps, 1, || start.elapsed().as_secs_f64())
}

/// The best over at least `reps` runs (and at least [`PEAK_SECONDS`] of wall time) of `products` n x n f32
/// products, in FLOPs per unit of `clock` (seconds).
fn best_matmul_rate(
    dev: &Device,
    n: usize,
    reps: usize,
    products: usize,
    clock: impl Fn() -> f64,
) -> Result<f64, TrainError> {
    let a = Tensor::randn(0f32, 1.0, (n, n), dev)?;
    let b = Tensor::randn(0f32, 1.0, (n, n), dev)?;
    let mut best = 0f64;
    let began = Instant::now();
    let mut done = 0;
    while done < reps || began.elapsed().as_secs_f64() < PEAK_SECONDS {
        let t = clock();
        for _ in 0..products {
            let c = a.matmul(&b)?;
            let _ = c.sum_all()?.to_scalar::<f32>()?;
        }
        let spent = (clock() - t).max(1e-9);
        best = best.max(products as f64 * 2.0 * (n * n * n) as f64 / spent);
        done += 1;
    }
    Ok(best)
}

/// The best of `peak` ([`matmul_peak`] or [`matmul_peak_cpu`]) at 512^2 and 1024^2.
fn peak_over_sizes(
    dev: &Device,
    reps: usize,
    peak: fn(&Device, usize, usize) -> Result<f64, TrainError>,
) -> Result<f64, TrainError> {
    Ok(peak(dev, 512, reps)?.max(peak(dev, 1024, reps)?))
}

/// Measures `cfg` at `batch_size` (D_a 12 / 24 / 38 / 54 mixed, as in a cross-embodiment mixture) on
/// `dev`: `steps` timed training steps after one warm-up step, `reps` timed samplings per K, and candle's
/// matmul peak on the same device. Every timed region ends by reading a value back, so a GPU's queue is
/// drained inside it.
pub fn run(
    cfg: &RunConfig,
    batch_size: usize,
    steps: usize,
    reps: usize,
    dev: &Device,
) -> Result<SpeedReport, TrainError> {
    let peak = peak_over_sizes(dev, reps.max(10), matmul_peak)?;
    let peak_cpu = peak_over_sizes(dev, reps.max(10), matmul_peak_cpu)?;
    let mut trainer = Trainer::new(cfg.clone(), None, dev, "")?;
    let mut rng = Rng::new(0);
    // D_a of a heterogeneous mixture: xHand (12), Shadow (24), the SAT rig (38), bimanual hands (54).
    let sizes = [12usize, 24, 38, 54];
    let parts: Vec<HostBatch> = (0..batch_size)
        .map(|i| sample(&mut rng, &cfg.model, sizes[i % 4], None))
        .collect();
    let refs: Vec<&HostBatch> = parts.iter().collect();
    let batch = stack(&refs)?;
    trainer.train_step(&batch)?;
    let (t, cpu0) = (Instant::now(), process_cpu_s());
    for _ in 0..steps.max(1) {
        trainer.train_step(&batch)?;
    }
    let step_s = t.elapsed().as_secs_f64() / steps.max(1) as f64;
    let cpu_step = (process_cpu_s() - cpu0) / steps.max(1) as f64;
    // Training ~ 3x the forward work (forward, and the backward's two products per layer).
    let flops = 3.0 * forward_flops(&cfg.model, batch_size, batch.d_max, 1);
    let achieved = flops / step_s;
    let one = sample(&mut rng, &cfg.model, 24, None);
    let mb = ModelBatch::from_host(&one, cfg.model.points, dev)?;
    let mut latency = BTreeMap::new();
    for k in [10usize, 1] {
        trainer.model.sample(&mb, k, 1.0, &mut rng)?;
        let t = Instant::now();
        for _ in 0..reps.max(1) {
            trainer
                .model
                .sample(&mb, k, 1.0, &mut rng)?
                .sum_all()?
                .to_scalar::<f32>()?;
        }
        latency.insert(
            format!("K={k}"),
            t.elapsed().as_secs_f64() / reps.max(1) as f64 * 1e3,
        );
    }
    Ok(SpeedReport {
        device: if dev.is_cuda() { "cuda" } else { "cpu" }.to_string(),
        parameters: trainer.model.parameter_count(),
        batch_size,
        d_max: batch.d_max,
        train_step_s: step_s,
        train_samples_per_s: batch_size as f64 / step_s,
        train_gflop_per_step: flops / 1e9,
        achieved_gflop_s: achieved / 1e9,
        matmul_peak_gflop_s: peak / 1e9,
        fraction_of_peak: achieved / peak,
        train_cpu_s_per_step: cpu_step,
        matmul_peak_gflop_per_cpu_s: peak_cpu / 1e9,
        fraction_of_peak_cpu: flops / cpu_step.max(1e-9) / peak_cpu,
        sample_latency_ms: latency,
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
    })
}
