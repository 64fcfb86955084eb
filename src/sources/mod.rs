//! Sources: each turns some input (files, a generator) into [`Episode`]s. A source never writes shards.
//!
//! A source first lists its episodes cheaply ([`Source::list`]); the pipeline then loads them in parallel
//! ([`Source::load`]), so one bad episode fails alone.

pub mod actionnet;
pub mod dexcap;
#[cfg(feature = "hdf5")]
mod h5;
pub mod human;
pub mod joint_map;
pub mod lerobot;
pub mod npy;
pub mod robot;
pub mod sim;
pub mod synthetic;

use std::path::PathBuf;

use crate::episode::Episode;

/// A handle to one loadable unit of a source (a file, a directory, an episode index).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EpisodeKey {
    /// Identifier used in reports until the episode itself is loaded.
    pub id: String,
    /// Source-specific position.
    pub index: usize,
    /// The input file or directory, where there is one.
    pub path: Option<PathBuf>,
}

/// Input paths as the manifest lists them.
pub fn display_paths(paths: &[PathBuf]) -> Vec<String> {
    paths.iter().map(|p| p.display().to_string()).collect()
}

/// Errors of reading source data; each names the file (and the episode, key or field) at fault.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file's content is not what was expected.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What was found and what was expected.
        message: String,
    },
    /// A file's content is not what was expected, with the typed cause kept as the source.
    #[error("{path}: {context}{source}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Where in the file (`frame 3: `, `` `pose`: ``), or empty.
        context: String,
        /// The cause.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The source was configured wrongly.
    #[error("{0}")]
    Config(String),
    /// An option value is out of range.
    #[error("{0}")]
    InvalidOption(#[from] crate::InvalidOption),
    /// A codebook lookup failed.
    #[error(transparent)]
    Codebook(#[from] crate::codebook::CodebookError),
}

impl From<crate::npy_format::NpyError> for SourceError {
    fn from(e: crate::npy_format::NpyError) -> Self {
        match e {
            crate::npy_format::NpyError::Io { path, source } => SourceError::Io { path, source },
            crate::npy_format::NpyError::Format { path, problem } => SourceError::Format {
                path,
                message: problem.to_string(),
            },
        }
    }
}

impl SourceError {
    /// A format error for `path`.
    pub fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> SourceError {
        SourceError::Format {
            path: path.into(),
            message: message.into(),
        }
    }
    /// An adapter for typed errors in the content of `path`, at `context` (a prefix such as `frame 3: `).
    pub fn invalid<E: std::error::Error + Send + Sync + 'static>(
        path: impl Into<PathBuf>,
        context: impl Into<String>,
    ) -> impl FnOnce(E) -> SourceError {
        let (path, context) = (path.into(), context.into());
        move |e| SourceError::Invalid {
            path,
            context,
            source: Box::new(e),
        }
    }
    /// An adapter for I/O errors on `path`.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> SourceError {
        let path = path.into();
        move |source| SourceError::Io { path, source }
    }
}

/// A producer of episodes.
pub trait Source: Send + Sync {
    /// Short source name, stored in the `source` column.
    fn name(&self) -> &str;
    /// The inputs, as the user named them (for the manifest).
    fn inputs(&self) -> Vec<String>;
    /// Source options (for the manifest).
    fn options(&self) -> serde_json::Value;
    /// Lists the loadable units, in a deterministic order.
    fn list(&self) -> Result<Vec<EpisodeKey>, SourceError>;
    /// Loads one unit (which may hold several episodes).
    fn load(&self, key: &EpisodeKey) -> Result<Vec<Episode>, SourceError>;
    /// A cheap estimate of the frames one unit of [`Source::list`] holds, for splitting a run into
    /// balanced parts ([`crate::plan`]); `None` when unknown (the planner then weighs units by the size
    /// of their input files). Must not depend on anything but the inputs.
    fn estimate_frames(&self, _key: &EpisodeKey) -> Option<u64> {
        None
    }
}
