//! DexCap raw frames in one frame: the glove hands and the chest camera's cloud registered in the T265
//! world as DexCap's own visualizer does (the steps and constants are in `[dexcap.registration]` of
//! `human/datasets.toml`).

use std::path::Path;

use glam::{DMat3, DMat4, DQuat, DVec3};

use super::facts::{DexcapRegistrationFacts, dexcap_registration};
use super::hand_model::{KEYPOINTS, Keypoints, Side};
use crate::sources::SourceError;

/// The per-hand calibration of a recording: translation and rotation (Euler 'sxyz') offsets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Right hand: translation offset (m), rotation offset (rad).
    pub right: (DVec3, DVec3),
    /// Left hand: translation offset (m), rotation offset (rad).
    pub left: (DVec3, DVec3),
    /// Where the offsets came from.
    pub source: &'static str,
}

/// The calibration files of a recording, in the order DexCap's replay script reads them.
pub const CALIBRATION_FILES: [&str; 4] = [
    "calib_offset.txt",
    "calib_ori_offset.txt",
    "calib_offset_left.txt",
    "calib_ori_offset_left.txt",
];

fn facts() -> DexcapRegistrationFacts {
    dexcap_registration()
}

impl Calibration {
    /// DexCap's default offsets (`default_offset/`).
    pub fn defaults() -> Calibration {
        let f = facts();
        Calibration {
            right: (f.right_offset.into(), f.right_ori_offset.into()),
            left: (f.left_offset.into(), f.left_ori_offset.into()),
            source: "DexCap default_offset",
        }
    }

    /// The recording's own offsets when all four calibration files are in `dir`, else the defaults.
    pub fn for_recording(dir: &Path) -> Result<Calibration, SourceError> {
        if !CALIBRATION_FILES.iter().all(|f| dir.join(f).is_file()) {
            return Ok(Calibration::defaults());
        }
        let v: Vec<DVec3> = CALIBRATION_FILES
            .iter()
            .map(|f| read_vector(&dir.join(f)))
            .collect::<Result<_, _>>()?;
        Ok(Calibration {
            right: (v[0], v[1]),
            left: (v[2], v[3]),
            source: "the recording's calib_*offset*.txt",
        })
    }
}

fn numbers(path: &Path) -> Result<Vec<f64>, SourceError> {
    let text = std::fs::read_to_string(path).map_err(SourceError::io(path))?;
    text.split_whitespace()
        .map(|t| {
            t.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| SourceError::format(path, format!("`{t}` is not a finite number")))
        })
        .collect()
}

fn read_vector(path: &Path) -> Result<DVec3, SourceError> {
    let v = numbers(path)?;
    if v.len() != 3 {
        return Err(SourceError::format(
            path,
            format!("{} numbers: expected 3", v.len()),
        ));
    }
    Ok(DVec3::new(v[0], v[1], v[2]))
}

/// The wrist orientation of a glove frame: row 0 of `<side>_hand_joint_ori.txt` (21 rows x y z w).
pub fn read_wrist_quaternion(path: &Path, frame: usize) -> Result<DQuat, SourceError> {
    let v = numbers(path)?;
    if v.len() != KEYPOINTS * 4 {
        return Err(SourceError::format(
            path,
            format!(
                "frame {frame}: {} numbers, expected 21 rows of a quaternion (x y z w)",
                v.len()
            ),
        ));
    }
    let q = DQuat::from_xyzw(v[0], v[1], v[2], v[3]);
    let n = q.length();
    if n.is_nan() || n <= 1e-6 {
        return Err(SourceError::format(
            path,
            format!("frame {frame}: the wrist quaternion (row 0) has zero length"),
        ));
    }
    Ok(q / n)
}

/// transforms3d's `euler2mat(ai, aj, ak)` with its default axes 'sxyz': `R_z(ak) R_y(aj) R_x(ai)`.
pub fn euler_sxyz(a: DVec3) -> DMat3 {
    DMat3::from_rotation_z(a.z) * DMat3::from_rotation_y(a.y) * DMat3::from_rotation_x(a.x)
}

/// The chest camera's pose for the cloud: `pose.txt @ between_cam`.
pub fn camera_to_world(pose: &DMat4) -> DMat4 {
    let between = DMat4::from_cols(
        glam::DVec4::new(1.0, 0.0, 0.0, 0.0),
        glam::DVec4::new(0.0, -1.0, 0.0, 0.0),
        glam::DVec4::new(0.0, 0.0, -1.0, 0.0),
        DVec3::from(facts().camera_translation).extend(1.0),
    );
    *pose * between
}

/// The affine map `p -> A p + b` that takes a glove joint relative to the glove's joint 0 into the T265
/// world: the visualizer's steps (`[dexcap.registration]`) with the hand's tracking-camera pose
/// (`pose_2.txt` left, `pose_3.txt` right) and the calibration.
pub fn glove_to_world(
    side: Side,
    wrist: DQuat,
    hand_pose: &DMat4,
    calibration: &Calibration,
) -> (DMat3, DVec3) {
    let f = facts();
    let (t_between, (offset, ori)) = match side {
        Side::Left => (f.left_translation, calibration.left),
        Side::Right => (f.right_translation, calibration.right),
    };
    let between = DMat4::from_translation(DVec3::from(t_between));
    let world = *hand_pose * between;
    let flip_z = DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0));
    let axes = DMat3::from_rotation_z(-std::f64::consts::FRAC_PI_2)
        * DMat3::from_rotation_x(std::f64::consts::FRAC_PI_2)
        * DMat3::from_rotation_y(-std::f64::consts::FRAC_PI_2);
    let local = euler_sxyz(ori) * axes * flip_z * DMat3::from_quat(wrist).transpose();
    let r = DMat3::from_mat4(world);
    (r * local, r * offset + world.w_axis.truncate())
}

/// Registers one glove frame's 21 joints (Rokoko order = MANO/MediaPipe order) into the T265 world.
pub fn register(raw: &Keypoints, map: &(DMat3, DVec3)) -> Keypoints {
    let origin = raw[0];
    raw.map(|p| map.0 * (p - origin) + map.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_sxyz_is_static_xyz() {
        // A static-frame x rotation first: the x axis stays put under R_x, then turns with z.
        let r = euler_sxyz(DVec3::new(0.3, 0.0, std::f64::consts::FRAC_PI_2));
        assert!((r * DVec3::X - DVec3::Y).length() < 1e-12);
    }

    #[test]
    fn registration_mirrors_the_glove_frame() {
        // The z flip makes the glove's left-handed frame right-handed: the map has determinant -1.
        let map = glove_to_world(
            Side::Right,
            DQuat::IDENTITY,
            &DMat4::IDENTITY,
            &Calibration::defaults(),
        );
        assert!((map.0.determinant() + 1.0).abs() < 1e-12);
        // With the identity poses the wrist lands at offset + between_cam_3's translation.
        let p = register(&[DVec3::ONE; KEYPOINTS], &map);
        assert!((p[0] - DVec3::new(0.0345, 0.0595 - 0.064, 0.136)).length() < 1e-12);
    }
}
