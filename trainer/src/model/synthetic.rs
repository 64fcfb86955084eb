//! Synthetic one-sample batches: the policy benchmark's training batches ([`crate::train::speed`]) and the
//! trainer tests' samples.

use super::{HostBatch, Rng, SatConfig};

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
