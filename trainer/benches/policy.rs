//! Policy benchmark: training samples/s of `configs/sat-d64.toml` at batch 64, its achieved FLOP/s beside
//! candle's f32 matmul peak measured in the same run, and the sampling latency per chunk for K = 10 and K = 1
//! (`satdata_trainer::train::speed`, also `satdata-trainer policy-bench`).
//!
//! `cargo bench -p satdata-trainer --bench policy` (add `-- --quick` for fewer repetitions). Prints one JSON
//! object; the figures in trainer/README.md come from it.

use std::path::PathBuf;

use satdata_trainer::train::{RunConfig, speed};

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("configs/sat-d64.toml");
    let cfg = RunConfig::read(&path).unwrap_or_else(|e| panic!("{e}"));
    let (steps, reps) = if quick { (2, 2) } else { (5, 10) };
    let dev = candle_core::Device::cuda_if_available(0).unwrap_or_else(|e| panic!("{e}"));
    let report = speed::run(&cfg, 64, steps, reps, &dev).unwrap_or_else(|e| panic!("{e}"));
    let mut v = serde_json::to_value(&report).unwrap_or_default();
    v["config"] = "sat-d64".into();
    println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
}
