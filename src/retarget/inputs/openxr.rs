//! satdata's OpenXR hand-tracking recording (`.xrhands`, version 1), little-endian:
//!
//! ```text
//! magic        8 bytes   "SATXRH01"
//! header_len   u32       length of the JSON header that follows
//! header       UTF-8 JSON {"format": "satdata-openxr-hands", "version": 1, "joints": 26,
//!                          "hands": ["left", "right"], "space": "stage", "device": "..."}
//! frames, until the end of the file, each:
//!   time       f64       seconds (strictly increasing)
//!   per hand, in header order:
//!     hand_flags  u32    bit 0: the hand tracker was active (XrHandJointLocationsEXT.isActive)
//!     26 joints in XrHandJointEXT order (palm, wrist, thumb metacarpal .. tip, index metacarpal .. tip,
//!     middle, ring, little), each 36 bytes:
//!       position     3 x f32   metres, in the OpenXR space named by "space"
//!       orientation  4 x f32   quaternion x, y, z, w (joint -Z along the bone toward the tip, +Y dorsal)
//!       radius       f32       metres
//!       flags        u32       XrSpaceLocationFlags: 1 orientation valid, 2 position valid,
//!                              4 orientation tracked, 8 position tracked
//! ```
//!
//! A hand's frame is valid for retargeting when the hand is active and the 21 keypoint joints (all but the
//! palm and the four finger metacarpals) have a valid, finite position.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{HandTrack, InputFormat, Recording, check_times};
use crate::retarget::frames::openxr_to_world;
use crate::retarget::{Hand, KEYPOINTS, Keypoints, RetargetError};

/// The file's first 8 bytes.
pub const MAGIC: &[u8; 8] = b"SATXRH01";
/// Joints per hand (XR_HAND_JOINT_COUNT_EXT).
pub const JOINTS: usize = 26;
/// Bytes per joint record.
pub const JOINT_BYTES: usize = 36;
/// `hand_flags` bit: the hand was tracked.
pub const HAND_ACTIVE: u32 = 1;
/// XrSpaceLocationFlags: orientation valid.
pub const ORIENTATION_VALID: u32 = 0x1;
/// XrSpaceLocationFlags: position valid.
pub const POSITION_VALID: u32 = 0x2;
/// XrSpaceLocationFlags: orientation tracked.
pub const ORIENTATION_TRACKED: u32 = 0x4;
/// XrSpaceLocationFlags: position tracked.
pub const POSITION_TRACKED: u32 = 0x8;
/// All four location flags.
pub const ALL_VALID: u32 =
    ORIENTATION_VALID | POSITION_VALID | ORIENTATION_TRACKED | POSITION_TRACKED;

/// XrHandJointEXT names.
pub const JOINT_NAMES: [&str; JOINTS] = [
    "palm",
    "wrist",
    "thumb_metacarpal",
    "thumb_proximal",
    "thumb_distal",
    "thumb_tip",
    "index_metacarpal",
    "index_proximal",
    "index_intermediate",
    "index_distal",
    "index_tip",
    "middle_metacarpal",
    "middle_proximal",
    "middle_intermediate",
    "middle_distal",
    "middle_tip",
    "ring_metacarpal",
    "ring_proximal",
    "ring_intermediate",
    "ring_distal",
    "ring_tip",
    "little_metacarpal",
    "little_proximal",
    "little_intermediate",
    "little_distal",
    "little_tip",
];

/// The XrHandJointEXT index of each MANO-21 keypoint (wrist, thumb metacarpal..tip, then per finger
/// proximal, intermediate, distal, tip).
pub const KEYPOINT_JOINTS: [usize; KEYPOINTS] = [
    1, 2, 3, 4, 5, 7, 8, 9, 10, 12, 13, 14, 15, 17, 18, 19, 20, 22, 23, 24, 25,
];

/// The JSON header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Always `satdata-openxr-hands`.
    pub format: String,
    /// Format version (1).
    pub version: u32,
    /// Joints per hand (26).
    pub joints: usize,
    /// The hands recorded in each frame, in order.
    pub hands: Vec<Hand>,
    /// The OpenXR reference space of the positions (`stage`, `local`, ...).
    pub space: String,
    /// The recording device, free text.
    #[serde(default)]
    pub device: String,
}

impl Header {
    /// A version-1 header for `hands`.
    pub fn new(hands: Vec<Hand>, space: &str, device: &str) -> Header {
        Header {
            format: "satdata-openxr-hands".into(),
            version: 1,
            joints: JOINTS,
            hands,
            space: space.into(),
            device: device.into(),
        }
    }
}

/// One joint's location.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointLocation {
    /// Position (m, OpenXR axes).
    pub position: [f32; 3],
    /// Orientation quaternion (x, y, z, w).
    pub orientation: [f32; 4],
    /// Joint radius (m).
    pub radius: f32,
    /// XrSpaceLocationFlags.
    pub flags: u32,
}

/// One hand in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct HandPose {
    /// `hand_flags` (bit 0: active).
    pub flags: u32,
    /// The 26 joints.
    pub joints: [JointLocation; JOINTS],
}

impl HandPose {
    /// An inactive hand (all zeros).
    pub fn inactive() -> HandPose {
        HandPose {
            flags: 0,
            joints: [JointLocation::default(); JOINTS],
        }
    }

    /// The 21 keypoints in the world frame, if the hand is active and all of them have valid positions.
    pub fn keypoints(&self) -> Option<Keypoints> {
        if self.flags & HAND_ACTIVE == 0 {
            return None;
        }
        let m = openxr_to_world();
        let mut out = [[0.0; 3]; KEYPOINTS];
        for (o, &j) in out.iter_mut().zip(&KEYPOINT_JOINTS) {
            let joint = &self.joints[j];
            let p = joint.position.map(f64::from);
            if joint.flags & POSITION_VALID == 0 || p.iter().any(|v| !v.is_finite()) {
                return None;
            }
            let w = m * nalgebra::Vector3::new(p[0], p[1], p[2]);
            *o = [w.x, w.y, w.z];
        }
        Some(out)
    }
}

/// One frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Seconds.
    pub time: f64,
    /// The hands, in header order.
    pub hands: Vec<HandPose>,
}

/// A whole `.xrhands` file.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenXrRecording {
    /// The header.
    pub header: Header,
    /// The frames.
    pub frames: Vec<Frame>,
}

/// Reads an `.xrhands` file.
pub fn read(path: &Path) -> Result<OpenXrRecording, RetargetError> {
    let bytes = crate::limits::read_file(path).map_err(RetargetError::io(path))?;
    parse(&bytes, path)
}

/// Parses `.xrhands` bytes; `path` names the file in errors.
pub fn parse(bytes: &[u8], path: &Path) -> Result<OpenXrRecording, RetargetError> {
    let bad = |m: String| RetargetError::input(path, m);
    if bytes.len() < 12 || &bytes[..8] != MAGIC {
        return Err(bad(format!(
            "not a satdata OpenXR hand recording (expected the magic bytes {:?})",
            String::from_utf8_lossy(MAGIC)
        )));
    }
    let header_len = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
    let body = 12 + header_len;
    if bytes.len() < body {
        return Err(bad(format!(
            "header of {header_len} bytes runs past the end of the file ({} bytes)",
            bytes.len()
        )));
    }
    let header: Header = serde_json::from_slice(&bytes[12..body])
        .map_err(|e| bad(format!("header is not valid JSON: {e}")))?;
    if header.format != "satdata-openxr-hands" || header.version != 1 {
        return Err(bad(format!(
            "header says format `{}` version {}: expected satdata-openxr-hands version 1",
            header.format, header.version
        )));
    }
    if header.joints != JOINTS {
        return Err(bad(format!(
            "header says {} joints per hand, expected {JOINTS}",
            header.joints
        )));
    }
    if header.hands.is_empty()
        || header.hands.len() > 2
        || (header.hands.len() == 2 && header.hands[0] == header.hands[1])
    {
        return Err(bad(format!(
            "header lists hands {:?}: expected one or two different hands",
            header.hands
        )));
    }
    let frame_bytes = 8 + header.hands.len() * (4 + JOINTS * JOINT_BYTES);
    let data = &bytes[body..];
    if !data.len().is_multiple_of(frame_bytes) {
        return Err(bad(format!(
            "frame {} is truncated: {} bytes of frames is not a multiple of {frame_bytes} bytes per frame",
            data.len() / frame_bytes,
            data.len()
        )));
    }
    let mut frames = Vec::with_capacity(data.len() / frame_bytes);
    for chunk in data.chunks_exact(frame_bytes) {
        let mut at = 0;
        let mut word = || {
            let w = [chunk[at], chunk[at + 1], chunk[at + 2], chunk[at + 3]];
            at += 4;
            w
        };
        let lo = word();
        let hi = word();
        let time = f64::from_le_bytes([lo[0], lo[1], lo[2], lo[3], hi[0], hi[1], hi[2], hi[3]]);
        let mut hands = Vec::with_capacity(header.hands.len());
        for _ in &header.hands {
            let flags = u32::from_le_bytes(word());
            let mut joints = [JointLocation::default(); JOINTS];
            for j in joints.iter_mut() {
                let mut f = || f32::from_le_bytes(word());
                j.position = [f(), f(), f()];
                j.orientation = [f(), f(), f(), f()];
                j.radius = f();
                j.flags = u32::from_le_bytes(word());
            }
            hands.push(HandPose { flags, joints });
        }
        frames.push(Frame { time, hands });
    }
    let times: Vec<f64> = frames.iter().map(|f| f.time).collect();
    check_times(path, "frame", &times)?;
    Ok(OpenXrRecording { header, frames })
}

impl OpenXrRecording {
    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let header = serde_json::to_vec(&self.header).expect("the header serialises");
        let mut out = Vec::with_capacity(
            12 + header.len()
                + self.frames.len() * (8 + self.header.hands.len() * (4 + JOINTS * JOINT_BYTES)),
        );
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(header.len() as u32).to_le_bytes());
        out.extend_from_slice(&header);
        for frame in &self.frames {
            out.extend_from_slice(&frame.time.to_le_bytes());
            for hand in &frame.hands {
                out.extend_from_slice(&hand.flags.to_le_bytes());
                for j in &hand.joints {
                    for v in j.position.iter().chain(&j.orientation).chain([&j.radius]) {
                        out.extend_from_slice(&v.to_le_bytes());
                    }
                    out.extend_from_slice(&j.flags.to_le_bytes());
                }
            }
        }
        out
    }

    /// Writes the file.
    pub fn write(&self, path: &Path) -> Result<(), RetargetError> {
        crate::fsio::write_atomic(path, self.to_bytes()).map_err(RetargetError::io(path))
    }

    /// Per hand, the keypoints of every frame in the world frame (`None` where not valid).
    pub fn to_recording(&self, path: &Path) -> Result<Recording, RetargetError> {
        for (k, f) in self.frames.iter().enumerate() {
            if f.hands.len() != self.header.hands.len() {
                return Err(RetargetError::input(
                    path,
                    format!(
                        "frame {k} has {} hands, the header lists {}",
                        f.hands.len(),
                        self.header.hands.len()
                    ),
                ));
            }
        }
        let mut hands: Vec<HandTrack> = self
            .header
            .hands
            .iter()
            .enumerate()
            .map(|(h, &hand)| HandTrack {
                hand,
                timestamps: self.frames.iter().map(|f| f.time).collect(),
                keypoints: self.frames.iter().map(|f| f.hands[h].keypoints()).collect(),
            })
            .collect();
        hands.sort_by_key(|h| h.hand);
        Ok(Recording {
            path: path.to_path_buf(),
            format: InputFormat::OpenXr,
            hands,
        })
    }
}
