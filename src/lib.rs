//! satdata: heterogeneous structural-action datasets for dexterous manipulation.
//!
//! An action chunk is stored as D_a joint tokens, each the joint's trajectory over T steps, and every joint
//! is tagged with an Embodied Joint Codebook triplet (embodiment, functional category, rotation axis), so
//! one policy can learn from hands with any number of joints.
//!
//! Data flows one way: a [`sources::Source`] yields [`episode::Episode`]s; [`pipeline::ingest`] resamples
//! them ([`resample`]), cuts samples ([`chunk`]), prepares point clouds ([`pointcloud`]) and writes Parquet
//! shards with [`shard::ShardWriter`]. [`shard::ShardReader`] reads them back; [`stats`] summarises the
//! codebook and datasets. [`retarget`] turns human hand tracking into robot joint trajectories (which a
//! source then yields as episodes).
//!
//! # Example
//!
//! Two synthetic episodes of an xHand through the pipeline into a dataset, read back:
//!
//! ```
//! use satdata::codebook::Codebook;
//! use satdata::shard::Dataset;
//! use satdata::sources::synthetic::{SyntheticOptions, SyntheticSource};
//! use satdata::{IngestOptions, Source, ingest};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let codebook = Codebook::builtin()?;
//! let source = SyntheticSource::new(
//!     SyntheticOptions {
//!         embodiments: vec!["xhand_right".into()],
//!         episodes: 2,
//!         ..SyntheticOptions::default()
//!     },
//!     &codebook,
//! )?;
//! let mut options = IngestOptions::default();
//! options.clouds.points = 64;
//! let dir = std::env::temp_dir().join(format!("satdata-doc-{}", std::process::id()));
//! options.overwrite = true;
//! let summary = ingest(
//!     &[&source as &dyn Source],
//!     &codebook,
//!     &dir,
//!     &options,
//!     &satdata::progress::NoProgress,
//! )?;
//! assert_eq!(summary.episodes, 2);
//! let dataset = Dataset::open(&dir)?;
//! assert_eq!(dataset.manifest.totals.samples, summary.samples);
//! # std::fs::remove_dir_all(&dir)?;
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]

pub mod export;
#[cfg(feature = "samples")]
pub mod fixtures;
pub mod limits;
pub mod merge;
pub mod npy_format;
pub mod pipeline;
pub mod plan;
pub mod progress;
pub mod retarget;
pub mod sources;
pub mod stats;

// The dataset format lives in the `satdata-format` crate (which the trainer uses alone); its modules keep
// their paths here.
pub use pipeline::{IngestOptions, RunSummary, ingest};
pub use satdata_format::{InvalidOption, UnknownValue};
pub use satdata_format::{
    chunk, codebook, episode, fsio, joint_limits, pointcloud, resample, shard,
};
pub use shard::{Dataset, ShardWriter};
pub use sources::Source;
