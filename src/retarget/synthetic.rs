//! Deterministic synthetic hand recordings made from a robot's own kinematics: a smooth joint trajectory
//! within the limits, the robot's keypoint points ([`crate::retarget::config::KeypointPoint`]) shrunk by the
//! config's scaling to human size, placed on a moving wrist in the world, with optional tracking noise.
//! Retargeting them back must recover the joint trajectory; the committed sample recordings, the tests and
//! the benchmark are made from them.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::config::RetargetConfig;
use super::frames::{self, openxr_to_world, unity_to_world};
use super::inputs::openxr::{self, HandPose, JointLocation, OpenXrRecording};
use super::inputs::streamer::{self, WristPose};
use super::kinematics::RobotModel;
use super::{Hand, KEYPOINTS, Keypoints, RetargetError};

/// A small deterministic random generator (SplitMix64).
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    /// Standard normal (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform(f64::MIN_POSITIVE, 1.0);
        let u2 = self.uniform(0.0, 1.0);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Smooth motion of each joint within `[lower, upper]` (a 5 % margin kept; infinite bounds treated as
/// +-1 rad): two sines per joint with random frequencies (0.15-0.5 Hz and 0.5-1.2 Hz) and phases.
/// Returns one row per frame.
pub fn joint_motion(
    lower: &[f64],
    upper: &[f64],
    frames: usize,
    rate: f64,
    seed: u64,
) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64(seed);
    let tau = std::f64::consts::TAU;
    let params: Vec<(f64, f64, f64, f64, f64, f64)> = lower
        .iter()
        .zip(upper)
        .map(|(&l, &u)| {
            let (l, u) = (
                if l.is_finite() { l } else { -1.0 },
                if u.is_finite() { u } else { 1.0 },
            );
            let mid = 0.5 * (l + u);
            let amp = 0.45 * (u - l);
            (
                mid,
                amp,
                rng.uniform(0.15, 0.5),
                rng.uniform(0.0, tau),
                rng.uniform(0.5, 1.2),
                rng.uniform(0.0, tau),
            )
        })
        .collect();
    (0..frames)
        .map(|k| {
            let t = k as f64 / rate;
            params
                .iter()
                .map(|&(mid, amp, f1, p1, f2, p2)| {
                    mid + amp * (0.7 * (tau * f1 * t + p1).sin() + 0.3 * (tau * f2 * t + p2).sin())
                })
                .collect()
        })
        .collect()
}

/// Settings of a synthetic hand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticOptions {
    /// Frames.
    pub frames: usize,
    /// Frame rate (Hz).
    pub rate: f64,
    /// Seed of the joint motion and the noise.
    pub seed: u64,
    /// Standard deviation of the keypoint noise added in the world (m); 0 for exact keypoints.
    pub noise: f64,
}

/// A synthetic hand: the ground-truth robot motion and the human keypoints it gives.
#[derive(Debug, Clone)]
pub struct SyntheticHand {
    /// The hand.
    pub hand: Hand,
    /// Frame times (s).
    pub timestamps: Vec<f64>,
    /// The robot's degrees of freedom per frame (the ground truth).
    pub dofs: Vec<Vec<f64>>,
    /// Human-sized keypoints (robot keypoint points / scaling) in the robot root frame, without noise.
    pub robot_frame: Vec<Keypoints>,
    /// The keypoints in the world frame (noise added).
    pub world: Vec<Keypoints>,
    /// Operator frame to world, per frame (the wrist pose).
    pub wrist: Vec<Isometry3<f64>>,
    /// Whether the tracker saw the hand in each frame (all true; writers of gaps clear some).
    pub valid: Vec<bool>,
}

/// Operator frame to world for a hand held palm down, fingers forward, in front of the operator.
fn wrist_pose(hand: Hand, t: f64) -> Isometry3<f64> {
    let tau = std::f64::consts::TAU;
    // Columns: operator x (out of the palm) -> world -z, operator y -> world +y, operator z -> world +x.
    let base = Rotation3::from_matrix_unchecked(Matrix3::new(
        0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0,
    ));
    let wobble = Rotation3::from_euler_angles(
        0.2 * (tau * 0.17 * t).sin(),
        0.15 * (tau * 0.13 * t + 1.0).sin(),
        0.25 * (tau * 0.2 * t).sin(),
    );
    let side = match hand {
        Hand::Left => 0.15,
        Hand::Right => -0.15,
    };
    let p = Vector3::new(
        0.35 + 0.03 * (tau * 0.25 * t).sin(),
        side + 0.02 * (tau * 0.3 * t).sin(),
        1.0 + 0.02 * (tau * 0.2 * t).sin(),
    );
    Isometry3::from_parts(
        Translation3::from(p),
        UnitQuaternion::from_rotation_matrix(&(wobble * base)),
    )
}

/// Builds a synthetic hand for `config` on `model` (the hand is the embodiment's side, given as `hand`).
pub fn synthetic_hand(
    config: &RetargetConfig,
    model: &RobotModel,
    hand: Hand,
    options: &SyntheticOptions,
) -> Result<SyntheticHand, RetargetError> {
    let lower: Vec<f64> = model.dofs().iter().map(|d| d.lower).collect();
    let upper: Vec<f64> = model.dofs().iter().map(|d| d.upper).collect();
    let dofs = joint_motion(&lower, &upper, options.frames, options.rate, options.seed);
    let root = frames::root_rotation(config, model, hand)?;
    let mut rng = SplitMix64(options.seed ^ 0x05EE_D0FA_015E);
    let mut out = SyntheticHand {
        hand,
        timestamps: (0..options.frames)
            .map(|k| k as f64 / options.rate)
            .collect(),
        robot_frame: Vec::with_capacity(options.frames),
        world: Vec::with_capacity(options.frames),
        wrist: Vec::with_capacity(options.frames),
        valid: vec![true; options.frames],
        dofs,
    };
    for (k, q) in out.dofs.iter().enumerate() {
        let robot = frames::robot_keypoints(config, model, q)?;
        let mut human = [[0.0; 3]; KEYPOINTS];
        for (h, r) in human.iter_mut().zip(&robot) {
            *h = r.map(|v| v / config.scaling);
        }
        let pose = wrist_pose(hand, out.timestamps[k]);
        let mut world = [[0.0; 3]; KEYPOINTS];
        for (w, h) in world.iter_mut().zip(&human) {
            let op = root.transpose() * Vector3::from(*h);
            let mut p = pose * nalgebra::Point3::from(op);
            if options.noise > 0.0 {
                p += Vector3::new(rng.normal(), rng.normal(), rng.normal()) * options.noise;
            }
            *w = [p.x, p.y, p.z];
        }
        out.robot_frame.push(human);
        out.world.push(world);
        out.wrist.push(pose);
    }
    Ok(out)
}

fn vec3(p: &[f64; 3]) -> Vector3<f64> {
    Vector3::from(*p)
}

/// The 26 OpenXR joints of one frame of `hand` (world keypoints `k`, dorsal direction from the wrist pose).
fn openxr_joints(k: &Keypoints, wrist: &Isometry3<f64>) -> HandPose {
    let m = openxr_to_world();
    // World positions of the 26 joints: the 21 keypoints, the palm and the four finger metacarpals.
    let mut p = [Vector3::zeros(); openxr::JOINTS];
    for (i, &j) in openxr::KEYPOINT_JOINTS.iter().enumerate() {
        p[j] = vec3(&k[i]);
    }
    for meta in [6, 11, 16, 21] {
        p[meta] = p[1] + (p[meta + 1] - p[1]) * 0.3;
    }
    p[0] = (p[11] + p[12]) * 0.5;
    // The next joint along each bone (tips point along their last bone).
    let next = |j: usize| -> Option<usize> {
        match j {
            0 => Some(12),
            1 => Some(11),
            5 | 10 | 15 | 20 | 25 => None,
            j => Some(j + 1),
        }
    };
    let dorsal = -(wrist.rotation * Vector3::x());
    let radius = |j: usize| -> f32 {
        match j {
            0 => 0.025,
            1 => 0.02,
            2 | 6 | 11 | 16 | 21 => 0.015,
            5 | 10 | 15 | 20 | 25 => 0.007,
            _ if j % 5 == 2 => 0.011,
            _ => 0.009,
        }
    };
    let mut joints = [JointLocation::default(); openxr::JOINTS];
    for (j, loc) in joints.iter_mut().enumerate() {
        let along = match next(j) {
            Some(n) => p[n] - p[j],
            None => p[j] - p[j - 1],
        };
        let z = -along.normalize();
        let y = (dorsal - z * dorsal.dot(&z)).normalize();
        let x = y.cross(&z);
        let r_world = Matrix3::from_columns(&[x, y, z]);
        let r_xr = m.transpose() * r_world * m;
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r_xr));
        let pos = m.transpose() * p[j];
        loc.position = [pos.x as f32, pos.y as f32, pos.z as f32];
        loc.orientation = [q.i as f32, q.j as f32, q.k as f32, q.w as f32];
        loc.radius = radius(j);
        loc.flags = openxr::ALL_VALID;
    }
    HandPose {
        flags: openxr::HAND_ACTIVE,
        joints,
    }
}

/// An OpenXR recording of `hands` (same frame times), frames where a hand is not `valid` written as an
/// inactive hand.
pub fn openxr_recording(hands: &[&SyntheticHand], device: &str) -> OpenXrRecording {
    let header = openxr::Header::new(hands.iter().map(|h| h.hand).collect(), "stage", device);
    let frames = hands.first().map_or(0, |h| h.timestamps.len());
    OpenXrRecording {
        header,
        frames: (0..frames)
            .map(|k| openxr::Frame {
                time: hands[0].timestamps[k],
                hands: hands
                    .iter()
                    .map(|h| {
                        if h.valid[k] {
                            openxr_joints(&h.world[k], &h.wrist[k])
                        } else {
                            HandPose::inactive()
                        }
                    })
                    .collect(),
            })
            .collect(),
    }
}

/// A hand-tracking-streamer log of `hands` (left then right each frame, debug headers with frame id and
/// nanosecond time from `start_ns`); frames where a hand is not `valid` are left out, as the app does.
pub fn streamer_log(hands: &[&SyntheticHand], start_ns: i64) -> String {
    let mu = unity_to_world();
    let mut out = String::new();
    let frames = hands.first().map_or(0, |h| h.timestamps.len());
    for k in 0..frames {
        for h in hands {
            if !h.valid[k] {
                continue;
            }
            let pose = &h.wrist[k];
            let p_u = mu.transpose() * pose.translation.vector;
            let r_w = pose.rotation.to_rotation_matrix().into_inner();
            let r_u = mu.transpose() * r_w * mu;
            let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r_u));
            let mut local = [[0.0; 3]; KEYPOINTS];
            for (l, w) in local.iter_mut().zip(&h.world[k]) {
                let w_u = mu.transpose() * vec3(w);
                let v = r_u.transpose() * (w_u - p_u);
                *l = [v.x, v.y, v.z];
            }
            let t = start_ns + (h.timestamps[k] * 1e9).round() as i64;
            let f = Some(k as u64);
            let wrist = WristPose {
                position: [p_u.x, p_u.y, p_u.z],
                rotation: [q.i, q.j, q.k, q.w],
            };
            out.push_str(&streamer::wrist_line(h.hand, f, Some(t), &wrist));
            out.push('\n');
            out.push_str(&streamer::landmarks_line(h.hand, f, Some(t), &local));
            out.push('\n');
        }
    }
    out
}
