//! Fixtures shared by the trainer's integration tests: small datasets for the loader, a tiny model config and
//! synthetic samples for the policy.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use satdata::codebook::Codebook;
use satdata::episode::Domain;
use satdata::pipeline::{IngestOptions, ingest};
use satdata::progress::NoProgress;
use satdata::sources::synthetic::{SyntheticOptions, SyntheticSource};
use satdata_trainer::model::{ActionTarget, Activation, Prediction, SatConfig};

/// A synthetic dataset: `episodes` episodes of `seconds` per embodiment at 30 fps, T = 8, T_o = 2,
/// N = 64 points (clouds at 15 Hz when `clouds`), row groups of `row_group_rows`, shards of about
/// `shard_bytes`.
#[allow(clippy::too_many_arguments)]
pub fn dataset(
    dir: &Path,
    embodiments: &[&str],
    episodes: usize,
    seconds: f64,
    clouds: bool,
    row_group_rows: usize,
    shard_bytes: u64,
    domain: Option<Domain>,
    seed: u64,
) -> PathBuf {
    let cb = Codebook::builtin().expect("codebook");
    let src = SyntheticSource::new(
        SyntheticOptions {
            embodiments: embodiments.iter().map(|s| s.to_string()).collect(),
            episodes,
            seconds,
            fps: 30.0,
            cloud_fps: if clouds { 15.0 } else { 0.0 },
            cloud_points: 256,
            seed,
            include_mimic: false,
            domain,
        },
        &cb,
    )
    .expect("source");
    let mut o = IngestOptions::default();
    o.chunk.horizon = 8;
    o.chunk.max_pad = 7;
    o.chunk.obs_horizon = 2;
    o.clouds.points = 64;
    o.writer.row_group_rows = row_group_rows;
    o.writer.max_shard_bytes = shard_bytes;
    o.overwrite = true;
    ingest(&[&src], &cb, dir, &o, &NoProgress).expect("ingest");
    dir.to_path_buf()
}

/// A small default dataset (xhand + inspire + sat_rig, clouds, 16-row groups, several shards).
pub fn mixed(dir: &Path) -> PathBuf {
    dataset(
        dir,
        &["xhand_right", "inspire_right", "sat_rig"],
        2,
        2.0,
        true,
        16,
        40_000,
        None,
        0,
    )
}

/// A small model that trains in seconds in a debug build.
pub fn tiny_config() -> SatConfig {
    SatConfig {
        d_feat: 32,
        width_mult: 2,
        depth: 2,
        heads: 2,
        mlp_ratio: 2,
        cond_dim: 64,
        time_freqs: 32,
        groups: 8,
        group_size: 8,
        points: 32,
        pointnet: vec![32, 64],
        centre_hidden: 32,
        action_hidden: 64,
        horizon: 16,
        obs_horizon: 2,
        embodiments: 64,
        functions: 64,
        rotations: 16,
        instructions: 16,
        language_tokens: 16,
        action_target: ActionTarget::Absolute,
        pointnet_activation: Activation::Relu,
        prediction: Prediction::Velocity,
    }
}

/// One synthetic sample (the library's builder, shared with the policy benchmark).
#[allow(unused_imports)] // not every test binary that includes `common` uses it
pub use satdata_trainer::model::synthetic::sample;
