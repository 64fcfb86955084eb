//! A transform tree from `/tf` and `/tf_static`, to bring point clouds into the dataset frame.
//!
//! Every `TransformStamped` is an edge parent -> child (the child frame's pose in the parent). Static edges
//! hold at all times; dynamic ones are interpolated between their samples (translation linearly, rotation
//! by slerp) and may be used up to a tolerance outside their span.

use std::collections::HashMap;

use super::decode::{Transform, TransformStamped};

/// A rigid transform: `p' = R(q) p + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    /// Unit quaternion (x, y, z, w).
    pub rotation: [f64; 4],
    /// Translation.
    pub translation: [f64; 3],
}

impl Rigid {
    /// The identity.
    pub const IDENTITY: Rigid = Rigid {
        rotation: [0.0, 0.0, 0.0, 1.0],
        translation: [0.0; 3],
    };

    /// From a ROS transform (the quaternion is normalised).
    pub fn from_transform(t: &Transform) -> Rigid {
        Rigid {
            rotation: normalize(t.rotation),
            translation: t.translation,
        }
    }

    /// Applies the transform to a point.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = rotate(self.rotation, p);
        [
            r[0] + self.translation[0],
            r[1] + self.translation[1],
            r[2] + self.translation[2],
        ]
    }

    /// `self * other`: first `other`, then `self`.
    pub fn then_after(&self, other: &Rigid) -> Rigid {
        Rigid {
            rotation: normalize(qmul(self.rotation, other.rotation)),
            translation: self.apply(other.translation),
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Rigid {
        let q = self.rotation;
        let qi = [-q[0], -q[1], -q[2], q[3]];
        let t = rotate(qi, self.translation);
        Rigid {
            rotation: qi,
            translation: [-t[0], -t[1], -t[2]],
        }
    }

    /// The 6D rotation representation: the first two columns of the rotation matrix.
    pub fn rot6d(&self) -> [f64; 6] {
        let x = rotate(self.rotation, [1.0, 0.0, 0.0]);
        let y = rotate(self.rotation, [0.0, 1.0, 0.0]);
        [x[0], x[1], x[2], y[0], y[1], y[2]]
    }

    /// Interpolates between `a` (at 0) and `b` (at 1).
    pub fn interpolate(a: &Rigid, b: &Rigid, alpha: f64) -> Rigid {
        let lerp = |x: f64, y: f64| x + (y - x) * alpha;
        Rigid {
            rotation: slerp(a.rotation, b.rotation, alpha),
            translation: [0, 1, 2].map(|k| lerp(a.translation[k], b.translation[k])),
        }
    }
}

fn normalize(q: [f64; 4]) -> [f64; 4] {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if n > 0.0 && n.is_finite() {
        q.map(|v| v / n)
    } else {
        [0.0, 0.0, 0.0, 1.0]
    }
}

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

fn rotate(q: [f64; 4], p: [f64; 3]) -> [f64; 3] {
    // p' = p + 2 w (u x p) + 2 u x (u x p), u = (x, y, z)
    let u = [q[0], q[1], q[2]];
    let w = q[3];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let c1 = cross(u, p);
    let c2 = cross(u, c1);
    [0, 1, 2].map(|k| p[k] + 2.0 * w * c1[k] + 2.0 * c2[k])
}

fn slerp(a: [f64; 4], b: [f64; 4], alpha: f64) -> [f64; 4] {
    let mut dot: f64 = (0..4).map(|k| a[k] * b[k]).sum();
    let b = if dot < 0.0 {
        dot = -dot;
        b.map(|v| -v)
    } else {
        b
    };
    if dot > 0.9995 {
        return normalize([0, 1, 2, 3].map(|k| a[k] + (b[k] - a[k]) * alpha));
    }
    let theta = dot.clamp(-1.0, 1.0).acos();
    let s = theta.sin();
    let wa = ((1.0 - alpha) * theta).sin() / s;
    let wb = (alpha * theta).sin() / s;
    normalize([0, 1, 2, 3].map(|k| wa * a[k] + wb * b[k]))
}

/// Where a child frame hangs: its parent and the child's pose in it.
#[derive(Debug, Clone)]
enum Edge {
    Static {
        parent: String,
        pose: Rigid,
    },
    Dynamic {
        parent: String,
        /// (stamp ns, pose), sorted by stamp.
        samples: Vec<(i64, Rigid)>,
    },
}

/// Transforms collected from the tf topics.
#[derive(Debug, Clone, Default)]
pub struct TfTree {
    edges: HashMap<String, Edge>,
}

fn trim(frame: &str) -> &str {
    frame.strip_prefix('/').unwrap_or(frame)
}

impl TfTree {
    /// Adds one transform (static ones replace earlier ones for the same child).
    pub fn add(&mut self, t: &TransformStamped, is_static: bool) {
        let child = trim(&t.child_frame_id).to_string();
        let parent = trim(&t.header.frame_id).to_string();
        let pose = Rigid::from_transform(&t.transform);
        if is_static {
            self.edges.insert(child, Edge::Static { parent, pose });
            return;
        }
        let stamp = t.header.stamp.nanos();
        match self.edges.get_mut(&child) {
            Some(Edge::Dynamic { samples, parent: p }) if *p == parent => {
                let at = samples.partition_point(|(s, _)| *s <= stamp);
                samples.insert(at, (stamp, pose));
            }
            Some(Edge::Static { .. }) => {}
            _ => {
                self.edges.insert(
                    child,
                    Edge::Dynamic {
                        parent,
                        samples: vec![(stamp, pose)],
                    },
                );
            }
        }
    }

    /// True without transforms.
    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }

    fn edge_pose(
        &self,
        child: &str,
        stamp: i64,
        tolerance_ns: i64,
    ) -> Result<Option<(&str, Rigid)>, TfError> {
        match self.edges.get(child) {
            None => Ok(None),
            Some(Edge::Static { parent, pose }) => Ok(Some((parent, *pose))),
            Some(Edge::Dynamic { parent, samples }) => {
                let at = samples.partition_point(|(s, _)| *s <= stamp);
                let pose = if at == 0 {
                    let (s, p) = samples[0];
                    if s - stamp > tolerance_ns {
                        return Err(span_error(child, parent, stamp, samples));
                    }
                    p
                } else if at == samples.len() {
                    let (s, p) = samples[at - 1];
                    if stamp - s > tolerance_ns {
                        return Err(span_error(child, parent, stamp, samples));
                    }
                    p
                } else {
                    let (s0, p0) = samples[at - 1];
                    let (s1, p1) = samples[at];
                    let alpha = (stamp - s0) as f64 / (s1 - s0) as f64;
                    Rigid::interpolate(&p0, &p1, alpha)
                };
                Ok(Some((parent, pose)))
            }
        }
    }

    /// Pose of `frame` in the root of its tree, with the chain of frames walked.
    fn to_root(
        &self,
        frame: &str,
        stamp: i64,
        tolerance_ns: i64,
    ) -> Result<(Vec<String>, Vec<Rigid>), TfError> {
        let mut chain = vec![frame.to_string()];
        let mut poses = vec![Rigid::IDENTITY];
        let mut current = frame.to_string();
        while let Some((parent, pose)) = self.edge_pose(&current, stamp, tolerance_ns)? {
            if chain.iter().any(|c| c == parent) || chain.len() > 1000 {
                return Err(TfError::Cycle {
                    frame: parent.to_string(),
                });
            }
            let last = *poses.last().expect("chain starts with the identity");
            poses.push(pose.then_after(&last));
            chain.push(parent.to_string());
            current = parent.to_string();
        }
        Ok((chain, poses))
    }

    /// The transform that maps points in `source` to `target` at `stamp` (ns).
    pub fn lookup(
        &self,
        target: &str,
        source: &str,
        stamp: i64,
        tolerance_ns: i64,
    ) -> Result<Rigid, TfError> {
        let (target, source) = (trim(target), trim(source));
        if target == source {
            return Ok(Rigid::IDENTITY);
        }
        let (sc, sp) = self.to_root(source, stamp, tolerance_ns)?;
        let (tc, tp) = self.to_root(target, stamp, tolerance_ns)?;
        // The first frame on the source's chain that is also on the target's.
        for (i, f) in sc.iter().enumerate() {
            if let Some(j) = tc.iter().position(|g| g == f) {
                // source -> common is sp[i]; target -> common is tp[j].
                return Ok(tp[j].inverse().then_after(&sp[i]));
            }
        }
        let mut known: Vec<&str> = self.edges.keys().map(String::as_str).collect();
        known.sort_unstable();
        Err(TfError::Disconnected {
            from: source.to_string(),
            to: target.to_string(),
            from_chain: sc.join(" -> "),
            to_chain: tc.join(" -> "),
            known: known.join(", "),
        })
    }
}

/// Why a transform cannot be looked up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TfError {
    /// A dynamic transform has no sample within the tolerance of the stamp.
    #[error(
        "no tf `{parent}` -> `{child}` near {stamp:.3} s: its samples span {first:.3} .. {last:.3} s"
    )]
    OutOfSpan {
        /// The parent frame.
        parent: String,
        /// The child frame.
        child: String,
        /// The stamp looked up (s).
        stamp: f64,
        /// The first sample (s).
        first: f64,
        /// The last sample (s).
        last: f64,
    },
    /// The tree has a cycle.
    #[error("the tf tree has a cycle through frame `{frame}`")]
    Cycle {
        /// A frame on the cycle.
        frame: String,
    },
    /// The two frames are in different trees.
    #[error(
        "no transform from frame `{from}` to `{to}`: `{from}` leads to `{from_chain}`, `{to}` to `{to_chain}` (frames known: {known})"
    )]
    Disconnected {
        /// The source frame.
        from: String,
        /// The target frame.
        to: String,
        /// The source's chain to its root.
        from_chain: String,
        /// The target's chain to its root.
        to_chain: String,
        /// The frames with a parent, sorted, comma separated.
        known: String,
    },
}

fn span_error(child: &str, parent: &str, stamp: i64, samples: &[(i64, Rigid)]) -> TfError {
    let first = samples.first().map(|s| s.0).unwrap_or(0);
    let last = samples.last().map(|s| s.0).unwrap_or(0);
    TfError::OutOfSpan {
        parent: parent.to_string(),
        child: child.to_string(),
        stamp: stamp as f64 * 1e-9,
        first: first as f64 * 1e-9,
        last: last as f64 * 1e-9,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sources::robot::decode::{Header, Stamp};

    fn ts(parent: &str, child: &str, sec: i64, t: [f64; 3], q: [f64; 4]) -> TransformStamped {
        TransformStamped {
            header: Header {
                stamp: Stamp { sec, nsec: 0 },
                frame_id: parent.into(),
            },
            child_frame_id: child.into(),
            transform: Transform {
                translation: t,
                rotation: q,
            },
        }
    }

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        (0..3).all(|k| (a[k] - b[k]).abs() < 1e-9)
    }

    #[test]
    fn chains_static_and_interpolated_dynamic_edges() {
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let mut tree = TfTree::default();
        // world -> base: moves from x=0 to x=2 between t=0 and t=2.
        tree.add(
            &ts("world", "base", 0, [0.0; 3], [0.0, 0.0, 0.0, 1.0]),
            false,
        );
        tree.add(
            &ts("world", "base", 2, [2.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]),
            false,
        );
        // base -> camera: 90 degrees about z, 1 m up (static).
        tree.add(
            &ts("/base", "camera", 0, [0.0, 0.0, 1.0], [0.0, 0.0, s, s]),
            true,
        );
        let t = tree.lookup("world", "camera", 1_000_000_000, 0).unwrap();
        // camera x axis is base y axis.
        assert!(
            close(t.apply([1.0, 0.0, 0.0]), [1.0, 1.0, 1.0]),
            "{:?}",
            t.apply([1.0, 0.0, 0.0])
        );
        let back = tree.lookup("camera", "world", 1_000_000_000, 0).unwrap();
        assert!(close(
            back.apply(t.apply([0.3, -0.2, 0.7])),
            [0.3, -0.2, 0.7]
        ));
        // Outside the dynamic span, beyond the tolerance.
        let e = tree
            .lookup("world", "camera", 5_000_000_000, 100)
            .unwrap_err()
            .to_string();
        assert!(e.contains("world") && e.contains("base"), "{e}");
        assert!(
            tree.lookup("world", "camera", 2_050_000_000, 100_000_000)
                .is_ok()
        );
        let e = tree.lookup("map", "camera", 0, 0).unwrap_err().to_string();
        assert!(e.contains("no transform"), "{e}");
    }

    #[test]
    fn slerp_halfway_is_half_the_angle() {
        let a = [0.0, 0.0, 0.0, 1.0];
        let b = [0.0, 0.0, 1.0, 0.0]; // 180 deg about z
        let h = slerp(a, b, 0.5);
        let s = std::f64::consts::FRAC_1_SQRT_2;
        assert!(
            (h[2] - s).abs() < 1e-12 && (h[3] - s).abs() < 1e-12,
            "{h:?}"
        );
    }
}
