//! LeRobot datasets (v2.1 and v3.0) as a source: `meta/info.json` gives the fps and the features, the
//! episodes file lists the episodes and their data files, `meta/tasks.*` gives the instructions, and the
//! data Parquet files hold the per-frame `observation.state` / `action` vectors, which a mapping file
//! ([`mapping`]) turns into codebook joints.
//!
//! Videos are not decoded, so episodes have no point clouds from them (the source notes which video features
//! it left); a float32 `observation.pointcloud` feature of N x 3 values per frame (satdata's export,
//! Fourier's converter) gives a cloud per frame: its first `observation.pointcloud_count` points when that
//! feature exists (else the points that are not all zero), coloured by `observation.pointcloud_rgb`.
//! Frame times are `frame_index / fps` when the `timestamp` column agrees with that grid within 0.1 ms
//! (LeRobot writes float32 times of that grid), else the `timestamp` column itself.

pub mod mapping;
pub mod meta;
pub mod table;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::codebook::Codebook;
use crate::episode::{Episode, JointMatrix};
use crate::sources::{EpisodeKey, Source, SourceError};

pub use mapping::{LerobotMapping, ResolvedLerobotMapping};
pub use meta::{EpisodeEntry, Info, Version};

/// The point-cloud feature read (and written by `export lerobot`).
pub const POINTCLOUD: &str = "observation.pointcloud";
/// Real points per frame of [`POINTCLOUD`].
pub const POINTCLOUD_COUNT: &str = "observation.pointcloud_count";
/// Colours of [`POINTCLOUD`].
pub const POINTCLOUD_RGB: &str = "observation.pointcloud_rgb";

/// How far (s) the `timestamp` column may lie from `frame_index / fps` for the exact grid to be used.
pub const GRID_TOLERANCE: f64 = 1e-4;

/// One input dataset, read up front.
#[derive(Debug, Clone)]
struct LerobotDataset {
    root: PathBuf,
    name: String,
    info: Info,
    tasks: BTreeMap<i64, String>,
    episodes: Vec<EpisodeEntry>,
    state_columns: Vec<usize>,
    action_columns: Option<Vec<usize>>,
}

/// The LeRobot source.
pub struct LerobotSource {
    mapping: ResolvedLerobotMapping,
    embodiment: String,
    joint_names: Vec<String>,
    datasets: Vec<LerobotDataset>,
    /// (dataset, episode) per listed key.
    keys: Vec<(usize, usize)>,
    notes: Mutex<BTreeMap<String, String>>,
}

impl LerobotSource {
    /// Opens the datasets at `roots` (each with `meta/info.json`) with the mapping file at `mapping`.
    pub fn new(
        roots: Vec<PathBuf>,
        mapping_path: &Path,
        codebook: &Codebook,
    ) -> Result<LerobotSource, SourceError> {
        let mapping = LerobotMapping::read(mapping_path)?.resolve(mapping_path, codebook)?;
        let mut datasets = Vec::new();
        let mut notes = BTreeMap::new();
        for root in &roots {
            let info = Info::read(root)?;
            let state_columns = mapping.columns(&info, &mapping.mapping.state)?;
            let action = mapping.mapping.action.as_str();
            let action_columns = if action.is_empty() {
                None
            } else if info.features.contains_key(action) {
                Some(mapping.columns(&info, action)?)
            } else {
                notes.insert(
                    format!("{}: no action", root.display()),
                    format!(
                        "{}: no feature `{action}`: actions are the next frame's positions",
                        root.display()
                    ),
                );
                None
            };
            let videos: Vec<&str> = info
                .features
                .iter()
                .filter(|(_, f)| f.dtype == "video" || f.dtype == "image")
                .map(|(k, _)| k.as_str())
                .collect();
            if !videos.is_empty() {
                notes.insert(
                    format!("{}: videos", root.display()),
                    format!(
                        "{}: {} video/image feature(s) not decoded ({}){}",
                        root.display(),
                        videos.len(),
                        videos.join(", "),
                        if info.features.contains_key(POINTCLOUD) {
                            format!("; point clouds come from {POINTCLOUD}")
                        } else {
                            ": episodes have no point clouds".to_string()
                        }
                    ),
                );
            }
            let tasks = meta::read_tasks(root, &info)?;
            let episodes = meta::read_episodes(root, &info)?;
            let name = root
                .canonicalize()
                .unwrap_or_else(|_| root.clone())
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_else(|| "lerobot".into());
            datasets.push(LerobotDataset {
                root: root.clone(),
                name,
                info,
                tasks,
                episodes,
                state_columns,
                action_columns,
            });
        }
        let keys = datasets
            .iter()
            .enumerate()
            .flat_map(|(d, ds)| (0..ds.episodes.len()).map(move |e| (d, e)))
            .collect();
        let embodiment = mapping.mapping.embodiment.clone();
        let joint_names = mapping.joints.iter().map(|j| j.joint.clone()).collect();
        Ok(LerobotSource {
            mapping,
            embodiment,
            joint_names,
            datasets,
            keys,
            notes: Mutex::new(notes),
        })
    }

    /// Facts worth telling the user (features left out, missing actions), one line each.
    pub fn notes(&self) -> Vec<String> {
        self.notes
            .lock()
            .map(|n| n.values().cloned().collect())
            .unwrap_or_default()
    }

    /// The fps each input declares, in input order.
    pub fn fps(&self) -> Vec<f64> {
        self.datasets.iter().map(|d| d.info.fps).collect()
    }

    fn episode(&self, ds: &LerobotDataset, entry: &EpisodeEntry) -> Result<Episode, SourceError> {
        let path = ds.root.join(&entry.data_file);
        let state = self.mapping.mapping.state.as_str();
        let action = self.mapping.mapping.action.as_str();
        let mut columns = vec![state, "episode_index", "frame_index"];
        if ds.action_columns.is_some() {
            columns.push(action);
        }
        let cloud_width = ds
            .info
            .features
            .get(POINTCLOUD)
            .filter(|f| {
                f.dtype == "float32" && f.shape.len() == 1 && f.width() % 3 == 0 && f.width() > 0
            })
            .map(|f| f.width());
        let t = table::Table::read_where(
            &path,
            &columns,
            &[
                "timestamp",
                "task_index",
                POINTCLOUD,
                POINTCLOUD_COUNT,
                POINTCLOUD_RGB,
            ],
            Some(("episode_index", entry.index)),
        )?;
        let episode_index = t.ints("episode_index")?;
        let frame_index = t.ints("frame_index")?;
        let mut rows: Vec<usize> = (0..t.rows())
            .filter(|&r| episode_index[r] == entry.index)
            .collect();
        if rows.is_empty() {
            return Err(SourceError::format(
                &path,
                format!(
                    "no rows of episode {} (episodes file lists it here)",
                    entry.index
                ),
            ));
        }
        rows.sort_by_key(|&r| frame_index[r]);
        if entry.length >= 0 && rows.len() as i64 != entry.length {
            return Err(SourceError::format(
                &path,
                format!(
                    "episode {}: {} rows, but the episodes file gives length {}",
                    entry.index,
                    rows.len(),
                    entry.length
                ),
            ));
        }
        let fps = ds.info.fps;
        let grid: Vec<f64> = rows.iter().map(|&r| frame_index[r] as f64 / fps).collect();
        let timestamps = if t.has("timestamp") {
            let ts = t.floats("timestamp")?;
            let ts: Vec<f64> = rows.iter().map(|&r| ts[r]).collect();
            if ts
                .iter()
                .zip(&grid)
                .all(|(a, b)| (a - b).abs() <= GRID_TOLERANCE)
            {
                grid
            } else {
                ts
            }
        } else {
            grid
        };
        let convert = |feature: &str, columns: &[usize]| -> Result<JointMatrix, SourceError> {
            let width = ds.info.feature(feature)?.width();
            let v = t.vectors(feature, width)?;
            let mut m = JointMatrix::new(columns.len());
            let mut frame = vec![0.0; columns.len()];
            for &r in &rows {
                for (k, (&c, j)) in columns.iter().zip(&self.mapping.joints).enumerate() {
                    frame[k] = j.factor * v[r * width + c] + j.offset;
                }
                m.push_frame(&frame);
            }
            Ok(m)
        };
        let positions = convert(state, &ds.state_columns)?;
        let actions = match &ds.action_columns {
            Some(c) => Some(convert(action, c)?),
            None => None,
        };
        let mut clouds = Vec::new();
        if let Some(w) = cloud_width.filter(|_| t.has(POINTCLOUD)) {
            let pts = t.vectors(POINTCLOUD, w)?;
            let counts = if t.has(POINTCLOUD_COUNT) {
                Some(t.ints(POINTCLOUD_COUNT)?)
            } else {
                None
            };
            let rgb = if t.has(POINTCLOUD_RGB) {
                Some(t.byte_vectors(POINTCLOUD_RGB, w)?)
            } else {
                None
            };
            let n = w / 3;
            for (i, &r) in rows.iter().enumerate() {
                let keep: Vec<usize> = match &counts {
                    Some(c) => (0..(c[r].clamp(0, n as i64) as usize)).collect(),
                    None => (0..n)
                        .filter(|&k| (0..3).any(|a| pts[r * w + k * 3 + a] != 0.0))
                        .collect(),
                };
                if keep.is_empty() {
                    continue;
                }
                let xyz = keep
                    .iter()
                    .map(|&k| {
                        let b = r * w + k * 3;
                        [pts[b] as f32, pts[b + 1] as f32, pts[b + 2] as f32]
                    })
                    .collect();
                let colours = rgb.as_ref().map(|c| {
                    keep.iter()
                        .map(|&k| {
                            let b = r * w + k * 3;
                            [c[b], c[b + 1], c[b + 2]]
                        })
                        .collect()
                });
                clouds.push(crate::episode::CloudFrame {
                    timestamp: timestamps[i],
                    cloud: crate::episode::PointCloud { xyz, rgb: colours },
                });
            }
        }
        let first_task = if t.has("task_index") {
            t.ints("task_index")?.get(rows[0]).copied()
        } else {
            None
        };
        let instruction = first_task
            .and_then(|k| ds.tasks.get(&k).cloned())
            .or_else(|| entry.tasks.first().cloned());
        let mut metadata = BTreeMap::new();
        metadata.insert("lerobot_dataset".into(), ds.name.clone());
        metadata.insert("lerobot_version".into(), ds.info.codebase_version.clone());
        metadata.insert("lerobot_episode_index".into(), entry.index.to_string());
        metadata.insert("lerobot_fps".into(), fps.to_string());
        if let Some(r) = &ds.info.robot_type {
            metadata.insert("lerobot_robot_type".into(), r.clone());
        }
        if entry.tasks.len() > 1 {
            metadata.insert("lerobot_tasks".into(), entry.tasks.join(" | "));
        }
        Ok(Episode {
            id: format!("{}/ep{:06}", ds.name, entry.index),
            source: "lerobot".into(),
            domain: self.mapping.mapping.domain,
            embodiment: self.embodiment.clone(),
            joint_names: self.joint_names.clone(),
            timestamps,
            positions,
            actions,
            clouds,
            instruction,
            metadata,
        })
    }
}

impl Source for LerobotSource {
    fn name(&self) -> &str {
        "lerobot"
    }
    fn inputs(&self) -> Vec<String> {
        self.datasets
            .iter()
            .map(|d| d.root.display().to_string())
            .collect()
    }
    fn options(&self) -> serde_json::Value {
        serde_json::json!({
            "mapping": self.mapping.path.display().to_string(),
            "embodiment": self.embodiment,
            "state": self.mapping.mapping.state,
            "action": self.mapping.mapping.action,
        })
    }
    fn list(&self) -> Result<Vec<EpisodeKey>, SourceError> {
        Ok(self
            .keys
            .iter()
            .enumerate()
            .map(|(i, &(d, e))| {
                let ds = &self.datasets[d];
                EpisodeKey {
                    id: format!("{}/ep{:06}", ds.name, ds.episodes[e].index),
                    index: i,
                    path: Some(ds.root.clone()),
                }
            })
            .collect())
    }
    fn load(&self, key: &EpisodeKey) -> Result<Vec<Episode>, SourceError> {
        let &(d, e) = self
            .keys
            .get(key.index)
            .ok_or_else(|| SourceError::Config(format!("lerobot: no episode {}", key.id)))?;
        let ds = &self.datasets[d];
        Ok(vec![self.episode(ds, &ds.episodes[e])?])
    }
}
