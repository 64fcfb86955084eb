//! The supported message types, each read once against [`Wire`] (so for both wire formats).

use super::wire::{Encoding, Wire};
use super::{DecodeError, Stamp};

/// `std_msgs/Header` (ROS1's `seq` is read and dropped).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    /// Time stamp.
    pub stamp: Stamp,
    /// Frame of the data.
    pub frame_id: String,
}

impl Header {
    pub(crate) fn read(w: &mut Wire<'_>) -> Result<Self, DecodeError> {
        if w.encoding() == Encoding::Ros1 {
            w.u32("header.seq")?;
        }
        let stamp = w.time("header.stamp")?;
        let frame_id = w.string("header.frame_id")?;
        Ok(Header { stamp, frame_id })
    }
}

/// `sensor_msgs/JointState`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointState {
    /// Header.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions (rad or m), one per name or empty.
    pub position: Vec<f64>,
    /// Velocities, one per name or empty.
    pub velocity: Vec<f64>,
    /// Efforts, one per name or empty.
    pub effort: Vec<f64>,
}

impl JointState {
    pub(crate) fn read(w: &mut Wire<'_>) -> Result<Self, DecodeError> {
        Ok(JointState {
            header: Header::read(w)?,
            name: w.strings("name")?,
            position: w.f64_sequence("position")?,
            velocity: w.f64_sequence("velocity")?,
            effort: w.f64_sequence("effort")?,
        })
    }
}

/// `sensor_msgs/PointField`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PointField {
    /// Field name (`x`, `y`, `z`, `rgb`, `intensity`, ...).
    pub name: String,
    /// Byte offset within a point.
    pub offset: u32,
    /// Data type code (1 INT8 ... 8 FLOAT64).
    pub datatype: u8,
    /// Elements in the field.
    pub count: u32,
}

/// `sensor_msgs/PointCloud2`.
#[derive(Debug, Clone, PartialEq)]
pub struct PointCloud2 {
    /// Header.
    pub header: Header,
    /// Rows (1 for unorganised clouds).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// Layout of one point.
    pub fields: Vec<PointField>,
    /// Byte order of `data`.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// Point data.
    pub data: Vec<u8>,
    /// True if there are no invalid points.
    pub is_dense: bool,
}

impl PointCloud2 {
    pub(crate) fn read(w: &mut Wire<'_>) -> Result<Self, DecodeError> {
        let header = Header::read(w)?;
        let height = w.u32("height")?;
        let width = w.u32("width")?;
        let n = w.sequence_len("fields", 13)?;
        let mut fields = Vec::with_capacity(n);
        for _ in 0..n {
            fields.push(PointField {
                name: w.string("fields.name")?,
                offset: w.u32("fields.offset")?,
                datatype: w.u8("fields.datatype")?,
                count: w.u32("fields.count")?,
            });
        }
        Ok(PointCloud2 {
            header,
            height,
            width,
            fields,
            is_bigendian: w.bool("is_bigendian")?,
            point_step: w.u32("point_step")?,
            row_step: w.u32("row_step")?,
            data: w.byte_sequence("data")?.to_vec(),
            is_dense: w.bool("is_dense")?,
        })
    }
}

/// `geometry_msgs/Transform`: translation (m) and rotation quaternion (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transform {
    /// Translation (m).
    pub translation: [f64; 3],
    /// Rotation quaternion, (x, y, z, w).
    pub rotation: [f64; 4],
}

impl Default for Transform {
    fn default() -> Self {
        Transform {
            translation: [0.0; 3],
            rotation: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

impl Transform {
    fn read(w: &mut Wire<'_>, what: &'static str) -> Result<Self, DecodeError> {
        Ok(Transform {
            translation: w.f64s::<3>(what)?,
            rotation: w.f64s::<4>(what)?,
        })
    }
}

/// `geometry_msgs/TransformStamped`: the pose of `child_frame_id` in `header.frame_id`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    /// Header (its frame is the parent).
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// Child frame in the parent frame.
    pub transform: Transform,
}

impl TransformStamped {
    pub(crate) fn read(w: &mut Wire<'_>) -> Result<Self, DecodeError> {
        Ok(TransformStamped {
            header: Header::read(w)?,
            child_frame_id: w.string("child_frame_id")?,
            transform: Transform::read(w, "transform")?,
        })
    }
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseStamped {
    /// Header.
    pub header: Header,
    /// Position (m) and orientation quaternion (x, y, z, w), as a transform.
    pub pose: Transform,
}

impl PoseStamped {
    pub(crate) fn read(w: &mut Wire<'_>) -> Result<Self, DecodeError> {
        Ok(PoseStamped {
            header: Header::read(w)?,
            pose: Transform::read(w, "pose")?,
        })
    }
}

/// `tf2_msgs/TFMessage` (ROS1 `tf/tfMessage` has the same layout).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl TfMessage {
    pub(crate) fn read(w: &mut Wire<'_>) -> Result<Self, DecodeError> {
        // A transform takes at least 4 (stamp) + 4 + 4 (strings) + 56 bytes.
        let n = w.sequence_len("transforms", 68)?;
        let transforms = (0..n)
            .map(|_| TransformStamped::read(w))
            .collect::<Result<_, _>>()?;
        Ok(TfMessage { transforms })
    }
}

/// `std_msgs/String`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct StringMessage {
    /// The text.
    pub data: String,
}

impl StringMessage {
    pub(crate) fn read(w: &mut Wire<'_>) -> Result<Self, DecodeError> {
        Ok(StringMessage {
            data: w.string("data")?,
        })
    }
}
