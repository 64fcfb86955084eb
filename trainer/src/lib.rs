//! satdata-trainer: streams satdata shards for training the Structural Action Transformer.
//!
//! - [`loader`]: the streaming loader (mixtures, deterministic shuffle, rank partition, exact resume, padded
//!   and normalized [`Batch`]es);
//! - [`bench`]: the `loader-bench` measurement;
//! - [`dataset_info`]: what a dataset holds, counted by streaming its shards.

pub mod bench;
pub mod loader;

pub use loader::{Batch, Loader, LoaderError, LoaderOptions, LoaderState, Mixture};

pub mod model;
pub mod train;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use arrow_array::types::UInt16Type;
use satdata_format::shard::{Dataset, SampleView, ShardError};
use serde::Serialize;

/// Rows and joint counts of one embodiment in a dataset.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct EmbodimentRows {
    /// Codebook embodiment id.
    pub id: u16,
    /// Samples of this embodiment.
    pub rows: u64,
    /// Smallest D_a.
    pub min_joints: u16,
    /// Largest D_a.
    pub max_joints: u16,
}

/// What a dataset holds, counted by streaming its shards.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DatasetInfo {
    /// The dataset directory.
    pub dataset: PathBuf,
    /// Samples.
    pub rows: u64,
    /// Shards.
    pub shards: usize,
    /// Per embodiment name.
    pub embodiments: BTreeMap<String, EmbodimentRows>,
    /// Smallest D_a over all samples.
    pub min_joints: u16,
    /// Largest D_a over all samples.
    pub max_joints: u16,
    /// Action horizon T.
    pub horizon: usize,
    /// Observation history T_o.
    pub obs_horizon: usize,
    /// Points per cloud N.
    pub points: usize,
}

/// Streams the dataset's shards (only the columns needed) and counts rows per embodiment and D_a.
pub fn dataset_info(dir: &Path) -> Result<DatasetInfo, ShardError> {
    let ds = Dataset::open(dir)?;
    let mut info = DatasetInfo {
        dataset: dir.to_path_buf(),
        rows: 0,
        shards: ds.manifest.shards.len(),
        embodiments: BTreeMap::new(),
        min_joints: u16::MAX,
        max_joints: 0,
        horizon: ds.manifest.params.horizon,
        obs_horizon: ds.manifest.params.obs_horizon,
        points: ds.manifest.params.points,
    };
    for reader in ds.readers()? {
        for batch in reader.batches(Some(&["embodiment_id", "embodiment", "num_joints"]), 8192)? {
            let batch = batch?;
            let view = SampleView::new(&batch, reader.path());
            let ids = view.primitive::<UInt16Type>("embodiment_id")?;
            let names = view.strings("embodiment")?;
            let joints = view.primitive::<UInt16Type>("num_joints")?;
            for (row, name) in names.into_iter().enumerate() {
                let d = joints.value(row);
                let name = name.unwrap_or_default();
                let e = info.embodiments.entry(name).or_insert(EmbodimentRows {
                    id: ids.value(row),
                    rows: 0,
                    min_joints: d,
                    max_joints: d,
                });
                e.rows += 1;
                e.min_joints = e.min_joints.min(d);
                e.max_joints = e.max_joints.max(d);
                info.rows += 1;
                info.min_joints = info.min_joints.min(d);
                info.max_joints = info.max_joints.max(d);
            }
        }
    }
    if info.rows == 0 {
        info.min_joints = 0;
    }
    Ok(info)
}
