//! The project's own hand skeleton (`human/hand_skeleton.toml`): rest pose, per-joint anatomical frames,
//! the bend / splay / twist decomposition of joint rotations, forward kinematics to 21 keypoints, and the
//! inverse: joint angles and the wrist frame from 21 keypoints.
//!
//! Conventions (also in the data file):
//! - **Canonical hand frame** (MANO's): for the right hand +x points from the fingers to the wrist, +y out of
//!   the back of the hand, +z toward the thumb; the left hand is mirrored in x. A MANO global orientation
//!   maps this frame into the recording frame.
//! - **Joint angles**: the rotation of MANO joint j relative to its parent, written in the joint's rest
//!   anatomical frame `A_j` (x along the bone, y the bend axis, z minus the flexion direction), is
//!   `R_y(bend) * R_z(splay) * R_x(twist)`. Left-hand rotations are mirrored into the right hand first
//!   (`M R M`, `M = diag(-1, 1, 1)`), so both hands share signs: bend > 0 flexes.
//! - **Keypoints**: 21 points in MANO/MediaPipe order: 0 wrist; 1-4 thumb CMC, MCP, IP, tip; 5-8 index MCP,
//!   PIP, DIP, tip; 9-12 middle; 13-16 ring; 17-20 pinky.
//! - **Wrist frame** (the floating-wrist channels): origin at the wrist keypoint; x from the wrist to the
//!   middle-finger MCP; z the palm normal out of the back of the hand (from the index and pinky MCPs),
//!   made orthogonal to x; y = z x x (toward the thumb on a right hand, away from it on a left hand).

use std::sync::OnceLock;

use glam::{DMat3, DVec3};
use serde::Deserialize;

/// Number of hand keypoints (MANO/MediaPipe order).
pub const KEYPOINTS: usize = 21;
/// Number of MANO articulated joints (15 x 3 pose parameters).
pub const JOINTS: usize = 15;
/// Fingers in MANO joint order.
pub const FINGERS: [&str; 5] = ["index", "middle", "pinky", "ring", "thumb"];
/// The three angles of a joint, in codebook channel order.
pub const CHANNELS: [&str; 3] = ["bend", "splay", "twist"];
/// Keypoint index of the wrist.
pub const WRIST: usize = 0;
/// Keypoint index of the middle-finger MCP.
pub const MIDDLE_MCP: usize = 9;
/// Keypoint index of the index-finger MCP.
pub const INDEX_MCP: usize = 5;
/// Keypoint index of the pinky MCP.
pub const PINKY_MCP: usize = 17;
/// Keypoint index of the thumb CMC.
pub const THUMB_CMC: usize = 1;

/// The built-in skeleton's data file.
pub const SKELETON_TOML: &str = include_str!("../../../human/hand_skeleton.toml");

/// Which hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// Right hand (codebook `mano_right`).
    Right,
    /// Left hand (codebook `mano_left`).
    Left,
}

impl Side {
    /// `right` or `left`.
    pub fn as_str(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
        }
    }
    /// The codebook embodiment of this hand.
    pub fn embodiment(self) -> &'static str {
        match self {
            Side::Right => "mano_right",
            Side::Left => "mano_left",
        }
    }
    /// Both hands, right first.
    pub const BOTH: [Side; 2] = [Side::Right, Side::Left];
}

impl std::str::FromStr for Side {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "right" => Ok(Side::Right),
            "left" => Ok(Side::Left),
            other => Err(format!("unknown hand `{other}`: expected right or left")),
        }
    }
}

/// Bend, splay and twist (radians) of the 15 MANO joints, in MANO joint order.
pub type HandAngles = [[f64; 3]; JOINTS];

/// 21 keypoints.
pub type Keypoints = [DVec3; KEYPOINTS];

/// The mirror that maps a left hand onto a right one (and back): x -> -x.
pub const MIRROR: DMat3 = DMat3::from_cols(
    DVec3::new(-1.0, 0.0, 0.0),
    DVec3::new(0.0, 1.0, 0.0),
    DVec3::new(0.0, 0.0, 1.0),
);

/// The codebook joint name of channel `c` (0 bend, 1 splay, 2 twist) of MANO joint `j`.
pub fn joint_name(j: usize, c: usize) -> String {
    format!("{}{}.{}", FINGERS[j / 3], j % 3 + 1, CHANNELS[c])
}

/// `R_y(bend) * R_z(splay) * R_x(twist)`.
pub fn local_rotation(angles: [f64; 3]) -> DMat3 {
    DMat3::from_rotation_y(angles[0])
        * DMat3::from_rotation_z(angles[1])
        * DMat3::from_rotation_x(angles[2])
}

/// The inverse of [`local_rotation`] (splay in [-pi/2, pi/2]).
pub fn decompose(local: &DMat3) -> [f64; 3] {
    // Column 0 of R_y(b) R_z(s) R_x(t) is (cos b cos s, sin s, -sin b cos s); row 1 is
    // (sin s, cos s cos t, -cos s sin t).
    let splay = local.x_axis.y.clamp(-1.0, 1.0).asin();
    let bend = (-local.x_axis.z).atan2(local.x_axis.x);
    let twist = (-local.z_axis.y).atan2(local.y_axis.y);
    [bend, splay, twist]
}

/// Rotation matrix from an axis-angle vector (radians).
pub fn rotation_from_axis_angle(v: DVec3) -> DMat3 {
    let angle = v.length();
    if angle < 1e-12 {
        return DMat3::IDENTITY;
    }
    DMat3::from_axis_angle(v / angle, angle)
}

/// Axis-angle vector of a rotation matrix.
pub fn axis_angle_from_rotation(m: &DMat3) -> DVec3 {
    let q = glam::DQuat::from_mat3(m).normalize();
    let (axis, angle) = q.to_axis_angle();
    axis * angle
}

/// The 9 floating-wrist channels: position, then the first and second column of the wrist rotation.
pub fn wrist_channels(frame: &DMat3, position: DVec3) -> [f64; 9] {
    [
        position.x,
        position.y,
        position.z,
        frame.x_axis.x,
        frame.x_axis.y,
        frame.x_axis.z,
        frame.y_axis.x,
        frame.y_axis.y,
        frame.y_axis.z,
    ]
}

/// A pose of the whole hand.
#[derive(Debug, Clone, PartialEq)]
pub struct HandPose {
    /// MANO global orientation: canonical hand frame -> recording frame.
    pub global: DMat3,
    /// Wrist position in the recording frame (m).
    pub wrist: DVec3,
    /// Joint angles.
    pub angles: HandAngles,
}

/// Why keypoints could not be turned into angles.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KeypointError {
    /// Two keypoints of a bone coincide.
    #[error("keypoints {0} and {1} coincide (a zero-length bone)")]
    ZeroBone(usize, usize),
    /// The palm keypoints are (nearly) collinear.
    #[error("the wrist, index MCP, middle MCP and pinky MCP keypoints do not span a palm")]
    DegeneratePalm,
    /// A keypoint is NaN or infinite.
    #[error("keypoint {0} is not finite")]
    NotFinite(usize),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SkeletonFile {
    finger: Vec<FingerFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FingerFile {
    name: String,
    keypoints: [usize; 4],
    base: [f64; 3],
    bones: [f64; 3],
    directions: [[f64; 3]; 3],
    flexion: [f64; 3],
}

#[derive(Debug, Clone)]
struct Finger {
    keypoints: [usize; 4],
    /// Rest anatomical frame of each of the finger's three joints (columns x, y, z).
    frames: [DMat3; 3],
}

/// The hand skeleton (right hand, canonical frame).
#[derive(Debug, Clone)]
pub struct HandSkeleton {
    fingers: Vec<Finger>,
    rest: Keypoints,
    rest_wrist_frame: DMat3,
}

impl HandSkeleton {
    /// The built-in skeleton (`human/hand_skeleton.toml`).
    pub fn builtin() -> &'static HandSkeleton {
        static SKELETON: OnceLock<HandSkeleton> = OnceLock::new();
        SKELETON.get_or_init(|| {
            HandSkeleton::from_toml(SKELETON_TOML).expect("human/hand_skeleton.toml is valid")
        })
    }

    /// Parses and checks a skeleton file.
    pub fn from_toml(text: &str) -> Result<HandSkeleton, String> {
        let file: SkeletonFile = toml::from_str(text).map_err(|e| e.to_string())?;
        let names: Vec<&str> = file.finger.iter().map(|f| f.name.as_str()).collect();
        if names != FINGERS {
            return Err(format!(
                "fingers must be listed in MANO order {FINGERS:?}, found {names:?}"
            ));
        }
        let mut rest = [DVec3::ZERO; KEYPOINTS];
        let mut seen = [false; KEYPOINTS];
        seen[WRIST] = true;
        let mut fingers = Vec::new();
        for f in &file.finger {
            let mut frames = [DMat3::IDENTITY; 3];
            for (k, &i) in f.keypoints.iter().enumerate() {
                if i >= KEYPOINTS || seen[i] {
                    return Err(format!(
                        "finger {}: keypoint {i} is out of range or used twice",
                        f.name
                    ));
                }
                seen[i] = true;
                if k == 0 {
                    rest[i] = DVec3::from(f.base);
                }
            }
            for k in 0..3 {
                let x = DVec3::from(f.directions[k]).normalize_or_zero();
                let flex = DVec3::from(f.flexion);
                let f_perp = (flex - x * flex.dot(x)).normalize_or_zero();
                if x == DVec3::ZERO
                    || f_perp == DVec3::ZERO
                    || f.bones[k].is_nan()
                    || f.bones[k] <= 0.0
                {
                    return Err(format!(
                        "finger {} bone {}: direction, flexion and length must be non-degenerate",
                        f.name,
                        k + 1
                    ));
                }
                let z = -f_perp;
                let y = z.cross(x);
                frames[k] = DMat3::from_cols(x, y, z);
                rest[f.keypoints[k + 1]] = rest[f.keypoints[k]] + x * f.bones[k];
            }
            fingers.push(Finger {
                keypoints: f.keypoints,
                frames,
            });
        }
        let rest_wrist_frame = wrist_frame(&rest, Side::Right).map_err(|e| e.to_string())?;
        Ok(HandSkeleton {
            fingers,
            rest,
            rest_wrist_frame,
        })
    }

    /// Rest keypoints of one hand in its canonical frame (the left hand is the mirrored right one).
    pub fn rest_keypoints(&self, side: Side) -> Keypoints {
        match side {
            Side::Right => self.rest,
            Side::Left => self.rest.map(|p| MIRROR * p),
        }
    }

    /// The rest wrist frame of one hand, in its canonical frame.
    pub fn rest_wrist_frame(&self, side: Side) -> DMat3 {
        match side {
            Side::Right => self.rest_wrist_frame,
            Side::Left => wrist_frame(&self.rest_keypoints(Side::Left), Side::Left)
                .expect("the mirrored rest palm spans a plane"),
        }
    }

    /// Rest anatomical frame of MANO joint `j` (right hand, canonical frame).
    pub fn joint_frame(&self, j: usize) -> DMat3 {
        self.fingers[j / 3].frames[j % 3]
    }

    /// MANO-style rotations (relative to the parent, in the hand's canonical frame) of `angles`.
    pub fn mano_rotations(&self, angles: &HandAngles, side: Side) -> [DMat3; JOINTS] {
        std::array::from_fn(|j| {
            let a = self.joint_frame(j);
            let r = a * local_rotation(angles[j]) * a.transpose();
            match side {
                Side::Right => r,
                Side::Left => MIRROR * r * MIRROR,
            }
        })
    }

    /// Joint angles of MANO-style rotations (the inverse of [`HandSkeleton::mano_rotations`]).
    pub fn angles_from_mano(&self, rotations: &[DMat3; JOINTS], side: Side) -> HandAngles {
        std::array::from_fn(|j| {
            let r = match side {
                Side::Right => rotations[j],
                Side::Left => MIRROR * rotations[j] * MIRROR,
            };
            let a = self.joint_frame(j);
            decompose(&(a.transpose() * r * a))
        })
    }

    /// The wrist frame in the recording frame for a MANO global orientation.
    pub fn wrist_frame_from_global(&self, global: &DMat3, side: Side) -> DMat3 {
        *global * self.rest_wrist_frame(side)
    }

    /// Forward kinematics: the 21 keypoints of `pose` in the recording frame.
    pub fn forward(&self, pose: &HandPose, side: Side) -> Keypoints {
        // Pose the right hand in its canonical frame, mirror for the left hand, then place it.
        let mut local = [DVec3::ZERO; KEYPOINTS];
        for (fi, f) in self.fingers.iter().enumerate() {
            let mut g = DMat3::IDENTITY;
            local[f.keypoints[0]] = self.rest[f.keypoints[0]];
            for k in 0..3 {
                let a = f.frames[k];
                g *= a * local_rotation(pose.angles[fi * 3 + k]) * a.transpose();
                let bone = self.rest[f.keypoints[k + 1]] - self.rest[f.keypoints[k]];
                local[f.keypoints[k + 1]] = local[f.keypoints[k]] + g * bone;
            }
        }
        let wrist_offset = local[WRIST];
        local.map(|p| {
            let p = match side {
                Side::Right => p,
                Side::Left => MIRROR * p,
            };
            pose.wrist + pose.global * (p - wrist_offset)
        })
    }

    /// Places a thumb CMC keypoint where the skeleton has it relative to the palm, scaled to the measured
    /// wrist-to-middle-MCP length (for trackers without a CMC landmark, such as Aria MPS).
    pub fn estimate_thumb_cmc(
        &self,
        keypoints: &Keypoints,
        side: Side,
    ) -> Result<DVec3, KeypointError> {
        let frame = wrist_frame(keypoints, side)?;
        let rest = self.rest_keypoints(side);
        let rest_frame = self.rest_wrist_frame(side);
        let scale = (keypoints[MIDDLE_MCP] - keypoints[WRIST]).length()
            / (rest[MIDDLE_MCP] - rest[WRIST]).length();
        let offset = rest_frame.transpose() * (rest[THUMB_CMC] - rest[WRIST]);
        Ok(keypoints[WRIST] + frame * offset * scale)
    }

    /// Joint angles from 21 keypoints (any recording frame): bend and splay of every joint from the bone
    /// directions. Twist is not observable from points and is taken as zero while walking down each finger.
    pub fn angles_from_keypoints(
        &self,
        keypoints: &Keypoints,
        side: Side,
    ) -> Result<HandAngles, KeypointError> {
        if let Some(i) = keypoints.iter().position(|p| !p.is_finite()) {
            return Err(KeypointError::NotFinite(i));
        }
        // Work on the right-hand equivalent: mirroring the points mirrors the hand.
        let p: Keypoints = match side {
            Side::Right => *keypoints,
            Side::Left => keypoints.map(|q| MIRROR * q),
        };
        let root = wrist_frame(&p, Side::Right)? * self.rest_wrist_frame.transpose();
        let mut angles = [[0.0; 3]; JOINTS];
        for (fi, f) in self.fingers.iter().enumerate() {
            let mut g = root;
            for k in 0..3 {
                let (a, b) = (f.keypoints[k], f.keypoints[k + 1]);
                let d = p[b] - p[a];
                let len = d.length();
                if len.is_nan() || len <= 1e-9 {
                    return Err(KeypointError::ZeroBone(a, b));
                }
                let frame = f.frames[k];
                let u = frame.transpose() * (g.transpose() * d) / len;
                let splay = u.y.clamp(-1.0, 1.0).asin();
                let bend = (-u.z).atan2(u.x);
                angles[fi * 3 + k] = [bend, splay, 0.0];
                g *= frame * local_rotation([bend, splay, 0.0]) * frame.transpose();
            }
        }
        Ok(angles)
    }
}

/// The wrist frame (columns x, y, z) of 21 keypoints; see the module docs.
pub fn wrist_frame(keypoints: &Keypoints, side: Side) -> Result<DMat3, KeypointError> {
    let w = keypoints[WRIST];
    let x = (keypoints[MIDDLE_MCP] - w).normalize_or_zero();
    let index = keypoints[INDEX_MCP] - w;
    let pinky = keypoints[PINKY_MCP] - w;
    let dorsal = match side {
        Side::Right => pinky.cross(index),
        Side::Left => index.cross(pinky),
    };
    let z = (dorsal - x * dorsal.dot(x)).normalize_or_zero();
    if x == DVec3::ZERO || z == DVec3::ZERO || !x.is_finite() || !z.is_finite() {
        return Err(KeypointError::DegeneratePalm);
    }
    Ok(DMat3::from_cols(x, z.cross(x), z))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_angles(seed: f64) -> HandAngles {
        std::array::from_fn(|j| {
            let s = (seed + j as f64 * 0.37).sin();
            let c = (seed * 0.7 + j as f64 * 0.11).cos();
            [0.2 + 0.6 * s.abs(), 0.15 * c, 0.1 * s * c]
        })
    }

    #[test]
    fn decompose_inverts_local_rotation() {
        for a in [
            [0.3, -0.2, 0.1],
            [1.5, 0.4, -0.7],
            [-0.5, 0.0, 0.0],
            [2.0, -1.0, 1.2],
        ] {
            let b = decompose(&local_rotation(a));
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-12, "{a:?} -> {b:?}");
            }
        }
    }

    #[test]
    fn rest_pose_is_documented_geometry() {
        let s = HandSkeleton::builtin();
        let rest = s.rest_keypoints(Side::Right);
        // Bone lengths of the data file.
        assert!(((rest[6] - rest[5]).length() - 0.040).abs() < 1e-12);
        assert!(((rest[4] - rest[3]).length() - 0.027).abs() < 1e-12);
        // Fingers point along -x, the thumb sits at +z, the back of the hand is +y.
        assert!(rest[12].x < -0.18 && rest[4].z > 0.05);
        let w = s.rest_wrist_frame(Side::Right);
        assert!(w.x_axis.x < -0.99 && w.z_axis.y > 0.99 && w.y_axis.z > 0.99);
        // Finger joint frames: bend axis toward the thumb, z dorsal.
        let a = s.joint_frame(3);
        assert!(a.y_axis.z > 0.99 && a.z_axis.y > 0.99);
        // The left hand is mirrored: fingers along +x, its y axis points away from the thumb.
        let wl = s.rest_wrist_frame(Side::Left);
        assert!(wl.x_axis.x > 0.99 && wl.z_axis.y > 0.99 && wl.y_axis.z < -0.99);
        assert!((wl.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn positive_bend_flexes_toward_the_palm() {
        let s = HandSkeleton::builtin();
        let mut angles = [[0.0; 3]; JOINTS];
        angles[3] = [0.5, 0.0, 0.0]; // middle1 bend
        for side in Side::BOTH {
            let pose = HandPose {
                global: DMat3::IDENTITY,
                wrist: DVec3::ZERO,
                angles,
            };
            let k = s.forward(&pose, side);
            assert!(k[10].y < -0.015, "{side:?}: the middle PIP moves palmar");
            angles[4] = [0.0, 0.3, 0.0]; // middle2 splay toward the thumb
        }
    }

    #[test]
    fn mano_and_keypoint_paths_invert_forward_kinematics() {
        let s = HandSkeleton::builtin();
        for side in Side::BOTH {
            for seed in [0.0, 1.3, 2.9] {
                let mut angles = sample_angles(seed);
                let global = DMat3::from_euler(glam::EulerRot::XYZ, 0.3 + seed, -0.8, 1.1 * seed);
                let pose = HandPose {
                    global,
                    wrist: DVec3::new(0.1, -0.2, 0.5),
                    angles,
                };
                // MANO path: exact, twist included.
                let back = s.angles_from_mano(&s.mano_rotations(&angles, side), side);
                for j in 0..JOINTS {
                    for c in 0..3 {
                        assert!((back[j][c] - angles[j][c]).abs() < 1e-10);
                    }
                }
                // Keypoint path: exact without twist.
                for a in angles.iter_mut() {
                    a[2] = 0.0;
                }
                let pose = HandPose { angles, ..pose };
                let k = s.forward(&pose, side);
                let rec = s.angles_from_keypoints(&k, side).unwrap();
                for j in 0..JOINTS {
                    for c in 0..2 {
                        assert!(
                            (rec[j][c] - angles[j][c]).abs() < 1e-9,
                            "{side:?} joint {j} channel {c}: {} vs {}",
                            rec[j][c],
                            angles[j][c]
                        );
                    }
                }
                // The wrist frames of both paths agree.
                let a = wrist_frame(&k, side).unwrap();
                let b = s.wrist_frame_from_global(&global, side);
                assert!((a - b).abs_diff_eq(DMat3::ZERO, 1e-12));
                assert!((k[WRIST] - pose.wrist).length() < 1e-12);
                // The estimated thumb CMC is exact on skeleton data.
                assert!((s.estimate_thumb_cmc(&k, side).unwrap() - k[THUMB_CMC]).length() < 1e-12);
            }
        }
    }

    #[test]
    fn axis_angle_round_trip() {
        for v in [
            DVec3::new(0.3, -0.2, 0.1),
            DVec3::new(0.0, 2.5, 0.4),
            DVec3::ZERO,
        ] {
            let back = axis_angle_from_rotation(&rotation_from_axis_angle(v));
            assert!((back - v).length() < 1e-9, "{v} -> {back}");
        }
    }

    #[test]
    fn degenerate_keypoints_are_errors() {
        let s = HandSkeleton::builtin();
        let mut k = s.rest_keypoints(Side::Right);
        k[6] = k[5];
        assert_eq!(
            s.angles_from_keypoints(&k, Side::Right),
            Err(KeypointError::ZeroBone(5, 6))
        );
        let flat = [DVec3::ZERO; KEYPOINTS];
        assert_eq!(
            s.angles_from_keypoints(&flat, Side::Right),
            Err(KeypointError::DegeneratePalm)
        );
        let mut k = s.rest_keypoints(Side::Right);
        k[3].x = f64::NAN;
        assert_eq!(
            s.angles_from_keypoints(&k, Side::Right),
            Err(KeypointError::NotFinite(3))
        );
    }
}
