//! The hand skeleton on MANO's rest geometry (the mean-shape template of `human/hand_skeleton.toml`):
//! per-joint anatomical frames, the bend / splay / twist decomposition of joint rotations, forward
//! kinematics (MANO's tree) to 21 keypoints, and the inverse: joint angles and the wrist frame from 21
//! keypoints.
//!
//! Conventions (also in the data file):
//! - **Canonical hand frame** (MANO's): for the right hand +x points from the fingers to the wrist, +y out of
//!   the back of the hand, +z toward the thumb; the left hand is mirrored in x. A MANO global orientation
//!   maps this frame into the recording frame.
//! - **Joint angles**: the rotation of MANO joint j relative to its parent, written in the joint's rest
//!   anatomical frame `A_j` (x along the bone, y the bend axis, z the splay axis: the palm normal for
//!   fingers, the palm's long axis for the thumb, see the data file), is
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

/// Why a rest geometry (or a skeleton data file) gives no joint frames.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SkeletonError {
    /// The skeleton file is not valid TOML of the expected shape.
    #[error("{source}")]
    Parse {
        /// The TOML error.
        #[source]
        source: toml::de::Error,
    },
    /// A rest keypoint is NaN or infinite.
    #[error("rest keypoint {0} is not finite")]
    NotFinite(usize),
    /// The rest keypoints give no wrist frame.
    #[error("{0}")]
    WristFrame(#[source] KeypointError),
    /// A finger bone has no frame.
    #[error("{finger} bone {bone}: a zero-length bone, or one along the {reference}")]
    DegenerateBone {
        /// The finger.
        finger: &'static str,
        /// The bone, 1-3 from the palm.
        bone: usize,
        /// The reference direction it lies along (the palm normal, or the palm's long axis for the thumb).
        reference: &'static str,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SkeletonFile {
    joints: [[f64; 3]; MANO_JOINTS],
    tips: [[f64; 3]; 5],
}

/// The number of MANO kinematic joints (the wrist and the 15 articulated joints).
pub const MANO_JOINTS: usize = 16;

/// The keypoints (MANO/MediaPipe order) of each finger in MANO finger order: its three joints, then the tip.
pub const FINGER_KEYPOINTS: [[usize; 4]; 5] = [
    [5, 6, 7, 8],
    [9, 10, 11, 12],
    [17, 18, 19, 20],
    [13, 14, 15, 16],
    [1, 2, 3, 4],
];

/// The index of the thumb in [`FINGERS`].
pub const THUMB: usize = 4;

/// Keypoint index (MANO/MediaPipe order) of MANO joint `j` (0 wrist, 1..=15 in MANO order).
pub fn keypoint_of_joint(j: usize) -> usize {
    if j == 0 {
        WRIST
    } else {
        FINGER_KEYPOINTS[(j - 1) / 3][(j - 1) % 3]
    }
}

/// MANO's rest geometry of one right hand, in the canonical frame: the 16 joints and the 5 fingertips
/// (MANO finger order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestGeometry {
    /// The 16 rest joints (MANO order), metres.
    pub joints: [DVec3; MANO_JOINTS],
    /// The fingertips (index, middle, pinky, ring, thumb), metres.
    pub tips: [DVec3; 5],
}

impl RestGeometry {
    /// The 21 rest keypoints in MANO/MediaPipe order.
    pub fn keypoints(&self) -> Keypoints {
        let mut k = [DVec3::ZERO; KEYPOINTS];
        k[WRIST] = self.joints[0];
        for (fi, kp) in FINGER_KEYPOINTS.iter().enumerate() {
            for i in 0..3 {
                k[kp[i]] = self.joints[1 + fi * 3 + i];
            }
            k[kp[3]] = self.tips[fi];
        }
        k
    }
}

/// The hand skeleton (right hand, canonical frame): MANO's rest geometry and the joint frames built on it.
#[derive(Debug, Clone)]
pub struct HandSkeleton {
    rest: Keypoints,
    /// Rest anatomical frame of each MANO joint (columns x, y, z).
    frames: [DMat3; JOINTS],
    rest_wrist_frame: DMat3,
}

impl HandSkeleton {
    /// The built-in skeleton: MANO's mean-shape template (`human/hand_skeleton.toml`).
    pub fn builtin() -> &'static HandSkeleton {
        static SKELETON: OnceLock<HandSkeleton> = OnceLock::new();
        SKELETON.get_or_init(|| {
            HandSkeleton::from_toml(SKELETON_TOML).expect("human/hand_skeleton.toml is valid")
        })
    }

    /// The mean-shape rest geometry of the data file (`human/hand_skeleton.toml`).
    pub fn template_geometry() -> RestGeometry {
        static GEOMETRY: OnceLock<RestGeometry> = OnceLock::new();
        *GEOMETRY.get_or_init(|| {
            let file: SkeletonFile =
                toml::from_str(SKELETON_TOML).expect("human/hand_skeleton.toml is valid");
            RestGeometry {
                joints: file.joints.map(DVec3::from),
                tips: file.tips.map(DVec3::from),
            }
        })
    }

    /// Parses a skeleton data file (the format of `human/hand_skeleton.toml`) and builds its frames.
    pub fn from_toml(text: &str) -> Result<HandSkeleton, SkeletonError> {
        let file: SkeletonFile =
            toml::from_str(text).map_err(|source| SkeletonError::Parse { source })?;
        HandSkeleton::from_rest(&RestGeometry {
            joints: file.joints.map(DVec3::from),
            tips: file.tips.map(DVec3::from),
        })
    }

    /// Builds the joint frames of a right-hand rest geometry (the rules are in `human/hand_skeleton.toml`).
    pub fn from_rest(geometry: &RestGeometry) -> Result<HandSkeleton, SkeletonError> {
        let rest = geometry.keypoints();
        if let Some(i) = rest.iter().position(|p| !p.is_finite()) {
            return Err(SkeletonError::NotFinite(i));
        }
        let rest_wrist_frame =
            wrist_frame(&rest, Side::Right).map_err(SkeletonError::WristFrame)?;
        let palm_normal = rest_wrist_frame.z_axis;
        let long_axis = rest_wrist_frame.x_axis;
        let mut frames = [DMat3::IDENTITY; JOINTS];
        for (fi, kp) in FINGER_KEYPOINTS.iter().enumerate() {
            for k in 0..3 {
                let bone = rest[kp[k + 1]] - rest[kp[k]];
                let x = bone.normalize_or_zero();
                let reference = if fi == THUMB { -long_axis } else { palm_normal };
                let z = (reference - x * reference.dot(x)).normalize_or_zero();
                if x == DVec3::ZERO || z == DVec3::ZERO || bone.length() < 1e-4 {
                    return Err(SkeletonError::DegenerateBone {
                        finger: FINGERS[fi],
                        bone: k + 1,
                        reference: if fi == THUMB {
                            "palm's long axis"
                        } else {
                            "palm normal"
                        },
                    });
                }
                frames[fi * 3 + k] = DMat3::from_cols(x, z.cross(x), z);
            }
        }
        Ok(HandSkeleton {
            rest,
            frames,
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

    /// The rest wrist joint of one hand in its canonical frame (MANO's `J_0(beta)`).
    pub fn rest_wrist(&self, side: Side) -> DVec3 {
        self.rest_keypoints(side)[WRIST]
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
        self.frames[j]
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

    /// Forward kinematics (MANO's tree; a fingertip moves with its last joint): the 21 keypoints of `pose`
    /// in the recording frame, the wrist keypoint at `pose.wrist`.
    pub fn forward(&self, pose: &HandPose, side: Side) -> Keypoints {
        // Pose the right hand in its canonical frame, mirror for the left hand, then place it.
        let mut local = self.rest;
        for (fi, kp) in FINGER_KEYPOINTS.iter().enumerate() {
            let mut g = DMat3::IDENTITY;
            for k in 0..3 {
                let a = self.frames[fi * 3 + k];
                g *= a * local_rotation(pose.angles[fi * 3 + k]) * a.transpose();
                let bone = self.rest[kp[k + 1]] - self.rest[kp[k]];
                local[kp[k + 1]] = local[kp[k]] + g * bone;
            }
        }
        let wrist_offset = local[WRIST];
        local.map(|p| {
            let p = match side {
                Side::Right => p,
                Side::Left => MIRROR * p,
            };
            let o = match side {
                Side::Right => wrist_offset,
                Side::Left => MIRROR * wrist_offset,
            };
            pose.wrist + pose.global * (p - o)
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

    /// Joint angles from 21 keypoints (any recording frame). What keypoints determine:
    /// - the first joint of each finger (MCP, thumb CMC): bend and splay, exactly (the direction of its
    ///   bone in the palm frame does not depend on the joint's own twist);
    /// - the second and third joints (PIP, DIP; thumb MCP, IP): bend, from the angle between the joint's
    ///   bone and its parent's, measured against the rest geometry. The parent's twist is solved on the
    ///   way (taking the joint as a hinge), so a twisted finger does not turn bend into splay.
    ///
    /// Twist is never observed (it is zero in the result). Channel 1 of the second and third joints is a
    /// twist-free splay estimate that absorbs the parent's twist: see [`DISTAL_SPLAY_NOTE`].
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
        for (fi, kp) in FINGER_KEYPOINTS.iter().enumerate() {
            let mut dirs = [DVec3::ZERO; 3];
            for k in 0..3 {
                let (a, b) = (kp[k], kp[k + 1]);
                let d = p[b] - p[a];
                let len = d.length();
                if len.is_nan() || len <= 1e-9 {
                    return Err(KeypointError::ZeroBone(a, b));
                }
                dirs[k] = d / len;
            }
            // g: the rotation canonical -> recording of the current joint's parent, twists as solved.
            let a0 = self.frames[fi * 3];
            let u = a0.transpose() * (root.transpose() * dirs[0]);
            let bend0 = (-u.z).atan2(u.x);
            let splay0 = u.y.clamp(-1.0, 1.0).asin();
            angles[fi * 3] = [bend0, splay0, 0.0];
            let mut g = root * a0 * local_rotation([bend0, splay0, 0.0]) * a0.transpose();
            for k in 1..3 {
                let parent = self.frames[fi * 3 + k - 1];
                let frame = self.frames[fi * 3 + k];
                // The bone in the parent's frame, up to the parent's unknown twist about its x axis.
                let w = parent.transpose() * (g.transpose() * dirs[k]);
                // The twist-free reading of the joint (also the channel-1 estimate).
                let u = frame.transpose() * (g.transpose() * dirs[k]);
                let guess = (-u.z).atan2(u.x);
                let splay = u.y.clamp(-1.0, 1.0).asin();
                // A hinge bend b puts the bone at q(b) = P^T A R_y(b) e_x in the parent's frame; the
                // parent's twist keeps q.x, so c . R_y(b) e_x = w.x with c = A^T P e_x.
                let c = frame.transpose() * parent.x_axis;
                let r = c.x.hypot(c.z);
                let bend = if r < 1e-9 {
                    guess
                } else {
                    let phi = c.z.atan2(c.x);
                    let base = (w.x / r).clamp(-1.0, 1.0).acos();
                    let candidates = [base - phi, -base - phi];
                    let wrap = |x: f64| {
                        (x + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                            - std::f64::consts::PI
                    };
                    let pick =
                        if wrap(candidates[0] - guess).abs() <= wrap(candidates[1] - guess).abs() {
                            candidates[0]
                        } else {
                            candidates[1]
                        };
                    wrap(pick)
                };
                // The parent's twist: the rotation about x that takes q(b) onto w.
                let q = parent.transpose() * frame * local_rotation([bend, 0.0, 0.0]).x_axis;
                let cross = q.y * w.z - q.z * w.y;
                let dot = q.y * w.y + q.z * w.z;
                // Near a straight joint the twist is ill-conditioned (a little splay turns it anywhere):
                // it is only taken from a clearly bent joint, and never beyond a plausible 60 degrees.
                let twist = if q.y.hypot(q.z).min(w.y.hypot(w.z)) < TWIST_MIN_SINE {
                    0.0
                } else {
                    cross
                        .atan2(dot)
                        .clamp(-std::f64::consts::FRAC_PI_3, std::f64::consts::FRAC_PI_3)
                };
                g = g * parent * DMat3::from_rotation_x(twist) * parent.transpose();
                angles[fi * 3 + k] = [bend, splay, 0.0];
                g = g * frame * DMat3::from_rotation_y(bend) * frame.transpose();
            }
        }
        Ok(angles)
    }
}

/// The keypoint path solves a parent's twist only where the child bone leaves the parent's axis by more
/// than about 15 degrees (this sine).
const TWIST_MIN_SINE: f64 = 0.25;

/// What channel 1 (splay) of the PIP and DIP joints (thumb MCP and IP) means on the keypoint path.
pub const DISTAL_SPLAY_NOTE: &str = "PIP/DIP (thumb MCP/IP) splay is not determined by keypoints: the estimate reads the parent's twist as splay";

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
    fn rest_pose_is_manos_template() {
        let s = HandSkeleton::builtin();
        let rest = s.rest_keypoints(Side::Right);
        // MANO's mean-shape wrist J_0 is 9.6 cm from the canonical origin; index MCP -> PIP is 3.3 cm.
        assert!((rest[WRIST].length() - 0.09608).abs() < 1e-4);
        assert!(((rest[6] - rest[5]).length() - 0.03300).abs() < 1e-4);
        // Fingers point along -x, the thumb sits at +z, the back of the hand is +y.
        assert!(rest[12].x < -0.07 && rest[4].z > 0.05);
        let w = s.rest_wrist_frame(Side::Right);
        assert!(w.x_axis.x < -0.99 && w.z_axis.y > 0.98 && w.y_axis.z > 0.98);
        // Finger joint frames: bend axis toward the thumb, z dorsal.
        let a = s.joint_frame(3);
        assert!(a.y_axis.z > 0.95 && a.z_axis.y > 0.95);
        // Thumb CMC: the splay axis is the palm's long axis (back toward the wrist) made orthogonal to the
        // metacarpal, so the bend axis is about the palm normal (palmar).
        let t = s.joint_frame(12);
        assert!(t.z_axis.x > 0.6 && t.y_axis.y < -0.95, "{t}");
        // The left hand is mirrored: fingers along +x, its y axis points away from the thumb.
        let wl = s.rest_wrist_frame(Side::Left);
        assert!(wl.x_axis.x > 0.99 && wl.z_axis.y > 0.98 && wl.y_axis.z < -0.98);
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
            let rest = s.rest_keypoints(side);
            let rest_pip = rest[10] - rest[WRIST];
            assert!(
                k[10].y < rest_pip.y - 0.012,
                "{side:?}: the middle PIP moves palmar"
            );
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
                // Keypoint path: exact for MCP / CMC bend and splay and for hinge PIP / DIP bends, whatever
                // the twist.
                for (j, a) in angles.iter_mut().enumerate() {
                    if j % 3 != 0 {
                        a[1] = 0.0;
                    }
                }
                let pose = HandPose { angles, ..pose };
                let k = s.forward(&pose, side);
                let rec = s.angles_from_keypoints(&k, side).unwrap();
                for j in 0..JOINTS {
                    for c in 0..if j % 3 == 0 { 2 } else { 1 } {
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
