//! The dataset manifest (`manifest.json`), written last: a dataset without one is incomplete.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::ShardError;
use super::schema::{FORMAT, FORMAT_VERSION};
use crate::codebook::CodebookSnapshot;
use crate::pointcloud::CropBox;

/// File name of the manifest inside a dataset directory.
pub const MANIFEST_FILE: &str = "manifest.json";
/// Directory (inside a dataset) for statistics files.
pub const STATS_DIR: &str = "stats";

/// One shard file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardEntry {
    /// Path relative to the dataset directory.
    pub file: String,
    /// Rows.
    pub rows: u64,
    /// Parquet row groups.
    pub row_groups: usize,
    /// File size in bytes.
    pub bytes: u64,
    /// SHA-256 of the file (hex).
    pub sha256: String,
}

impl ShardEntry {
    /// The shard's path inside `dataset_dir`: `file` must be a relative path of plain names (no `..`, no
    /// root, no drive), so a manifest can never point outside its dataset.
    pub fn path_in(&self, dataset_dir: &Path) -> Result<PathBuf, UnsafeShardPath> {
        let rel = Path::new(&self.file);
        let plain = !self.file.is_empty()
            && rel
                .components()
                .all(|c| matches!(c, std::path::Component::Normal(_)));
        if !plain {
            return Err(UnsafeShardPath {
                file: self.file.clone(),
            });
        }
        Ok(dataset_dir.join(rel))
    }
}

/// A manifest's shard path that could point outside its dataset ([`ShardEntry::path_in`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "shard path `{file}` is not a relative path inside the dataset (no `..`, no absolute paths)"
)]
pub struct UnsafeShardPath {
    /// The path as the manifest gives it.
    pub file: String,
}

/// Parameters the dataset was built with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetParams {
    /// Action horizon T.
    pub horizon: usize,
    /// Observation history T_o.
    pub obs_horizon: usize,
    /// Anchor stride (frames).
    pub stride: usize,
    /// Most padded steps per sample.
    pub max_pad: usize,
    /// Frame rate (frames per second).
    pub fps: f64,
    /// Points per cloud N.
    pub points: usize,
    /// Longest joint-sample interval interpolated across (s).
    pub max_gap: f64,
    /// Oldest a cloud may be to serve a frame (s).
    pub cloud_staleness: f64,
    /// Crop box applied to clouds.
    pub crop: Option<CropBox>,
    /// Voxel size applied to clouds (m).
    pub voxel: Option<f32>,
}

/// One source that contributed to the dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SourceEntry {
    /// Source name (`synthetic`, `npy`, ...).
    pub name: String,
    /// Inputs as given on the command line.
    pub inputs: Vec<String>,
    /// Source options.
    pub options: serde_json::Value,
    /// Episodes written.
    pub episodes: usize,
    /// Episodes skipped because of errors.
    pub episodes_failed: usize,
}

/// An episode that was not written, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SkippedEpisode {
    /// Source name.
    pub source: String,
    /// Episode id (or the input that failed to open).
    pub episode: String,
    /// The error.
    pub reason: String,
}

/// Dataset-wide counts.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Totals {
    /// Samples (rows).
    pub samples: u64,
    /// Episodes written.
    pub episodes: u64,
    /// Gap-free segments.
    pub segments: u64,
    /// Resampled frames.
    pub frames: u64,
    /// Gaps that split episodes.
    pub gaps: u64,
    /// Frames that had no fresh point cloud.
    pub frames_without_cloud: u64,
}

/// The manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always `satdata-shard`.
    pub format: String,
    /// Format version.
    pub format_version: u32,
    /// satdata version that wrote the dataset.
    pub satdata_version: String,
    /// Build parameters.
    pub params: DatasetParams,
    /// Contributing sources.
    pub sources: Vec<SourceEntry>,
    /// Counts.
    pub totals: Totals,
    /// Shards in sample order.
    pub shards: Vec<ShardEntry>,
    /// Episodes that failed.
    pub skipped: Vec<SkippedEpisode>,
    /// Directory for statistics, relative to the dataset.
    pub statistics_dir: String,
    /// SHA-256 of the codebook snapshot.
    pub codebook_hash: String,
    /// The codebook the dataset was tagged with (vocabulary + its embodiments).
    pub codebook: CodebookSnapshot,
    /// Joint values beyond the codebook's limits, and what was done with them (absent in older
    /// manifests: read as none counted under the clamp policy).
    #[serde(default)]
    pub limits: LimitReport,
}

/// What happens to a joint value beyond its codebook limits (one policy for every source).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LimitPolicy {
    /// Move it onto the nearest limit (the dataset then validates).
    #[default]
    Clamp,
    /// Write it as recorded (`validate` accepts it for the joints counted here).
    Keep,
}

/// Joint values found beyond the codebook's limits (positions and actions, before resampling).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct LimitReport {
    /// The policy applied.
    pub policy: LimitPolicy,
    /// Values beyond the limits, in all.
    pub values: u64,
    /// Per `embodiment/joint`: values beyond its limits.
    pub per_joint: std::collections::BTreeMap<String, u64>,
}

impl Manifest {
    /// A manifest for the current format.
    pub fn new(params: DatasetParams, codebook: CodebookSnapshot) -> Manifest {
        Manifest {
            format: FORMAT.to_string(),
            format_version: FORMAT_VERSION,
            satdata_version: env!("CARGO_PKG_VERSION").to_string(),
            params,
            sources: Vec::new(),
            totals: Totals::default(),
            shards: Vec::new(),
            skipped: Vec::new(),
            statistics_dir: STATS_DIR.to_string(),
            codebook_hash: codebook.hash(),
            codebook,
            limits: LimitReport::default(),
        }
    }

    /// Reads and checks `dataset_dir/manifest.json`.
    pub fn read(dataset_dir: &Path) -> Result<Manifest, ShardError> {
        let path = dataset_dir.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| ShardError::Manifest {
            path: path.clone(),
            message: if e.kind() == std::io::ErrorKind::NotFound {
                "no manifest: not a satdata dataset, or its writing did not finish".to_string()
            } else {
                e.to_string()
            },
        })?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| ShardError::Manifest {
                path: path.clone(),
                message: format!("not valid JSON: {e}"),
            })?;
        let format = value.get("format").and_then(|v| v.as_str()).unwrap_or("");
        let version = value.get("format_version").and_then(|v| v.as_u64());
        if format != FORMAT {
            return Err(ShardError::Manifest {
                path,
                message: format!("format is `{format}`, expected `{FORMAT}`"),
            });
        }
        if version != Some(u64::from(FORMAT_VERSION)) {
            return Err(ShardError::Manifest {
                path,
                message: format!(
                    "format version {}, this satdata reads version {FORMAT_VERSION}",
                    version.map_or("missing".to_string(), |v| v.to_string())
                ),
            });
        }
        let manifest: Manifest =
            serde_json::from_value(value).map_err(|e| ShardError::Manifest {
                path: path.clone(),
                message: e.to_string(),
            })?;
        for shard in &manifest.shards {
            shard
                .path_in(dataset_dir)
                .map_err(|e| ShardError::Manifest {
                    path: path.clone(),
                    message: e.to_string(),
                })?;
        }
        Ok(manifest)
    }

    /// Writes `dataset_dir/manifest.json` atomically ([`crate::fsio::write_atomic`]).
    pub fn write(&self, dataset_dir: &Path) -> Result<PathBuf, ShardError> {
        let path = dataset_dir.join(MANIFEST_FILE);
        let mut text = serde_json::to_string_pretty(self).map_err(|e| ShardError::Manifest {
            path: path.clone(),
            message: e.to_string(),
        })?;
        text.push('\n');
        crate::fsio::write_atomic(&path, text.as_bytes()).map_err(ShardError::io(&path))?;
        Ok(path)
    }
}
