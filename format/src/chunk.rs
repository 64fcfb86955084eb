//! Cutting a resampled segment into training samples: a (D_a, T) action chunk per anchor frame, with a
//! validity mask, the current joint state and T_o observation frames.
//!
//! At anchor frame `t` the action stream is `A[t], ..., A[t+T-1]`, where `A[k]` is the commanded action of
//! frame `k` when the source records actions, otherwise the next measured position `q[k+1]`. Steps past the
//! end of the segment repeat the last valid action (edge padding, as DP3 pads) and are masked out.
//! Observation frames are `t-T_o+1 ..= t`, clamped to the first frame (DP3's start padding).

use crate::resample::Segment;

/// Chunking parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkOptions {
    /// Action horizon T (steps per joint trajectory).
    pub horizon: usize,
    /// Observation history T_o (point-cloud frames per sample).
    pub obs_horizon: usize,
    /// Frames between consecutive anchors.
    pub stride: usize,
    /// Most padded (masked) steps a sample may have; `horizon - 1` keeps every anchor with one valid step.
    pub max_pad: usize,
}

/// One planned sample of a segment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChunkPlan {
    /// Anchor (current) frame.
    pub anchor: usize,
    /// Number of valid action steps (the rest is padding).
    pub valid: usize,
    /// Frame index of each observation step, oldest first.
    pub obs_frames: Vec<usize>,
}

/// Number of frames that have an action (all frames with recorded actions, all but the last otherwise).
pub fn action_frames(segment: &Segment) -> usize {
    let n = segment.frames();
    if segment.actions.is_some() {
        n
    } else {
        n.saturating_sub(1)
    }
}

/// Plans the samples of a segment.
pub fn plan(segment: &Segment, options: &ChunkOptions) -> Vec<ChunkPlan> {
    let available = action_frames(segment);
    let t = options.horizon;
    let min_valid = t.saturating_sub(options.max_pad).max(1);
    let mut out = Vec::new();
    let mut anchor = 0;
    while anchor < available {
        let valid = t.min(available - anchor);
        if valid < min_valid {
            break;
        }
        let obs_frames = (0..options.obs_horizon)
            .map(|i| (anchor + i + 1).saturating_sub(options.obs_horizon))
            .collect();
        out.push(ChunkPlan {
            anchor,
            valid,
            obs_frames,
        });
        anchor += options.stride.max(1);
    }
    out
}

/// Fills `actions` (joint-major, `D * T`) and `mask` (`T`) for one planned sample.
pub fn fill_actions(
    segment: &Segment,
    plan: &ChunkPlan,
    horizon: usize,
    actions: &mut [f32],
    mask: &mut [bool],
) {
    let d = segment.positions.joints;
    debug_assert_eq!(actions.len(), d * horizon);
    debug_assert_eq!(mask.len(), horizon);
    for s in 0..horizon {
        let step = s.min(plan.valid - 1);
        let frame = plan.anchor + step;
        let row = match &segment.actions {
            Some(a) => a.frame(frame),
            None => segment.positions.frame(frame + 1),
        };
        for j in 0..d {
            actions[j * horizon + s] = row[j] as f32;
        }
        mask[s] = s < plan.valid;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::JointMatrix;

    fn segment(n: usize, with_actions: bool) -> Segment {
        let pos: Vec<f64> = (0..n).flat_map(|k| [k as f64, 100.0 + k as f64]).collect();
        Segment {
            start_time: 0.0,
            positions: JointMatrix::from_values(2, pos.clone()),
            actions: with_actions
                .then(|| JointMatrix::from_values(2, pos.iter().map(|v| v + 0.5).collect())),
            cloud_index: vec![None; n],
        }
    }

    fn opts(horizon: usize, stride: usize, max_pad: usize) -> ChunkOptions {
        ChunkOptions {
            horizon,
            obs_horizon: 2,
            stride,
            max_pad,
        }
    }

    #[test]
    fn counts_for_stride_and_padding() {
        // 10 frames, derived actions -> 9 action frames.
        let s = segment(10, false);
        assert_eq!(plan(&s, &opts(4, 1, 3)).len(), 9);
        assert_eq!(plan(&s, &opts(4, 1, 0)).len(), 6);
        assert_eq!(plan(&s, &opts(4, 3, 3)).len(), 3);
        let s = segment(10, true);
        assert_eq!(plan(&s, &opts(4, 1, 3)).len(), 10);
        assert_eq!(plan(&s, &opts(4, 2, 0)).len(), 4);
        assert!(plan(&segment(1, false), &opts(4, 1, 3)).is_empty());
    }

    #[test]
    fn derived_actions_are_next_positions_with_edge_padding() {
        let s = segment(5, false);
        let p = plan(&s, &opts(3, 1, 2));
        let last = p.last().unwrap();
        assert_eq!(last.anchor, 3);
        assert_eq!(last.valid, 1);
        let mut a = vec![0.0; 6];
        let mut m = vec![false; 3];
        fill_actions(&s, &p[0], 3, &mut a, &mut m);
        assert_eq!(a, vec![1.0, 2.0, 3.0, 101.0, 102.0, 103.0]);
        assert_eq!(m, vec![true, true, true]);
        fill_actions(&s, last, 3, &mut a, &mut m);
        assert_eq!(a, vec![4.0, 4.0, 4.0, 104.0, 104.0, 104.0]);
        assert_eq!(m, vec![true, false, false]);
        assert_eq!(p[0].obs_frames, vec![0, 0]);
        assert_eq!(p[2].obs_frames, vec![1, 2]);
    }

    #[test]
    fn recorded_actions_are_used_as_they_are() {
        let s = segment(3, true);
        let p = plan(&s, &opts(2, 1, 1));
        let mut a = vec![0.0; 4];
        let mut m = vec![false; 2];
        fill_actions(&s, &p[2], 2, &mut a, &mut m);
        assert_eq!(a, vec![2.5, 2.5, 102.5, 102.5]);
        assert_eq!(m, vec![true, false]);
    }
}
