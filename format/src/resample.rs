//! Resampling an episode onto a uniform time grid.
//!
//! Joint positions are interpolated linearly; joints that wrap (continuous joints) are unwrapped first so
//! that a step from +pi to -pi is a small step; 6D rotation channels are re-orthonormalised after
//! interpolation. A gap between joint samples longer than `max_gap` is never bridged: the episode is split
//! there and the gap is reported. Every grid frame gets the latest point cloud at or before it, if that cloud
//! is at most `cloud_staleness` old; frames without one are counted.

use crate::episode::{Episode, JointMatrix};

/// How a joint channel is interpolated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interp {
    /// Plain linear interpolation.
    Linear,
    /// Angle in radians that may wrap at +-pi: unwrapped, then linear.
    Angle,
}

/// Resampling parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResampleOptions {
    /// Target frame rate (frames per second).
    pub fps: f64,
    /// Longest interval between two joint samples that is interpolated across (seconds).
    pub max_gap: f64,
    /// Oldest a point cloud may be to serve a frame (seconds).
    pub cloud_staleness: f64,
}

/// A stretch of the episode without gaps, on a uniform grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Time of the segment's first frame (seconds, episode clock).
    pub start_time: f64,
    /// Resampled joint positions.
    pub positions: JointMatrix,
    /// Resampled commanded actions, when the episode has them.
    pub actions: Option<JointMatrix>,
    /// Per frame: index of the point cloud in `Episode::clouds` that serves it.
    pub cloud_index: Vec<Option<usize>>,
}

impl Segment {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.cloud_index.len()
    }
}

/// A gap in the joint stream that was not interpolated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gap {
    /// Last sample before the gap (seconds).
    pub from: f64,
    /// First sample after it.
    pub to: f64,
}

/// The result of resampling one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Resampled {
    /// Gap-free segments, in time order.
    pub segments: Vec<Segment>,
    /// Gaps that split the episode.
    pub gaps: Vec<Gap>,
    /// Grid frames that found no fresh point cloud (only counted when the episode has clouds).
    pub frames_without_cloud: usize,
}

const EPS: f64 = 1e-9;

/// Resamples `episode` (which must pass [`Episode::check`]).
///
/// `interp` has one entry per joint; `rot6d_groups` lists the column indices of each 6D rotation
/// (components 0..5 in order).
pub fn resample(
    episode: &Episode,
    interp: &[Interp],
    rot6d_groups: &[[usize; 6]],
    options: &ResampleOptions,
) -> Resampled {
    let ts = &episode.timestamps;
    let d = episode.joint_names.len();
    let positions = unwrap_angles(&episode.positions, interp);
    let actions = episode.actions.as_ref().map(|a| unwrap_angles(a, interp));

    // Split the sample indices into gap-free runs.
    let mut runs = Vec::new();
    let mut gaps = Vec::new();
    let mut start = 0;
    for i in 1..ts.len() {
        if ts[i] - ts[i - 1] > options.max_gap {
            runs.push((start, i - 1));
            gaps.push(Gap {
                from: ts[i - 1],
                to: ts[i],
            });
            start = i;
        }
    }
    if !ts.is_empty() {
        runs.push((start, ts.len() - 1));
    }

    let mut segments = Vec::with_capacity(runs.len());
    let mut frames_without_cloud = 0;
    let mut cloud = 0usize;
    for (a, b) in runs {
        let t0 = ts[a];
        let n = ((ts[b] - t0) * options.fps + 1e-6).floor() as usize + 1;
        let mut pos = JointMatrix::new(d);
        let mut act = actions.as_ref().map(|_| JointMatrix::new(d));
        let mut cloud_index = Vec::with_capacity(n);
        let mut i = a;
        let mut row = vec![0.0; d];
        for k in 0..n {
            let t = t0 + k as f64 / options.fps;
            while i < b && ts[i + 1] <= t + EPS {
                i += 1;
            }
            let (lo, alpha) = if i >= b || (t - ts[i]).abs() <= EPS {
                (i, 0.0)
            } else {
                (i, (t - ts[i]) / (ts[i + 1] - ts[i]))
            };
            interpolate(&positions, lo, alpha, &mut row);
            if alpha != 0.0 {
                orthonormalize(&mut row, rot6d_groups);
            }
            pos.push_frame(&row);
            if let (Some(src), Some(dst)) = (&actions, &mut act) {
                interpolate(src, lo, alpha, &mut row);
                if alpha != 0.0 {
                    orthonormalize(&mut row, rot6d_groups);
                }
                dst.push_frame(&row);
            }
            // Nearest-earlier point cloud within the staleness bound.
            let clouds = &episode.clouds;
            while cloud + 1 < clouds.len() && clouds[cloud + 1].timestamp <= t + EPS {
                cloud += 1;
            }
            let served = clouds
                .get(cloud)
                .filter(|c| {
                    c.timestamp <= t + EPS && t - c.timestamp <= options.cloud_staleness + EPS
                })
                .map(|_| cloud);
            if served.is_none() && !clouds.is_empty() {
                frames_without_cloud += 1;
            }
            cloud_index.push(served);
        }
        segments.push(Segment {
            start_time: t0,
            positions: pos,
            actions: act,
            cloud_index,
        });
    }
    Resampled {
        segments,
        gaps,
        frames_without_cloud,
    }
}

fn interpolate(m: &JointMatrix, lo: usize, alpha: f64, out: &mut [f64]) {
    let a = m.frame(lo);
    if alpha == 0.0 {
        out.copy_from_slice(a);
        return;
    }
    let b = m.frame(lo + 1);
    for j in 0..out.len() {
        out[j] = a[j] + alpha * (b[j] - a[j]);
    }
}

/// Unwraps the `Angle` columns so that consecutive samples differ by at most pi.
fn unwrap_angles(m: &JointMatrix, interp: &[Interp]) -> JointMatrix {
    let mut out = m.clone();
    let d = m.joints;
    let frames = m.frames();
    for (j, kind) in interp.iter().enumerate() {
        if *kind != Interp::Angle {
            continue;
        }
        let mut offset = 0.0;
        for k in 1..frames {
            let prev = m.values[(k - 1) * d + j];
            let cur = m.values[k * d + j];
            let step = cur - prev;
            offset -= std::f64::consts::TAU * ((step / std::f64::consts::TAU).round());
            out.values[k * d + j] = cur + offset;
        }
    }
    out
}

/// Makes each 6D rotation's two columns orthonormal again (Gram-Schmidt).
fn orthonormalize(row: &mut [f64], groups: &[[usize; 6]]) {
    for g in groups {
        let mut a = [row[g[0]], row[g[1]], row[g[2]]];
        let mut b = [row[g[3]], row[g[4]], row[g[5]]];
        let na = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        if na < 1e-12 {
            continue;
        }
        a.iter_mut().for_each(|v| *v /= na);
        let dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        for k in 0..3 {
            b[k] -= dot * a[k];
        }
        let nb = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
        if nb < 1e-12 {
            continue;
        }
        b.iter_mut().for_each(|v| *v /= nb);
        for k in 0..3 {
            row[g[k]] = a[k];
            row[g[3 + k]] = b[k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::{CloudFrame, Domain, PointCloud};
    use std::collections::BTreeMap;

    fn episode(ts: Vec<f64>, values: Vec<f64>, d: usize) -> Episode {
        Episode {
            id: "e".into(),
            source: "t".into(),
            domain: Domain::Sim,
            embodiment: "x".into(),
            joint_names: (0..d).map(|j| format!("j{j}")).collect(),
            timestamps: ts,
            positions: JointMatrix::from_values(d, values),
            actions: None,
            clouds: vec![],
            instruction: None,
            metadata: BTreeMap::new(),
        }
    }

    fn opts(fps: f64) -> ResampleOptions {
        ResampleOptions {
            fps,
            max_gap: 0.5,
            cloud_staleness: 0.05,
        }
    }

    #[test]
    fn linear_interpolation_on_a_finer_grid() {
        let e = episode(vec![0.0, 0.1, 0.2], vec![0.0, 1.0, 3.0], 1);
        let r = resample(&e, &[Interp::Linear], &[], &opts(20.0));
        assert_eq!(r.segments.len(), 1);
        let v = &r.segments[0].positions.values;
        assert_eq!(v.len(), 5);
        let want = [0.0, 0.5, 1.0, 2.0, 3.0];
        for (a, b) in v.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{v:?}");
        }
    }

    #[test]
    fn same_rate_keeps_samples_exactly() {
        let e = episode(vec![0.0, 0.1, 0.2, 0.3], vec![0.3, -0.2, 0.7, 0.1], 1);
        let r = resample(&e, &[Interp::Linear], &[], &opts(10.0));
        assert_eq!(r.segments[0].positions.values, vec![0.3, -0.2, 0.7, 0.1]);
    }

    #[test]
    fn angles_interpolate_across_the_wrap() {
        use std::f64::consts::PI;
        let e = episode(vec![0.0, 1.0], vec![PI - 0.1, -PI + 0.1], 1);
        let lin = resample(
            &e,
            &[Interp::Linear],
            &[],
            &ResampleOptions {
                max_gap: 2.0,
                ..opts(2.0)
            },
        );
        let ang = resample(
            &e,
            &[Interp::Angle],
            &[],
            &ResampleOptions {
                max_gap: 2.0,
                ..opts(2.0)
            },
        );
        // Linear goes through 0; angle-aware goes through pi.
        assert!(lin.segments[0].positions.values[1].abs() < 1e-12);
        assert!((ang.segments[0].positions.values[1] - PI).abs() < 1e-12);
        assert!((ang.segments[0].positions.values[2] - (PI + 0.1)).abs() < 1e-12);
    }

    #[test]
    fn gaps_split_and_are_reported() {
        let e = episode(
            vec![0.0, 0.1, 0.2, 1.0, 1.1],
            vec![0.0, 1.0, 2.0, 3.0, 4.0],
            1,
        );
        let r = resample(&e, &[Interp::Linear], &[], &opts(10.0));
        assert_eq!(r.gaps, vec![Gap { from: 0.2, to: 1.0 }]);
        assert_eq!(r.segments.len(), 2);
        assert_eq!(r.segments[0].frames(), 3);
        assert_eq!(r.segments[1].frames(), 2);
        assert_eq!(r.segments[1].start_time, 1.0);
        assert_eq!(r.segments[1].positions.values, vec![3.0, 4.0]);
    }

    #[test]
    fn clouds_nearest_earlier_within_staleness() {
        let mut e = episode(vec![0.0, 0.1, 0.2, 0.3, 0.4], vec![0.0; 5], 1);
        let c = |t| CloudFrame {
            timestamp: t,
            cloud: PointCloud::default(),
        };
        e.clouds = vec![c(0.02), c(0.19), c(0.21)];
        let r = resample(&e, &[Interp::Linear], &[], &opts(10.0));
        // t=0.0: none yet; 0.1: cloud 0 is 0.08 old (> 0.05) -> none; 0.2: cloud 1 (0.01 old);
        // 0.3: cloud 2 is 0.09 old -> none; 0.4 none.
        assert_eq!(
            r.segments[0].cloud_index,
            vec![None, None, Some(1), None, None]
        );
        assert_eq!(r.frames_without_cloud, 4);
    }

    #[test]
    fn rot6d_stays_orthonormal() {
        // Rotation about z by 0 and by 90 degrees; halfway must be a unit 45-degree rotation.
        let r0 = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let r1 = [0.0, 1.0, 0.0, -1.0, 0.0, 0.0];
        let e = episode(vec![0.0, 1.0], [r0, r1].concat(), 6);
        let r = resample(
            &e,
            &[Interp::Linear; 6],
            &[[0, 1, 2, 3, 4, 5]],
            &ResampleOptions {
                max_gap: 2.0,
                ..opts(2.0)
            },
        );
        let mid = r.segments[0].positions.frame(1);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let want = [h, h, 0.0, -h, h, 0.0];
        for (a, b) in mid.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{mid:?}");
        }
    }
}
