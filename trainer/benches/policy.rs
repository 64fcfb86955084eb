//! Policy benchmark: training samples/s of `configs/sat-d64.toml` at batch 64, its achieved FLOP/s beside
//! candle's f32 matmul peak measured in the same run, and the sampling latency per chunk for K = 10 and K = 1.
//!
//! `cargo bench -p satdata-trainer --bench policy` (add `-- --quick` for fewer repetitions). Prints one JSON
//! object; the figures in trainer/README.md come from it.

use std::path::PathBuf;
use std::time::Instant;

use candle_core::{Device, Tensor};
use satdata_trainer::model::batch::stack;
use satdata_trainer::model::flops::forward_flops;
use satdata_trainer::model::{HostBatch, ModelBatch, Rng, SatConfig};
use satdata_trainer::train::{RunConfig, Trainer};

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

/// f32 GEMM peak of candle's CPU matmul: the best of several n x n products.
fn matmul_peak(n: usize, reps: usize) -> f64 {
    let dev = Device::Cpu;
    let a = Tensor::randn(0f32, 1.0, (n, n), &dev).unwrap_or_else(|e| panic!("{e}"));
    let b = Tensor::randn(0f32, 1.0, (n, n), &dev).unwrap_or_else(|e| panic!("{e}"));
    let mut best = 0f64;
    for _ in 0..reps {
        let t = Instant::now();
        let c = a.matmul(&b).unwrap_or_else(|e| panic!("{e}"));
        let _ = c.sum_all().and_then(|s| s.to_scalar::<f32>());
        best = best.max(2.0 * (n * n * n) as f64 / t.elapsed().as_secs_f64());
    }
    best
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("configs/sat-d64.toml");
    let cfg = RunConfig::read(&path).unwrap_or_else(|e| panic!("{e}"));
    let dev = Device::Cpu;
    let peak = matmul_peak(1024, if quick { 3 } else { 8 });
    let mut trainer = Trainer::new(cfg.clone(), None, &dev, "").unwrap_or_else(|e| panic!("{e}"));
    let mut rng = Rng::new(0);
    let batch_size = 64;
    // D_a of a heterogeneous mixture: xHand (12), Shadow (24), the SAT rig (38), bimanual hands (54).
    let sizes = [12usize, 24, 38, 54];
    let parts: Vec<HostBatch> = (0..batch_size)
        .map(|i| sample(&mut rng, &cfg.model, sizes[i % 4]))
        .collect();
    let refs: Vec<&HostBatch> = parts.iter().collect();
    let batch = stack(&refs).unwrap_or_else(|e| panic!("{e}"));
    let steps = if quick { 2 } else { 5 };
    trainer.train_step(&batch).unwrap_or_else(|e| panic!("{e}"));
    let t = Instant::now();
    for _ in 0..steps {
        trainer.train_step(&batch).unwrap_or_else(|e| panic!("{e}"));
    }
    let step_s = t.elapsed().as_secs_f64() / steps as f64;
    // Training ~ 3x the forward work (forward, and the backward's two products per layer).
    let flops = 3.0 * forward_flops(&cfg.model, batch_size, batch.d_max, 1);
    let achieved = flops / step_s;

    let one = sample(&mut rng, &cfg.model, 24);
    let mb = ModelBatch::from_host(&one, cfg.model.points, &dev).unwrap_or_else(|e| panic!("{e}"));
    let mut latency = Vec::new();
    for k in [10usize, 1] {
        let _ = trainer.model.sample(&mb, k, &mut rng);
        let reps = if quick { 2 } else { 10 };
        let t = Instant::now();
        for _ in 0..reps {
            trainer
                .model
                .sample(&mb, k, &mut rng)
                .unwrap_or_else(|e| panic!("{e}"));
        }
        latency.push((k, t.elapsed().as_secs_f64() / reps as f64 * 1e3));
    }
    let out = serde_json::json!({
        "config": "sat-d64",
        "parameters": trainer.model.parameter_count(),
        "batch_size": batch_size,
        "d_max": batch.d_max,
        "train_step_s": step_s,
        "train_samples_per_s": batch_size as f64 / step_s,
        "train_gflop_per_step": flops / 1e9,
        "achieved_gflop_s": achieved / 1e9,
        "matmul_peak_gflop_s": peak / 1e9,
        "fraction_of_peak": achieved / peak,
        "sample_latency_ms": latency.iter().map(|(k, ms)| (format!("K={k}"), *ms)).collect::<std::collections::BTreeMap<_, _>>(),
        "threads": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
}
