//! The trainer's data, all through the streaming loader ([`crate::loader::Loader`]): the [`LoaderSource`]
//! batch source, the conversion of loader batches to model input, the run's normalization file and the
//! episode-level held-out [`Split`].
//!
//! Normalization is the loader's: a run stores one `normalization.json` (the datasets' own statistics files
//! merged by embodiment, the first dataset's entry winning), and every loader of the run (training, resume,
//! evaluation, prediction) reads that file, so the model always sees the normalization it was trained with;
//! joint units come back through the loader's exact inverse.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::{BatchSource, TrainError, fnv_hex};
use crate::loader::{
    Batch, EpisodeFilter, Loader, LoaderOptions, LoaderState, Mixture, NormalizationMode,
    Normalizer,
};
use crate::model::{HostBatch, Rng};
use satdata_format::shard::Manifest;

/// The domain name of a loader domain code.
pub fn domain_name(code: u8) -> &'static str {
    match code {
        0 => "human",
        1 => "robot",
        2 => "sim",
        _ => "unknown",
    }
}

/// The model's instruction id of a loader instruction id: 0 without an instruction (-1), else the loader's
/// dataset-stable id folded into `1..table`.
pub fn model_instruction_id(loader_id: i64, table: usize) -> u32 {
    if loader_id < 0 {
        0
    } else {
        1 + (loader_id as u64 % (table.max(2) as u64 - 1)) as u32
    }
}

/// A loader batch as model input (normalized units, the loader's padding and FPS prefix). `normalizers`
/// (the loader's, when it normalizes) give each token's anchor position in the action's normalization
/// (`HostBatch::hold`); without them the state is used as it is.
pub fn host_batch(
    b: &Batch,
    instruction_table: usize,
    normalizers: Option<&[Arc<Normalizer>]>,
) -> Result<HostBatch, TrainError> {
    let d = b.max_joints;
    let mut hold = vec![0f32; b.state.len()];
    for (tok, h) in hold.iter_mut().enumerate() {
        if !b.token_mask[tok] {
            continue;
        }
        let i = tok / d.max(1);
        *h = match normalizers.and_then(|n| n.get(b.dataset[i] as usize)) {
            Some(n) => {
                let (e, j) = (b.embodiment[i] as u16, b.joint_index[tok] as u16);
                n.action(e, j)?.apply(n.state(e, j)?.invert(b.state[tok]))
            }
            None => b.state[tok],
        };
    }
    Ok(HostBatch {
        batch_size: b.size,
        d_max: b.max_joints,
        horizon: b.horizon,
        obs_horizon: b.obs_horizon,
        points_per_cloud: b.points_per_frame,
        actions: b.actions.clone(),
        token_mask: b.token_mask.clone(),
        ids: b.ids.iter().map(|&v| v as u16).collect(),
        action_mask: b.action_mask.clone(),
        state: b.state.clone(),
        hold,
        points: b.points.clone(),
        point_counts: b.point_counts.iter().map(|&c| c.max(0) as u32).collect(),
        instruction: b
            .instruction
            .iter()
            .map(|i| i.as_deref().map(str::to_string))
            .collect(),
        instruction_id: b
            .instruction_id
            .iter()
            .map(|&i| model_instruction_id(i, instruction_table))
            .collect(),
        embodiment: b.embodiment.iter().map(|&e| e as u16).collect(),
        domain: b
            .domain
            .iter()
            .map(|&d| domain_name(d).to_string())
            .collect(),
        sample_id: b.sample_id.iter().map(|&s| s as u64).collect(),
    })
}

/// Training batches from the streaming loader, epoch after epoch. Its state is the loader's exact-resume
/// state.
pub struct LoaderSource {
    loader: Loader,
    instruction_table: usize,
}

impl std::fmt::Debug for LoaderSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "LoaderSource(epoch {})", self.loader.epoch())
    }
}

impl LoaderSource {
    /// Wraps `loader`; instruction ids are folded into a table of `instruction_table` entries.
    pub fn new(loader: Loader, instruction_table: usize) -> LoaderSource {
        LoaderSource {
            loader,
            instruction_table,
        }
    }

    /// The loader.
    pub fn loader(&self) -> &Loader {
        &self.loader
    }
}

impl BatchSource for LoaderSource {
    fn next_batch(&mut self) -> Result<HostBatch, TrainError> {
        // `None` ends an epoch; the next call starts the next one. Two in a row: nothing to serve.
        for _ in 0..2 {
            if let Some(b) = self.loader.next_batch()? {
                return host_batch(&b, self.instruction_table, self.loader.normalizers());
            }
        }
        Err(TrainError::EmptySource)
    }

    fn state(&self) -> serde_json::Value {
        serde_json::to_value(self.loader.state()).unwrap_or_default()
    }

    fn load_state(&mut self, state: &serde_json::Value) -> Result<(), TrainError> {
        let s = LoaderState::from_json(&state.to_string())?;
        self.loader.load_state(&s)?;
        Ok(())
    }
}

/// What a loader of the run is for.
#[derive(Debug, Clone)]
pub struct LoaderSpec<'a> {
    /// Dataset directories.
    pub datasets: &'a [PathBuf],
    /// The run's normalization file (None: raw values, for listing episodes).
    pub normalization: Option<&'a Path>,
    /// Episodes to serve or leave out.
    pub episodes: Option<EpisodeFilter>,
    /// Samples per batch.
    pub batch_size: usize,
    /// Shuffle seed.
    pub seed: u64,
    /// Points per cloud the model reads.
    pub points: usize,
    /// T and T_o the model expects.
    pub horizon: (usize, usize),
    /// Verify shard checksums (SHA-256) at open.
    pub checksums: bool,
}

/// Opens a loader for the run, refusing datasets whose T or T_o differ from the model's.
pub fn open_loader(spec: LoaderSpec<'_>) -> Result<Loader, TrainError> {
    let mixture = Mixture::from_paths(spec.datasets)?;
    let loader = Loader::open(
        &mixture,
        LoaderOptions {
            batch_size: spec.batch_size.max(1),
            seed: spec.seed,
            points: Some(spec.points),
            normalize: spec.normalization.map(|_| NormalizationMode::Quantile),
            normalization_file: spec.normalization.map(Path::to_path_buf),
            episodes: spec.episodes,
            check: if spec.checksums {
                crate::loader::ShardCheck::Sha256
            } else {
                crate::loader::ShardCheck::Footer
            },
            ..LoaderOptions::default()
        },
    )?;
    let s = loader.shape();
    if (s.horizon, s.obs_horizon) != spec.horizon {
        return Err(TrainError::Data {
            dataset: loader
                .datasets()
                .first()
                .map(|d| d.dir.clone())
                .unwrap_or_default(),
            message: format!(
                "T = {}, T_o = {}, but the model expects T = {}, T_o = {}",
                s.horizon, s.obs_horizon, spec.horizon.0, spec.horizon.1
            ),
        });
    }
    Ok(loader)
}

/// The statistics file of a dataset (`DATASET/<statistics_dir>/normalization.json`).
pub fn statistics_file(dir: &Path, manifest: &Manifest) -> PathBuf {
    dir.join(&manifest.statistics_dir)
        .join("normalization.json")
}

/// Merges the datasets' normalization files into the run's one file (same format; an embodiment present in
/// several files keeps the first file's entry). A dataset without statistics is refused with the command
/// that computes them.
pub fn merge_normalization(loader: &Loader) -> Result<Vec<u8>, TrainError> {
    let mut merged: Option<serde_json::Value> = None;
    let mut seen: BTreeSet<u64> = BTreeSet::new();
    let mut embodiments = Vec::new();
    for d in loader.datasets() {
        let path = statistics_file(&d.dir, &d.manifest);
        let bytes = std::fs::read(&path).map_err(|_| TrainError::MissingNormalization {
            dataset: d.dir.clone(),
            path: path.clone(),
        })?;
        let v: serde_json::Value =
            serde_json::from_slice(&bytes).map_err(|e| TrainError::Data {
                dataset: d.dir.clone(),
                message: format!("{}: not JSON: {e}", path.display()),
            })?;
        let list = v
            .get("embodiments")
            .and_then(|e| e.as_array())
            .ok_or_else(|| TrainError::Data {
                dataset: d.dir.clone(),
                message: format!("{}: no `embodiments` list", path.display()),
            })?;
        for e in list {
            let id = e
                .get("id")
                .and_then(|i| i.as_u64())
                .ok_or_else(|| TrainError::Data {
                    dataset: d.dir.clone(),
                    message: format!("{}: an embodiment without an `id`", path.display()),
                })?;
            if seen.insert(id) {
                embodiments.push(e.clone());
            }
        }
        if merged.is_none() {
            merged = Some(v);
        }
    }
    let mut out = merged.unwrap_or_default();
    if let Some(o) = out.as_object_mut() {
        o.insert("embodiments".into(), serde_json::Value::Array(embodiments));
    }
    serde_json::to_vec_pretty(&out).map_err(|e| TrainError::Plot(e.to_string()))
}

/// The held-out split of a run (stored as `split.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Split {
    /// Seed that drew it.
    pub seed: u64,
    /// Target share of held-out episodes.
    pub heldout_fraction: f64,
    /// Held-out episodes as `DATASET_INDEX:EPISODE`.
    pub heldout: BTreeSet<String>,
}

impl Split {
    /// Episode-level split of `episodes` (per dataset, in input order): an episode is held out when a hash
    /// of (seed, dataset index, episode) falls below the fraction, so its side depends only on the seed and
    /// its own key, whatever the other episodes are. Keeps at least one episode on each side when there are
    /// two or more.
    pub fn draw(episodes: &[BTreeSet<String>], seed: u64, fraction: f64) -> Split {
        let keys: BTreeSet<String> = episodes
            .iter()
            .enumerate()
            .flat_map(|(d, set)| set.iter().map(move |e| format!("{d}:{e}")))
            .collect();
        let score = |k: &String| {
            let h = u64::from_str_radix(&fnv_hex(&format!("{seed}:{k}")), 16).unwrap_or(0);
            Rng::new(h).uniform()
        };
        let mut heldout: BTreeSet<String> = keys
            .iter()
            .filter(|k| score(k) < fraction)
            .cloned()
            .collect();
        if fraction > 0.0 && keys.len() >= 2 {
            if heldout.is_empty()
                && let Some(k) = keys.iter().min_by(|a, b| score(a).total_cmp(&score(b)))
            {
                heldout.insert(k.clone());
            }
            if heldout.len() == keys.len()
                && let Some(k) = keys.iter().max_by(|a, b| score(a).total_cmp(&score(b)))
            {
                heldout.remove(k);
            }
        }
        Split {
            seed,
            heldout_fraction: fraction,
            heldout,
        }
    }

    /// The held-out episodes as loader keys (dataset index, episode).
    pub fn episodes(&self) -> BTreeSet<(usize, String)> {
        self.heldout
            .iter()
            .filter_map(|k| {
                let (d, e) = k.split_once(':')?;
                Some((d.parse().ok()?, e.to_string()))
            })
            .collect()
    }

    /// The filter of the training episodes (everything but the held-out ones).
    pub fn training(&self) -> EpisodeFilter {
        EpisodeFilter::exclude(self.episodes())
    }

    /// The filter of the held-out episodes.
    pub fn heldout(&self) -> EpisodeFilter {
        EpisodeFilter::include(self.episodes())
    }
}

/// Embodiment names of a loader's datasets: (dataset index, embodiment id) -> name.
pub fn embodiment_names(loader: &Loader) -> BTreeMap<(usize, u16), String> {
    let mut out = BTreeMap::new();
    for (d, ds) in loader.datasets().iter().enumerate() {
        for e in &ds.manifest.codebook.embodiments {
            out.insert((d, e.id), e.name.clone());
        }
    }
    out
}
