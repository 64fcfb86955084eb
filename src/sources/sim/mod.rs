//! The `sim` source: expert rollouts of simulated dexterous-manipulation benchmarks (Adroit, DexArt,
//! Bi-DexHands) as 3D Diffusion Policy (DP3) and 3D ManiFlow store them (zarr v2, or v3 from zarr-python 3), and Minari / D4RL HDF5
//! datasets.
//!
//! ```text
//! STORE.zarr/data/action        (N, D_a)     float32, the policy's commands, one row per control step
//! STORE.zarr/data/state         (N, S)       float32, proprioception (which columns are joint positions:
//!                                            the preset says)
//! STORE.zarr/data/point_cloud   (N, P, 3|6)  float32 xyz in metres (+ rgb, 0..1 or 0..255), optional
//! STORE.zarr/data/img, depth                 optional, not stored in shards
//! STORE.zarr/meta/episode_ends  (E,)         int64, cumulative exclusive end row of each episode
//! DATASET/data/main_data.hdf5                Minari (see [`hdf5`]), or a D4RL .hdf5 file
//! ```
//!
//! A [`presets::Preset`] maps the action columns to codebook joints (D_a = action width), converts units
//! (normalized actuator commands to joint targets through the actuator ranges), gives the control rate
//! (these stores have no timestamps: frame k is at k / rate) and the instruction. Recorded actions become
//! `Episode::actions`; state columns that are joint positions become `Episode::positions` (other joints
//! take their commanded target). HDF5 episodes pass a success filter ([`SuccessRule`]) whose kept and
//! dropped counts [`SimSource::filter_counts`] reports.

#[cfg(feature = "hdf5")]
pub mod hdf5;
pub mod presets;
pub mod zarr;

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Serialize;

use self::presets::{Format, Preset};
use self::zarr::{ZarrError, ZarrStore};
use super::{EpisodeKey, Source, SourceError};
use crate::codebook::{Codebook, Embodiment};
use crate::episode::{CloudFrame, Domain, Episode, PointCloud};

/// Which HDF5 episodes the success filter keeps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SuccessRule {
    /// Keep every episode (no filtering).
    pub keep_all: bool,
    /// Least number of steps whose success signal (`infos/success`, `infos/goal_achieved`) is set; DP3
    /// keeps Adroit rollouts with at least 10 goal-achieved environment steps, the default 1 keeps every
    /// episode that reaches the goal.
    pub min_success_steps: usize,
    /// The reward rule, for files without a success signal (or to tighten it): keep episodes whose return
    /// (sum of rewards) is at least this.
    pub min_return: Option<f64>,
}

impl Default for SuccessRule {
    fn default() -> Self {
        Self {
            keep_all: false,
            min_success_steps: 1,
            min_return: None,
        }
    }
}

/// Options of the sim source.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Zarr stores (directories with a `.zgroup` or `zarr.json`), Minari dataset directories or HDF5 files.
    pub inputs: Vec<PathBuf>,
    /// A built-in preset name or a preset file; None picks a built-in preset per store by its name.
    pub preset: Option<String>,
    /// Success filter for HDF5 episodes.
    pub success: SuccessRule,
    /// Keep cloud points at exactly (0, 0, 0). DP3's generators pad a cropped cloud that has fewer points
    /// than asked with all-zero rows (`point_cloud_sampling`: `np.concatenate([pc, np.zeros(...)])`), so
    /// by default those rows are dropped as padding (counted in the episode metadata).
    pub keep_origin_points: bool,
}

/// Episodes kept and dropped by the success filter, per store and in all.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FilterCounts {
    /// Episodes that passed (or were not filtered).
    pub kept: usize,
    /// Episodes dropped as unsuccessful.
    pub dropped: usize,
}

/// Per episode of a store: its index there and its rows (zarr) or index range (HDF5), or why it cannot be
/// read.
type EpisodeTable = Vec<(usize, Result<Range<usize>, String>)>;

/// One input store, opened.
#[derive(Debug, Clone)]
struct Store {
    path: PathBuf,
    /// The file errors name (the store directory, or the HDF5 file inside a Minari dataset).
    file: PathBuf,
    name: String,
    format: Format,
    preset: Preset,
    embodiment: Embodiment,
    /// Per episode: its rows (zarr) or index (HDF5), or why it cannot be read.
    episodes: EpisodeTable,
    counts: FilterCounts,
}

/// Reads DP3 / ManiFlow zarr stores and Minari / D4RL HDF5 files.
#[derive(Debug)]
pub struct SimSource {
    options: SimOptions,
    stores: Vec<Store>,
    /// (store, position in that store's episode list) per listed episode.
    keys: Vec<(usize, usize)>,
}

fn store_name(path: &Path) -> String {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| path.display().to_string());
    for ext in [".zarr", ".hdf5", ".h5"] {
        if let Some(stem) = name.strip_suffix(ext) {
            return stem.to_string();
        }
    }
    name
}

fn zarr_error(e: ZarrError, episode: Option<(usize, &Range<usize>)>) -> SourceError {
    let at = match episode {
        Some((i, r)) => format!("episode {i} (rows {}..{}): ", r.start, r.end),
        None => String::new(),
    };
    SourceError::format(e.store, format!("{at}{}: {}", e.key, e.kind))
}

impl SimSource {
    /// Opens every input, resolves its preset and lists (and, for HDF5, filters) its episodes.
    pub fn new(options: SimOptions, codebook: &Codebook) -> Result<SimSource, SourceError> {
        if options.inputs.is_empty() {
            return Err(SourceError::Config("sim: no input stores".into()));
        }
        let fixed = options.preset.as_deref().map(Preset::resolve).transpose()?;
        let mut stores = Vec::new();
        for path in &options.inputs {
            let name = store_name(path);
            let is_zarr = zarr::is_store(path);
            let format = if is_zarr {
                Format::Zarr
            } else if path.is_dir() && !path.join("data").join("main_data.hdf5").is_file() {
                return Err(SourceError::format(
                    path,
                    "not a zarr store (no .zgroup or zarr.json) nor a Minari dataset (no data/main_data.hdf5)",
                ));
            } else {
                Format::Hdf5
            };
            let mut store = match format {
                Format::Zarr => {
                    let preset = match &fixed {
                        Some(p) => p.clone(),
                        None => Preset::detect(&name)?,
                    };
                    let embodiment = preset.validate(codebook)?.clone();
                    preset.layout(Format::Zarr)?;
                    let zs = ZarrStore::open(path).map_err(|e| zarr_error(e, None))?;
                    let episodes = zarr_episodes(&zs)?;
                    Store {
                        path: path.clone(),
                        file: path.clone(),
                        name,
                        format,
                        preset,
                        embodiment,
                        counts: FilterCounts {
                            kept: episodes.len(),
                            dropped: 0,
                        },
                        episodes,
                    }
                }
                Format::Hdf5 => open_hdf5(path, name, fixed.as_ref(), &options.success, codebook)?,
            };
            store.name = unique_name(&stores, &store.name);
            stores.push(store);
        }
        let keys = stores
            .iter()
            .enumerate()
            .flat_map(|(s, st)| (0..st.episodes.len()).map(move |k| (s, k)))
            .collect();
        Ok(SimSource {
            options,
            stores,
            keys,
        })
    }

    /// Kept and dropped episode counts of the success filter, in all.
    pub fn filter_counts(&self) -> FilterCounts {
        let mut c = FilterCounts::default();
        for s in &self.stores {
            c.kept += s.counts.kept;
            c.dropped += s.counts.dropped;
        }
        c
    }

    /// Per store: (name, format, preset, counts).
    pub fn stores(&self) -> Vec<(String, &'static str, String, FilterCounts)> {
        self.stores
            .iter()
            .map(|s| {
                (
                    s.name.clone(),
                    s.format.as_str(),
                    s.preset.name.clone(),
                    s.counts.clone(),
                )
            })
            .collect()
    }

    fn load_zarr(
        &self,
        store: &Store,
        episode: usize,
        rows: &Range<usize>,
    ) -> Result<Episode, SourceError> {
        let layout = store.preset.layout(Format::Zarr)?;
        let at = Some((episode, rows));
        let zs = ZarrStore::open(&store.path).map_err(|e| zarr_error(e, None))?;
        let bad = |key: &str, message: String| {
            SourceError::format(
                &store.path,
                format!(
                    "episode {episode} (rows {}..{}): {key}: {message}",
                    rows.start, rows.end
                ),
            )
        };
        let action = zs.array("data/action").map_err(|e| zarr_error(e, at))?;
        let d = store.preset.width();
        if action.shape().len() != 2 || action.shape()[1] != d {
            return Err(bad(
                "data/action",
                format!(
                    "shape {:?}, but preset `{}` maps {d} action columns (N, {d})",
                    action.shape(),
                    store.preset.name
                ),
            ));
        }
        let actions: Vec<f64> = action
            .read_rows(rows.clone())
            .map_err(|e| zarr_error(e, at))?;
        let state = if layout.state_joints.is_empty() {
            None
        } else {
            let s = zs.array("data/state").map_err(|e| zarr_error(e, at))?;
            if s.shape().len() != 2 || s.shape()[0] != action.shape()[0] {
                return Err(bad(
                    "data/state",
                    format!(
                        "shape {:?}, expected ({}, S): one state row per action row",
                        s.shape(),
                        action.shape()[0]
                    ),
                ));
            }
            let width = s.shape()[1];
            Some((
                s.read_rows::<f64>(rows.clone())
                    .map_err(|e| zarr_error(e, at))?,
                width,
            ))
        };
        let converted = store
            .preset
            .convert(layout, &actions, state.as_ref().map(|(v, w)| (&v[..], *w)))
            .map_err(|e| {
                let key = if e.is_state() {
                    "data/state"
                } else {
                    "data/action"
                };
                SourceError::invalid(
                    &store.path,
                    format!(
                        "episode {episode} (rows {}..{}): {key}: ",
                        rows.start, rows.end
                    ),
                )(e)
            })?;
        let frames = rows.len();
        let timestamps: Vec<f64> = (0..frames).map(|k| k as f64 / layout.rate_hz).collect();
        let clouds = if zs.has_array("data/point_cloud") {
            let pc = zs
                .array("data/point_cloud")
                .map_err(|e| zarr_error(e, at))?;
            let shape = pc.shape().to_vec();
            if shape.len() != 3
                || shape[0] != action.shape()[0]
                || !(shape[2] == 3 || shape[2] == 6)
            {
                return Err(bad(
                    "data/point_cloud",
                    format!(
                        "shape {shape:?}, expected ({}, P, 3) or ({}, P, 6)",
                        action.shape()[0],
                        action.shape()[0]
                    ),
                ));
            }
            let values: Vec<f32> = pc.read_rows(rows.clone()).map_err(|e| zarr_error(e, at))?;
            clouds_from(
                &values,
                shape[1],
                shape[2],
                &timestamps,
                !self.options.keep_origin_points,
            )
        } else {
            (Vec::new(), 0)
        };
        let (clouds, padding) = clouds;
        let mut metadata = self.metadata(store, episode, layout.rate_hz);
        if padding > 0 {
            metadata.insert(
                "padding_points_dropped".into(),
                format!("{padding} (rows at exactly (0, 0, 0): DP3's zero padding)"),
            );
        }
        metadata.insert("rows".into(), format!("{}..{}", rows.start, rows.end));
        for optional in ["data/img", "data/depth"] {
            if zs.has_array(optional) {
                metadata.insert(
                    optional.trim_start_matches("data/").into(),
                    "present in the store, not stored in shards".into(),
                );
            }
        }
        let episode = Episode {
            id: format!("{}/ep{episode:04}", store.name),
            source: "sim".into(),
            domain: Domain::Sim,
            embodiment: store.embodiment.name.clone(),
            joint_names: store.preset.joint_names(),
            timestamps,
            positions: converted.positions,
            actions: Some(converted.actions),
            clouds,
            instruction: Some(store.preset.instruction.clone()),
            metadata,
        };
        episode
            .check()
            .map_err(|e| SourceError::format(&store.path, e.to_string()))?;
        Ok(episode)
    }

    fn metadata(&self, store: &Store, episode: usize, rate: f64) -> BTreeMap<String, String> {
        let layout = store
            .preset
            .layout(store.format)
            .expect("checked when opened");
        let mut m = BTreeMap::new();
        m.insert("benchmark".into(), store.preset.benchmark.clone());
        m.insert("task".into(), store.preset.task.clone());
        m.insert("preset".into(), store.preset.name.clone());
        m.insert("store".into(), store.path.display().to_string());
        m.insert("format".into(), store.format.as_str().into());
        m.insert("store_episode".into(), episode.to_string());
        m.insert("rate_hz".into(), rate.to_string());
        m.insert("positions".into(), store.preset.position_sources(layout));
        m
    }

    #[cfg(feature = "hdf5")]
    fn load_hdf5(&self, store: &Store, k: usize) -> Result<Episode, SourceError> {
        let layout = store.preset.layout(Format::Hdf5)?;
        let h = hdf5::Hdf5Store::open(&store.path).map_err(hdf5_error)?;
        let summary = h.summary(k).map_err(hdf5_error)?;
        let e = h.episode(k).map_err(hdf5_error)?;
        let d = store.preset.width();
        let bad = |key: &str, message: String| {
            SourceError::format(
                h.path(),
                format!("episode {k} ({}): {key}: {message}", summary.name),
            )
        };
        if e.action_width != d {
            return Err(bad(
                "actions",
                format!(
                    "{} columns, but preset `{}` maps {d} action columns",
                    e.action_width, store.preset.name
                ),
            ));
        }
        let state = (!layout.state_joints.is_empty()).then_some((&e.observations[..], e.obs_width));
        let converted = store
            .preset
            .convert(layout, &e.actions, state)
            .map_err(|e| {
                let key = if e.is_state() {
                    "observations"
                } else {
                    "actions"
                };
                SourceError::invalid(h.path(), format!("episode {k} ({}): {key}: ", summary.name))(
                    e,
                )
            })?;
        let frames = e.actions.len() / d;
        let mut metadata = self.metadata(store, k, layout.rate_hz);
        metadata.insert("group".into(), summary.name.clone());
        metadata.insert("return".into(), format!("{}", summary.episode_return));
        if let Some(s) = summary.success_steps {
            metadata.insert("success_steps".into(), s.to_string());
        }
        if let Some(id) = &h.dataset_id {
            metadata.insert("dataset_id".into(), id.clone());
        }
        let episode = Episode {
            id: format!("{}/{}", store.name, summary.name),
            source: "sim".into(),
            domain: Domain::Sim,
            embodiment: store.embodiment.name.clone(),
            joint_names: store.preset.joint_names(),
            timestamps: (0..frames).map(|i| i as f64 / layout.rate_hz).collect(),
            positions: converted.positions,
            actions: Some(converted.actions),
            clouds: Vec::new(),
            instruction: Some(store.preset.instruction.clone()),
            metadata,
        };
        episode
            .check()
            .map_err(|e| SourceError::format(h.path(), e.to_string()))?;
        Ok(episode)
    }
}

fn unique_name(stores: &[Store], name: &str) -> String {
    let taken = |n: &str| stores.iter().any(|s| s.name == n);
    if !taken(name) {
        return name.to_string();
    }
    (2..)
        .map(|k| format!("{name}~{k}"))
        .find(|n| !taken(n))
        .expect("some suffix is free")
}

/// Episode row ranges from `meta/episode_ends`; an end that does not follow the previous one (or lies
/// beyond the data) makes that episode alone unreadable.
fn zarr_episodes(zs: &ZarrStore) -> Result<EpisodeTable, SourceError> {
    let ends_arr = zs
        .array("meta/episode_ends")
        .map_err(|e| zarr_error(e, None))?;
    if ends_arr.shape().len() != 1 {
        return Err(SourceError::format(
            zs.root(),
            format!(
                "meta/episode_ends: shape {:?}, expected (episodes,)",
                ends_arr.shape()
            ),
        ));
    }
    let ends: Vec<i64> = ends_arr.read_all().map_err(|e| zarr_error(e, None))?;
    let rows = zs
        .array("data/action")
        .map_err(|e| zarr_error(e, None))?
        .shape()
        .first()
        .copied()
        .unwrap_or(0);
    let mut out = Vec::with_capacity(ends.len());
    let mut start = 0usize;
    for (i, &end) in ends.iter().enumerate() {
        let r = if end <= start as i64 {
            Err(format!(
                "meta/episode_ends: episode {i} ends at row {end}, not after the previous end {start} (episode_ends must increase)"
            ))
        } else if end as u64 > rows as u64 {
            Err(format!(
                "meta/episode_ends: episode {i} ends at row {end}, beyond data/action's {rows} rows"
            ))
        } else {
            let r = start..end as usize;
            start = end as usize;
            Ok(r)
        };
        out.push((i, r));
    }
    Ok(out)
}

/// Point clouds from (frames, P, 3|6) values: NaN rows are padding, and so are rows at exactly (0, 0, 0)
/// when `drop_origin` (DP3's zero padding); colours are 0..1 when every colour value of the episode is at
/// most 1, else 0..255. Returns the clouds and the number of origin rows dropped.
fn clouds_from(
    values: &[f32],
    points: usize,
    width: usize,
    timestamps: &[f64],
    drop_origin: bool,
) -> (Vec<CloudFrame>, usize) {
    let mut dropped = 0usize;
    let unit_colours = width == 6
        && values
            .chunks_exact(6)
            .all(|p| p[3..].iter().all(|c| c.is_nan() || *c <= 1.0));
    let scale = if unit_colours { 255.0 } else { 1.0 };
    let clouds = timestamps
        .iter()
        .enumerate()
        .map(|(k, &t)| {
            let frame = &values[k * points * width..(k + 1) * points * width];
            let mut cloud = PointCloud {
                xyz: Vec::with_capacity(points),
                rgb: (width == 6).then(|| Vec::with_capacity(points)),
            };
            for p in frame.chunks_exact(width) {
                if p[..3].iter().any(|v| v.is_nan()) {
                    continue;
                }
                if drop_origin && p[..3].iter().all(|v| *v == 0.0) {
                    dropped += 1;
                    continue;
                }
                cloud.xyz.push([p[0], p[1], p[2]]);
                if let Some(rgb) = &mut cloud.rgb {
                    rgb.push([3, 4, 5].map(|c| (p[c] * scale).round().clamp(0.0, 255.0) as u8));
                }
            }
            CloudFrame {
                timestamp: t,
                cloud,
            }
        })
        .collect();
    (clouds, dropped)
}

#[cfg(feature = "hdf5")]
fn hdf5_error(e: hdf5::Hdf5Error) -> SourceError {
    SourceError::format(e.file, format!("{}: {}", e.key, e.message))
}

#[cfg(feature = "hdf5")]
fn open_hdf5(
    path: &Path,
    name: String,
    fixed: Option<&Preset>,
    rule: &SuccessRule,
    codebook: &Codebook,
) -> Result<Store, SourceError> {
    let h = hdf5::Hdf5Store::open(path).map_err(hdf5_error)?;
    let preset = match fixed {
        Some(p) => p.clone(),
        None => {
            let label = h.dataset_id.clone().unwrap_or_else(|| name.clone());
            Preset::detect(&label).or_else(|_| Preset::detect(&path.display().to_string()))?
        }
    };
    let embodiment = preset.validate(codebook)?.clone();
    preset.layout(Format::Hdf5)?;
    let mut episodes = Vec::new();
    let mut counts = FilterCounts::default();
    for k in 0..h.len() {
        let summary = match h.summary(k) {
            Ok(s) => s,
            Err(e) => {
                // Unreadable: listed so that the pipeline reports it, not silently dropped.
                counts.kept += 1;
                episodes.push((k, Err(format!("{}: {}", e.key, e.message))));
                continue;
            }
        };
        let keep = if rule.keep_all {
            true
        } else {
            let by_signal = match (summary.success_steps, rule.min_return) {
                (Some(s), _) => Some(s >= rule.min_success_steps.max(1)),
                (None, Some(_)) => None,
                (None, None) => {
                    return Err(SourceError::format(
                        h.path(),
                        format!(
                            "{}: no success signal (infos/success or infos/goal_achieved): set `SuccessRule.min_return` (keep episodes whose return is at least it) or `SuccessRule.keep_all`",
                            summary.name
                        ),
                    ));
                }
            };
            let by_return = rule.min_return.map(|r| summary.episode_return >= r);
            by_signal.unwrap_or(true) && by_return.unwrap_or(true)
        };
        if keep {
            counts.kept += 1;
            episodes.push((k, Ok(k..k + 1)));
        } else {
            counts.dropped += 1;
        }
    }
    Ok(Store {
        path: path.to_path_buf(),
        file: h.path().to_path_buf(),
        name,
        format: Format::Hdf5,
        preset,
        embodiment,
        episodes,
        counts,
    })
}

#[cfg(not(feature = "hdf5"))]
fn open_hdf5(
    path: &Path,
    _name: String,
    _fixed: Option<&Preset>,
    _rule: &SuccessRule,
    _codebook: &Codebook,
) -> Result<Store, SourceError> {
    Err(SourceError::format(
        path,
        "Minari / D4RL HDF5 input needs satdata built with the `hdf5` feature (cargo build --features hdf5; it links the HDF5 C library, Debian package libhdf5-dev)",
    ))
}

impl Source for SimSource {
    fn name(&self) -> &str {
        "sim"
    }
    fn inputs(&self) -> Vec<String> {
        crate::sources::display_paths(&self.options.inputs)
    }
    fn options(&self) -> serde_json::Value {
        let stores: Vec<serde_json::Value> = self
            .stores
            .iter()
            .map(|s| {
                serde_json::json!({
                    "store": s.name,
                    "format": s.format.as_str(),
                    "preset": s.preset.name,
                    "embodiment": s.embodiment.name,
                    "kept": s.counts.kept,
                    "dropped_unsuccessful": s.counts.dropped,
                })
            })
            .collect();
        serde_json::json!({
            "preset": self.options.preset,
            "success_filter": self.options.success,
            "stores": stores,
        })
    }
    fn list(&self) -> Result<Vec<EpisodeKey>, SourceError> {
        Ok(self
            .keys
            .iter()
            .enumerate()
            .map(|(index, &(s, k))| {
                let store = &self.stores[s];
                let (episode, _) = &store.episodes[k];
                EpisodeKey {
                    id: match store.format {
                        Format::Zarr => format!("{}/ep{episode:04}", store.name),
                        Format::Hdf5 => format!("{}/episode_{episode}", store.name),
                    },
                    index,
                    path: Some(store.path.clone()),
                }
            })
            .collect())
    }
    fn load(&self, key: &EpisodeKey) -> Result<Vec<Episode>, SourceError> {
        let &(s, k) = self
            .keys
            .get(key.index)
            .ok_or_else(|| SourceError::Config(format!("sim: no episode {}", key.index)))?;
        let store = &self.stores[s];
        let (episode, rows) = &store.episodes[k];
        let rows = rows
            .as_ref()
            .map_err(|m| SourceError::format(&store.file, format!("episode {episode}: {m}")))?;
        match store.format {
            Format::Zarr => Ok(vec![self.load_zarr(store, *episode, rows)?]),
            #[cfg(feature = "hdf5")]
            Format::Hdf5 => Ok(vec![self.load_hdf5(store, *episode)?]),
            #[cfg(not(feature = "hdf5"))]
            Format::Hdf5 => Err(SourceError::Config("built without the hdf5 feature".into())),
        }
    }
    fn estimate_frames(&self, key: &EpisodeKey) -> Option<u64> {
        let &(s, k) = self.keys.get(key.index)?;
        let rows = self.stores.get(s)?.episodes.get(k)?.1.as_ref().ok()?;
        Some(rows.len() as u64)
    }
}
