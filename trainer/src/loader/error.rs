//! Errors of the loader: every variant names the file, dataset, shard, row group or joint it is about.

use std::path::PathBuf;

use satdata_format::shard::ShardError;

/// What can go wrong while opening or streaming datasets.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LoaderError {
    /// The library's shard reader failed (missing manifest, unreadable footer, bad column).
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A mixture or normalization file is malformed.
    #[error("{path}: {message}")]
    BadFile {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Two datasets cannot be mixed.
    #[error("datasets {first} and {second} cannot be mixed: {message}")]
    Incompatible {
        /// The first dataset.
        first: PathBuf,
        /// The dataset that disagrees with it.
        second: PathBuf,
        /// What differs.
        message: String,
    },
    /// A shard is corrupt, truncated or does not match its manifest entry.
    #[error("{path}: {message}")]
    BadShard {
        /// The shard file.
        path: PathBuf,
        /// What is wrong (checksum, size, row counts, a decode error, an inconsistent row).
        message: String,
    },
    /// An option has a value the loader cannot use.
    #[error("option `{option}` = {value}: expected {expected}")]
    InvalidOption {
        /// The option (the library's field name).
        option: &'static str,
        /// The value given.
        value: String,
        /// What is accepted.
        expected: String,
    },
    /// Normalization was asked for but a joint has no statistics.
    #[error(
        "{path}: no normalization statistics for embodiment {embodiment}, joint {joint} ({block})"
    )]
    MissingStatistics {
        /// The normalization file (or the dataset whose file is missing).
        path: PathBuf,
        /// Codebook embodiment id.
        embodiment: u16,
        /// Joint index in the embodiment.
        joint: u16,
        /// `position` or `action`.
        block: &'static str,
    },
    /// A saved state does not belong to this loader's datasets and options.
    #[error("loader state: {message}")]
    BadState {
        /// What does not match.
        message: String,
    },
    /// Every shard was bad or the datasets hold no samples.
    #[error("no samples to load: {message}")]
    Empty {
        /// Why.
        message: String,
    },
}

impl LoaderError {
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> LoaderError {
        let path = path.into();
        move |source| LoaderError::Io { path, source }
    }
    pub(crate) fn bad_shard(path: impl Into<PathBuf>, message: impl Into<String>) -> LoaderError {
        LoaderError::BadShard {
            path: path.into(),
            message: message.into(),
        }
    }
}
