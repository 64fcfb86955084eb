//! Training: AdamW and the schedule against their published definitions, exact resume, checkpoint refusal,
//! and the `train` / `eval` / `predict` commands on a real (synthetic-source) dataset.

mod common;

use std::path::Path;
use std::process::Command;

use candle_core::{Device, Tensor, Var};
use satdata::codebook::Codebook;
use satdata::pipeline::{IngestOptions, ingest};
use satdata::sources::synthetic::{SyntheticOptions, SyntheticSource};
use satdata_trainer::model::Rng;
use satdata_trainer::train::ema::{Ema, EmaParams};
use satdata_trainer::train::optim::{AdamW, AdamWParams, learning_rate};
use satdata_trainer::train::{
    MemorySource, Quiet, RunConfig, StepStats, TrainObserver, Trainer, Weights, checkpoint,
    metrics, run,
};

#[test]
fn adamw_matches_the_published_update() {
    // One step of AdamW (Loshchilov & Hutter; PyTorch's torch.optim.AdamW algorithm): theta = 1, g = 0.5,
    // lr = 0.1, weight decay 0.01, betas (0.9, 0.999), eps 1e-8:
    // m = 0.05, v = 0.00025, m_hat = 0.5, v_hat = 0.25, theta = 1 * (1 - 0.1 * 0.01) - 0.1 * 0.5 / (0.5 + 1e-8)
    //   = 0.999 - 0.09999998 = 0.89900002.
    let var = Var::from_tensor(&Tensor::new(&[1f32], &Device::Cpu).unwrap()).unwrap();
    let mut opt = AdamW::new(vec![("w".into(), var.clone())], AdamWParams::default()).unwrap();
    let g = Tensor::new(&[0.5f32], &Device::Cpu).unwrap();
    opt.step(&[Some(g.clone())], 0.1).unwrap();
    let v = var.as_tensor().to_vec1::<f32>().unwrap()[0];
    assert!((v - 0.899_000_02).abs() < 1e-6, "{v}");
    // Second step with the same gradient: m = 0.095, v = 0.00049975, bias corrections 0.19 and 0.001999.
    opt.step(&[Some(g)], 0.1).unwrap();
    let (m, vv) = (0.095f64 / 0.19, 0.000_499_75f64 / 0.001_999);
    let want = 0.899_000_02f64 * (1.0 - 0.001) - 0.1 * m / (vv.sqrt() + 1e-8);
    let v = var.as_tensor().to_vec1::<f32>().unwrap()[0] as f64;
    assert!((v - want).abs() < 1e-6, "{v} vs {want}");
}

#[test]
fn schedule_warms_up_then_decays_to_the_floor() {
    let (w, total, peak, min) = (100, 1100, 1e-4, 1e-6);
    assert!((learning_rate(0, w, total, peak, min) - 1e-6).abs() < 1e-15);
    assert!((learning_rate(99, w, total, peak, min) - peak).abs() < 1e-15);
    assert!((learning_rate(100, w, total, peak, min) - peak).abs() < 1e-15);
    // Half-way through the cosine: (peak + min) / 2.
    assert!((learning_rate(600, w, total, peak, min) - (peak + min) / 2.0).abs() < 1e-12);
    assert!((learning_rate(1100, w, total, peak, min) - min).abs() < 1e-15);
    assert!((learning_rate(5000, w, total, peak, min) - min).abs() < 1e-15);
}

#[test]
fn ema_decay_follows_diffusion_policys_schedule() {
    // Diffusion Policy's EMAModel.get_decay(optimization_step) with its defaults (update_after_step 0,
    // inv_gamma 1, power 0.75, min_value 0, max_value 0.9999): step = max(0, optimization_step - 1);
    // 0 when step <= 0, else clamp(1 - (1 + step)^-0.75). Values: 2^-0.75 = 0.59460355750,
    // 9^-0.75 = 0.19245008973, 10000^-0.75 = 0.001.
    let p = EmaParams::default();
    assert_eq!((p.power, p.max_decay, p.enabled), (0.75, 0.9999, true));
    assert_eq!(p.decay(0), 0.0);
    assert_eq!(p.decay(1), 0.0);
    assert!(
        (p.decay(2) - 0.405_396_442_5).abs() < 1e-9,
        "{}",
        p.decay(2)
    );
    assert!(
        (p.decay(9) - 0.807_549_910_3).abs() < 1e-9,
        "{}",
        p.decay(9)
    );
    assert!(
        (p.decay(10_000) - 0.999).abs() < 1e-12,
        "{}",
        p.decay(10_000)
    );
    // Clamped to max_value once 1 - (1 + step)^-0.75 passes it (step + 1 > 10^(4 / 0.75) ~ 215,444).
    assert_eq!(p.decay(10_000_000), 0.9999);
}

#[test]
fn ema_moves_each_weight_towards_its_parameter() {
    let dev = Device::Cpu;
    let var = Var::from_tensor(&Tensor::new(&[1f32, -2.0], &dev).unwrap()).unwrap();
    let mut ema = Ema::new(vec![("w".into(), var.clone())], EmaParams::default()).unwrap();
    let shadow = |ema: &Ema| ema.tensors().unwrap()["w"].to_vec1::<f32>().unwrap();
    assert_eq!(shadow(&ema), [1.0, -2.0]);
    // The first two updates copy the parameter (decay 0), the third keeps 0.4054 of the average.
    for (x, want) in [(3f32, [3f32, -6.0]), (5.0, [5.0, -10.0])] {
        var.set(&Tensor::new(&[x, -2.0 * x], &dev).unwrap())
            .unwrap();
        ema.update().unwrap();
        assert_eq!(shadow(&ema), want);
    }
    var.set(&Tensor::new(&[7f32, -14.0], &dev).unwrap())
        .unwrap();
    ema.update().unwrap();
    let d = 0.405_396_442_5f64;
    let want = 5.0 * d + 7.0 * (1.0 - d);
    let got = shadow(&ema);
    assert!((got[0] as f64 - want).abs() < 1e-5, "{got:?} vs {want}");
    assert!((got[1] as f64 + 2.0 * want).abs() < 1e-5, "{got:?}");
    assert_eq!(ema.updates, 3);
    // The parameter itself is untouched.
    assert_eq!(var.as_tensor().to_vec1::<f32>().unwrap(), [7.0, -14.0]);
}

fn tiny_run_config() -> RunConfig {
    let mut cfg = RunConfig {
        model: common::tiny_config(),
        train: Default::default(),
    };
    cfg.train.batch_size = 4;
    cfg.train.steps = 40;
    cfg.train.warmup = 2;
    cfg.train.lr = 1e-3;
    cfg.train.checkpoint_every = 3;
    cfg.train.log_every = 1;
    cfg.train.seed = 5;
    cfg
}

fn source(cfg: &RunConfig) -> MemorySource {
    let mut rng = Rng::new(77);
    let samples = [12usize, 24, 38, 54, 12, 24, 6, 16, 20]
        .iter()
        .enumerate()
        .map(|(i, &d)| common::sample(&mut rng, &cfg.model, d, (i == 3).then_some(0)))
        .collect();
    MemorySource::new(samples, cfg.train.batch_size, cfg.train.seed).unwrap()
}

fn losses(dir: &Path) -> Vec<(u64, f64)> {
    metrics::read(&dir.join("metrics.jsonl"))
        .iter()
        .map(|l| (l.step, l.loss))
        .collect()
}

#[test]
fn resume_continues_exactly() {
    let cfg = tiny_run_config();
    let dev = Device::Cpu;
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));

    let mut t = Trainer::new(cfg.clone(), None, &dev, "cb").unwrap();
    let mut src = source(&cfg);
    run(&mut t, &mut src, None, &a, 7, &mut Quiet).unwrap();

    let mut t = Trainer::new(cfg.clone(), None, &dev, "cb").unwrap();
    let mut src = source(&cfg);
    let s = run(&mut t, &mut src, None, &b, 4, &mut Quiet).unwrap();
    assert_eq!(s.step, 4);
    // A fresh process: new trainer and source, restored from the checkpoint alone.
    let ck = checkpoint::load(&checkpoint::latest(&b).unwrap(), &dev).unwrap();
    assert_eq!(ck.state.step, 4);
    let mut t = Trainer::new(cfg.clone(), None, &dev, "cb").unwrap();
    let mut src = source(&cfg);
    t.resume(&ck, &mut src).unwrap();
    run(&mut t, &mut src, None, &b, 7, &mut Quiet).unwrap();

    let (la, lb) = (losses(&a), losses(&b));
    assert_eq!(la.len(), 7);
    assert_eq!(
        la, lb,
        "the resumed loss curve equals the uninterrupted one"
    );
    assert!(a.join("loss.svg").exists());
    let svg = std::fs::read_to_string(a.join("loss.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("flow loss"));

    // The weights and their moving average end bit-identical too.
    let (ca, cb) = (
        checkpoint::load(&checkpoint::latest(&a).unwrap(), &dev).unwrap(),
        checkpoint::load(&checkpoint::latest(&b).unwrap(), &dev).unwrap(),
    );
    assert_eq!(ca.state.ema_updates, Some(7));
    assert_eq!(cb.state.ema_updates, Some(7));
    let (ema_a, ema_b) = (ca.ema.as_ref().unwrap(), cb.ema.as_ref().unwrap());
    let bits = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert_eq!(ema_a.len(), ca.model.len());
    let mut differs = false;
    for (name, w) in &ca.model {
        assert_eq!(bits(w), bits(&cb.model[name]), "weights {name}");
        assert_eq!(bits(&ema_a[name]), bits(&ema_b[name]), "average {name}");
        differs |= bits(w) != bits(&ema_a[name]);
    }
    assert!(
        differs,
        "after 7 steps the average differs from the weights"
    );

    // Loading picks the checkpoint's average or its raw weights.
    let (name, _) = ca.model.iter().next().unwrap();
    for (which, want) in [
        (Weights::Ema, &ema_a[name]),
        (Weights::Raw, &ca.model[name]),
    ] {
        let mut t = Trainer::new(cfg.clone(), None, &dev, "cb").unwrap();
        assert_eq!(t.load_weights_of(&ca, which).unwrap(), which);
        let vars = t.weights().unwrap();
        assert_eq!(bits(&vars[name]), bits(want), "{which:?}");
    }
}

/// Validation during training (`[train.validation]`): it scores the moving average, repeats its draws, and
/// trains exactly as a run without it.
#[test]
fn validation_scores_the_average_and_leaves_training_unchanged() {
    use satdata_trainer::train::validate::Validation;
    let mut cfg = tiny_run_config();
    cfg.train.validation.every = 2;
    let dev = Device::Cpu;
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    // Held-out batches from other samples than the training source's.
    let mut rng = Rng::new(99);
    let held: Vec<_> = [10usize, 30, 14, 22]
        .iter()
        .map(|&d| common::sample(&mut rng, &cfg.model, d, None))
        .collect();
    let mut held_src = MemorySource::new(held, 2, 1).unwrap();
    use satdata_trainer::train::BatchSource;
    let batches = vec![
        held_src.next_batch().unwrap(),
        held_src.next_batch().unwrap(),
    ];
    let validation = Validation::new(batches, cfg.train.seed, cfg.train.tau_distribution);

    let mut t = Trainer::new(cfg.clone(), None, &dev, "cb").unwrap();
    let s = run(
        &mut t,
        &mut source(&cfg),
        Some(&validation),
        &a,
        6,
        &mut Quiet,
    )
    .unwrap();
    let mut t = Trainer::new(cfg.clone(), None, &dev, "cb").unwrap();
    let s_without = run(&mut t, &mut source(&cfg), None, &b, 6, &mut Quiet).unwrap();
    assert_eq!(
        losses(&a),
        losses(&b),
        "validation changes no training step"
    );
    assert!(s_without.heldout.is_none());
    let lines = metrics::read(&a.join("metrics.jsonl"));
    let validated: Vec<u64> = lines
        .iter()
        .filter(|l| l.heldout.is_some())
        .map(|l| l.step)
        .collect();
    assert_eq!(validated, [2, 4, 6]);
    let last = lines.last().unwrap().heldout.unwrap();
    assert_eq!(s.heldout, Some(last));
    assert_eq!(last.samples, 4);
    assert!(last.flow_loss.is_finite() && last.mse.is_finite() && last.mse > 0.0);

    let (ca, cb) = (
        checkpoint::load(&checkpoint::latest(&a).unwrap(), &dev).unwrap(),
        checkpoint::load(&checkpoint::latest(&b).unwrap(), &dev).unwrap(),
    );
    let bits = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    for (name, w) in &ca.model {
        assert_eq!(bits(w), bits(&cb.model[name]), "weights {name}");
    }
    // The score is the checkpoint's average's, measured again from scratch; the raw weights score otherwise.
    let score_of = |which| {
        let mut t = Trainer::new(cfg.clone(), None, &dev, "cb").unwrap();
        t.load_weights_of(&ca, which).unwrap();
        validation.measure(&t.model).unwrap()
    };
    assert_eq!(score_of(Weights::Ema), last);
    assert_ne!(score_of(Weights::Raw), last);
}

#[test]
fn a_run_without_an_average_writes_and_evaluates_its_raw_weights() {
    let mut cfg = tiny_run_config();
    cfg.train.ema.enabled = false;
    let dev = Device::Cpu;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("r");
    let mut t = Trainer::new(cfg.clone(), None, &dev, "cb").unwrap();
    assert!(t.ema.is_none());
    run(&mut t, &mut source(&cfg), None, &dir, 3, &mut Quiet).unwrap();
    let latest = checkpoint::latest(&dir).unwrap();
    assert!(!latest.join("ema.safetensors").exists());
    let ck = checkpoint::load(&latest, &dev).unwrap();
    assert!(ck.ema.is_none() && ck.state.ema_updates.is_none());
    let mut t = Trainer::new(cfg.clone(), None, &dev, "cb").unwrap();
    assert_eq!(t.load_weights_of(&ck, Weights::Ema).unwrap(), Weights::Raw);
    // The config file round-trips the table.
    let back: RunConfig = toml::from_str(&cfg.to_toml()).unwrap();
    assert!(!back.train.ema.enabled);
}

struct StopAfter(u64, u64);
impl TrainObserver for StopAfter {
    fn on_step(&mut self, s: &StepStats, _: f64) {
        self.1 = s.step;
    }
    fn should_stop(&self) -> bool {
        self.1 >= self.0
    }
}

#[test]
fn a_stopped_run_leaves_a_complete_checkpoint_and_others_are_refused() {
    let cfg = tiny_run_config();
    let dev = Device::Cpu;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("r");
    let mut t = Trainer::new(cfg.clone(), None, &dev, "cb").unwrap();
    let mut src = source(&cfg);
    let s = run(&mut t, &mut src, None, &dir, 40, &mut StopAfter(2, 0)).unwrap();
    assert!(s.interrupted);
    assert_eq!(s.step, 2);
    let ck = checkpoint::load(&checkpoint::latest(&dir).unwrap(), &dev).unwrap();
    assert_eq!(ck.state.step, 2);
    // No temporary leftovers.
    let leftovers: Vec<_> = std::fs::read_dir(dir.join("checkpoints"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(leftovers.is_empty());

    // Another model config: refused.
    let mut other = cfg.clone();
    other.model.depth = 3;
    let mut t2 = Trainer::new(other, None, &dev, "cb").unwrap();
    let e = t2.load_weights(&ck).unwrap_err().to_string();
    assert!(e.contains("another model config"), "{e}");
    // Data of another codebook: refused.
    let mut t3 = Trainer::new(cfg.clone(), None, &dev, "other-codebook").unwrap();
    let e = t3.load_weights(&ck).unwrap_err().to_string();
    assert!(e.contains("codebook"), "{e}");
}

/// A small dataset of three embodiments with clouds, and its normalization statistics from `satdata stats`'s
/// library function.
fn dataset(dir: &Path, with_stats: bool) {
    let cb = Codebook::builtin().unwrap();
    let src = SyntheticSource::new(
        SyntheticOptions {
            embodiments: vec![
                "xhand_right".into(),
                "inspire_right".into(),
                "allegro_right".into(),
            ],
            episodes: 3,
            seconds: 1.0,
            cloud_fps: 10.0,
            cloud_points: 200,
            include_mimic: false,
            ..SyntheticOptions::default()
        },
        &cb,
    )
    .unwrap();
    let mut o = IngestOptions::default();
    o.clouds.points = 64;
    ingest(&[&src], &cb, dir, &o, &satdata::progress::NoProgress).unwrap();
    if with_stats {
        let stats = satdata::stats::dataset::compute(
            &[dir.to_path_buf()],
            &satdata::stats::dataset::StatsOptions {
                by: satdata::stats::dataset::GroupBy::Embodiment,
                allow_missing: false,
                ..Default::default()
            },
        )
        .unwrap();
        satdata::stats::dataset::write_normalization(dir, &stats.normalization).unwrap();
    }
}

fn trainer_cli(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_satdata-trainer"))
        .args(args)
        .output()
        .unwrap()
}

/// `policy-bench` on the tests' tiny model: a report of the CPU with a FLOP rate below the matmul peak it
/// measured.
#[test]
fn policy_bench_reports_the_device_and_a_fraction_of_the_peak() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg_path = tmp.path().join("tiny.toml");
    std::fs::write(&cfg_path, tiny_run_config().to_toml()).unwrap();
    let out = trainer_cli(&[
        "policy-bench",
        "--config",
        cfg_path.to_str().unwrap(),
        "--batch-size",
        "4",
        "--steps",
        "1",
        "--reps",
        "1",
        "--cpu",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["device"], "cpu");
    assert_eq!(r["batch_size"], 4);
    let fraction = r["fraction_of_peak"].as_f64().unwrap();
    assert!(fraction > 0.0 && fraction < 1.0, "{fraction}");
    assert!(r["sample_latency_ms"]["K=1"].as_f64().unwrap() > 0.0);
}

#[test]
fn train_eval_predict_commands() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    dataset(&ds, true);
    let mut cfg = tiny_run_config();
    cfg.model.points = 32;
    cfg.train.checkpoint_every = 5;
    cfg.train.heldout = 0.3;
    cfg.train.sample_steps = 2;
    cfg.train.validation.every = 3;
    let cfg_path = tmp.path().join("tiny.toml");
    std::fs::write(&cfg_path, cfg.to_toml()).unwrap();
    let run_dir = tmp.path().join("run");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let out = trainer_cli(&[
        "train",
        "--quiet",
        "--data",
        &s(&ds),
        "--config",
        &s(&cfg_path),
        "--out",
        &s(&run_dir),
        "--steps",
        "6",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "config.toml",
        "normalization.json",
        "split.json",
        "run.json",
        "latest",
        "metrics.jsonl",
        "loss.svg",
    ] {
        assert!(run_dir.join(f).exists(), "{f}");
    }
    let split: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run_dir.join("split.json")).unwrap()).unwrap();
    assert!(!split["heldout"].as_array().unwrap().is_empty());
    // Validations on the held-out episodes at steps 3 and 6.
    let validated: Vec<(u64, f64)> = metrics::read(&run_dir.join("metrics.jsonl"))
        .iter()
        .filter_map(|l| l.heldout.map(|h| (l.step, h.mse)))
        .collect();
    assert_eq!(validated.iter().map(|v| v.0).collect::<Vec<_>>(), [3, 6]);
    assert!(validated.iter().all(|v| v.1.is_finite() && v.1 > 0.0));

    // Resume to step 8.
    let out = trainer_cli(&[
        "train",
        "--json",
        "--data",
        &s(&ds),
        "--resume",
        &s(&run_dir),
        "--steps",
        "8",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["step"], 8);
    assert_eq!(summary["steps_this_run"], 2);

    let out = trainer_cli(&["eval", &s(&run_dir), "--data", &s(&ds), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["weights"], "ema");
    let latest = std::fs::read_to_string(run_dir.join("latest")).unwrap();
    assert!(run_dir.join(latest.trim()).join("ema.safetensors").exists());
    let raw = trainer_cli(&[
        "eval",
        &s(&run_dir),
        "--data",
        &s(&ds),
        "--json",
        "--raw-weights",
    ]);
    assert!(raw.status.success());
    let raw: serde_json::Value = serde_json::from_slice(&raw.stdout).unwrap();
    assert_eq!(raw["weights"], "raw");
    assert_ne!(
        raw["overall"]["flow_loss"], report["overall"]["flow_loss"],
        "the raw weights are another model than their average"
    );
    for key in ["mse", "hold_state_mse", "mean_chunk_mse"] {
        assert!(
            report["overall"][key].as_f64().unwrap().is_finite(),
            "{key}"
        );
        for (_, e) in report["per_embodiment"].as_object().unwrap() {
            assert!(e[key].is_number());
        }
    }

    let pq = tmp.path().join("pred.parquet");
    let out = trainer_cli(&[
        "predict",
        &s(&run_dir),
        "--data",
        &s(&ds),
        "--rows",
        "0,3",
        "--out",
        &s(&pq),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let f = std::fs::File::open(&pq).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .unwrap()
        .build()
        .unwrap();
    let rows: usize = reader.map(|b| b.unwrap().num_rows()).sum();
    assert_eq!(rows, 2);

    // Without normalization statistics: the error says how to make them.
    let bare = tmp.path().join("bare");
    dataset(&bare, false);
    let out = trainer_cli(&[
        "train",
        "--quiet",
        "--data",
        &s(&bare),
        "--config",
        &s(&cfg_path),
        "--out",
        &s(&tmp.path().join("r2")),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("satdata stats"), "{err}");
}
