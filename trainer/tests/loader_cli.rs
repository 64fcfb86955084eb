//! `satdata-trainer loader-bench`: streams a dataset and reports rows, rates, RSS and shuffle quality; a
//! corrupt shard is fatal by default and counted with `--skip-bad-shards`.

mod common;

use std::process::Command;

fn bench(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_satdata-trainer"))
        .arg("loader-bench")
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn loader_bench_reports_and_counts_bad_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let d = common::mixed(&tmp.path().join("a"));
    let ds = satdata::shard::Dataset::open(&d).unwrap();
    let rows = ds.manifest.totals.samples;
    let path = d.to_str().unwrap();
    let out = bench(&[
        path,
        "--json",
        "--batch-size",
        "32",
        "--epochs",
        "2",
        "--warmup",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // The warm-up epoch is not counted: only the two timed ones.
    assert_eq!(r["rows"], 2 * rows);
    assert_eq!(r["stats"]["samples"], 2 * rows);
    assert!(r["rows_per_second"].as_f64().unwrap() > 0.0);
    assert!(r["same_episode_share"].as_f64().unwrap() < 0.5);
    let text = bench(&[path, "--quiet"]);
    let text = String::from_utf8_lossy(&text.stdout).to_string();
    assert!(text.contains("rows/s") && text.contains("MB/s"), "{text}");

    let shard = d.join(&ds.manifest.shards[0].file);
    let mut bytes = std::fs::read(&shard).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 1;
    std::fs::write(&shard, bytes).unwrap();
    let out = bench(&[path, "--quiet"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("shard-00000.parquet") && err.contains("SHA-256"),
        "{err}"
    );
    let out = bench(&[path, "--json", "--skip-bad-shards"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["stats"]["bad_shards"].as_array().unwrap().len(), 1);
    assert_eq!(r["rows"], rows - ds.manifest.shards[0].rows);
}
