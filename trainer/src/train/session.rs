//! Whole commands as library calls: a training run directory, its evaluation and prediction.
//!
//! A run directory holds `config.toml`, `normalization.json`, `split.json` (held-out episodes), `run.json`
//! (datasets, T5 directory, codebook hash), `checkpoints/step-N/`, `latest`, `metrics.jsonl` and `loss.svg`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{FixedSizeListBuilder, Float32Builder, ListBuilder, UInt16Builder};
use arrow_array::{ArrayRef, RecordBatch, StringArray, UInt64Array};
use candle_core::Device;
use serde::{Deserialize, Serialize};

use super::checkpoint::{self, write_atomic};
use super::eval::{EvalReport, evaluate, sample_records};
use super::interim_data::{InterimData, Normalizer, Record, Split, load};
use super::{MemorySource, RunConfig, RunSummary, TrainError, TrainObserver, Trainer, run};
use crate::model::Sat;

/// What a run directory records about its data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// Datasets trained on (as given).
    pub datasets: Vec<PathBuf>,
    /// The T5 directory, if any.
    pub t5: Option<PathBuf>,
    /// Codebook hash of the data.
    pub codebook_hash: String,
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

fn read_normalizer(run: &Path) -> Result<Normalizer, TrainError> {
    let mut n: Normalizer = read_json(&run.join("normalization.json"))?;
    n.rebuild();
    Ok(n)
}

/// Training samples (not held out) of `data`.
fn split_records<'a>(data: &'a InterimData, split: &Split) -> (Vec<&'a Record>, Vec<&'a Record>) {
    data.records.iter().partition(|r| !split.is_heldout(r))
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
    let m = &cfg.model;
    let norm = if resume {
        Some(read_normalizer(out)?)
    } else {
        None
    };
    let data = load(
        &req.datasets,
        m.points,
        m.horizon,
        m.obs_horizon,
        m.instructions,
        norm,
    )?;
    let split = if resume {
        read_json(&out.join("split.json"))?
    } else {
        Split::draw(&data.records, cfg.train.seed, cfg.train.heldout)
    };
    let (train_set, _) = split_records(&data, &split);
    if train_set.is_empty() {
        return Err(TrainError::Data {
            dataset: req.datasets.first().cloned().unwrap_or_default(),
            message: format!(
                "no usable training samples ({} skipped)",
                data.skipped.len()
            ),
        });
    }
    let t5 = if resume {
        read_json::<RunInfo>(&out.join("run.json"))?.t5
    } else {
        req.t5.clone()
    };
    let mut trainer = Trainer::new(cfg.clone(), t5.as_deref(), device, &data.codebook_hash)?;
    let mut source = MemorySource::new(
        train_set.iter().map(|r| r.input.clone()).collect(),
        cfg.train.batch_size,
        cfg.train.seed,
    )?;
    std::fs::create_dir_all(out).map_err(|e| TrainError::io(out, e))?;
    if resume {
        let ck = checkpoint::load(&checkpoint::latest(out)?, device)?;
        trainer.resume(&ck, &mut source)?;
    } else {
        if let Some(from) = &req.finetune {
            let ck = checkpoint::load(&checkpoint::latest(from)?, device)?;
            trainer.finetune_from(&ck)?;
        }
        write_atomic(&out.join("config.toml"), cfg.to_toml().as_bytes())?;
        write_json(&out.join("normalization.json"), &data.normalizer)?;
        write_json(&out.join("split.json"), &split)?;
        write_json(
            &out.join("run.json"),
            &RunInfo {
                datasets: req.datasets.clone(),
                t5: t5.clone(),
                codebook_hash: data.codebook_hash.clone(),
            },
        )?;
    }
    let until = req.steps.unwrap_or(cfg.train.steps);
    run(&mut trainer, &mut source, out, until, observer)
}

/// A trained model read back from a run directory.
pub struct LoadedRun {
    /// The model with the latest checkpoint's weights.
    pub model: Sat,
    /// Its config.
    pub cfg: RunConfig,
    /// Normalization of the run.
    pub normalizer: Normalizer,
    /// Held-out split.
    pub split: Split,
    /// Data identity.
    pub info: RunInfo,
}

/// Loads the latest checkpoint of `run` (refusing a config or codebook that does not match).
pub fn load_run(run_dir: &Path, device: &Device) -> Result<LoadedRun, TrainError> {
    let cfg = RunConfig::read(&run_dir.join("config.toml"))?;
    let info: RunInfo = read_json(&run_dir.join("run.json"))?;
    let mut trainer = Trainer::new(cfg.clone(), info.t5.as_deref(), device, &info.codebook_hash)?;
    let ck = checkpoint::load(&checkpoint::latest(run_dir)?, device)?;
    trainer.load_weights(&ck)?;
    Ok(LoadedRun {
        model: trainer.model,
        cfg,
        normalizer: read_normalizer(run_dir)?,
        split: read_json(&run_dir.join("split.json"))?,
        info,
    })
}

fn load_for(run: &LoadedRun, datasets: &[PathBuf]) -> Result<InterimData, TrainError> {
    let m = &run.cfg.model;
    let data = load(
        datasets,
        m.points,
        m.horizon,
        m.obs_horizon,
        m.instructions,
        Some(run.normalizer.clone()),
    )?;
    if data.codebook_hash != run.info.codebook_hash {
        return Err(TrainError::Data {
            dataset: datasets.first().cloned().unwrap_or_default(),
            message: format!(
                "codebook {} does not match the run's codebook {}",
                data.codebook_hash, run.info.codebook_hash
            ),
        });
    }
    Ok(data)
}

/// `eval`: the report on the held-out episodes of `datasets` (all of them when the datasets are not the
/// run's own).
pub fn eval_run(
    run_dir: &Path,
    datasets: &[PathBuf],
    device: &Device,
) -> Result<EvalReport, TrainError> {
    let run = load_run(run_dir, device)?;
    let data = load_for(&run, datasets)?;
    let own = datasets == run.info.datasets.as_slice();
    let (train, held): (Vec<&Record>, Vec<&Record>) = if own {
        split_records(&data, &run.split)
    } else {
        (data.records.iter().collect(), data.records.iter().collect())
    };
    if held.is_empty() {
        return Err(TrainError::Data {
            dataset: datasets.first().cloned().unwrap_or_default(),
            message: "no held-out samples to evaluate".into(),
        });
    }
    let t = &run.cfg.train;
    evaluate(
        &run.model,
        &held,
        &train,
        &run.normalizer,
        t.sample_steps,
        t.batch_size,
        t.seed,
    )
}

/// `predict`: samples chunks for `rows` (sample ids of the first dataset; all rows when empty) and writes
/// them as Parquet to `out`: `sample_id`, `episode_id`, `embodiment`, `joint_index` (list<uint16>) and
/// `actions` (list<fixed_size_list<float32, T>>, joint units, the dataset's joint order).
pub fn predict_run(
    run_dir: &Path,
    datasets: &[PathBuf],
    rows: &[u64],
    out: &Path,
    device: &Device,
) -> Result<usize, TrainError> {
    let run = load_run(run_dir, device)?;
    let data = load_for(&run, datasets)?;
    let chosen: Vec<&Record> = data
        .records
        .iter()
        .filter(|r| rows.is_empty() || (r.dataset == 0 && rows.contains(&r.sample_id)))
        .collect();
    let t = &run.cfg.train;
    let sampled = sample_records(&run.model, &chosen, t.sample_steps, t.batch_size, t.seed)?;
    let horizon = run.cfg.model.horizon;
    let mut joints = ListBuilder::new(UInt16Builder::new());
    let mut actions = ListBuilder::new(FixedSizeListBuilder::new(
        Float32Builder::new(),
        horizon as i32,
    ));
    for (r, a) in chosen.iter().zip(&sampled) {
        for (j, &ji) in r.joint_index.iter().enumerate() {
            joints.values().append_value(ji);
            let e = r.input.ids[j * 3];
            let fl = actions.values();
            for k in 0..horizon {
                let y = a[j * horizon + k];
                fl.values()
                    .append_value(run.normalizer.denormalize(e, ji, y).unwrap_or(y));
            }
            fl.append(true);
        }
        joints.append(true);
        actions.append(true);
    }
    let cols: Vec<(&str, ArrayRef)> = vec![
        (
            "sample_id",
            Arc::new(UInt64Array::from(
                chosen.iter().map(|r| r.sample_id).collect::<Vec<_>>(),
            )),
        ),
        (
            "episode_id",
            Arc::new(StringArray::from(
                chosen.iter().map(|r| r.episode.clone()).collect::<Vec<_>>(),
            )),
        ),
        (
            "embodiment",
            Arc::new(StringArray::from(
                chosen
                    .iter()
                    .map(|r| r.embodiment.clone())
                    .collect::<Vec<_>>(),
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
