//! Training the Structural Action Transformer: the loop, AdamW and its schedule, checkpoints, metrics.
//!
//! - [`config`]: [`RunConfig`] (`[model]` + `[train]`);
//! - [`optim`]: AdamW, warm-up + cosine schedule, gradient clipping;
//! - [`ema`]: the moving average of the weights that `eval` and `predict` use;
//! - [`checkpoint`]: atomic checkpoints (weights, optimizer, generator, loader state);
//! - [`metrics`]: `metrics.jsonl` and the SVG loss plot;
//! - [`source`]: the [`BatchSource`] trait and an in-memory source (tests, benchmarks);
//! - [`data`]: [`LoaderSource`] (training batches from the streaming loader), the run's normalization and
//!   its episode-level held-out split;
//! - [`eval`]: held-out evaluation against two baselines;
//! - [`session`]: the `train` / `eval` / `predict` commands as library calls;
//! - [`speed`]: the policy speed benchmark (`policy-bench`).

pub mod checkpoint;
pub mod config;
pub mod data;
pub mod ema;
pub mod eval;
pub mod metrics;
pub mod optim;
pub mod session;
pub mod source;
pub mod speed;
pub mod validate;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{Device, Tensor};

pub use config::{RunConfig, TrainConfig};
pub use data::LoaderSource;
pub use source::{BatchSource, MemorySource};

use crate::model::nn::sorted_vars;
use crate::model::{HostBatch, ModelBatch, ModelError, Rng, Sat};
use checkpoint::{Checkpoint, CheckpointState};
use ema::Ema;
use metrics::MetricsLine;
use optim::{AdamW, learning_rate};
use validate::{HeldoutScore, Validation};

/// Errors of training, evaluation and prediction.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The model failed.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A config file is invalid.
    #[error("config {path}: {message}")]
    Config {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A checkpoint is unreadable or does not fit the run.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// The checkpoint.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A checkpoint's optimizer moments or moving average do not fit the model.
    #[error("checkpoint {path}: {source}")]
    OptimizerState {
        /// The checkpoint.
        path: PathBuf,
        /// What does not fit.
        source: optim::OptimStateError,
    },
    /// A dataset cannot be used.
    #[error("dataset {dataset}: {message}")]
    Data {
        /// The dataset.
        dataset: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A dataset has no normalization statistics.
    #[error(
        "dataset {dataset}: no normalization statistics at {path} (compute them with `satdata stats {dataset}`)"
    )]
    MissingNormalization {
        /// The dataset.
        dataset: PathBuf,
        /// Where they were looked for.
        path: PathBuf,
    },
    /// Reading shards failed.
    #[error(transparent)]
    Shard(#[from] satdata_format::shard::ShardError),
    /// The streaming loader failed.
    #[error(transparent)]
    Loader(#[from] crate::loader::LoaderError),
    /// Drawing the loss plot failed.
    #[error("loss plot: {0}")]
    Plot(String),
    /// The batch source has nothing to give.
    #[error("the batch source is empty")]
    EmptySource,
}

impl TrainError {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> TrainError {
        TrainError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

impl From<candle_core::Error> for TrainError {
    fn from(e: candle_core::Error) -> Self {
        TrainError::Model(ModelError::Candle(e))
    }
}

/// Allocator settings for the policy commands (train, eval, predict, policy-bench): glibc serves every
/// allocation from its heap (no `mmap`, whose pages the kernel zeroes on first touch) and keeps up to
/// 1 GiB of freed memory before trimming. A d64 training step at batch 64 allocates and frees tensors of
/// up to 67 MB many times over, above the largest mmap threshold glibc accepts (32 MiB); each was a fresh
/// mapping. No effect on other platforms.
pub fn tune_allocator() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `mallopt` only sets allocator parameters, here with valid parameter numbers and values.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
}

/// What one optimizer step did.
#[derive(Debug, Clone, PartialEq)]
pub struct StepStats {
    /// Steps done after this one.
    pub step: u64,
    /// Flow loss of the batch.
    pub loss: f32,
    /// Learning rate used.
    pub lr: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
    /// Per-sample flow losses.
    pub per_sample: Vec<f32>,
}

/// A stable 64-bit FNV-1a hash (hex) of a string, for config identity.
pub fn fnv_hex(s: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in s.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Model, optimizer, schedule position and random generator of a run.
pub struct Trainer {
    /// The model.
    pub model: Sat,
    /// Its optimizer.
    pub optim: AdamW,
    /// The moving average of the weights (`[train.ema]`; none when it is off).
    pub ema: Option<Ema>,
    /// The run's configuration.
    pub cfg: RunConfig,
    /// Steps done.
    pub step: u64,
    /// Noise, flow times and shuffles.
    pub rng: Rng,
    /// Peak learning rate of the schedule (the config's `lr`, or `finetune_lr` for a fine-tune).
    pub peak_lr: f64,
    /// Codebook hash of the training data.
    pub codebook_hash: String,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Trainer(step {}, {:?})", self.step, self.model)
    }
}

impl Trainer {
    /// A fresh run: model initialised from the config's seed.
    pub fn new(
        cfg: RunConfig,
        t5: Option<&Path>,
        device: &Device,
        codebook_hash: &str,
    ) -> Result<Trainer, TrainError> {
        let model = Sat::new(&cfg.model, t5, device, cfg.train.seed)?;
        let vars = sorted_vars(&model.varmap)?;
        let optim = AdamW::new(vars.clone(), cfg.train.adamw.clone())?;
        let ema = match cfg.train.ema.enabled {
            true => Some(Ema::new(vars, cfg.train.ema.clone())?),
            false => None,
        };
        Ok(Trainer {
            model,
            optim,
            ema,
            peak_lr: cfg.train.lr,
            rng: Rng::derive(cfg.train.seed, 2),
            cfg,
            step: 0,
            codebook_hash: codebook_hash.to_string(),
        })
    }

    /// Identity of the model config (a checkpoint of another config is refused).
    pub fn config_hash(&self) -> String {
        fnv_hex(&serde_json::to_string(&self.cfg.model).unwrap_or_default())
    }

    /// The learning rate of the next step.
    pub fn lr(&self) -> f64 {
        let t = &self.cfg.train;
        learning_rate(self.step, t.warmup, t.steps, self.peak_lr, t.min_lr)
    }

    /// One optimizer step on a batch: fresh noise and flow times, flow loss, backward, clip, AdamW, and the
    /// moving average.
    pub fn train_step(&mut self, batch: &HostBatch) -> Result<StepStats, TrainError> {
        let mb = ModelBatch::from_host(batch, self.cfg.model.points, self.model.device())?;
        let (b, d, t) = (batch.batch_size, batch.d_max, batch.horizon);
        let noise = self.rng.normals(b * d * t);
        let dist = self.cfg.train.tau_distribution;
        let tau: Vec<f32> = (0..b).map(|_| dist.draw(&mut self.rng)).collect();
        let fl = self
            .model
            .flow_loss(&mb, &noise, &tau, Some(&mut self.rng))?;
        let grads = fl.loss.backward()?;
        let (norm, clipped) = self.optim.clip(&grads, self.cfg.train.grad_clip)?;
        let lr = self.lr();
        self.optim.step(&clipped, lr)?;
        if let Some(ema) = &mut self.ema {
            ema.update()?;
        }
        self.step += 1;
        Ok(StepStats {
            step: self.step,
            loss: fl.loss.to_scalar::<f32>()?,
            lr,
            grad_norm: norm,
            per_sample: fl.per_sample.to_vec1::<f32>()?,
        })
    }

    /// Runs `f` on the model holding the weights `eval` samples with: the moving average when the run
    /// keeps one (copied in, and the optimizer's own weights copied back afterwards, bit for bit), else its
    /// own.
    pub fn with_eval_weights<T>(
        &self,
        f: impl FnOnce(&Sat) -> Result<T, TrainError>,
    ) -> Result<T, TrainError> {
        let Some(ema) = &self.ema else {
            return f(&self.model);
        };
        let average = ema.tensors()?;
        let vars = sorted_vars(&self.model.varmap)?;
        let mut own = Vec::with_capacity(vars.len());
        for (name, var) in &vars {
            own.push(var.as_tensor().copy()?);
            if let Some(a) = average.get(name) {
                var.set(a)?;
            }
        }
        let out = f(&self.model);
        for ((_, var), t) in vars.iter().zip(&own) {
            var.set(t)?;
        }
        out
    }

    /// Model weights as named tensors.
    pub fn weights(&self) -> Result<HashMap<String, Tensor>, TrainError> {
        Ok(sorted_vars(&self.model.varmap)?
            .into_iter()
            .map(|(k, v)| (k, v.as_tensor().clone()))
            .collect())
    }

    /// Writes a checkpoint of the current state to `run`.
    pub fn save(&self, run: &Path, loader: serde_json::Value) -> Result<PathBuf, TrainError> {
        let state = CheckpointState {
            step: self.step,
            optimizer_t: self.optim.t,
            rng: self.rng.clone(),
            loader,
            config_hash: self.config_hash(),
            codebook_hash: self.codebook_hash.clone(),
            ema_updates: self.ema.as_ref().map(|e| e.updates),
        };
        let ema = self.ema.as_ref().map(Ema::tensors).transpose()?;
        let tensors = checkpoint::Tensors {
            model: &self.weights()?,
            optimizer: &self.optim.state_tensors(),
            ema: ema.as_ref(),
        };
        checkpoint::save(run, &tensors, &state)
    }

    /// Copies checkpoint weights into the model, refusing a different config or codebook.
    pub fn load_weights(&mut self, ck: &Checkpoint) -> Result<(), TrainError> {
        self.load_weights_of(ck, Weights::Raw).map(|_| ())
    }

    /// Copies the checkpoint's `weights` into the model (its raw weights when it has no average),
    /// refusing a different config or codebook; returns the weights copied.
    pub fn load_weights_of(
        &mut self,
        ck: &Checkpoint,
        weights: Weights,
    ) -> Result<Weights, TrainError> {
        let refuse = |message: String| TrainError::Checkpoint {
            path: ck.dir.clone(),
            message,
        };
        if ck.state.config_hash != self.config_hash() {
            return Err(refuse(format!(
                "was trained with another model config (hash {}, this config {})",
                ck.state.config_hash,
                self.config_hash()
            )));
        }
        if !self.codebook_hash.is_empty() && ck.state.codebook_hash != self.codebook_hash {
            return Err(refuse(format!(
                "was trained on data of codebook {}, these datasets use codebook {}",
                ck.state.codebook_hash, self.codebook_hash
            )));
        }
        let (tensors, used, file) = match (weights, &ck.ema) {
            (Weights::Ema, Some(ema)) => (ema, Weights::Ema, "ema.safetensors"),
            _ => (&ck.model, Weights::Raw, "model.safetensors"),
        };
        for (name, var) in sorted_vars(&self.model.varmap)? {
            let t = tensors
                .get(&name)
                .ok_or_else(|| refuse(format!("{file} has no weights `{name}`")))?;
            if t.shape() != var.shape() {
                return Err(refuse(format!(
                    "{file}: weights `{name}` have shape {:?}, the model {:?}",
                    t.dims(),
                    var.dims()
                )));
            }
            var.set(t)?;
        }
        Ok(used)
    }

    /// Restores everything for an exact resume: weights, optimizer moments, the moving average (started
    /// afresh at the weights when the checkpoint has none), step, generator, and the source's state.
    pub fn resume(
        &mut self,
        ck: &Checkpoint,
        source: &mut dyn BatchSource,
    ) -> Result<(), TrainError> {
        self.load_weights(ck)?;
        self.optim
            .load_state(&ck.optimizer, ck.state.optimizer_t)
            .map_err(|source| TrainError::OptimizerState {
                path: ck.dir.clone(),
                source,
            })?;
        match (&mut self.ema, &ck.ema, ck.state.ema_updates) {
            (Some(ema), Some(saved), Some(updates)) => {
                ema.load(saved, updates)
                    .map_err(|source| TrainError::OptimizerState {
                        path: ck.dir.clone(),
                        source,
                    })?
            }
            (Some(_), _, _) => self.restart_average()?,
            (None, _, _) => {}
        }
        self.step = ck.state.step;
        self.rng = ck.state.rng.clone();
        source.load_state(&ck.state.loader)?;
        Ok(())
    }

    /// Starts the moving average afresh at the model's current weights.
    fn restart_average(&mut self) -> Result<(), TrainError> {
        if let Some(ema) = &self.ema {
            let params = ema.params().clone();
            self.ema = Some(Ema::new(sorted_vars(&self.model.varmap)?, params)?);
        }
        Ok(())
    }

    /// A fine-tune: the weights `ck`'s run evaluates (its average, or its raw weights when it kept none),
    /// a fresh optimizer, schedule at the config's `finetune_lr` and average.
    pub fn finetune_from(&mut self, ck: &Checkpoint) -> Result<(), TrainError> {
        self.load_weights_of(ck, Weights::Ema)?;
        self.restart_average()?;
        self.peak_lr = self.cfg.train.finetune_lr;
        Ok(())
    }
}

/// Which weights of a checkpoint are loaded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Weights {
    /// The moving average (`ema.safetensors`), what `eval` and `predict` use by default; a checkpoint
    /// without one gives its raw weights.
    #[default]
    Ema,
    /// The optimizer's own weights (`model.safetensors`).
    Raw,
}

/// Hooks of a training run (progress display, Ctrl-C).
pub trait TrainObserver {
    /// Before the first step: steps already done and the step the run ends at.
    fn on_start(&mut self, _done: u64, _until: u64) {}
    /// After every step.
    fn on_step(&mut self, _stats: &StepStats, _samples_per_s: f64) {}
    /// After every checkpoint.
    fn on_checkpoint(&mut self, _dir: &Path) {}
    /// After every validation.
    fn on_validation(&mut self, _step: u64, _score: &HeldoutScore) {}
    /// Checked after every step; true ends the run with a checkpoint.
    fn should_stop(&self) -> bool {
        false
    }
}

/// An observer that does nothing.
#[derive(Debug, Default)]
pub struct Quiet;
impl TrainObserver for Quiet {}

/// The outcome of [`run`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunSummary {
    /// Steps done when the run ended.
    pub step: u64,
    /// Steps this call did.
    pub steps_this_run: u64,
    /// Loss of the first and the last step of this call.
    pub first_loss: f32,
    /// Loss of the last step.
    pub last_loss: f32,
    /// Training samples per second.
    pub samples_per_s: f64,
    /// True when the observer stopped it.
    pub interrupted: bool,
    /// The last checkpoint.
    pub checkpoint: Option<PathBuf>,
    /// The last validation of this call, if any.
    pub heldout: Option<HeldoutScore>,
}

/// Trains until `until` steps are done (or the observer stops it), logging to `run/metrics.jsonl`,
/// validating on `validation` every `[train.validation] every` steps, checkpointing every
/// `checkpoint_every` steps and at the end, and drawing `run/loss.svg`.
pub fn run(
    trainer: &mut Trainer,
    source: &mut dyn BatchSource,
    validation: Option<&Validation>,
    run_dir: &Path,
    until: u64,
    observer: &mut dyn TrainObserver,
) -> Result<RunSummary, TrainError> {
    std::fs::create_dir_all(run_dir).map_err(|e| TrainError::io(run_dir, e))?;
    let metrics_path = run_dir.join("metrics.jsonl");
    metrics::truncate_after(&metrics_path, trainer.step)?;
    let t = trainer.cfg.train.clone();
    let start = trainer.step;
    let started = Instant::now();
    let (mut window, mut window_samples) = (Instant::now(), 0usize);
    let (mut first, mut last) = (f32::NAN, f32::NAN);
    let mut checkpoint = None;
    let mut interrupted = false;
    let mut last_heldout = None;
    observer.on_start(start, until);
    while trainer.step < until {
        let batch = source.next_batch()?;
        let stats = trainer.train_step(&batch)?;
        window_samples += batch.batch_size;
        if first.is_nan() {
            first = stats.loss;
        }
        last = stats.loss;
        let sps = window_samples as f64 / window.elapsed().as_secs_f64().max(1e-9);
        observer.on_step(&stats, sps);
        let every = t.validation.every;
        let heldout = match validation {
            Some(v) if every > 0 && stats.step % every == 0 => {
                let score = trainer.with_eval_weights(|model| v.measure(model))?;
                observer.on_validation(stats.step, &score);
                last_heldout = Some(score);
                Some(score)
            }
            _ => None,
        };
        if heldout.is_some() || (t.log_every > 0 && stats.step % t.log_every == 0) {
            let mut groups: BTreeMap<String, (f64, usize)> = BTreeMap::new();
            for (i, l) in stats.per_sample.iter().enumerate() {
                let name = batch
                    .embodiment
                    .get(i)
                    .map_or("?".to_string(), |e| e.to_string());
                let g = groups.entry(name).or_default();
                g.0 += *l as f64;
                g.1 += 1;
            }
            metrics::append(
                &metrics_path,
                &MetricsLine {
                    step: stats.step,
                    loss: stats.loss as f64,
                    lr: stats.lr,
                    grad_norm: stats.grad_norm,
                    samples_per_s: sps,
                    per_embodiment: groups
                        .into_iter()
                        .map(|(k, (s, n))| (k, s / n as f64))
                        .collect(),
                    heldout,
                },
            )?;
            window = Instant::now();
            window_samples = 0;
        }
        let stop = observer.should_stop();
        if stop
            || (t.checkpoint_every > 0 && stats.step % t.checkpoint_every == 0)
            || trainer.step == until
        {
            let dir = trainer.save(run_dir, source.state())?;
            observer.on_checkpoint(&dir);
            checkpoint = Some(dir);
        }
        if stop {
            interrupted = true;
            break;
        }
    }
    metrics::plot_loss(&run_dir.join("loss.svg"), &metrics::read(&metrics_path))?;
    let done = trainer.step - start;
    Ok(RunSummary {
        step: trainer.step,
        steps_this_run: done,
        first_loss: first,
        last_loss: last,
        samples_per_s: (done as f64 * t.batch_size as f64)
            / started.elapsed().as_secs_f64().max(1e-9),
        interrupted,
        checkpoint,
        heldout: last_heldout,
    })
}
