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

pub mod chunk;
pub mod codebook;
pub mod episode;
pub mod merge;
pub mod npy;
pub mod pipeline;
pub mod plan;
pub mod pointcloud;
pub mod resample;
pub mod retarget;
pub mod shard;
pub mod sources;
pub mod stats;
