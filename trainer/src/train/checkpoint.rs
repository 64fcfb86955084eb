//! Checkpoints: `RUN/checkpoints/step-NNNNNNNN/` with `model.safetensors`, `optimizer.safetensors`,
//! `ema.safetensors` (the moving average, when the run keeps one) and `state.json` (step, random generator,
//! loader state), written under a temporary name, fsynced and renamed; `RUN/latest` names the newest
//! complete one and is replaced last.

use std::collections::HashMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::TrainError;
use crate::model::Rng;

/// What a checkpoint stores besides tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointState {
    /// Optimizer steps done.
    pub step: u64,
    /// AdamW update count.
    pub optimizer_t: u64,
    /// The training random generator (noise, flow times, shuffles).
    pub rng: Rng,
    /// The batch source's resume state (the loader's `state()`).
    pub loader: serde_json::Value,
    /// Hash of the run's config, to refuse a checkpoint of another config.
    pub config_hash: String,
    /// Codebook hash of the data the run trains on.
    pub codebook_hash: String,
    /// Updates of the moving average (none when the run keeps no average).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ema_updates: Option<u64>,
}

/// The tensors of a checkpoint.
#[derive(Debug, Clone, Copy)]
pub struct Tensors<'a> {
    /// Model weights.
    pub model: &'a HashMap<String, Tensor>,
    /// Optimizer moments.
    pub optimizer: &'a HashMap<String, Tensor>,
    /// The moving average of the weights, when the run keeps one.
    pub ema: Option<&'a HashMap<String, Tensor>>,
}

/// Writes `bytes` to `path` atomically: a temporary file in the same directory, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp"));
    let mut f = fs::File::create(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
    f.write_all(bytes).map_err(|e| TrainError::io(&tmp, e))?;
    f.sync_all().map_err(|e| TrainError::io(&tmp, e))?;
    drop(f);
    fs::rename(&tmp, path).map_err(|e| TrainError::io(path, e))?;
    Ok(())
}

fn fsync_dir(dir: &Path) {
    if let Ok(f) = fs::File::open(dir) {
        let _ = f.sync_all();
    }
}

/// Safetensors bytes of named tensors (sorted by name, so the bytes are deterministic).
pub fn safetensors_bytes(tensors: &HashMap<String, Tensor>) -> Result<Vec<u8>, TrainError> {
    let mut items: Vec<(&String, &Tensor)> = tensors.iter().collect();
    items.sort_by(|a, b| a.0.cmp(b.0));
    safetensors::serialize(items, None).map_err(|e| TrainError::Checkpoint {
        path: PathBuf::new(),
        message: e.to_string(),
    })
}

/// Writes a checkpoint directory under `run/checkpoints/` and points `run/latest` at it.
pub fn save(run: &Path, tensors: &Tensors, state: &CheckpointState) -> Result<PathBuf, TrainError> {
    let root = run.join("checkpoints");
    fs::create_dir_all(&root).map_err(|e| TrainError::io(&root, e))?;
    let name = format!("step-{:08}", state.step);
    let tmp = root.join(format!(".{name}.tmp"));
    if tmp.exists() {
        fs::remove_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
    }
    fs::create_dir_all(&tmp).map_err(|e| TrainError::io(&tmp, e))?;
    write_atomic(
        &tmp.join("model.safetensors"),
        &safetensors_bytes(tensors.model)?,
    )?;
    write_atomic(
        &tmp.join("optimizer.safetensors"),
        &safetensors_bytes(tensors.optimizer)?,
    )?;
    if let Some(ema) = tensors.ema {
        write_atomic(&tmp.join("ema.safetensors"), &safetensors_bytes(ema)?)?;
    }
    let json = serde_json::to_vec_pretty(state).map_err(|e| TrainError::Checkpoint {
        path: tmp.clone(),
        message: e.to_string(),
    })?;
    write_atomic(&tmp.join("state.json"), &json)?;
    fsync_dir(&tmp);
    let dest = root.join(&name);
    if dest.exists() {
        fs::remove_dir_all(&dest).map_err(|e| TrainError::io(&dest, e))?;
    }
    fs::rename(&tmp, &dest).map_err(|e| TrainError::io(&dest, e))?;
    fsync_dir(&root);
    write_atomic(
        &run.join("latest"),
        format!("checkpoints/{name}\n").as_bytes(),
    )?;
    fsync_dir(run);
    Ok(dest)
}

/// A loaded checkpoint.
#[derive(Debug)]
pub struct Checkpoint {
    /// Its directory.
    pub dir: PathBuf,
    /// Model weights.
    pub model: HashMap<String, Tensor>,
    /// Optimizer moments.
    pub optimizer: HashMap<String, Tensor>,
    /// The moving average of the weights (none in a checkpoint of a run without one).
    pub ema: Option<HashMap<String, Tensor>>,
    /// Step, generator, loader state, hashes.
    pub state: CheckpointState,
}

/// The checkpoint `run/latest` names.
pub fn latest(run: &Path) -> Result<PathBuf, TrainError> {
    let p = run.join("latest");
    let text = fs::read_to_string(&p).map_err(|e| TrainError::Checkpoint {
        path: p.clone(),
        message: format!("no complete checkpoint in this run ({e})"),
    })?;
    Ok(run.join(text.trim()))
}

/// Reads a checkpoint directory.
pub fn load(dir: &Path, device: &Device) -> Result<Checkpoint, TrainError> {
    let read = |name: &str| -> Result<HashMap<String, Tensor>, TrainError> {
        let p = dir.join(name);
        let bytes = fs::read(&p).map_err(|e| TrainError::io(&p, e))?;
        candle_core::safetensors::load_buffer(&bytes, device).map_err(|e| TrainError::Checkpoint {
            path: p.clone(),
            message: e.to_string(),
        })
    };
    let sp = dir.join("state.json");
    let text = fs::read(&sp).map_err(|e| TrainError::io(&sp, e))?;
    let state: CheckpointState =
        serde_json::from_slice(&text).map_err(|e| TrainError::Checkpoint {
            path: sp.clone(),
            message: e.to_string(),
        })?;
    let ema = match state.ema_updates {
        Some(_) => Some(read("ema.safetensors")?),
        None => None,
    };
    Ok(Checkpoint {
        dir: dir.to_path_buf(),
        model: read("model.safetensors")?,
        optimizer: read("optimizer.safetensors")?,
        ema,
        state,
    })
}
