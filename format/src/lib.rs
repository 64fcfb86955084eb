//! satdata-format: the satdata dataset format, without any source reader.
//!
//! - [`episode`]: [`episode::Episode`], what every source yields (joint trajectories, clouds, instruction);
//! - [`codebook`]: the Embodied Joint Codebook (built-in files compiled in, plus embodiment directories);
//! - [`resample`] and [`chunk`]: episodes to a target rate, then to action chunks with end padding;
//! - [`pointcloud`]: crop box, voxel grid and farthest-point sampling of the observation clouds;
//! - [`shard`]: the Parquet shards (schema, column names, writer, manifest, reader, typed views, validation);
//! - [`joint_limits`]: the one policy for joint values beyond the codebook's limits (clamp or keep, counted);
//! - [`fsio`]: atomic file writes.
//!
//! The `satdata` crate re-exports every module under the same path (`satdata::shard`, ...); a consumer of
//! datasets (the trainer) depends on this crate alone and compiles none of the sources.

#![warn(missing_docs)]

pub mod chunk;
pub mod codebook;
pub mod episode;
pub mod fsio;
pub mod joint_limits;
mod parse_error;
pub mod pointcloud;
pub mod resample;
pub mod shard;

pub use parse_error::{InvalidOption, UnknownValue};
