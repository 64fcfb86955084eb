//! Fixtures shared by the trainer's integration tests: small datasets for the loader, a tiny model config and
//! synthetic samples for the policy.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use satdata::codebook::Codebook;
use satdata::episode::Domain;
use satdata::pipeline::{IngestOptions, ingest};
use satdata::progress::NoProgress;
use satdata::sources::synthetic::{SyntheticOptions, SyntheticSource};
use satdata_trainer::model::{ActionTarget, Activation, HostBatch, Prediction, Rng, SatConfig};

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

/// One synthetic sample of `d` joints: smooth trajectories in [-1, 1], a random cloud per frame
/// (`empty_frame` zeroes one frame with count 0), random codebook ids.
pub fn sample(rng: &mut Rng, cfg: &SatConfig, d: usize, empty_frame: Option<usize>) -> HostBatch {
    let (t, to, m) = (cfg.horizon, cfg.obs_horizon, cfg.points);
    let e = 1 + rng.below(cfg.embodiments - 1) as u16;
    let mut actions = Vec::with_capacity(d * t);
    let mut state = Vec::with_capacity(d);
    let mut ids = Vec::with_capacity(d * 3);
    for _ in 0..d {
        let (a, ph, f) = (
            0.3 + 0.6 * rng.uniform(),
            rng.uniform() * std::f64::consts::TAU,
            0.5 + rng.uniform(),
        );
        for s in 0..t {
            actions.push((a * (ph + f * s as f64 / t as f64 * 3.0).sin()) as f32);
        }
        state.push((a * ph.sin()) as f32);
        ids.extend([
            e,
            1 + rng.below(cfg.functions - 1) as u16,
            1 + rng.below(cfg.rotations - 1) as u16,
        ]);
    }
    let mut points = Vec::with_capacity(to * m * 3);
    let mut counts = Vec::with_capacity(to);
    for f in 0..to {
        let empty = empty_frame == Some(f);
        for _ in 0..m * 3 {
            points.push(if empty {
                0.0
            } else {
                (rng.uniform() * 0.4 - 0.2) as f32
            });
        }
        counts.push(if empty { 0 } else { m as u32 });
    }
    let mut action_mask = vec![true; t];
    let pad = rng.below(4);
    for v in action_mask.iter_mut().rev().take(pad) {
        *v = false;
    }
    HostBatch {
        batch_size: 1,
        d_max: d,
        horizon: t,
        obs_horizon: to,
        points_per_cloud: m,
        actions,
        token_mask: vec![true; d],
        ids,
        action_mask,
        hold: state.clone(),
        state,
        points,
        point_counts: counts,
        instruction: vec![Some("open the door".into())],
        instruction_id: vec![1 + rng.below(cfg.instructions - 1) as u32],
        embodiment: vec![e],
        domain: vec!["sim".into()],
        sample_id: vec![rng.next_u64() % 1000],
    }
}
