//! `part.json`: what a partial dataset holds, unit by unit, so that `satdata merge` can lay its rows and
//! reports back into single-machine order.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{PartSpec, Plan};
use crate::codebook::Codebook;
use crate::pipeline::IngestOptions;
use crate::shard::ShardError;
use crate::shard::ShardWriterOptions;
use crate::shard::build::WrittenEpisode;
use crate::shard::manifest::SkippedEpisode;

/// File name of the part record inside a partial dataset.
pub const PART_FILE: &str = "part.json";
/// The `format` of a part record.
pub const PART_FORMAT: &str = "satdata-part";
/// The version of the part record this satdata writes and reads.
pub const PART_VERSION: u32 = 1;
/// Largest part record read (a bound on hostile files).
const MAX_PART_FILE_BYTES: u64 = 1 << 30;

/// One outcome of a unit, in the order the writer saw it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UnitOutcome {
    /// An episode was written (the counts the item journal keeps too).
    Episode(WrittenEpisode),
    /// An episode (or the whole unit) was skipped.
    Skipped(SkippedEpisode),
}

/// What one unit of work gave.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UnitLog {
    /// The unit's position in single-machine order.
    pub unit: usize,
    /// The index of its source.
    pub source: usize,
    /// Its outcomes, in order.
    pub outcomes: Vec<UnitOutcome>,
}

/// The record of one partial dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartRecord {
    /// Always [`PART_FORMAT`].
    pub format: String,
    /// [`PART_VERSION`].
    pub version: u32,
    /// Which part this is.
    pub part: PartSpec,
    /// The hash of the plan it was cut from.
    pub plan_hash: String,
    /// Units of the whole run (all parts).
    pub units_total: usize,
    /// The units of this part.
    pub units: Vec<usize>,
    /// SHA-256 of the whole codebook the part was tagged with (every embodiment, not only those used).
    pub codebook_hash: String,
    /// Shard settings (not in the manifest, but they shape the bytes of the merged shards).
    pub writer: ShardWriterOptions,
    /// What each unit of this part gave, in single-machine order.
    pub log: Vec<UnitLog>,
}

impl PartRecord {
    /// The record of `part` of `plan`.
    pub fn new(
        plan: &Plan,
        part: PartSpec,
        codebook: &Codebook,
        options: &IngestOptions,
        log: Vec<UnitLog>,
    ) -> PartRecord {
        let all: Vec<u16> = codebook.embodiments().iter().map(|e| e.id).collect();
        PartRecord {
            format: PART_FORMAT.to_string(),
            version: PART_VERSION,
            part,
            plan_hash: plan.plan_hash.clone(),
            units_total: plan.units.len(),
            units: plan
                .parts
                .get(part.index)
                .map(|p| p.units.clone())
                .unwrap_or_default(),
            codebook_hash: codebook.snapshot(&all).hash(),
            writer: options.writer,
            log,
        }
    }

    /// Writes `dataset_dir/part.json` atomically (temporary file, sync, rename).
    pub fn write(&self, dataset_dir: &Path) -> Result<(), ShardError> {
        let path = dataset_dir.join(PART_FILE);
        let tmp = dataset_dir.join(format!(".{PART_FILE}.tmp"));
        let mut text = serde_json::to_string_pretty(self).map_err(|e| ShardError::Manifest {
            path: path.clone(),
            message: e.to_string(),
        })?;
        text.push('\n');
        let mut f = std::fs::File::create(&tmp).map_err(|source| ShardError::Io {
            path: tmp.clone(),
            source,
        })?;
        let io = |source| ShardError::Io {
            path: tmp.clone(),
            source,
        };
        f.write_all(text.as_bytes()).map_err(io)?;
        f.sync_all().map_err(io)?;
        std::fs::rename(&tmp, &path).map_err(|source| ShardError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(())
    }

    /// Reads and checks `dataset_dir/part.json`.
    pub fn read(dataset_dir: &Path) -> Result<PartRecord, ShardError> {
        let path: PathBuf = dataset_dir.join(PART_FILE);
        let bad = |message: String| ShardError::Manifest {
            path: path.clone(),
            message,
        };
        let meta = std::fs::metadata(&path).map_err(|e| {
            bad(if e.kind() == std::io::ErrorKind::NotFound {
                "no part record: not a partial dataset (made by an ingest of one part)".to_string()
            } else {
                e.to_string()
            })
        })?;
        if meta.len() > MAX_PART_FILE_BYTES {
            return Err(bad(format!(
                "{} bytes: larger than the {MAX_PART_FILE_BYTES} a part record may have",
                meta.len()
            )));
        }
        let text = std::fs::read_to_string(&path).map_err(|e| bad(e.to_string()))?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("not valid JSON: {e}")))?;
        let format = value.get("format").and_then(|v| v.as_str()).unwrap_or("");
        let version = value.get("version").and_then(|v| v.as_u64());
        if format != PART_FORMAT || version != Some(u64::from(PART_VERSION)) {
            return Err(bad(format!(
                "format `{format}` version {version:?}, expected `{PART_FORMAT}` version {PART_VERSION}"
            )));
        }
        serde_json::from_value(value).map_err(|e| bad(e.to_string()))
    }
}
