//! 21 hand keypoints per frame: Aria MPS `hand_tracking_results` CSV (v1, v2), Ego-Exo4D 3D hand
//! annotation JSON, NumPy arrays (T, 21, 3), and DexCap raw frames. Every reader returns the points in
//! MANO/MediaPipe order (see [`super::hand_model`]) in the frame the format documents; joint angles are
//! then computed geometrically by [`super::hand_model::HandSkeleton::angles_from_keypoints`].
//!
//! Frames:
//! - **Aria MPS**: the Aria device frame, metres; timestamps in microseconds on the device clock. Rows
//!   whose `{left,right}_tracking_confidence` is below the threshold (MPS writes -1 for an invalid hand)
//!   have no hand. Landmarks 0-4 are the fingertips (thumb..pinky), 5 the wrist, 6-7 thumb intermediate
//!   and distal, 8-19 proximal/intermediate/distal of index, middle, ring, pinky, 20 the palm centre.
//!   MPS has no thumb CMC landmark: it is placed from the palm (see
//!   [`super::hand_model::HandSkeleton::estimate_thumb_cmc`]).
//! - **Ego-Exo4D**: the take's world frame, metres; keys are frame numbers (30 fps by default); each
//!   frame's `annotation3D` holds `{left,right}_{wrist,thumb_1..4,index_1..4,middle_1..4,ring_1..4,pinky_1..4}`
//!   (1 = base joint, 4 = tip) as `{x, y, z}`. A hand with any of its 21 points missing is absent in that frame.
//! - **npy**: `(T, 21, 3)` in MANO/MediaPipe order, metres, in the user's frame; a frame that is all NaN
//!   has no hand; times from `<stem>.timestamps.npy` (T,) when present, else frame / --rate.
//! - **DexCap**: `frame_<N>/{left,right}_hand_joint.txt` (21 x 3, Rokoko order: hand, then thumb, index,
//!   middle, ring, little x proximal, medial, distal, tip, which is the MediaPipe order), as recorded.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::DVec3;

use super::hand_model::{HandSkeleton, KEYPOINTS, Keypoints, Side, THUMB_CMC};
use crate::sources::SourceError;
use crate::sources::npy::read_npy;

/// One frame of keypoints.
#[derive(Debug, Clone, PartialEq)]
pub struct KeypointFrame {
    /// Frame number (row) in the source.
    pub index: usize,
    /// Seconds.
    pub time: f64,
    /// The 21 points.
    pub points: Keypoints,
}

/// The keypoint frames of one hand.
#[derive(Debug, Clone, PartialEq)]
pub struct KeypointTrack {
    /// The hand.
    pub side: Side,
    /// Frames with a hand, in time order.
    pub frames: Vec<KeypointFrame>,
    /// Facts for the episode metadata.
    pub metadata: BTreeMap<String, String>,
    /// Whether the fingertips are observed (false: the DIP / thumb IP bend is not written).
    pub tips: bool,
}

impl KeypointTrack {
    /// An empty track of one hand whose points are in `frame` (recorded as the episode's `frame` fact).
    pub fn new(side: Side, frame: &str) -> KeypointTrack {
        KeypointTrack {
            side,
            frames: Vec::new(),
            metadata: BTreeMap::from([("frame".to_string(), frame.to_string())]),
            tips: true,
        }
    }

    /// Empty tracks of both hands (right first) in `frame`.
    pub fn both(frame: &str) -> Vec<KeypointTrack> {
        Side::BOTH
            .iter()
            .map(|&side| KeypointTrack::new(side, frame))
            .collect()
    }
}

/// Aria landmark index of each MANO/MediaPipe keypoint (`None`: the thumb CMC, which MPS lacks).
pub const ARIA_TO_MEDIAPIPE: [Option<usize>; KEYPOINTS] = [
    Some(5),
    None,
    Some(6),
    Some(7),
    Some(0),
    Some(8),
    Some(9),
    Some(10),
    Some(1),
    Some(11),
    Some(12),
    Some(13),
    Some(2),
    Some(14),
    Some(15),
    Some(16),
    Some(3),
    Some(17),
    Some(18),
    Some(19),
    Some(4),
];

fn column(header: &csv::StringRecord, name: &str) -> Option<usize> {
    header.iter().position(|h| h == name)
}

fn is_aria_column(name: &str) -> bool {
    if name == "tracking_timestamp_us" {
        return true;
    }
    for s in ["left", "right"] {
        if name == format!("{s}_tracking_confidence") {
            return true;
        }
        for a in ["tx", "ty", "tz"] {
            for i in 0..21 {
                if name == format!("{a}_{s}_landmark_{i}_device") {
                    return true;
                }
            }
            if name == format!("{a}_{s}_device_wrist") {
                return true;
            }
        }
        for a in ["qx", "qy", "qz", "qw"] {
            if name == format!("{a}_{s}_device_wrist") {
                return true;
            }
        }
        for a in ["nx", "ny", "nz"] {
            for part in ["palm", "wrist"] {
                if name == format!("{a}_{s}_{part}_device") {
                    return true;
                }
            }
        }
    }
    false
}

/// Reads an Aria MPS `hand_tracking_results.csv` (v1 or v2).
pub fn read_aria_csv(
    path: &Path,
    min_confidence: f64,
    skeleton: &HandSkeleton,
) -> Result<Vec<KeypointTrack>, SourceError> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_path(path)
        .map_err(|e| SourceError::format(path, format!("not a readable CSV: {e}")))?;
    let header = reader
        .headers()
        .map_err(|e| SourceError::format(path, format!("no CSV header: {e}")))?
        .clone();
    if column(&header, "tx_left_landmark_0_device").is_none()
        && column(&header, "tx_left_wrist_device").is_some()
    {
        return Err(SourceError::format(
            path,
            "this is an MPS wrist_and_palm_poses.csv (wrist and palm only): use hand_tracking_results.csv, which has the 21 landmarks",
        ));
    }
    if let Some(h) = header.iter().find(|h| !is_aria_column(h)) {
        return Err(SourceError::format(
            path,
            format!("unknown column `{h}`: expected Aria MPS hand_tracking_results v1 or v2"),
        ));
    }
    let need = |name: &str| {
        column(&header, name).ok_or_else(|| {
            SourceError::format(
                path,
                format!("missing column `{name}` (Aria MPS hand_tracking_results v1/v2)"),
            )
        })
    };
    let t_col = need("tracking_timestamp_us")?;
    let mut cols = Vec::new();
    for side in Side::BOTH {
        let s = side.as_str();
        let conf = need(&format!("{s}_tracking_confidence"))?;
        let mut lm = Vec::with_capacity(21);
        for i in 0..21 {
            lm.push([
                need(&format!("tx_{s}_landmark_{i}_device"))?,
                need(&format!("ty_{s}_landmark_{i}_device"))?,
                need(&format!("tz_{s}_landmark_{i}_device"))?,
            ]);
        }
        cols.push((side, conf, lm));
    }
    let version = if column(&header, "nx_left_palm_device").is_some() {
        "v2"
    } else {
        "v1"
    };
    let mut tracks = KeypointTrack::both("Aria device frame (m)");
    for t in tracks.iter_mut() {
        t.metadata
            .insert("aria_mps_format".to_string(), version.to_string());
        t.metadata.insert(
            "thumb_cmc".to_string(),
            "estimated from the palm (MPS has no thumb CMC landmark)".to_string(),
        );
    }
    for (row, record) in reader.records().enumerate() {
        let record = record.map_err(|e| SourceError::format(path, format!("frame {row}: {e}")))?;
        let num = |c: usize, what: &str| -> Result<f64, SourceError> {
            let text = record.get(c).unwrap_or("");
            let v: f64 = text.trim().parse().map_err(|_| {
                SourceError::format(
                    path,
                    format!("frame {row}: `{what}` is {text:?}, not a number"),
                )
            })?;
            Ok(v)
        };
        let t_us = num(t_col, "tracking_timestamp_us")?;
        if !t_us.is_finite() {
            return Err(SourceError::format(
                path,
                format!("frame {row}: the timestamp is not finite"),
            ));
        }
        for (track, (side, conf_col, lm)) in tracks.iter_mut().zip(&cols) {
            let conf = num(*conf_col, &header[*conf_col])?;
            if conf.is_nan() || conf < min_confidence {
                continue;
            }
            let mut aria = [DVec3::ZERO; 21];
            for (i, c) in lm.iter().enumerate() {
                let p = DVec3::new(
                    num(c[0], &header[c[0]])?,
                    num(c[1], &header[c[1]])?,
                    num(c[2], &header[c[2]])?,
                );
                if !p.is_finite() {
                    return Err(SourceError::format(
                        path,
                        format!("frame {row}: {} landmark {i} is not finite", side.as_str()),
                    ));
                }
                aria[i] = p;
            }
            let mut points = [DVec3::ZERO; KEYPOINTS];
            for (k, a) in ARIA_TO_MEDIAPIPE.iter().enumerate() {
                if let Some(a) = a {
                    points[k] = aria[*a];
                }
            }
            points[THUMB_CMC] = skeleton.estimate_thumb_cmc(&points, *side).map_err(|e| {
                SourceError::format(path, format!("frame {row}: {} hand: {e}", side.as_str()))
            })?;
            track.frames.push(KeypointFrame {
                index: row,
                time: t_us * 1e-6,
                points,
            });
        }
    }
    Ok(tracks)
}

/// The Ego-Exo4D name of keypoint `k` (without the side prefix).
pub fn egoexo_part(k: usize) -> String {
    if k == 0 {
        return "wrist".into();
    }
    let finger = ["thumb", "index", "middle", "ring", "pinky"][(k - 1) / 4];
    format!("{finger}_{}", (k - 1) % 4 + 1)
}

/// Reads an Ego-Exo4D hand annotation JSON (`annotations/ego_pose/<split>/hand/annotation/<take>.json`).
pub fn read_egoexo_json(path: &Path, rate: f64) -> Result<Vec<KeypointTrack>, SourceError> {
    let text = crate::limits::read_text(path).map_err(SourceError::io(path))?;
    let root: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| SourceError::format(path, format!("not JSON: {e}")))?;
    let frames = root
        .as_object()
        .ok_or_else(|| SourceError::format(path, "expected an object keyed by frame number"))?;
    let names: Vec<String> = (0..KEYPOINTS).map(egoexo_part).collect();
    let mut parsed: Vec<(usize, &serde_json::Value)> = Vec::with_capacity(frames.len());
    for (key, v) in frames {
        let n: usize = key
            .parse()
            .map_err(|_| SourceError::format(path, format!("key `{key}` is not a frame number")))?;
        parsed.push((n, v));
    }
    parsed.sort_by_key(|(n, _)| *n);
    let mut tracks = KeypointTrack::both("Ego-Exo4D take world frame (m)");
    for (n, v) in parsed {
        let ann = match v {
            serde_json::Value::Array(a) => a.first(),
            serde_json::Value::Object(_) => Some(v),
            _ => None,
        };
        let Some(points3d) = ann.and_then(|a| a.get("annotation3D")) else {
            // Frames without a 3D annotation have no hand.
            continue;
        };
        let points3d = points3d.as_object().ok_or_else(|| {
            SourceError::format(path, format!("frame {n}: `annotation3D` is not an object"))
        })?;
        let mut found: [[Option<DVec3>; KEYPOINTS]; 2] = [[None; KEYPOINTS]; 2];
        for (part, p) in points3d {
            let lower = part.to_lowercase();
            let (side_idx, rest) = if let Some(r) = lower.strip_prefix("right_") {
                (0, r)
            } else if let Some(r) = lower.strip_prefix("left_") {
                (1, r)
            } else {
                return Err(SourceError::format(
                    path,
                    format!(
                        "frame {n}: unknown keypoint `{part}`: expected {{left,right}}_{{wrist,thumb_1..4,index_1..4,middle_1..4,ring_1..4,pinky_1..4}}"
                    ),
                ));
            };
            let Some(k) = names.iter().position(|nm| nm == rest) else {
                return Err(SourceError::format(
                    path,
                    format!(
                        "frame {n}: unknown keypoint `{part}`: expected {{left,right}}_{{wrist,thumb_1..4,index_1..4,middle_1..4,ring_1..4,pinky_1..4}}"
                    ),
                ));
            };
            let coord = |c: &str| -> Result<f64, SourceError> {
                p.get(c).and_then(|x| x.as_f64()).ok_or_else(|| {
                    SourceError::format(path, format!("frame {n}: `{part}` has no number `{c}`"))
                })
            };
            let q = DVec3::new(coord("x")?, coord("y")?, coord("z")?);
            if !q.is_finite() {
                return Err(SourceError::format(
                    path,
                    format!("frame {n}: `{part}` is not finite"),
                ));
            }
            found[side_idx][k] = Some(q);
        }
        for (track, f) in tracks.iter_mut().zip(found) {
            if f.iter().all(|p| p.is_some()) {
                track.frames.push(KeypointFrame {
                    index: n,
                    time: n as f64 / rate,
                    points: f.map(|p| p.unwrap_or_default()),
                });
            }
        }
    }
    Ok(tracks)
}

/// Reads keypoints `(T, 21, 3)` from a `.npy` file (see the module docs for times and missing frames).
pub fn read_keypoints_npy(
    path: &Path,
    side: Side,
    rate: f64,
) -> Result<KeypointTrack, SourceError> {
    let a = read_npy(path)?;
    if a.shape.len() != 3 || a.shape[1] != KEYPOINTS || a.shape[2] != 3 {
        return Err(SourceError::format(
            path,
            format!(
                "shape {:?}, expected (T, 21, 3): 21 keypoints in MANO/MediaPipe order",
                a.shape
            ),
        ));
    }
    let t = a.shape[0];
    let ts_path = timestamps_path(path);
    let times: Vec<f64> = if ts_path.is_file() {
        let ts = read_npy(&ts_path)?;
        if ts.shape != [t] {
            return Err(SourceError::format(
                &ts_path,
                format!(
                    "shape {:?}, expected ({t},): one time per keypoint frame",
                    ts.shape
                ),
            ));
        }
        ts.values
    } else {
        (0..t).map(|f| f as f64 / rate).collect()
    };
    let mut frames = Vec::new();
    for (f, (v, &time)) in a.values.chunks_exact(63).zip(&times).enumerate() {
        if v.iter().all(|x| x.is_nan()) {
            continue;
        }
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(SourceError::format(
                path,
                format!(
                    "frame {f}: keypoint {} coordinate {} is {} (a frame without a hand is all NaN)",
                    i / 3,
                    i % 3,
                    v[i]
                ),
            ));
        }
        frames.push(KeypointFrame {
            index: f,
            time,
            points: std::array::from_fn(|k| DVec3::new(v[k * 3], v[k * 3 + 1], v[k * 3 + 2])),
        });
    }
    Ok(KeypointTrack {
        frames,
        ..KeypointTrack::new(side, "as recorded (m)")
    })
}

/// `<stem>.timestamps.npy` beside a keypoint file.
pub fn timestamps_path(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    path.with_file_name(format!("{stem}.timestamps.npy"))
}

/// Reads a DexCap `{left,right}_hand_joint.txt` (21 rows of x y z).
pub fn read_dexcap_joints(path: &Path, frame: usize) -> Result<Keypoints, SourceError> {
    let text = crate::limits::read_text(path).map_err(SourceError::io(path))?;
    let rows: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    if rows.len() != KEYPOINTS {
        return Err(SourceError::format(
            path,
            format!(
                "frame {frame}: {} rows, expected 21 (x y z per joint)",
                rows.len()
            ),
        ));
    }
    let mut points = [DVec3::ZERO; KEYPOINTS];
    for (k, row) in rows.iter().enumerate() {
        let v: Vec<f64> = row
            .split_whitespace()
            .map(|t| t.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| SourceError::format(path, format!("frame {frame}, joint {k}: {e}")))?;
        if v.len() != 3 || v.iter().any(|x| !x.is_finite()) {
            return Err(SourceError::format(
                path,
                format!("frame {frame}, joint {k}: expected 3 finite numbers, found {row:?}"),
            ));
        }
        points[k] = DVec3::new(v[0], v[1], v[2]);
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn egoexo_names_follow_mediapipe_order() {
        assert_eq!(egoexo_part(0), "wrist");
        assert_eq!(egoexo_part(1), "thumb_1");
        assert_eq!(egoexo_part(8), "index_4");
        assert_eq!(egoexo_part(20), "pinky_4");
    }

    #[test]
    fn aria_map_is_a_permutation_without_the_cmc() {
        let mut used: Vec<usize> = ARIA_TO_MEDIAPIPE.iter().flatten().copied().collect();
        used.sort();
        assert_eq!(used, (0..20).collect::<Vec<_>>());
        assert_eq!(ARIA_TO_MEDIAPIPE[THUMB_CMC], None);
    }
}
