//! Dataset format v1: Parquet shards of samples plus a manifest.
//!
//! - [`schema`]: the column definitions (from `schemas/shard-v1.json`);
//! - [`writer`]: [`ShardWriter`], rolling zstd Parquet shards written under temporary names;
//! - [`manifest`]: the dataset manifest, written last;
//! - [`build`]: the lock, the staging directory swapped in on success, the resume journal;
//! - [`reader`]: [`ShardReader`] (projection, row groups) and [`Dataset`];
//! - [`view`]: typed access to the columns of a record batch;
//! - [`validate`]: the checks of `satdata validate`.

pub mod build;
pub mod columns;
pub mod manifest;
pub mod reader;
pub mod schema;
pub mod validate;
pub mod view;
pub mod writer;

use std::path::PathBuf;
use std::sync::Arc;

pub use manifest::{Manifest, ShardEntry};
pub use reader::{Dataset, RowGroupBytes, RowGroupFooter, ShardReader};
pub use schema::{SchemaDef, ShapeParams};
pub use view::SampleView;
pub use writer::{ShardWriter, ShardWriterOptions};

use crate::episode::Domain;
use crate::pointcloud::PreparedCloud;

/// Per-token tags of a sample's joints (shared by all samples of an episode).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointTokens {
    /// Index of each token's joint in the embodiment.
    pub index: Vec<u16>,
    /// e: embodiment id.
    pub embodiment: Vec<u16>,
    /// f: functional category id.
    pub function: Vec<u16>,
    /// r: rotation axis id.
    pub rotation: Vec<u16>,
    /// 0 none, 1 left, 2 right.
    pub side: Vec<u8>,
}

impl JointTokens {
    /// Number of tokens (D_a).
    pub fn len(&self) -> usize {
        self.index.len()
    }
    /// True without tokens.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }
}

/// One training sample, as written to a shard row.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Episode identifier.
    pub episode_id: Arc<str>,
    /// Source name.
    pub source: Arc<str>,
    /// Human, robot or sim.
    pub domain: Domain,
    /// Codebook embodiment id.
    pub embodiment_id: u16,
    /// Codebook embodiment name.
    pub embodiment: Arc<str>,
    /// Anchor frame in the episode segment.
    pub start_frame: u32,
    /// Anchor time (seconds, episode clock).
    pub start_time: f64,
    /// Frames of the segment the sample comes from.
    pub segment_frames: u32,
    /// Frame rate.
    pub fps: f32,
    /// Joint token tags.
    pub tokens: Arc<JointTokens>,
    /// Action chunk, joint-major: `D_a * T` values.
    pub actions: Vec<f32>,
    /// Per-step validity, `T` values.
    pub action_mask: Vec<bool>,
    /// Joint positions at the anchor frame, `D_a` values.
    pub state: Vec<f32>,
    /// `T_o` observation clouds (oldest first; `None` for a frame without a fresh cloud), or `None` when the
    /// episode has no clouds.
    pub clouds: Option<Vec<Option<Arc<PreparedCloud>>>>,
    /// Language instruction.
    pub instruction: Option<Arc<str>>,
}

/// Errors of reading, writing and validating datasets.
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Parquet or Arrow failed on a file.
    #[error("{path}: {message}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The schema definition has a bad field.
    #[error("schema field `{field}`: {source}")]
    Schema {
        /// The field.
        field: String,
        /// What is wrong with its type expression.
        #[source]
        source: schema::TypeExprError,
    },
    /// A column is missing or has the wrong type.
    #[error("{path}: column `{column}`: {message}")]
    Column {
        /// The file.
        path: PathBuf,
        /// The column.
        column: String,
        /// What was expected.
        message: String,
    },
    /// A dataset is already at the output directory and the options do not allow replacing it.
    #[error("{path}: a dataset already exists here")]
    DatasetExists {
        /// The existing manifest.
        path: PathBuf,
        /// The option that replaces it (`overwrite`, off).
        #[source]
        option: crate::InvalidOption,
    },
    /// The manifest is missing or invalid.
    #[error("{path}: {message}")]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Another process is building the same output directory.
    #[error(
        "{path}: another satdata process (pid {pid}) is writing this dataset; wait for it, or remove {lock} if that process is not satdata"
    )]
    Locked {
        /// The output directory.
        path: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// The process holding it.
        pid: u32,
    },
    /// A sample does not fit the dataset's shape parameters.
    #[error("episode {episode}: {message}")]
    Sample {
        /// The episode of the sample.
        episode: String,
        /// What is wrong.
        message: String,
    },
}

impl ShardError {
    /// A closure wrapping an I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> ShardError {
        let path = path.into();
        move |source| ShardError::Io { path, source }
    }
    pub(crate) fn parquet(
        path: impl Into<PathBuf>,
    ) -> impl FnOnce(parquet::errors::ParquetError) -> ShardError {
        let path = path.into();
        move |e| ShardError::Parquet {
            path,
            message: e.to_string(),
        }
    }
    pub(crate) fn arrow(
        path: impl Into<PathBuf>,
    ) -> impl FnOnce(arrow_schema::ArrowError) -> ShardError {
        let path = path.into();
        move |e| ShardError::Parquet {
            path,
            message: e.to_string(),
        }
    }
}
