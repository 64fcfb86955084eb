//! Aria Digital Twin (ADT) sequences: the Optitrack body skeleton's hands (`Skeleton_<name>.json`) in the
//! Aria device frame of `aria_trajectory.csv`.
//!
//! Files read (facebookresearch/projectaria_tools@90f70ff, `AriaDigitalTwinSkeletonProvider.cpp` and the
//! ADT test sequence `data/gen1/aria_digital_twin_test_data/`):
//! - `Skeleton_<name>.json`: `{"dt_optitrack_minus_device_ns": {<device serial>: ns}, "frames": [{"markers":
//!   [[x, y, z] x 57], "joints": [[x, y, z] x 51], "timestamp_ns": ns}]}`, positions in metres in the ADT
//!   scene (Optitrack) frame. `timestamp_ns` is already on the Aria device clock: the provider looks frames
//!   up by device time, and the test sequence's skeleton times fall among its trajectory times;
//!   `dt_optitrack_minus_device_ns` (Optitrack time minus device time) is recorded in the metadata.
//! - `aria_trajectory.csv` beside it: `tracking_timestamp_us`, `tx/ty/tz_world_device`,
//!   `qx/qy/qz/qw_world_device` (T_world_device). The hands are moved into the device frame at each
//!   skeleton time (translation interpolated linearly, rotation by slerp); skeleton frames outside the
//!   trajectory's time range are left out. Without the file the hands stay in the scene frame.
//!
//! Joint names and order are projectaria_tools' `getJointLabels()` ([`JOINT_LABELS`]): each hand has a
//! wrist (`LHand`, `RHand`) and three joints per finger (`Thumb1-3` = CMC, MCP, IP; `Index1-3` etc. = MCP,
//! PIP, DIP) and no fingertip, so the DIP (thumb IP) bend is not observable. Frames where a hand's joints
//! are all zero or not finite have no hand. Depth and video are VRS files, which satdata does not decode:
//! ADT episodes have no point clouds.

use std::collections::BTreeMap;
use std::path::Path;

use glam::{DMat4, DQuat, DVec3};
use serde::Deserialize;

use super::hand_model::{FINGER_KEYPOINTS, KEYPOINTS, Keypoints, Side, WRIST};
use super::keypoints::{KeypointFrame, KeypointTrack};
use crate::sources::SourceError;

/// projectaria_tools' ADT skeleton joint labels, in the order of `joints` in `Skeleton_*.json`.
pub const JOINT_LABELS: [&str; 51] = [
    "Skeleton",
    "Ab",
    "Chest",
    "Neck",
    "Head",
    "LShoulder",
    "LUArm",
    "LFArm",
    "LHand",
    "LThumb1",
    "LThumb2",
    "LThumb3",
    "LIndex1",
    "LIndex2",
    "LIndex3",
    "LMiddle1",
    "LMiddle2",
    "LMiddle3",
    "LRing1",
    "LRing2",
    "LRing3",
    "LPinky1",
    "LPinky2",
    "LPinky3",
    "RShoulder",
    "RUArm",
    "RFArm",
    "RHand",
    "RThumb1",
    "RThumb2",
    "RThumb3",
    "RIndex1",
    "RIndex2",
    "RIndex3",
    "RMiddle1",
    "RMiddle2",
    "RMiddle3",
    "RRing1",
    "RRing2",
    "RRing3",
    "RPinky1",
    "RPinky2",
    "RPinky3",
    "LThigh",
    "LShin",
    "LFoot",
    "LToe",
    "RThigh",
    "RShin",
    "RFoot",
    "RToe",
];

/// The trajectory file beside a skeleton file.
pub const TRAJECTORY_FILE: &str = "aria_trajectory.csv";

/// True for an ADT skeleton file name (`Skeleton_<name>.json`).
pub fn is_skeleton_file(name: &str) -> bool {
    name.starts_with("Skeleton_") && name.ends_with(".json")
}

#[derive(Debug, Deserialize)]
struct SkeletonFile {
    #[serde(default)]
    dt_optitrack_minus_device_ns: BTreeMap<String, i64>,
    frames: Vec<SkeletonFrame>,
}

#[derive(Debug, Deserialize)]
struct SkeletonFrame {
    joints: Vec<[f64; 3]>,
    timestamp_ns: i64,
}

/// The joint index (in [`JOINT_LABELS`]) of each keypoint (MANO/MediaPipe order) of a hand; `None` for
/// the fingertips, which the skeleton does not have.
pub fn keypoint_joints(side: Side) -> [Option<usize>; KEYPOINTS] {
    let prefix = match side {
        Side::Left => 'L',
        Side::Right => 'R',
    };
    let find = |name: String| JOINT_LABELS.iter().position(|l| *l == name);
    let mut out = [None; KEYPOINTS];
    out[WRIST] = find(format!("{prefix}Hand"));
    // MANO finger order (index, middle, pinky, ring, thumb).
    for (fi, finger) in ["Index", "Middle", "Pinky", "Ring", "Thumb"]
        .iter()
        .enumerate()
    {
        for k in 0..3 {
            out[FINGER_KEYPOINTS[fi][k]] = find(format!("{prefix}{finger}{}", k + 1));
        }
    }
    out
}

/// A device pose at a time (ns).
type Pose = (i64, DVec3, DQuat);

fn read_trajectory(path: &Path) -> Result<Vec<Pose>, SourceError> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_path(path)
        .map_err(|e| SourceError::format(path, format!("not a readable CSV: {e}")))?;
    let header = reader
        .headers()
        .map_err(|e| SourceError::format(path, format!("no CSV header: {e}")))?
        .clone();
    let names = [
        "tracking_timestamp_us",
        "tx_world_device",
        "ty_world_device",
        "tz_world_device",
        "qx_world_device",
        "qy_world_device",
        "qz_world_device",
        "qw_world_device",
    ];
    let cols: Vec<usize> = names
        .iter()
        .map(|n| {
            header.iter().position(|h| h == *n).ok_or_else(|| {
                SourceError::format(
                    path,
                    format!("missing column `{n}` (ADT aria_trajectory.csv)"),
                )
            })
        })
        .collect::<Result<_, _>>()?;
    let mut out: Vec<Pose> = Vec::new();
    for (row, record) in reader.records().enumerate() {
        let record = record.map_err(|e| SourceError::format(path, format!("row {row}: {e}")))?;
        let mut v = [0.0; 8];
        for (k, &c) in cols.iter().enumerate() {
            let cell = record.get(c).unwrap_or("");
            v[k] = cell
                .trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    SourceError::format(
                        path,
                        format!(
                            "row {row}: `{}` = `{cell}` is not a finite number",
                            names[k]
                        ),
                    )
                })?;
        }
        let t = (v[0] * 1000.0).round() as i64;
        if out.last().is_some_and(|p| p.0 >= t) {
            return Err(SourceError::format(
                path,
                format!(
                    "row {row}: tracking_timestamp_us {} does not increase",
                    v[0]
                ),
            ));
        }
        let q = DQuat::from_xyzw(v[4], v[5], v[6], v[7]);
        if q.length().is_nan() || q.length() <= 1e-6 {
            return Err(SourceError::format(
                path,
                format!("row {row}: the device quaternion has zero length"),
            ));
        }
        out.push((t, DVec3::new(v[1], v[2], v[3]), q.normalize()));
    }
    Ok(out)
}

/// T_world_device at `t` (ns), interpolated; `None` outside the trajectory.
fn pose_at(trajectory: &[Pose], t: i64) -> Option<DMat4> {
    let i = trajectory.partition_point(|p| p.0 <= t);
    let (a, b) = match i {
        0 => return None,
        i if i == trajectory.len() => {
            let last = trajectory[i - 1];
            return (last.0 == t).then(|| DMat4::from_rotation_translation(last.2, last.1));
        }
        i => (trajectory[i - 1], trajectory[i]),
    };
    let s = (t - a.0) as f64 / (b.0 - a.0) as f64;
    Some(DMat4::from_rotation_translation(
        a.2.slerp(b.2, s),
        a.1.lerp(b.1, s),
    ))
}

/// Reads one ADT skeleton file (and `aria_trajectory.csv` beside it) into the two hands' keypoint tracks.
/// The fingertips, which the skeleton lacks, continue each finger's last bone (so that the geometry is
/// complete); the DIP (thumb IP) bend they imply is not written.
pub fn read_adt_skeleton(path: &Path) -> Result<Vec<KeypointTrack>, SourceError> {
    let text = std::fs::read_to_string(path).map_err(SourceError::io(path))?;
    let file: SkeletonFile = serde_json::from_str(&text).map_err(|e| {
        SourceError::format(
            path,
            format!(
                "not an ADT skeleton file ({{\"frames\": [{{\"joints\", \"timestamp_ns\"}}]}}): {e}"
            ),
        )
    })?;
    let trajectory_path = path.with_file_name(TRAJECTORY_FILE);
    let trajectory = if trajectory_path.is_file() {
        Some(read_trajectory(&trajectory_path)?)
    } else {
        None
    };
    let frame = if trajectory.is_some() {
        "Aria device frame (T_world_device of aria_trajectory.csv), m"
    } else {
        "ADT scene (Optitrack) frame: no aria_trajectory.csv beside the skeleton, m"
    };
    let mut tracks = KeypointTrack::both(frame);
    for t in tracks.iter_mut() {
        t.tips = false;
    }
    let mut outside = 0usize;
    let mut last = None;
    for (n, f) in file.frames.iter().enumerate() {
        if f.joints.len() != JOINT_LABELS.len() {
            return Err(SourceError::format(
                path,
                format!(
                    "frame {n}: {} joints, expected {} (projectaria_tools' ADT skeleton)",
                    f.joints.len(),
                    JOINT_LABELS.len()
                ),
            ));
        }
        if last.is_some_and(|t| t >= f.timestamp_ns) {
            return Err(SourceError::format(
                path,
                format!(
                    "frame {n}: timestamp_ns {} does not increase",
                    f.timestamp_ns
                ),
            ));
        }
        last = Some(f.timestamp_ns);
        let world_to_device = match &trajectory {
            Some(t) => match pose_at(t, f.timestamp_ns) {
                Some(p) => p.inverse(),
                None => {
                    outside += 1;
                    continue;
                }
            },
            None => DMat4::IDENTITY,
        };
        for t in tracks.iter_mut() {
            let map = keypoint_joints(t.side);
            let joints: Vec<DVec3> = map
                .iter()
                .flatten()
                .map(|&j| DVec3::from(f.joints[j]))
                .collect();
            if joints.iter().any(|p| !p.is_finite()) || joints.iter().all(|p| *p == DVec3::ZERO) {
                continue; // no hand in this frame
            }
            let mut points: Keypoints = [DVec3::ZERO; KEYPOINTS];
            for (k, j) in map.iter().enumerate() {
                if let Some(j) = j {
                    points[k] = world_to_device.transform_point3(DVec3::from(f.joints[*j]));
                }
            }
            for kp in FINGER_KEYPOINTS {
                points[kp[3]] = points[kp[2]] + (points[kp[2]] - points[kp[1]]);
            }
            t.frames.push(KeypointFrame {
                index: n,
                time: f.timestamp_ns as f64 * 1e-9,
                points,
            });
        }
    }
    for t in tracks.iter_mut() {
        if let Some(dt) = file.dt_optitrack_minus_device_ns.iter().next() {
            t.metadata.insert(
                "dt_optitrack_minus_device_ns".into(),
                format!("{} (device {})", dt.1, dt.0),
            );
        }
        t.metadata.insert(
            "dip".into(),
            "not observable: the ADT skeleton has no fingertips (no DIP / thumb IP channels)"
                .into(),
        );
        t.metadata.insert(
            "clouds".into(),
            "none: ADT depth is in VRS files, which satdata does not decode".into(),
        );
        if outside > 0 {
            t.metadata.insert(
                "frames_outside_trajectory".into(),
                format!("{outside} skeleton frames outside aria_trajectory.csv's time range were left out"),
            );
        }
    }
    Ok(tracks)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hands_map_onto_the_adt_labels() {
        let r = keypoint_joints(Side::Right);
        assert_eq!(r[WRIST], Some(27));
        assert_eq!(r[1], Some(28)); // thumb CMC = RThumb1
        assert_eq!(r[5], Some(31)); // index MCP = RIndex1
        assert_eq!(r[17], Some(40)); // pinky MCP = RPinky1
        assert_eq!(r[4], None); // no fingertips
        let l = keypoint_joints(Side::Left);
        assert_eq!((l[WRIST], l[13], l[19]), (Some(8), Some(18), Some(23)));
        assert_eq!(r.iter().flatten().count(), 16);
    }

    #[test]
    fn trajectory_interpolates_and_stops_at_its_ends() {
        let t = vec![
            (0, DVec3::ZERO, DQuat::IDENTITY),
            (10, DVec3::new(1.0, 0.0, 0.0), DQuat::from_rotation_z(1.0)),
        ];
        let p = pose_at(&t, 5).unwrap();
        assert!((p.w_axis.x - 0.5).abs() < 1e-12);
        assert!(pose_at(&t, -1).is_none() && pose_at(&t, 11).is_none());
        assert!(pose_at(&t, 10).is_some());
    }
}
