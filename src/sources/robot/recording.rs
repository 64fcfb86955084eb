//! A recording on disk (an MCAP file, a ROS1 bag, a ROS2 `.db3`, or a rosbag2 directory of either storage)
//! and the container-independent view of it: topics with types and counts, and raw messages.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::container::FileInfo;
pub use super::container::{
    Container, ROSBAG2_METADATA, RawMessage, ReadRequest, ReadResult, TopicTypes,
};
use super::{mcap, rosbags};
use crate::sources::SourceError;

const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";
const ROS1_MAGIC: &[u8] = b"#ROSBAG V2.0\n";
const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";
/// A recording: one file, or the storage files of a rosbag2 directory (read as one recording).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recording {
    /// The path as given (file or rosbag2 directory).
    pub path: PathBuf,
    /// The container of its files.
    pub container: Container,
    /// The files that hold the messages, in order.
    pub files: Vec<PathBuf>,
}

/// One topic of a recording.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Message type as recorded (`sensor_msgs/msg/JointState`, `tf/tfMessage`, ...).
    pub msgtype: String,
    /// Serialization (`cdr`, `ros1`, or what an MCAP channel names).
    pub encoding: String,
    /// Messages on the topic.
    pub messages: u64,
    /// Connections (ROS1) or channels (MCAP) that make up the topic.
    pub connections: usize,
}

/// What `satdata inspect` reports about a recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordingInfo {
    /// The path as given.
    pub path: String,
    /// The container.
    pub container: Container,
    /// The files read.
    pub files: Vec<String>,
    /// MCAP profile (`ros2`, `ros1`, ...), where the container has one.
    pub profile: Option<String>,
    /// Chunk compression formats seen (`zstd`, `lz4`, `bz2`, `none`).
    pub compression: Vec<String>,
    /// Whether the message counts came from the file's index (summary) rather than a full scan.
    pub indexed: bool,
    /// Messages in all.
    pub messages: u64,
    /// Log time of the first message (ns since the epoch).
    pub start_ns: Option<u64>,
    /// Log time of the last message (ns).
    pub end_ns: Option<u64>,
    /// `end - start` in seconds.
    pub duration_s: Option<f64>,
    /// Topics in name order.
    pub topics: Vec<TopicInfo>,
    /// Facts worth knowing (how a file that other tools misread was read).
    pub notes: Vec<String>,
}

impl Recording {
    /// Opens `path`: a recording file (detected by its magic bytes) or a rosbag2 directory.
    pub fn open(path: &Path) -> Result<Recording, SourceError> {
        if path.is_dir() {
            return Self::open_rosbag2_dir(path);
        }
        let container = detect(path)?;
        Ok(Recording {
            path: path.to_path_buf(),
            container,
            files: vec![path.to_path_buf()],
        })
    }

    fn open_rosbag2_dir(dir: &Path) -> Result<Recording, SourceError> {
        if !dir.join(ROSBAG2_METADATA).is_file() {
            return Err(SourceError::format(
                dir,
                format!("a directory, but not a rosbag2 directory: it has no {ROSBAG2_METADATA}"),
            ));
        }
        let entries = std::fs::read_dir(dir).map_err(SourceError::io(dir))?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file())
            .collect();
        if let Some(z) = files
            .iter()
            .find(|p| p.extension().is_some_and(|x| x == "zstd"))
        {
            return Err(SourceError::format(
                z,
                "compressed rosbag2 storage is not supported: run `ros2 bag decompress` first",
            ));
        }
        files.retain(|p| p.extension().is_some_and(|x| x == "mcap" || x == "db3"));
        files.sort_by_key(|p| natural_key(p));
        let Some(first) = files.first() else {
            return Err(SourceError::format(
                dir,
                "rosbag2 directory without storage files (*.db3 or *.mcap)",
            ));
        };
        let container = detect(first)?;
        for f in &files[1..] {
            if detect(f)? != container {
                return Err(SourceError::format(
                    f,
                    format!(
                        "storage files of one rosbag2 directory must share a format; {} is {}",
                        first.display(),
                        container.as_str()
                    ),
                ));
            }
        }
        Ok(Recording {
            path: dir.to_path_buf(),
            container,
            files,
        })
    }

    /// A name for episode ids: the file stem, or the directory name of a rosbag2 directory.
    pub fn name(&self) -> String {
        let stem = if self.path.is_dir() {
            self.path.file_name()
        } else {
            self.path.file_stem()
        };
        stem.map(|s| s.to_string_lossy().to_string())
            .unwrap_or_else(|| self.path.display().to_string())
    }

    /// Topics, types, counts and time range.
    pub fn info(&self) -> Result<RecordingInfo, SourceError> {
        let mut parts = Vec::with_capacity(self.files.len());
        for f in &self.files {
            parts.push(match self.container {
                Container::Mcap => mcap::info(f)?,
                Container::Ros1Bag | Container::Ros2Sqlite => rosbags::info(f, self.container)?,
            });
        }
        Ok(merge_info(self, parts))
    }

    /// Reads the messages `request` asks for, from every file, in log-time order.
    pub fn read(&self, request: &ReadRequest) -> Result<ReadResult, SourceError> {
        let mut result = ReadResult::default();
        for f in &self.files {
            let part = match self.container {
                Container::Mcap => mcap::read(f, request)?,
                Container::Ros1Bag | Container::Ros2Sqlite => {
                    rosbags::read(f, self.container, request)?
                }
            };
            for (topic, ty) in part.topics {
                result.topics.entry(topic).or_insert(ty);
            }
            result.messages.extend(part.messages);
        }
        result.messages.sort_by_key(|m| m.log_time);
        Ok(result)
    }
}

/// The container of a file, from its first bytes.
pub fn detect(path: &Path) -> Result<Container, SourceError> {
    use std::io::Read;
    let mut head = [0u8; 16];
    let mut file = std::fs::File::open(path).map_err(SourceError::io(path))?;
    let mut n = 0;
    while n < head.len() {
        match file.read(&mut head[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) => return Err(SourceError::io(path)(e)),
        }
    }
    let head = &head[..n];
    if head.starts_with(MCAP_MAGIC) {
        Ok(Container::Mcap)
    } else if head.starts_with(ROS1_MAGIC) {
        Ok(Container::Ros1Bag)
    } else if head.starts_with(SQLITE_MAGIC) {
        Ok(Container::Ros2Sqlite)
    } else if head.starts_with(b"#ROSBAG V") {
        Err(SourceError::format(
            path,
            "a ROS1 bag of an old format version: only bag format 2.0 is supported (rosbag reindex/fix converts)",
        ))
    } else {
        Err(SourceError::format(
            path,
            format!(
                "not a recording ({n} bytes read): expected an MCAP file, a ROS1 bag (v2.0), a ROS2 sqlite3 \
                 .db3 or a rosbag2 directory"
            ),
        ))
    }
}

/// Orders `x_2.db3` before `x_10.db3`.
fn natural_key(p: &Path) -> (String, u64) {
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let digits: String = stem
        .chars()
        .rev()
        .take_while(|c| c.is_ascii_digit())
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
        .collect();
    let prefix = stem[..stem.len() - digits.len()].to_string();
    (prefix, digits.parse().unwrap_or(0))
}

fn merge_info(rec: &Recording, parts: Vec<FileInfo>) -> RecordingInfo {
    let mut topics: BTreeMap<(String, String, String), (u64, usize)> = BTreeMap::new();
    let mut compression = BTreeSet::new();
    let mut profile = None;
    let mut notes = Vec::new();
    let (mut messages, mut start, mut end, mut indexed) = (0, None::<u64>, None::<u64>, true);
    for p in parts {
        for (k, (n, c)) in p.topics {
            let e = topics.entry(k).or_insert((0, 0));
            e.0 += n;
            e.1 = e.1.max(c);
        }
        compression.extend(p.compression);
        profile = profile.or(p.profile);
        messages += p.messages;
        start = match (start, p.start_ns) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        end = match (end, p.end_ns) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        };
        indexed &= p.indexed;
        notes.extend(p.notes);
    }
    RecordingInfo {
        path: rec.path.display().to_string(),
        container: rec.container,
        files: rec.files.iter().map(|f| f.display().to_string()).collect(),
        profile,
        compression: compression.into_iter().collect(),
        indexed,
        messages,
        start_ns: start,
        end_ns: end,
        duration_s: match (start, end) {
            (Some(a), Some(b)) => Some((b.saturating_sub(a)) as f64 * 1e-9),
            _ => None,
        },
        topics: topics
            .into_iter()
            .map(
                |((topic, msgtype, encoding), (messages, connections))| TopicInfo {
                    topic,
                    msgtype,
                    encoding,
                    messages,
                    connections,
                },
            )
            .collect(),
        notes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_of_split_files() {
        let mut v = vec![
            PathBuf::from("b_10.db3"),
            PathBuf::from("b_2.db3"),
            PathBuf::from("b_0.db3"),
        ];
        v.sort_by_key(|p| natural_key(p));
        assert_eq!(
            v,
            vec![
                PathBuf::from("b_0.db3"),
                PathBuf::from("b_2.db3"),
                PathBuf::from("b_10.db3")
            ]
        );
    }

    #[test]
    fn unknown_files_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.bag");
        std::fs::write(&p, b"hello").unwrap();
        let e = Recording::open(&p).unwrap_err().to_string();
        assert!(e.contains("x.bag") && e.contains("not a recording"), "{e}");
        let e = Recording::open(dir.path()).unwrap_err().to_string();
        assert!(e.contains("metadata.yaml"), "{e}");
    }
}
