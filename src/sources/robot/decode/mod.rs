//! The one decoder of the ROS messages satdata reads, from raw bytes in either wire format (ROS1
//! serialization or CDR), shared by all containers (MCAP, `.bag`, `.db3`).
//!
//! Supported types (ROS1 and ROS2 names): `sensor_msgs/JointState`, `sensor_msgs/PointCloud2` (any field
//! layout, endianness and `point_step`), `geometry_msgs/PoseStamped`, `geometry_msgs/TransformStamped`,
//! `tf2_msgs/TFMessage` (and ROS1's `tf/tfMessage`), `std_msgs/String`.

mod cloud;
mod messages;
mod wire;

pub use cloud::{PointFieldType, decode_points};
pub use messages::{
    Header, JointState, PointCloud2, PointField, PoseStamped, StringMessage, TfMessage, Transform,
    TransformStamped,
};
pub use wire::{Encoding, Wire};

/// Why a message could not be decoded: the field, the byte offset and what was wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("field `{field}` at byte {offset}: {message}")]
pub struct DecodeError {
    /// The field being read.
    pub field: &'static str,
    /// Byte offset in the message.
    pub offset: usize,
    /// What was found and what was expected.
    pub message: String,
}

impl DecodeError {
    /// An error at `offset` while reading `field`.
    pub fn new(field: &'static str, offset: usize, message: impl Into<String>) -> Self {
        Self {
            field,
            offset,
            message: message.into(),
        }
    }
}

/// A ROS time stamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub struct Stamp {
    /// Whole seconds.
    pub sec: i64,
    /// Nanoseconds within the second.
    pub nsec: u32,
}

impl Stamp {
    /// Nanoseconds since the epoch of the clock.
    pub fn nanos(self) -> i64 {
        self.sec * 1_000_000_000 + i64::from(self.nsec)
    }
    /// True for the zero stamp that unset headers carry.
    pub fn is_zero(self) -> bool {
        self.sec == 0 && self.nsec == 0
    }
}

/// The message types satdata decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageType {
    /// `sensor_msgs/JointState`.
    JointState,
    /// `sensor_msgs/PointCloud2`.
    PointCloud2,
    /// `geometry_msgs/PoseStamped`.
    PoseStamped,
    /// `geometry_msgs/TransformStamped`.
    TransformStamped,
    /// `tf2_msgs/TFMessage` or ROS1 `tf/tfMessage`.
    TfMessage,
    /// `std_msgs/String`.
    String,
}

impl MessageType {
    /// The type of a ROS1 (`pkg/Name`) or ROS2 (`pkg/msg/Name`) type name, if satdata decodes it.
    pub fn from_name(name: &str) -> Option<MessageType> {
        match normalize_type_name(name).as_str() {
            "sensor_msgs/JointState" => Some(MessageType::JointState),
            "sensor_msgs/PointCloud2" => Some(MessageType::PointCloud2),
            "geometry_msgs/PoseStamped" => Some(MessageType::PoseStamped),
            "geometry_msgs/TransformStamped" => Some(MessageType::TransformStamped),
            "tf2_msgs/TFMessage" | "tf/tfMessage" => Some(MessageType::TfMessage),
            "std_msgs/String" => Some(MessageType::String),
            _ => None,
        }
    }
    /// The ROS1-style name (`pkg/Name`).
    pub fn name(self) -> &'static str {
        match self {
            MessageType::JointState => "sensor_msgs/JointState",
            MessageType::PointCloud2 => "sensor_msgs/PointCloud2",
            MessageType::PoseStamped => "geometry_msgs/PoseStamped",
            MessageType::TransformStamped => "geometry_msgs/TransformStamped",
            MessageType::TfMessage => "tf2_msgs/TFMessage",
            MessageType::String => "std_msgs/String",
        }
    }
}

/// `pkg/msg/Name` -> `pkg/Name` (ROS2 interface names to the ROS1 form); other names unchanged.
pub fn normalize_type_name(name: &str) -> String {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", ty] => format!("{pkg}/{ty}"),
        _ => name.to_string(),
    }
}

/// A decoded message of one of the supported types.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// `sensor_msgs/JointState`.
    JointState(JointState),
    /// `sensor_msgs/PointCloud2`.
    PointCloud2(PointCloud2),
    /// `geometry_msgs/PoseStamped`.
    PoseStamped(PoseStamped),
    /// `geometry_msgs/TransformStamped`.
    TransformStamped(TransformStamped),
    /// `tf2_msgs/TFMessage`.
    TfMessage(TfMessage),
    /// `std_msgs/String`.
    String(StringMessage),
}

/// Decodes `data` as a message of type `ty` in `encoding`. Trailing bytes are an error (they mean the
/// bytes are of another type).
pub fn decode(ty: MessageType, data: &[u8], encoding: Encoding) -> Result<Message, DecodeError> {
    let mut w = Wire::new(data, encoding)?;
    let m = match ty {
        MessageType::JointState => Message::JointState(JointState::read(&mut w)?),
        MessageType::PointCloud2 => Message::PointCloud2(PointCloud2::read(&mut w)?),
        MessageType::PoseStamped => Message::PoseStamped(PoseStamped::read(&mut w)?),
        MessageType::TransformStamped => Message::TransformStamped(TransformStamped::read(&mut w)?),
        MessageType::TfMessage => Message::TfMessage(TfMessage::read(&mut w)?),
        MessageType::String => Message::String(StringMessage::read(&mut w)?),
    };
    finish(&w, ty)?;
    Ok(m)
}

/// Checks that a decoder consumed the whole message (CDR may pad the end to a multiple of 4).
pub(crate) fn finish(w: &Wire<'_>, ty: MessageType) -> Result<(), DecodeError> {
    let left = w.remaining();
    let padding_ok = w.encoding() == Encoding::Cdr && left < 4;
    if left > 0 && !padding_ok {
        return Err(DecodeError::new(
            "end of message",
            w.position(),
            format!(
                "{left} bytes left after a complete {}: the bytes are of another type",
                ty.name()
            ),
        ));
    }
    Ok(())
}
