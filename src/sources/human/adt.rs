//! Aria Digital Twin (ADT) sequences: the Optitrack body skeleton's hands (`Skeleton_<name>.json`) in the
//! Aria device frame of `aria_trajectory.csv`.
//!
//! Files read (facebookresearch/projectaria_tools@90f70ff, `AriaDigitalTwinSkeletonProvider.cpp`, the ADT
//! data-format page, and the ADT test sequence `data/gen1/aria_digital_twin_test_data/`):
//! - `Skeleton_<name>.json`: `{"dt_optitrack_minus_device_ns": {<device serial>: ns}, "frames": [{"markers":
//!   [[x, y, z] x 57], "joints": [[x, y, z] x 51], "timestamp_ns": ns}]}`, positions in metres in the ADT
//!   scene (Optitrack) frame.
//! - `metadata.json` beside it (ADT 2.0) or one folder up (ADT 1.x subsequences), when present: only
//!   `gt_time_domain` and `serial`.
//! - `aria_trajectory.csv` beside it: `tracking_timestamp_us`, `tx/ty/tz_world_device`,
//!   `qx/qy/qz/qw_world_device` (T_world_device). The hands are moved into the device frame at each
//!   skeleton time (translation interpolated linearly, rotation by slerp); skeleton frames outside the
//!   trajectory's time range are left out. Without the file the hands stay in the scene frame.
//!
//! Time ([`SkeletonClock`]): `dt_optitrack_minus_device_ns` is Optitrack time minus device time, in
//! nanoseconds, so `t_device = t_optitrack - dt`. ADT's published ground truth is already on the device
//! capture clock (`gt_time_domain` = `DEVICE_CAPTURE`; the provider looks skeleton frames up by device time
//! with no shift, and the test sequence's 20 skeleton times, 87551.175-87551.334 s, lie inside its
//! trajectory's 87551.171-87551.338 s while its dt is 2138633.358 s), so there `timestamp_ns` is used as
//! is and dt is only recorded. A skeleton written on the Optitrack clock (no `gt_time_domain`, no frame
//! inside the trajectory's time range, and frames inside once dt is subtracted) is moved onto the device
//! clock by subtracting dt. Any other `gt_time_domain` is refused.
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

/// The sequence metadata file, beside a skeleton file (ADT 2.0) or one folder up (ADT 1.x).
pub const METADATA_FILE: &str = "metadata.json";

/// `metadata.json`'s `gt_time_domain` for ground truth on the Aria device capture clock.
pub const DEVICE_CAPTURE: &str = "DEVICE_CAPTURE";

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

#[derive(Debug, Default, Deserialize)]
struct Metadata {
    #[serde(default)]
    gt_time_domain: Option<String>,
    #[serde(default)]
    serial: Option<String>,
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

/// The clock of a skeleton file's `timestamp_ns`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkeletonClock {
    /// Already the Aria device capture clock (ADT's published ground truth): used as is.
    Device,
    /// The Optitrack clock: `t_device = timestamp_ns - dt_ns` (`dt_optitrack_minus_device_ns`).
    Optitrack {
        /// Optitrack time minus device time (ns).
        dt_ns: i64,
    },
}

impl SkeletonClock {
    /// A skeleton time (ns) on the device clock.
    pub fn to_device(self, t_ns: i64) -> i64 {
        match self {
            SkeletonClock::Device => t_ns,
            SkeletonClock::Optitrack { dt_ns } => t_ns.saturating_sub(dt_ns),
        }
    }
}

/// A `gt_time_domain` other than the device clock.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "gt_time_domain `{0}`: expected `{DEVICE_CAPTURE}` (ADT ground truth on the Aria device clock)"
)]
pub struct TimeDomainError(pub String);

/// Which clock the skeleton times are on: `gt_time_domain` from `metadata.json` when it has one
/// ([`DEVICE_CAPTURE`]: the device clock; anything else is refused), else the device clock unless no
/// skeleton time falls inside the trajectory's time range (`trajectory_ns`, first and last) and some do
/// once `dt_ns` is subtracted (then the Optitrack clock).
pub fn skeleton_clock(
    gt_time_domain: Option<&str>,
    times_ns: &[i64],
    dt_ns: Option<i64>,
    trajectory_ns: Option<(i64, i64)>,
) -> Result<SkeletonClock, TimeDomainError> {
    match gt_time_domain {
        Some(DEVICE_CAPTURE) => return Ok(SkeletonClock::Device),
        Some(other) => {
            return Err(TimeDomainError(other.to_string()));
        }
        None => {}
    }
    let (Some(dt_ns), Some((first, last))) = (dt_ns, trajectory_ns) else {
        return Ok(SkeletonClock::Device);
    };
    let inside = |shift: i64| {
        times_ns
            .iter()
            .filter(|&&t| (first..=last).contains(&t.saturating_sub(shift)))
            .count()
    };
    Ok(if inside(0) == 0 && inside(dt_ns) > 0 {
        SkeletonClock::Optitrack { dt_ns }
    } else {
        SkeletonClock::Device
    })
}

/// `metadata.json` beside the skeleton file or one folder up, if either is there.
fn read_metadata(path: &Path) -> Result<Option<(std::path::PathBuf, Metadata)>, SourceError> {
    let beside = path.with_file_name(METADATA_FILE);
    let up = path
        .parent()
        .and_then(Path::parent)
        .map(|d| d.join(METADATA_FILE));
    let Some(file) = [Some(beside), up]
        .into_iter()
        .flatten()
        .find(|p| p.is_file())
    else {
        return Ok(None);
    };
    let text = std::fs::read_to_string(&file).map_err(SourceError::io(&file))?;
    let meta: Metadata = serde_json::from_str(&text).map_err(|e| {
        SourceError::format(
            &file,
            format!("not an ADT metadata.json (`gt_time_domain`, `serial` strings): {e}"),
        )
    })?;
    Ok(Some((file, meta)))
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
    let metadata = read_metadata(path)?;
    let serial = metadata.as_ref().and_then(|m| m.1.serial.clone());
    // The device's offset: the metadata's serial, else the file's only entry.
    let dt = match &serial {
        Some(s) if file.dt_optitrack_minus_device_ns.contains_key(s) => {
            Some((s.clone(), file.dt_optitrack_minus_device_ns[s]))
        }
        _ if file.dt_optitrack_minus_device_ns.len() == 1 => file
            .dt_optitrack_minus_device_ns
            .iter()
            .next()
            .map(|(k, v)| (k.clone(), *v)),
        _ => None,
    };
    let times: Vec<i64> = file.frames.iter().map(|f| f.timestamp_ns).collect();
    let span = trajectory
        .as_ref()
        .and_then(|t| Some((t.first()?.0, t.last()?.0)));
    let domain = metadata
        .as_ref()
        .and_then(|m| m.1.gt_time_domain.as_deref());
    let clock = skeleton_clock(domain, &times, dt.as_ref().map(|d| d.1), span).map_err(|e| {
        let file = metadata.as_ref().map_or(path, |m| m.0.as_path());
        SourceError::format(
            file,
            format!("{e}; cannot place {} on the device clock", path.display()),
        )
    })?;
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
        let t_device = clock.to_device(f.timestamp_ns);
        let world_to_device = match &trajectory {
            Some(t) => match pose_at(t, t_device) {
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
                time: t_device as f64 * 1e-9,
                points,
            });
        }
    }
    for t in tracks.iter_mut() {
        if let Some((device, dt)) = &dt {
            t.metadata.insert(
                "dt_optitrack_minus_device_ns".into(),
                format!("{dt} (device {device})"),
            );
        }
        let how = match (clock, domain) {
            (SkeletonClock::Device, Some(_)) => {
                "device capture clock (metadata.json gt_time_domain DEVICE_CAPTURE): timestamp_ns used as is"
            }
            (SkeletonClock::Device, None) => {
                "device capture clock (ADT's published ground truth): timestamp_ns used as is"
            }
            (SkeletonClock::Optitrack { .. }, _) => {
                "Optitrack clock (no gt_time_domain; only timestamp_ns - dt_optitrack_minus_device_ns falls in aria_trajectory.csv): moved onto the device clock by subtracting dt"
            }
        };
        t.metadata.insert("skeleton_clock".into(), how.into());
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
    fn the_clock_follows_gt_time_domain_then_the_trajectory() {
        // projectaria_tools' ADT test sequence: skeleton 87551.175 s on, trajectory 87551.171-87551.338 s,
        // dt 2138633.358 s.
        let dt = 2_138_633_358_000_000;
        let span = Some((87_551_170_910_000, 87_551_337_550_000));
        let device = [87_551_175_181_659, 87_551_183_514_556];
        let c = skeleton_clock(Some(DEVICE_CAPTURE), &device, Some(dt), span).unwrap();
        assert_eq!(c, SkeletonClock::Device);
        assert_eq!(c.to_device(device[0]), device[0]);
        assert_eq!(
            skeleton_clock(None, &device, Some(dt), span),
            Ok(SkeletonClock::Device)
        );
        let optitrack = device.map(|t| t + dt);
        let c = skeleton_clock(None, &optitrack, Some(dt), span).unwrap();
        assert_eq!(c, SkeletonClock::Optitrack { dt_ns: dt });
        assert_eq!(c.to_device(optitrack[1]), device[1]);
        // Neither reading lands in the trajectory: the device clock, and the frames are left out later.
        assert_eq!(
            skeleton_clock(None, &[5], Some(dt), span),
            Ok(SkeletonClock::Device)
        );
        let err = skeleton_clock(Some("TIME_CODE"), &device, Some(dt), span)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("TIME_CODE") && err.contains(DEVICE_CAPTURE),
            "{err}"
        );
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
