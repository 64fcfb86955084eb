//! Export to an MCAP recording that Foxglove opens: per frame, the joint state as `sensor_msgs/msg/JointState`
//! (ROS 2 CDR) on `/joint_states` and the frame's action on `/joint_commands`, the frame's point cloud as
//! `foxglove.PointCloud` (JSON, x y z float32 + red green blue alpha uint8) on `/point_cloud`, the
//! instruction and the episode id as a `foxglove.Log` on `/log` at each episode's start, and for
//! floating-wrist embodiments each wrist pose (`{prefix}wrist_tx ..`, `rot6d`) as a `foxglove.FrameTransform`
//! from `world` to `{prefix}wrist` on `/tf`.
//!
//! Episodes follow one another in time: the first starts at 1 s, each next one 1 s after the previous one
//! ends. Message log and publish times are the frame times.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::json;

use super::frames::{ExportEpisode, Selection, read_episodes};
use super::{ExportError, Progress, write_atomic};
use crate::codebook::FLOATING_WRIST_CHANNELS;
use crate::shard::Dataset;

/// Export settings.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct McapExportOptions {
    /// Which episodes.
    pub selection: Selection,
    /// Replace an existing file.
    pub overwrite: bool,
}

/// One topic of the written recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicCount {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Messages.
    pub messages: u64,
}

/// One episode of the written recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeSpan {
    /// Episode id.
    pub id: String,
    /// Frames written.
    pub frames: usize,
    /// Log time of its first frame (ns).
    pub start_ns: u64,
    /// Log time of its last frame (ns).
    pub end_ns: u64,
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct McapExportSummary {
    /// The file.
    pub out: PathBuf,
    /// Episodes, in time order.
    pub episodes: Vec<EpisodeSpan>,
    /// Topics in name order.
    pub topics: Vec<TopicCount>,
    /// Messages in all.
    pub messages: u64,
}

/// Topic of the joint states.
pub const JOINT_STATES: &str = "/joint_states";
/// Topic of the per-frame actions.
pub const JOINT_COMMANDS: &str = "/joint_commands";
/// Topic of the point clouds.
pub const POINT_CLOUD: &str = "/point_cloud";
/// Topic of the instructions.
pub const LOG: &str = "/log";
/// Topic of the wrist transforms.
pub const TF: &str = "/tf";

const JOINT_STATE_DEF: &str = "std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

fn time_schema() -> serde_json::Value {
    json!({"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}}})
}

fn vec3_schema() -> serde_json::Value {
    json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}})
}

fn quat_schema() -> serde_json::Value {
    json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}})
}

/// JSON schemas of the foxglove message types written (after the foxglove schemas' field lists).
fn foxglove_schema(name: &str) -> serde_json::Value {
    match name {
        "foxglove.PointCloud" => json!({
            "title": name, "type": "object",
            "properties": {
                "timestamp": time_schema(), "frame_id": {"type": "string"},
                "pose": {"type": "object", "properties": {"position": vec3_schema(), "orientation": quat_schema()}},
                "point_stride": {"type": "integer", "minimum": 0},
                "fields": {"type": "array", "items": {"type": "object", "properties": {
                    "name": {"type": "string"}, "offset": {"type": "integer", "minimum": 0},
                    "type": {"type": "integer"}}}},
                "data": {"type": "string", "contentEncoding": "base64"}
            }
        }),
        "foxglove.Log" => json!({
            "title": name, "type": "object",
            "properties": {
                "timestamp": time_schema(), "level": {"type": "integer"}, "message": {"type": "string"},
                "name": {"type": "string"}, "file": {"type": "string"}, "line": {"type": "integer", "minimum": 0}
            }
        }),
        _ => json!({
            "title": name, "type": "object",
            "properties": {
                "timestamp": time_schema(), "parent_frame_id": {"type": "string"},
                "child_frame_id": {"type": "string"}, "translation": vec3_schema(), "rotation": quat_schema()
            }
        }),
    }
}

#[derive(Serialize)]
struct RosTime {
    sec: i32,
    nanosec: u32,
}

#[derive(Serialize)]
struct RosHeader {
    stamp: RosTime,
    frame_id: String,
}

#[derive(Serialize)]
struct JointState<'a> {
    header: RosHeader,
    name: &'a [String],
    position: Vec<f64>,
    velocity: Vec<f64>,
    effort: Vec<f64>,
}

fn stamp_json(ns: u64) -> serde_json::Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// Standard base64 (RFC 4648, with padding), as foxglove's JSON encoding of `bytes` fields.
pub fn base64(bytes: &[u8]) -> String {
    use base64::Engine as _;
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// The floating wrists of an episode: (prefix, the nine joint columns in FLOATING_WRIST_CHANNELS order).
fn wrists(names: &[String]) -> Vec<(String, [usize; 9])> {
    let mut out = Vec::new();
    for n in names {
        let Some(prefix) = n.strip_suffix(FLOATING_WRIST_CHANNELS[0].0) else {
            continue;
        };
        let mut cols = [0usize; 9];
        let mut ok = true;
        for (k, (channel, _)) in FLOATING_WRIST_CHANNELS.iter().enumerate() {
            match names
                .iter()
                .position(|x| *x == format!("{prefix}{channel}"))
            {
                Some(c) => cols[k] = c,
                None => ok = false,
            }
        }
        if ok {
            out.push((prefix.to_string(), cols));
        }
    }
    out
}

/// The rotation (x, y, z, w) of a 6D rotation (first two matrix columns), re-orthonormalized.
pub fn rot6d_quaternion(r: [f64; 6]) -> [f64; 4] {
    let a = glam::DVec3::new(r[0], r[1], r[2]);
    let b = glam::DVec3::new(r[3], r[4], r[5]);
    let c1 = a.normalize_or(glam::DVec3::X);
    let c2 = (b - c1 * c1.dot(b)).normalize_or(c1.any_orthonormal_vector());
    let c3 = c1.cross(c2);
    let q = glam::DQuat::from_mat3(&glam::DMat3::from_cols(c1, c2, c3)).normalize();
    [q.x, q.y, q.z, q.w]
}

struct Out {
    writer: mcap::Writer<Cursor<Vec<u8>>>,
    channels: BTreeMap<&'static str, (u16, String, u64)>,
    sequence: u32,
    path: PathBuf,
}

impl Out {
    fn err(&self, source: mcap::McapError) -> ExportError {
        ExportError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    fn channel(&mut self, topic: &'static str, schema: &str) -> Result<u16, ExportError> {
        if let Some((id, _, _)) = self.channels.get(topic) {
            return Ok(*id);
        }
        let (encoding, data, message_encoding) = if schema == "sensor_msgs/msg/JointState" {
            ("ros2msg", JOINT_STATE_DEF.as_bytes().to_vec(), "cdr")
        } else {
            (
                "jsonschema",
                crate::fsio::sorted_json(foxglove_schema(schema))
                    .to_string()
                    .into_bytes(),
                "json",
            )
        };
        let s = self
            .writer
            .add_schema(schema, encoding, &data)
            .map_err(|e| self.err(e))?;
        let id = self
            .writer
            .add_channel(s, topic, message_encoding, &BTreeMap::new())
            .map_err(|e| self.err(e))?;
        self.channels.insert(topic, (id, schema.to_string(), 0));
        Ok(id)
    }

    fn write(
        &mut self,
        topic: &'static str,
        schema: &str,
        ns: u64,
        data: &[u8],
    ) -> Result<(), ExportError> {
        let id = self.channel(topic, schema)?;
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: id,
                    sequence: self.sequence,
                    log_time: ns,
                    publish_time: ns,
                },
                data,
            )
            .map_err(|e| self.err(e))?;
        if let Some(c) = self.channels.get_mut(topic) {
            c.2 += 1;
        }
        Ok(())
    }
}

fn joint_state(names: &[String], values: &[f32], ns: u64) -> Result<Vec<u8>, cdr::Error> {
    let msg = JointState {
        header: RosHeader {
            stamp: RosTime {
                sec: (ns / 1_000_000_000) as i32,
                nanosec: (ns % 1_000_000_000) as u32,
            },
            frame_id: String::new(),
        },
        name: names,
        position: values.iter().map(|v| *v as f64).collect(),
        velocity: Vec::new(),
        effort: Vec::new(),
    };
    cdr::serialize::<_, _, cdr::CdrLe>(&msg, cdr::Infinite)
}

fn point_cloud(c: &crate::pointcloud::PreparedCloud, ns: u64) -> Vec<u8> {
    // Only the real points (the first `count`, in FPS order); the rest repeat them.
    let n = c.count.min(c.xyz.len());
    let mut data = Vec::with_capacity(n * 16);
    for k in 0..n {
        for v in c.xyz[k] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        let rgb = c.rgb.as_ref().map_or([255, 255, 255], |r| r[k]);
        data.extend_from_slice(&[rgb[0], rgb[1], rgb[2], 255]);
    }
    let field =
        |name: &str, offset: u32, ty: u32| json!({"name": name, "offset": offset, "type": ty});
    crate::fsio::sorted_json(json!({
        "timestamp": stamp_json(ns),
        "frame_id": "world",
        "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        "point_stride": 16,
        // foxglove NumericType: 1 UINT8, 7 FLOAT32.
        "fields": [field("x", 0, 7), field("y", 4, 7), field("z", 8, 7),
                   field("red", 12, 1), field("green", 13, 1), field("blue", 14, 1), field("alpha", 15, 1)],
        "data": base64(&data),
    }))
    .to_string()
    .into_bytes()
}

/// Exports the selected episodes of `dataset` to the MCAP file `out`.
pub fn export(
    dataset: &Dataset,
    out: &Path,
    options: &McapExportOptions,
    progress: &dyn Progress,
) -> Result<McapExportSummary, ExportError> {
    if out.exists() && !options.overwrite {
        return Err(ExportError::Exists(out.to_path_buf()));
    }
    let episodes = read_episodes(dataset, &options.selection, progress)?;
    if episodes.is_empty() {
        return Err(ExportError::Dataset {
            dataset: dataset.dir.clone(),
            message: "no episode to export".into(),
        });
    }
    let writer = mcap::WriteOptions::new()
        .profile("")
        .library(format!("satdata {}", env!("CARGO_PKG_VERSION")))
        .compression(Some(mcap::Compression::Zstd))
        .create(Cursor::new(Vec::new()))
        .map_err(|source| ExportError::Mcap {
            path: out.to_path_buf(),
            source,
        })?;
    let mut w = Out {
        writer,
        channels: BTreeMap::new(),
        sequence: 0,
        path: out.to_path_buf(),
    };
    let mut spans = Vec::new();
    let mut base_ns: u64 = 1_000_000_000;
    for e in &episodes {
        let span = write_episode(&mut w, e, base_ns)?;
        base_ns = span.end_ns + 1_000_000_000;
        spans.push(span);
    }
    w.writer.finish().map_err(|e| w.err(e))?;
    let topics: Vec<TopicCount> = w
        .channels
        .iter()
        .map(|(t, (_, s, n))| TopicCount {
            topic: (*t).to_string(),
            schema: s.clone(),
            messages: *n,
        })
        .collect();
    let bytes = w.writer.into_inner().into_inner();
    write_atomic(out, &bytes)?;
    Ok(McapExportSummary {
        out: out.to_path_buf(),
        messages: topics.iter().map(|t| t.messages).sum(),
        episodes: spans,
        topics,
    })
}

fn write_episode(w: &mut Out, e: &ExportEpisode, base_ns: u64) -> Result<EpisodeSpan, ExportError> {
    let t0 = e.frames.first().map_or(0.0, |f| f.time);
    let ns_of = |t: f64| base_ns + ((t - t0).max(0.0) * 1e9).round() as u64;
    let path = w.path.clone();
    let enc = |m: String| ExportError::Encode {
        path: path.clone(),
        message: format!("episode {}: {m}", e.id),
    };
    let start_ns = ns_of(t0);
    let log = json!({
        "timestamp": stamp_json(start_ns),
        "level": 2,
        "message": format!("episode {}: {}", e.id, e.instruction.as_deref().unwrap_or("(no instruction)")),
        "name": "satdata",
        "file": "",
        "line": 0,
    });
    w.write(
        LOG,
        "foxglove.Log",
        start_ns,
        crate::fsio::sorted_json(log).to_string().as_bytes(),
    )?;
    let wrists = wrists(&e.joint_names);
    let mut end_ns = start_ns;
    for f in &e.frames {
        let ns = ns_of(f.time);
        end_ns = ns;
        let js = joint_state(&e.joint_names, &f.state, ns).map_err(|x| enc(x.to_string()))?;
        w.write(JOINT_STATES, "sensor_msgs/msg/JointState", ns, &js)?;
        let jc = joint_state(&e.joint_names, &f.action, ns).map_err(|x| enc(x.to_string()))?;
        w.write(JOINT_COMMANDS, "sensor_msgs/msg/JointState", ns, &jc)?;
        if let Some(c) = &f.cloud {
            w.write(POINT_CLOUD, "foxglove.PointCloud", ns, &point_cloud(c, ns))?;
        }
        for (prefix, cols) in &wrists {
            let v = |k: usize| f.state[cols[k]] as f64;
            let q = rot6d_quaternion([v(3), v(4), v(5), v(6), v(7), v(8)]);
            let tf = json!({
                "timestamp": stamp_json(ns),
                "parent_frame_id": "world",
                "child_frame_id": format!("{prefix}wrist"),
                "translation": {"x": v(0), "y": v(1), "z": v(2)},
                "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
            });
            w.write(
                TF,
                "foxglove.FrameTransform",
                ns,
                crate::fsio::sorted_json(tf).to_string().as_bytes(),
            )?;
        }
    }
    Ok(EpisodeSpan {
        id: e.id.clone(),
        frames: e.frames.len(),
        start_ns,
        end_ns,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_rfc4648_vectors() {
        // RFC 4648 section 10 test vectors.
        for (i, o) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(i.as_bytes()), o);
        }
    }

    #[test]
    fn rot6d_of_a_quarter_turn_about_z() {
        // R_z(90°): first column (0, 1, 0), second (-1, 0, 0); quaternion (0, 0, sin 45°, cos 45°).
        let q = rot6d_quaternion([0.0, 1.0, 0.0, -1.0, 0.0, 0.0]);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        for (a, b) in q.iter().zip([0.0, 0.0, h, h]) {
            assert!((a - b).abs() < 1e-12, "{q:?}");
        }
    }
}
