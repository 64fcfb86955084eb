//! Whole commands as library calls: a training run directory, its evaluation and prediction.
//!
//! A run directory holds `config.toml`, `normalization.json`, `split.json` (held-out episodes), `run.json`
//! (datasets, T5 directory, codebook hash), `checkpoints/step-N/`, `latest`, `metrics.jsonl` and `loss.svg`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{FixedSizeListBuilder, Float32Builder, ListBuilder, UInt16Builder};
use arrow_array::{ArrayRef, RecordBatch, StringArray, UInt16Array, UInt64Array};
use candle_core::Device;
use serde::{Deserialize, Serialize};

use super::checkpoint::{self, write_atomic};
use super::data::{
    LoaderSource, LoaderSpec, Split, embodiment_names, host_batch, merge_normalization, open_loader,
};
use super::eval::{EvalReport, evaluate, sample_batch};
use super::validate::Validation;
use super::{RunConfig, RunSummary, TrainConfig, TrainError, TrainObserver, Trainer, Weights, run};
use crate::loader::EpisodeFilter;
use crate::model::{Rng, Sat};

/// What a run directory records about its data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// Datasets trained on (as given).
    pub datasets: Vec<PathBuf>,
    /// The T5 directory, if any.
    pub t5: Option<PathBuf>,
    /// Identity of the data's codebooks: the one dataset's codebook hash, or a hash of every dataset's
    /// (checkpoints store it; another is refused).
    pub codebook_hash: String,
    /// Codebook hash of each dataset; `eval` and `predict` accept datasets with one of these.
    #[serde(default)]
    pub codebook_hashes: Vec<String>,
}

/// A `train` request.
#[derive(Debug, Clone, Default)]
pub struct TrainRequest {
    /// Datasets.
    pub datasets: Vec<PathBuf>,
    /// Config file (not needed to resume).
    pub config: Option<PathBuf>,
    /// Run directory to create.
    pub out: PathBuf,
    /// Continue this run exactly.
    pub resume: bool,
    /// Fine-tune from this run's latest checkpoint (fresh optimizer, `finetune_lr`).
    pub finetune: Option<PathBuf>,
    /// T5 directory.
    pub t5: Option<PathBuf>,
    /// Stop after this many total steps (default: the config's `steps`).
    pub steps: Option<u64>,
    /// A normalization file for every dataset (e.g. `satdata stats A B --normalization FILE` over the whole
    /// mixture); default: each dataset's own `stats/normalization.json`, merged.
    pub normalization: Option<PathBuf>,
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, TrainError> {
    let bytes = std::fs::read(path).map_err(|e| TrainError::io(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| TrainError::Checkpoint {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), TrainError> {
    let bytes = serde_json::to_vec_pretty(v).map_err(|e| TrainError::Checkpoint {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    write_atomic(path, &bytes)
}

/// The codebook identity of datasets with these codebook hashes (the hash itself for one dataset).
fn codebook_identity(hashes: &[String]) -> String {
    match hashes {
        [one] => one.clone(),
        many => super::fnv_hex(&many.join("|")),
    }
}

/// The run's normalization file.
fn normalization_path(run: &Path) -> PathBuf {
    run.join("normalization.json")
}

/// A loader over `datasets` for the model of `cfg`, normalized with `normalization`.
fn run_loader(
    datasets: &[PathBuf],
    cfg: &RunConfig,
    normalization: Option<&Path>,
    episodes: Option<EpisodeFilter>,
    checksums: bool,
) -> Result<crate::loader::Loader, TrainError> {
    let m = &cfg.model;
    open_loader(LoaderSpec {
        datasets,
        normalization,
        episodes,
        batch_size: cfg.train.batch_size,
        seed: cfg.train.seed,
        points: m.points,
        horizon: (m.horizon, m.obs_horizon),
        checksums,
    })
}

/// Runs (or resumes) training as the request says.
pub fn train(
    req: &TrainRequest,
    device: &Device,
    observer: &mut dyn TrainObserver,
) -> Result<RunSummary, TrainError> {
    let out = &req.out;
    let resume = req.resume && out.join("latest").exists();
    let cfg = if resume {
        RunConfig::read(&out.join("config.toml"))?
    } else {
        let path = req.config.as_ref().ok_or_else(|| TrainError::Config {
            path: out.join("config.toml"),
            message: "a new run needs a config file".into(),
        })?;
        RunConfig::read(path)?
    };
    let (split, codebook_hashes, t5) = if resume {
        let info: RunInfo = read_json(&out.join("run.json"))?;
        let hashes = if info.codebook_hashes.is_empty() {
            vec![info.codebook_hash]
        } else {
            info.codebook_hashes
        };
        (
            read_json::<Split>(&out.join("split.json"))?,
            hashes,
            info.t5,
        )
    } else {
        // A first pass over the small columns: the episodes (for the split), the statistics files and the
        // codebook. The training loader below verifies the shards' checksums.
        let probe = run_loader(&req.datasets, &cfg, None, None, false)?;
        let norm = match &req.normalization {
            Some(path) => std::fs::read(path).map_err(|e| TrainError::io(path, e))?,
            None => merge_normalization(&probe)?,
        };
        let split = Split::draw(&probe.episodes()?, cfg.train.seed, cfg.train.heldout);
        let hashes: Vec<String> = probe
            .datasets()
            .iter()
            .map(|d| d.manifest.codebook_hash.clone())
            .collect();
        std::fs::create_dir_all(out).map_err(|e| TrainError::io(out, e))?;
        write_atomic(&normalization_path(out), &norm)?;
        (split, hashes, req.t5.clone())
    };
    let codebook_hash = codebook_identity(&codebook_hashes);
    let loader = run_loader(
        &req.datasets,
        &cfg,
        Some(&normalization_path(out)),
        Some(split.training()),
        true,
    )
    .map_err(|e| match e {
        TrainError::Loader(crate::loader::LoaderError::Empty { .. }) => TrainError::Data {
            dataset: req.datasets.first().cloned().unwrap_or_default(),
            message: "no training samples outside the held-out episodes".into(),
        },
        e => e,
    })?;
    let mut trainer = Trainer::new(cfg.clone(), t5.as_deref(), device, &codebook_hash)?;
    let mut source = LoaderSource::new(loader, cfg.model.instructions);
    if resume {
        let ck = checkpoint::load(&checkpoint::latest(out)?, device)?;
        trainer.resume(&ck, &mut source)?;
    } else {
        if let Some(from) = &req.finetune {
            let ck = checkpoint::load(&checkpoint::latest(from)?, device)?;
            trainer.finetune_from(&ck)?;
        }
        write_atomic(&out.join("config.toml"), cfg.to_toml().as_bytes())?;
        write_json(&out.join("split.json"), &split)?;
        write_json(
            &out.join("run.json"),
            &RunInfo {
                datasets: req.datasets.clone(),
                t5: t5.clone(),
                codebook_hash: codebook_hash.clone(),
                codebook_hashes: codebook_hashes.clone(),
            },
        )?;
    }
    let validation = validation_of(req, &cfg, &split, out)?;
    let until = req.steps.unwrap_or(cfg.train.steps);
    run(
        &mut trainer,
        &mut source,
        validation.as_ref(),
        out,
        until,
        observer,
    )
}

/// The run's validation batches (`[train.validation]`): the first batches of its held-out episodes; none
/// when validation is off or nothing is held out.
fn validation_of(
    req: &TrainRequest,
    cfg: &RunConfig,
    split: &Split,
    out: &Path,
) -> Result<Option<Validation>, TrainError> {
    let t = &cfg.train;
    if t.validation.every == 0 || t.validation.batches == 0 || split.heldout.is_empty() {
        return Ok(None);
    }
    let mut held = match run_loader(
        &req.datasets,
        cfg,
        Some(&normalization_path(out)),
        Some(split.heldout()),
        true,
    ) {
        Ok(loader) => loader,
        Err(TrainError::Loader(crate::loader::LoaderError::Empty { .. })) => return Ok(None),
        Err(e) => return Err(e),
    };
    Validation::from_loader(
        &mut held,
        cfg.model.instructions,
        t.validation.batches,
        t.seed,
        t.tau_distribution,
    )
}

/// A trained model read back from a run directory.
pub struct LoadedRun {
    /// The model with the latest checkpoint's weights.
    pub model: Sat,
    /// Which of the checkpoint's weights it holds.
    pub weights: Weights,
    /// Its config.
    pub cfg: RunConfig,
    /// The run directory (its `normalization.json` normalizes every loader of the run).
    pub dir: PathBuf,
    /// Held-out split.
    pub split: Split,
    /// Data identity.
    pub info: RunInfo,
}

/// Loads the latest checkpoint of `run` with its `weights` (the raw ones when it has no average), refusing a
/// config or codebook that does not match.
pub fn load_run(
    run_dir: &Path,
    weights: Weights,
    device: &Device,
) -> Result<LoadedRun, TrainError> {
    let cfg = RunConfig::read(&run_dir.join("config.toml"))?;
    let info: RunInfo = read_json(&run_dir.join("run.json"))?;
    let mut trainer = Trainer::new(cfg.clone(), info.t5.as_deref(), device, &info.codebook_hash)?;
    let ck = checkpoint::load(&checkpoint::latest(run_dir)?, device)?;
    let weights = trainer.load_weights_of(&ck, weights)?;
    Ok(LoadedRun {
        model: trainer.model,
        weights,
        cfg,
        dir: run_dir.to_path_buf(),
        split: read_json(&run_dir.join("split.json"))?,
        info,
    })
}

/// A loader of `datasets` for a trained run (its normalization), refusing another codebook.
fn loader_for(
    run: &LoadedRun,
    datasets: &[PathBuf],
    episodes: Option<EpisodeFilter>,
) -> Result<crate::loader::Loader, TrainError> {
    let loader = run_loader(
        datasets,
        &run.cfg,
        Some(&normalization_path(&run.dir)),
        episodes,
        true,
    )?;
    let known = if run.info.codebook_hashes.is_empty() {
        std::slice::from_ref(&run.info.codebook_hash)
    } else {
        run.info.codebook_hashes.as_slice()
    };
    for d in loader.datasets() {
        if !known.contains(&d.manifest.codebook_hash) {
            return Err(TrainError::Data {
                dataset: d.dir.clone(),
                message: format!(
                    "codebook {} is none of the codebooks the run was trained on ({})",
                    d.manifest.codebook_hash,
                    known.join(", ")
                ),
            });
        }
    }
    Ok(loader)
}

/// How `eval` and `predict` sample.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SampleOptions {
    /// Euler steps K (default: the run's `sample_steps`).
    pub sample_steps: Option<usize>,
    /// Scale of the starting noise (default: the run's `sample_noise`).
    pub sample_noise: Option<f32>,
    /// The checkpoint's weights to sample with (default: the moving average).
    pub weights: Weights,
}

impl SampleOptions {
    /// Euler steps and noise scale: these options', else the run's `train` settings.
    pub fn resolve(&self, train: &TrainConfig) -> (usize, f32) {
        (
            self.sample_steps.unwrap_or(train.sample_steps),
            self.sample_noise.unwrap_or(train.sample_noise),
        )
    }
}

/// `eval`: the report on the held-out episodes of `datasets` (all of them when the datasets are not the
/// run's own), sampling as `options` say.
pub fn eval_run(
    run_dir: &Path,
    datasets: &[PathBuf],
    options: SampleOptions,
    device: &Device,
) -> Result<EvalReport, TrainError> {
    let run = load_run(run_dir, options.weights, device)?;
    let own = datasets == run.info.datasets.as_slice();
    let no_heldout = || TrainError::Data {
        dataset: datasets.first().cloned().unwrap_or_default(),
        message: "no held-out samples to evaluate".into(),
    };
    if own && run.split.heldout.is_empty() {
        return Err(no_heldout());
    }
    let (held, train) = if own {
        (Some(run.split.heldout()), Some(run.split.training()))
    } else {
        (None, None)
    };
    let mut held = loader_for(&run, datasets, held).map_err(|e| match e {
        TrainError::Loader(crate::loader::LoaderError::Empty { .. }) => no_heldout(),
        e => e,
    })?;
    let mut train = loader_for(&run, datasets, train)?;
    let t = &run.cfg.train;
    let (steps, noise) = options.resolve(t);
    let mut report = evaluate(
        &run.model,
        &mut held,
        &mut train,
        steps,
        noise,
        t.seed,
        t.tau_distribution,
    )?;
    report.weights = run.weights;
    Ok(report)
}

/// `predict`: samples chunks for `rows` (sample ids of the first dataset; every row of every dataset when
/// empty) as `options` say and writes them as Parquet to `out`, one row per sample sorted by (dataset,
/// sample_id): `dataset` (index in `datasets`), `sample_id`, `embodiment`, `joint_index` (list<uint16>) and `actions`
/// (list<fixed_size_list<float32, T>>, joint units through the loader's inverse normalization, the
/// dataset's joint order).
pub fn predict_run(
    run_dir: &Path,
    datasets: &[PathBuf],
    rows: &[u64],
    out: &Path,
    options: SampleOptions,
    device: &Device,
) -> Result<usize, TrainError> {
    let run = load_run(run_dir, options.weights, device)?;
    let mut loader = loader_for(&run, datasets, None)?;
    let names = embodiment_names(&loader);
    let t = &run.cfg.train;
    let horizon = run.cfg.model.horizon;
    let mut rng = Rng::derive(t.seed, 3);
    let (steps, noise) = options.resolve(t);
    // (dataset, sample_id) -> (embodiment name, joint indices, actions in joint units [D_a * T]).
    type Chunk = (String, Vec<u16>, Vec<f32>);
    let mut chosen: BTreeMap<(i64, i64), Chunk> = BTreeMap::new();
    while let Some(b) = loader.next_batch()? {
        let picked: Vec<usize> = (0..b.size)
            .filter(|&i| {
                rows.is_empty() || (b.dataset[i] == 0 && rows.contains(&(b.sample_id[i] as u64)))
            })
            .collect();
        if picked.is_empty() {
            continue;
        }
        let host =
            host_batch(&b, run.cfg.model.instructions, loader.normalizers())?.select(&picked);
        let sampled = sample_batch(&run.model, &host, steps, noise, &mut rng)?;
        let normalizers = loader.normalizers().unwrap_or_default();
        let d = b.max_joints;
        for (r, &i) in picked.iter().enumerate() {
            let (ds, e) = (b.dataset[i] as usize, b.embodiment[i] as u16);
            let mut joints = Vec::new();
            let mut actions = Vec::new();
            for k in 0..d {
                let tok = i * d + k;
                if !b.token_mask[tok] {
                    continue;
                }
                let j = b.joint_index[tok] as u16;
                let affine = normalizers.get(ds).map(|n| n.action(e, j)).transpose()?;
                joints.push(j);
                for s in 0..horizon {
                    let y = sampled[r][k * horizon + s];
                    actions.push(affine.map_or(y, |a| a.invert(y)));
                }
            }
            let name = names
                .get(&(ds, e))
                .cloned()
                .unwrap_or_else(|| format!("embodiment {e}"));
            chosen.insert((b.dataset[i], b.sample_id[i]), (name, joints, actions));
        }
    }
    let mut joints = ListBuilder::new(UInt16Builder::new());
    let mut actions = ListBuilder::new(FixedSizeListBuilder::new(
        Float32Builder::new(),
        horizon as i32,
    ));
    for (_, js, a) in chosen.values() {
        for (k, &ji) in js.iter().enumerate() {
            joints.values().append_value(ji);
            let fl = actions.values();
            for s in 0..horizon {
                fl.values().append_value(a[k * horizon + s]);
            }
            fl.append(true);
        }
        joints.append(true);
        actions.append(true);
    }
    let cols: Vec<(&str, ArrayRef)> = vec![
        (
            "dataset",
            Arc::new(UInt16Array::from(
                chosen.keys().map(|k| k.0 as u16).collect::<Vec<_>>(),
            )),
        ),
        (
            "sample_id",
            Arc::new(UInt64Array::from(
                chosen.keys().map(|k| k.1 as u64).collect::<Vec<_>>(),
            )),
        ),
        (
            "embodiment",
            Arc::new(StringArray::from(
                chosen.values().map(|v| v.0.clone()).collect::<Vec<_>>(),
            )),
        ),
        ("joint_index", Arc::new(joints.finish())),
        ("actions", Arc::new(actions.finish())),
    ];
    let batch = RecordBatch::try_from_iter(cols).map_err(|e| TrainError::Plot(e.to_string()))?;
    let mut buf = Vec::new();
    {
        let mut w =
            parquet::arrow::ArrowWriter::try_new(&mut buf, batch.schema(), None).map_err(|e| {
                TrainError::Data {
                    dataset: out.to_path_buf(),
                    message: e.to_string(),
                }
            })?;
        w.write(&batch)
            .and_then(|_| w.close().map(|_| ()))
            .map_err(|e| TrainError::Data {
                dataset: out.to_path_buf(),
                message: e.to_string(),
            })?;
    }
    write_atomic(out, &buf)?;
    Ok(chosen.len())
}
