//! The text log of the Quest hand-tracking-streamer app (UTF-8 CSV lines, Unity's left-handed axes):
//!
//! ```text
//! Right wrist:, x, y, z, qx, qy, qz, qw              wrist pose in the Unity world (m, quaternion)
//! Right landmarks:, x0, y0, z0, ..., x20, y20, z20   21 joints relative to the wrist pose (m)
//! Left wrist | f = 123 | t = 987654321:, ...         with the app's debug option: frame id, time (ns)
//! ```
//!
//! The landmarks are the OpenXR joints wrist, thumb metacarpal .. tip, then per finger proximal,
//! intermediate, distal, tip: the MANO-21 order. A landmarks line and the wrist line before it (same hand,
//! same frame id when ids are given) form one sample; keypoints are `M (p + R l)` with `M` the Unity-to-world
//! reflection ([`crate::retarget::frames::unity_to_world`]). Lines with other labels (head pose, controllers)
//! and blank or `#` lines are skipped. A sample whose landmarks are all zero or not finite is invalid.
//! Times come from `t = ...` (nanoseconds, shifted so the log starts at 0) or, for logs without them, from
//! the sample index and a given rate.

use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::{HandTrack, InputFormat, Recording, check_times};
use crate::retarget::frames::unity_to_world;
use crate::retarget::{Hand, KEYPOINTS, Keypoints, RetargetError};

/// A wrist pose as logged (Unity axes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WristPose {
    /// Position (m).
    pub position: [f64; 3],
    /// Rotation quaternion (x, y, z, w).
    pub rotation: [f64; 4],
}

/// One hand sample.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamerSample {
    /// Which hand.
    pub hand: Hand,
    /// Frame id from the debug header.
    pub frame: Option<u64>,
    /// Time from the debug header (ns).
    pub time_ns: Option<i64>,
    /// The wrist pose logged before the landmarks, when there was one.
    pub wrist: Option<WristPose>,
    /// Landmarks relative to the wrist (Unity axes, m).
    pub landmarks: Keypoints,
    /// 1-based line of the landmarks.
    pub line: usize,
}

impl StreamerSample {
    /// Keypoints in the world frame (`None` for an invalid sample).
    pub fn keypoints(&self) -> Option<Keypoints> {
        let all_zero = self.landmarks.iter().flatten().all(|&v| v == 0.0);
        if all_zero || self.landmarks.iter().flatten().any(|v| !v.is_finite()) {
            return None;
        }
        let (p, r) = match &self.wrist {
            Some(w) => (
                Vector3::from(w.position),
                UnitQuaternion::from_quaternion(Quaternion::new(
                    w.rotation[3],
                    w.rotation[0],
                    w.rotation[1],
                    w.rotation[2],
                )),
            ),
            None => (Vector3::zeros(), UnitQuaternion::identity()),
        };
        let m = unity_to_world();
        let mut out = [[0.0; 3]; KEYPOINTS];
        for (o, l) in out.iter_mut().zip(&self.landmarks) {
            let w = m * (p + r * Vector3::from(*l));
            *o = [w.x, w.y, w.z];
        }
        Some(out)
    }
}

/// A parsed log.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamerLog {
    /// Samples in file order.
    pub samples: Vec<StreamerSample>,
    /// Lines with other labels that were skipped.
    pub skipped_lines: usize,
}

/// Reads a log file.
pub fn read(path: &Path) -> Result<StreamerLog, RetargetError> {
    let text = crate::limits::read_text(path).map_err(RetargetError::io(path))?;
    parse(&text, path)
}

enum Kind {
    Wrist,
    Landmarks,
}

/// Parses log text; `path` names the file in errors.
pub fn parse(text: &str, path: &Path) -> Result<StreamerLog, RetargetError> {
    let mut samples = Vec::new();
    let mut skipped = 0;
    let mut wrists: [Option<(Option<u64>, WristPose)>; 2] = [None, None];
    for (n, line) in text.lines().enumerate() {
        let line_no = n + 1;
        let bad = |m: String| RetargetError::input(path, format!("line {line_no}: {m}"));
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let Some((label, values)) = line.split_once(':') else {
            skipped += 1;
            continue;
        };
        let mut parts = label.split('|').map(str::trim);
        let head = parts.next().unwrap_or("").to_ascii_lowercase();
        let (hand, kind) = match head.split_whitespace().collect::<Vec<_>>().as_slice() {
            ["right", "wrist"] => (Hand::Right, Kind::Wrist),
            ["left", "wrist"] => (Hand::Left, Kind::Wrist),
            ["right", "landmarks"] => (Hand::Right, Kind::Landmarks),
            ["left", "landmarks"] => (Hand::Left, Kind::Landmarks),
            _ => {
                skipped += 1;
                continue;
            }
        };
        let mut frame = None;
        let mut time_ns = None;
        for part in parts {
            let Some((key, value)) = part.split_once('=') else {
                return Err(bad(format!(
                    "label field `{part}`: expected `f = N` or `t = N`"
                )));
            };
            let value = value.trim();
            match key.trim() {
                "f" => {
                    frame =
                        Some(value.parse::<u64>().map_err(|_| {
                            bad(format!("frame id `{value}` is not a whole number"))
                        })?)
                }
                "t" => {
                    time_ns = Some(value.parse::<i64>().map_err(|_| {
                        bad(format!(
                            "time `{value}` is not a whole number of nanoseconds"
                        ))
                    })?)
                }
                other => {
                    return Err(bad(format!(
                        "unknown label field `{other}` (expected f or t)"
                    )));
                }
            }
        }
        let numbers: Vec<f64> = values
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<f64>()
                    .map_err(|_| bad(format!("`{s}` is not a number")))
            })
            .collect::<Result<_, _>>()?;
        let slot = match hand {
            Hand::Left => 0,
            Hand::Right => 1,
        };
        match kind {
            Kind::Wrist => {
                if numbers.len() != 7 {
                    return Err(bad(format!(
                        "{hand} wrist has {} numbers, expected 7 (x, y, z, qx, qy, qz, qw)",
                        numbers.len()
                    )));
                }
                wrists[slot] = Some((
                    frame,
                    WristPose {
                        position: [numbers[0], numbers[1], numbers[2]],
                        rotation: [numbers[3], numbers[4], numbers[5], numbers[6]],
                    },
                ));
            }
            Kind::Landmarks => {
                if numbers.len() != 3 * KEYPOINTS {
                    return Err(bad(format!(
                        "{hand} landmarks have {} numbers, expected {} (21 joints x 3)",
                        numbers.len(),
                        3 * KEYPOINTS
                    )));
                }
                let mut landmarks = [[0.0; 3]; KEYPOINTS];
                for (l, c) in landmarks.iter_mut().zip(numbers.chunks_exact(3)) {
                    *l = [c[0], c[1], c[2]];
                }
                let wrist = match wrists[slot].take() {
                    Some((f, w)) if f == frame => Some(w),
                    _ => None,
                };
                samples.push(StreamerSample {
                    hand,
                    frame,
                    time_ns,
                    wrist,
                    landmarks,
                    line: line_no,
                });
            }
        }
    }
    Ok(StreamerLog {
        samples,
        skipped_lines: skipped,
    })
}

impl StreamerLog {
    /// Per hand, the samples' keypoints and times (from `t = ...`, else `rate`).
    pub fn to_recording(&self, path: &Path, rate: Option<f64>) -> Result<Recording, RetargetError> {
        let timed = self.samples.iter().filter(|s| s.time_ns.is_some()).count();
        if timed != 0 && timed != self.samples.len() {
            let first = self
                .samples
                .iter()
                .find(|s| s.time_ns.is_none())
                .map_or(0, |s| s.line);
            return Err(RetargetError::input(
                path,
                format!(
                    "line {first}: landmarks without `t = ...` in a log whose other lines have times"
                ),
            ));
        }
        let t0 = self.samples.iter().filter_map(|s| s.time_ns).min();
        if t0.is_none() && rate.is_none() && !self.samples.is_empty() {
            return Err(RetargetError::NoRate {
                path: path.to_path_buf(),
                what: "the log has no timestamps (labels without `| t = ...`)",
            });
        }
        if let Some(r) = rate
            && !(r > 0.0 && r.is_finite())
        {
            return Err(RetargetError::input(
                path,
                format!("rate {r} Hz must be positive"),
            ));
        }
        let mut hands = Vec::new();
        for hand in [Hand::Left, Hand::Right] {
            let mine: Vec<&StreamerSample> =
                self.samples.iter().filter(|s| s.hand == hand).collect();
            if mine.is_empty() {
                continue;
            }
            let timestamps: Vec<f64> = match t0 {
                Some(t0) => mine
                    .iter()
                    .map(|s| (s.time_ns.unwrap_or(t0) - t0) as f64 * 1e-9)
                    .collect(),
                None => {
                    let r = rate.unwrap_or(1.0);
                    (0..mine.len()).map(|k| k as f64 / r).collect()
                }
            };
            check_times(path, &format!("{hand} hand"), &timestamps)?;
            hands.push(HandTrack {
                hand,
                timestamps,
                keypoints: mine.iter().map(|s| s.keypoints()).collect(),
            });
        }
        Ok(Recording {
            path: path.to_path_buf(),
            format: InputFormat::Streamer,
            hands,
        })
    }
}

fn label(hand: Hand, kind: &str, frame: Option<u64>, time_ns: Option<i64>) -> String {
    let side = match hand {
        Hand::Left => "Left",
        Hand::Right => "Right",
    };
    let mut s = format!("{side} {kind}");
    if let Some(f) = frame {
        s.push_str(&format!(" | f = {f}"));
    }
    if let Some(t) = time_ns {
        s.push_str(&format!(" | t = {t}"));
    }
    s
}

/// A wrist line as the app writes it (position with 4 decimals, quaternion with 3).
pub fn wrist_line(
    hand: Hand,
    frame: Option<u64>,
    time_ns: Option<i64>,
    wrist: &WristPose,
) -> String {
    let p = wrist.position;
    let q = wrist.rotation;
    format!(
        "{}:, {:.4}, {:.4}, {:.4}, {:.3}, {:.3}, {:.3}, {:.3}",
        label(hand, "wrist", frame, time_ns),
        p[0],
        p[1],
        p[2],
        q[0],
        q[1],
        q[2],
        q[3]
    )
}

/// A landmarks line as the app writes it (4 decimals).
pub fn landmarks_line(
    hand: Hand,
    frame: Option<u64>,
    time_ns: Option<i64>,
    landmarks: &Keypoints,
) -> String {
    let mut s = format!("{}:", label(hand, "landmarks", frame, time_ns));
    for l in landmarks {
        for v in l {
            s.push_str(&format!(", {v:.4}"));
        }
    }
    s
}
