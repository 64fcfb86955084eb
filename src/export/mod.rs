//! Exports of satdata datasets: a LeRobot v3.0 dataset ([`lerobot`]) and an MCAP recording for viewing in
//! Foxglove ([`mcap`]). Both rebuild per-frame episodes from the samples ([`frames`]): one frame per sample
//! anchor, with the joint state, the first action step, the latest observation cloud and the instruction.

pub mod frames;
pub mod lerobot;
pub mod mcap;

use std::io::Write;
use std::path::{Path, PathBuf};

pub use frames::{ExportEpisode, ExportFrame, read_episodes};

/// Errors of exporting: each names the file (or dataset) and what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Reading the satdata dataset failed.
    #[error(transparent)]
    Shard(#[from] crate::shard::ShardError),
    /// Writing an output file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The dataset cannot be exported as asked.
    #[error("{dataset}: {message}")]
    Dataset {
        /// The dataset directory.
        dataset: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Encoding an output file failed.
    #[error("{path}: {message}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// Writing a Parquet file failed.
    #[error("{path}: {source}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// What the Parquet writer reported.
        source: parquet::errors::ParquetError,
    },
    /// Building an Arrow record batch failed.
    #[error("{path}: {source}")]
    Arrow {
        /// The file the batch was for.
        path: PathBuf,
        /// What Arrow reported.
        source: arrow_schema::ArrowError,
    },
    /// Writing an MCAP file failed.
    #[error("{path}: writing MCAP: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the MCAP writer reported.
        source: ::mcap::McapError,
    },
    /// The output exists and replacing it was not asked for.
    #[error("{0} already exists (ask to overwrite it to replace it)")]
    Exists(PathBuf),
}

impl ExportError {
    fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ExportError + '_ {
        move |source| ExportError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

pub use crate::progress::{NoProgress, Progress};

/// Writes `bytes` to `path` through a temporary name in the same directory, fsynced, then renamed.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ExportError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(ExportError::io(dir))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp"));
    let mut f = std::fs::File::create(&tmp).map_err(ExportError::io(&tmp))?;
    f.write_all(bytes).map_err(ExportError::io(&tmp))?;
    f.sync_all().map_err(ExportError::io(&tmp))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(ExportError::io(path))
}
