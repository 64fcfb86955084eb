//! The types a recording's container readers ([`super::mcap`], [`super::rosbags`]) and the
//! container-independent view ([`super::recording`]) share: which container, which messages to read, and
//! what a read returns. Kept apart so that the readers depend on these types only, never on the view.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use serde::Serialize;

use super::decode::Encoding;

/// The container of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Container {
    /// MCAP, read natively.
    Mcap,
    /// ROS1 bag v2.0, read through rosbags.
    Ros1Bag,
    /// ROS2 sqlite3 storage (`.db3`), read through rosbags.
    Ros2Sqlite,
}

impl Container {
    /// Short name.
    pub fn as_str(self) -> &'static str {
        match self {
            Container::Mcap => "mcap",
            Container::Ros1Bag => "ros1_bag",
            Container::Ros2Sqlite => "ros2_sqlite",
        }
    }
}

/// Name of the metadata file of a rosbag2 directory.
pub const ROSBAG2_METADATA: &str = "metadata.yaml";

/// One raw message.
#[derive(Debug, Clone, PartialEq)]
pub struct RawMessage {
    /// Its topic.
    pub topic: Arc<str>,
    /// Log (receive) time, ns since the epoch.
    pub log_time: u64,
    /// Serialization of `data`.
    pub encoding: Encoding,
    /// The serialized message.
    pub data: Vec<u8>,
}

/// Which messages to read: topics limited to a log-time window, and topics read whole (static transforms,
/// instructions).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReadRequest {
    /// Topics whose messages are read only inside `window`.
    pub windowed: BTreeSet<String>,
    /// Topics read over the whole recording.
    pub whole: BTreeSet<String>,
    /// Log-time window `[start, end)` in ns; `None` reads everything.
    pub window: Option<(u64, u64)>,
}

impl ReadRequest {
    /// True if a message of `topic` at `log_time` is wanted.
    pub fn wants(&self, topic: &str, log_time: u64) -> bool {
        if self.whole.contains(topic) {
            return true;
        }
        self.windowed.contains(topic)
            && self
                .window
                .is_none_or(|(a, b)| log_time >= a && log_time < b)
    }
    /// Every topic asked for.
    pub fn topics(&self) -> BTreeSet<String> {
        self.windowed.union(&self.whole).cloned().collect()
    }
}

/// Topic -> (message type, encoding), for the topics a file declares.
pub type TopicTypes = BTreeMap<String, (String, String)>;

/// What a read returns: the declared topics and the wanted messages in log-time order.
#[derive(Debug, Clone, Default)]
pub struct ReadResult {
    /// Every topic of the recording with its type and encoding.
    pub topics: TopicTypes,
    /// Wanted messages, ordered by log time (stable).
    pub messages: Vec<RawMessage>,
}

/// What one file of a recording holds.
#[derive(Debug, Clone, Default)]
pub(crate) struct FileInfo {
    pub profile: Option<String>,
    pub compression: BTreeSet<String>,
    pub indexed: bool,
    /// (topic, type, encoding) -> (messages, connections).
    pub topics: BTreeMap<(String, String, String), (u64, usize)>,
    pub messages: u64,
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    pub notes: Vec<String>,
}
