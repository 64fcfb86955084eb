//! INTERIM: a small in-memory reader of datasets for `train`, `eval` and `predict`, until the streaming
//! loader (`crate::loader`, issue 11) replaces it. It reads every row with `satdata::shard::Dataset` /
//! `SampleView`, normalizes with `stats/normalization.json` (q01/q99 to [-1, 1]) and splits episodes into
//! training and held-out sets. Only for datasets that fit in memory; swap it for the loader's batches through
//! [`super::BatchSource`].

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{TrainError, fnv_hex};
use crate::model::{HostBatch, Rng};
use satdata::shard::{Dataset, SampleView};

#[derive(Debug, Deserialize)]
struct NormFile {
    format: String,
    embodiments: Vec<NormEmbodiment>,
}
#[derive(Debug, Deserialize)]
struct NormEmbodiment {
    id: u16,
    joints: Vec<NormJoint>,
}
#[derive(Debug, Deserialize)]
struct NormJoint {
    index: u16,
    position: NormSummary,
    action: Option<NormSummary>,
}
#[derive(Debug, Deserialize)]
struct NormSummary {
    q01: f64,
    q99: f64,
}

/// Per (embodiment id, joint index): the q01..q99 range mapped to [-1, 1], with its exact inverse.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    /// (embodiment, joint) -> (q01, q99), as a list for JSON.
    pub ranges: Vec<((u16, u16), (f64, f64))>,
    #[serde(skip)]
    map: HashMap<(u16, u16), (f64, f64)>,
}

/// Smallest q99 - q01 range used (a constant joint maps to its offset from q01).
const MIN_RANGE: f64 = 1e-4;

impl Normalizer {
    /// Reads `DATASET/stats/normalization.json`.
    pub fn read(dataset: &Path) -> Result<Normalizer, TrainError> {
        let path = dataset.join("stats").join("normalization.json");
        let text = std::fs::read(&path).map_err(|_| TrainError::MissingNormalization {
            dataset: dataset.to_path_buf(),
            path: path.clone(),
        })?;
        let f: NormFile = serde_json::from_slice(&text).map_err(|e| TrainError::Data {
            dataset: dataset.to_path_buf(),
            message: format!("{}: {e}", path.display()),
        })?;
        if f.format != "satdata-normalization" {
            return Err(TrainError::Data {
                dataset: dataset.to_path_buf(),
                message: format!(
                    "{}: format {:?}, expected satdata-normalization",
                    path.display(),
                    f.format
                ),
            });
        }
        let mut n = Normalizer::default();
        for e in f.embodiments {
            for j in e.joints {
                let s = j.action.as_ref().unwrap_or(&j.position);
                n.ranges.push(((e.id, j.index), (s.q01, s.q99)));
            }
        }
        n.rebuild();
        Ok(n)
    }

    /// Rebuilds the lookup after deserialisation.
    pub fn rebuild(&mut self) {
        self.map = self.ranges.iter().copied().collect();
    }

    /// Adds another dataset's ranges (the first dataset's range wins for a shared joint).
    pub fn merge(&mut self, other: &Normalizer) {
        for &(k, v) in &other.ranges {
            if !self.map.contains_key(&k) {
                self.ranges.push((k, v));
                self.map.insert(k, v);
            }
        }
    }

    /// (offset, half-range) of a joint.
    fn affine(&self, e: u16, j: u16) -> Option<(f64, f64)> {
        self.map.get(&(e, j)).map(|&(lo, hi)| {
            let half = ((hi - lo) / 2.0).max(MIN_RANGE / 2.0);
            (lo + (hi - lo) / 2.0, half)
        })
    }

    /// Joint units -> normalized.
    pub fn normalize(&self, e: u16, j: u16, x: f32) -> Option<f32> {
        self.affine(e, j).map(|(c, h)| ((x as f64 - c) / h) as f32)
    }

    /// Normalized -> joint units (the exact inverse of [`Normalizer::normalize`]).
    pub fn denormalize(&self, e: u16, j: u16, y: f32) -> Option<f32> {
        self.affine(e, j).map(|(c, h)| (y as f64 * h + c) as f32)
    }
}

/// One sample with what evaluation and prediction need besides the model input.
#[derive(Debug, Clone)]
pub struct Record {
    /// The model input (a batch of one).
    pub input: HostBatch,
    /// Index of its dataset in the list given.
    pub dataset: usize,
    /// `sample_id` in its dataset.
    pub sample_id: u64,
    /// Episode (segment suffix removed).
    pub episode: String,
    /// Embodiment name.
    pub embodiment: String,
    /// Domain name.
    pub domain: String,
    /// Joint index of each token.
    pub joint_index: Vec<u16>,
    /// Actions in joint units, [D_a, T].
    pub raw_actions: Vec<f32>,
    /// State in joint units, [D_a].
    pub raw_state: Vec<f32>,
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
    /// Episode-level split: an episode is held out when a hash of (seed, dataset index, episode) falls below
    /// the fraction; stable under the seed whatever the other episodes are. Keeps at least one episode on
    /// each side when there are two or more.
    pub fn draw(records: &[Record], seed: u64, fraction: f64) -> Split {
        let episodes: BTreeSet<String> = records.iter().map(Split::key).collect();
        let score = |k: &String| {
            let h = u64::from_str_radix(&fnv_hex(&format!("{seed}:{k}")), 16).unwrap_or(0);
            Rng::new(h).uniform()
        };
        let mut heldout: BTreeSet<String> = episodes
            .iter()
            .filter(|k| score(k) < fraction)
            .cloned()
            .collect();
        if fraction > 0.0 && episodes.len() >= 2 {
            if heldout.is_empty()
                && let Some(k) = episodes.iter().min_by(|a, b| score(a).total_cmp(&score(b)))
            {
                heldout.insert(k.clone());
            }
            if heldout.len() == episodes.len()
                && let Some(k) = episodes.iter().max_by(|a, b| score(a).total_cmp(&score(b)))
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

    /// The split key of a record.
    pub fn key(r: &Record) -> String {
        format!("{}:{}", r.dataset, r.episode)
    }

    /// True when the record is held out.
    pub fn is_heldout(&self, r: &Record) -> bool {
        self.heldout.contains(&Split::key(r))
    }
}

/// Datasets read into memory.
#[derive(Debug, Clone)]
pub struct InterimData {
    /// Every usable sample.
    pub records: Vec<Record>,
    /// Normalization of every (embodiment, joint) met.
    pub normalizer: Normalizer,
    /// Codebook hash shared by the datasets.
    pub codebook_hash: String,
    /// Samples that could not be used, with the reason.
    pub skipped: Vec<String>,
    /// The dataset directories.
    pub datasets: Vec<PathBuf>,
}

/// The instruction id: 0 without an instruction, else a stable hash of the text in 1..table.
pub fn instruction_id(text: Option<&str>, table: usize) -> u32 {
    match text {
        None => 0,
        Some(t) => {
            let h = u64::from_str_radix(&fnv_hex(t), 16).unwrap_or(0);
            1 + (h % (table.max(2) as u64 - 1)) as u32
        }
    }
}

/// Reads `datasets` (all rows), keeping the first `points` points of every cloud; `normalizer` given (from a
/// run) or read from each dataset's statistics.
pub fn load(
    datasets: &[PathBuf],
    points: usize,
    horizon: usize,
    obs_horizon: usize,
    instruction_table: usize,
    normalizer: Option<Normalizer>,
) -> Result<InterimData, TrainError> {
    let mut data = InterimData {
        records: Vec::new(),
        normalizer: normalizer.clone().unwrap_or_default(),
        codebook_hash: String::new(),
        skipped: Vec::new(),
        datasets: datasets.to_vec(),
    };
    let mut first: Option<PathBuf> = None;
    for (di, dir) in datasets.iter().enumerate() {
        let ds = Dataset::open(dir)?;
        let p = &ds.manifest.params;
        let bad = |message: String| TrainError::Data {
            dataset: dir.clone(),
            message,
        };
        if p.horizon != horizon || p.obs_horizon != obs_horizon {
            return Err(bad(format!(
                "T = {}, T_o = {}, but the model expects T = {horizon}, T_o = {obs_horizon}",
                p.horizon, p.obs_horizon
            )));
        }
        if p.points < points {
            return Err(bad(format!(
                "N = {} points per cloud, the model reads {points}",
                p.points
            )));
        }
        match &first {
            None => {
                data.codebook_hash = ds.manifest.codebook_hash.clone();
                first = Some(dir.clone());
            }
            Some(f) if ds.manifest.codebook_hash != data.codebook_hash => {
                return Err(bad(format!(
                    "codebook {} differs from {} of {}",
                    ds.manifest.codebook_hash,
                    data.codebook_hash,
                    f.display()
                )));
            }
            _ => {}
        }
        if normalizer.is_none() {
            data.normalizer.merge(&Normalizer::read(dir)?);
        }
        for reader in ds.readers()? {
            for batch in reader.batches(None, 1024)? {
                let batch = batch?;
                let view = SampleView::new(&batch, reader.path());
                let ids = view.primitive::<arrow_array::types::UInt64Type>("sample_id")?;
                for (row, s) in view.samples()?.into_iter().enumerate() {
                    match record(
                        &s,
                        di,
                        ids.value(row),
                        points,
                        horizon,
                        obs_horizon,
                        instruction_table,
                        &data.normalizer,
                    ) {
                        Ok(r) => data.records.push(r),
                        Err(why) => data.skipped.push(format!(
                            "{}: sample {} (episode {}): {why}",
                            dir.display(),
                            ids.value(row),
                            s.episode_id
                        )),
                    }
                }
            }
        }
    }
    Ok(data)
}

#[allow(clippy::too_many_arguments)]
fn record(
    s: &satdata::shard::Sample,
    dataset: usize,
    sample_id: u64,
    points: usize,
    t: usize,
    to: usize,
    table: usize,
    norm: &Normalizer,
) -> Result<Record, String> {
    let d = s.tokens.len();
    if d == 0 || s.actions.len() != d * t || s.state.len() != d || s.action_mask.len() != t {
        return Err(format!(
            "{d} tokens with {} action values, {} states",
            s.actions.len(),
            s.state.len()
        ));
    }
    let mut actions = Vec::with_capacity(d * t);
    let mut state = Vec::with_capacity(d);
    for j in 0..d {
        let (e, ji) = (s.tokens.embodiment[j], s.tokens.index[j]);
        let missing = || {
            format!(
                "no normalization statistics for embodiment {e} joint {ji} (run `satdata stats`)"
            )
        };
        for k in 0..t {
            actions.push(
                norm.normalize(e, ji, s.actions[j * t + k])
                    .ok_or_else(missing)?,
            );
        }
        state.push(norm.normalize(e, ji, s.state[j]).ok_or_else(missing)?);
    }
    if actions.iter().chain(&state).any(|v| !v.is_finite()) {
        return Err("non-finite action or state values".into());
    }
    let mut pts = vec![0f32; to * points * 3];
    let mut counts = vec![0u32; to];
    if let Some(clouds) = &s.clouds {
        for (f, c) in clouds.iter().enumerate().take(to) {
            if let Some(c) = c {
                if c.xyz.len() < points {
                    return Err(format!(
                        "frame {f} has {} points, the model reads {points}",
                        c.xyz.len()
                    ));
                }
                for (i, p) in c.xyz.iter().take(points).enumerate() {
                    pts[(f * points + i) * 3..(f * points + i) * 3 + 3].copy_from_slice(p);
                }
                counts[f] = c.count.min(u32::MAX as usize) as u32;
            }
        }
    }
    if pts.iter().any(|v| !v.is_finite()) {
        return Err("non-finite points".into());
    }
    let mut ids = Vec::with_capacity(d * 3);
    for j in 0..d {
        ids.extend([
            s.tokens.embodiment[j],
            s.tokens.function[j],
            s.tokens.rotation[j],
        ]);
    }
    let instruction = s.instruction.as_deref().map(str::to_string);
    let input = HostBatch {
        batch_size: 1,
        d_max: d,
        horizon: t,
        obs_horizon: to,
        points_per_cloud: points,
        actions,
        token_mask: vec![true; d],
        ids,
        action_mask: s.action_mask.clone(),
        state,
        points: pts,
        point_counts: counts,
        instruction_id: vec![instruction_id(instruction.as_deref(), table)],
        instruction: vec![instruction],
        embodiment: vec![s.embodiment_id],
        domain: vec![s.domain.as_str().to_string()],
        sample_id: vec![sample_id],
    };
    let episode = s.episode_id.split("#seg").next().unwrap_or("").to_string();
    Ok(Record {
        input,
        dataset,
        sample_id,
        episode,
        embodiment: s.embodiment.to_string(),
        domain: s.domain.as_str().to_string(),
        joint_index: s.tokens.index.clone(),
        raw_actions: s.actions.clone(),
        raw_state: s.state.clone(),
    })
}
