//! The sample robot logs: one synthetic demonstration session recorded as MCAP, ROS1 bag and ROS2 sqlite3,
//! with the same messages in each, as a recording setup described by `mappings/robot/sample_xarm7_xhand.toml`.
//!
//! The session (3 s): an xArm7 + xHand moving smoothly (the synthetic source's motion), the arm's JointState
//! at 30 Hz and the hand's at 30 Hz half a period later (in degrees, short names), a depth camera's
//! PointCloud2 at 10 Hz in its optical frame (the synthetic table scene, moved out of the world frame
//! through the camera pose), the camera mount's pose on /tf at 20 Hz and the optical frame on /tf_static,
//! two instructions and start/stop markers around two demonstrations. The values published are the
//! inverse of the mapping file (sign, offset, scale), so ingesting the sample gives back the motion.
//!
//! Messages are serialized to CDR with the `cdr` crate; the MCAP is written with the `mcap` crate (zstd
//! chunks, schemas from rosbags' ROS2 type store), the `.bag` and `.db3` by rosbags (the ROS1 bytes are
//! rosbags' conversion of the CDR bytes). Writing needs the `rosbags` feature.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Serialize;

use super::mapping::{Mapping, ResolvedMapping};
use super::tf::Rigid;
use crate::codebook::Codebook;
use crate::sources::SourceError;
use crate::sources::synthetic::{SyntheticOptions, SyntheticSource};

/// The mapping file of the samples (a data file, compiled in).
pub const SAMPLE_MAPPING: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/mappings/robot/sample_xarm7_xhand.toml"
));
/// Its path in the repository.
pub const SAMPLE_MAPPING_PATH: &str = "mappings/robot/sample_xarm7_xhand.toml";
/// Stem of the sample recordings.
pub const SAMPLE_NAME: &str = "pick_place";

/// Epoch of the session (ns): 2023-11-14T22:13:20Z.
const T0_NS: u64 = 1_700_000_000_000_000_000;
const SECONDS: f64 = 3.0;
const CLOUD_POINTS: usize = 96;
/// (log time s, marker) and (log time s, instruction).
const MARKERS: [(f64, &str); 4] = [(0.0, "start"), (1.3, "stop"), (1.6, "start"), (2.9, "stop")];
const INSTRUCTIONS: [(f64, &str); 2] = [
    (0.0, "pick up the red ball"),
    (1.55, "push the blue box to the left"),
];
const OPTICAL_FRAME: &str = "camera_depth_optical_frame";
const CAMERA_LINK: &str = "camera_link";

/// One message of the session: (topic, ROS2 type, log time ns, CDR bytes).
pub type SampleMessage = (String, String, u64, Vec<u8>);

#[derive(Serialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}

#[derive(Serialize)]
struct Header {
    stamp: Time,
    frame_id: String,
}

#[derive(Serialize)]
struct JointStateOut {
    header: Header,
    name: Vec<String>,
    position: Vec<f64>,
    velocity: Vec<f64>,
    effort: Vec<f64>,
}

#[derive(Serialize)]
struct PointFieldOut {
    name: String,
    offset: u32,
    datatype: u8,
    count: u32,
}

#[derive(Serialize)]
struct PointCloud2Out {
    header: Header,
    height: u32,
    width: u32,
    fields: Vec<PointFieldOut>,
    is_bigendian: bool,
    point_step: u32,
    row_step: u32,
    data: Vec<u8>,
    is_dense: bool,
}

#[derive(Serialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize)]
struct TransformOut {
    translation: Vector3,
    rotation: Quaternion,
}

#[derive(Serialize)]
struct TransformStampedOut {
    header: Header,
    child_frame_id: String,
    transform: TransformOut,
}

#[derive(Serialize)]
struct PoseOut {
    position: Vector3,
    orientation: Quaternion,
}

#[derive(Serialize)]
struct PoseStampedOut {
    header: Header,
    pose: PoseOut,
}

#[derive(Serialize)]
struct TfMessageOut {
    transforms: Vec<TransformStampedOut>,
}

#[derive(Serialize)]
struct StringOut {
    data: String,
}

fn cdr<T: Serialize>(value: &T) -> Result<Vec<u8>, SourceError> {
    cdr::serialize::<_, _, cdr::CdrLe>(value, cdr::Infinite)
        .map_err(|e| SourceError::Config(format!("CDR serialization: {e}")))
}

fn header(t_ns: u64, frame: &str) -> Header {
    Header {
        stamp: Time {
            sec: (t_ns / 1_000_000_000) as i32,
            nanosec: (t_ns % 1_000_000_000) as u32,
        },
        frame_id: frame.into(),
    }
}

fn ns(seconds: f64) -> u64 {
    T0_NS + (seconds * 1e9).round() as u64
}

/// The pose of the camera mount (`camera_link`) in `world` at `t` s: moving linearly and turning at a
/// constant rate about z, so that tf interpolation between samples is exact.
pub fn camera_link_pose(t: f64) -> Rigid {
    let yaw = 0.05 * t;
    // Looking down at the table: pitch 0.9 rad about y, then yaw about z.
    let (sp, cp) = (0.45f64.sin(), 0.45f64.cos());
    let (sy, cy) = ((0.5 * yaw).sin(), (0.5 * yaw).cos());
    // q = qz(yaw) * qy(pitch)
    let q = [-sy * sp, cy * sp, sy * cp, cy * cp];
    Rigid {
        rotation: q,
        translation: [-0.55 + 0.02 * t, 0.0, 0.45],
    }
}

/// The optical frame in `camera_link` (x right, y down, z forward).
pub fn optical_in_link() -> Rigid {
    Rigid {
        rotation: [-0.5, 0.5, -0.5, 0.5],
        translation: [0.0, 0.01, 0.0],
    }
}

fn vector(v: [f64; 3]) -> Vector3 {
    Vector3 {
        x: v[0],
        y: v[1],
        z: v[2],
    }
}

fn quaternion(q: [f64; 4]) -> Quaternion {
    Quaternion {
        x: q[0],
        y: q[1],
        z: q[2],
        w: q[3],
    }
}

fn transform_out(parent: &str, child: &str, t_ns: u64, r: &Rigid) -> TransformStampedOut {
    TransformStampedOut {
        header: header(t_ns, parent),
        child_frame_id: child.into(),
        transform: TransformOut {
            translation: vector(r.translation),
            rotation: quaternion(r.rotation),
        },
    }
}

/// CDR bytes (ROS2) of a `sensor_msgs/JointState` with positions only, stamped `t_ns`.
pub fn joint_state_cdr(
    t_ns: u64,
    names: &[String],
    position: &[f64],
) -> Result<Vec<u8>, SourceError> {
    cdr(&JointStateOut {
        header: header(t_ns, ""),
        name: names.to_vec(),
        position: position.to_vec(),
        velocity: Vec::new(),
        effort: Vec::new(),
    })
}

/// CDR bytes (ROS2) of a `geometry_msgs/PoseStamped`: pose `r` in `frame`, stamped `t_ns`. The quaternion is
/// written as given.
pub fn pose_stamped_cdr(t_ns: u64, frame: &str, r: &Rigid) -> Result<Vec<u8>, SourceError> {
    cdr(&PoseStampedOut {
        header: header(t_ns, frame),
        pose: PoseOut {
            position: vector(r.translation),
            orientation: quaternion(r.rotation),
        },
    })
}

/// CDR bytes (ROS2) of a `geometry_msgs/TransformStamped`: `child` in `parent` is `r`, stamped `t_ns`.
pub fn transform_stamped_cdr(
    t_ns: u64,
    parent: &str,
    child: &str,
    r: &Rigid,
) -> Result<Vec<u8>, SourceError> {
    cdr(&transform_out(parent, child, t_ns, r))
}

/// The sample mapping, resolved.
pub fn sample_mapping(codebook: &Codebook) -> Result<ResolvedMapping, SourceError> {
    Mapping::parse(Path::new(SAMPLE_MAPPING_PATH), SAMPLE_MAPPING)?
        .resolve(Path::new(SAMPLE_MAPPING_PATH), codebook)
}

/// Length and cloud size of a session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionOptions {
    /// Seconds recorded.
    pub seconds: f64,
    /// Points per cloud.
    pub cloud_points: usize,
}

impl SessionOptions {
    /// The committed samples: 3 s, 96 points per cloud.
    pub const SAMPLE: SessionOptions = SessionOptions {
        seconds: SECONDS,
        cloud_points: CLOUD_POINTS,
    };
}

/// Every message of the sample session in log-time order (stable for equal times).
pub fn sample_messages(codebook: &Codebook) -> Result<Vec<SampleMessage>, SourceError> {
    session_messages(codebook, SessionOptions::SAMPLE)
}

/// The messages of a session like the sample's but of any length and cloud size (benchmarks); the
/// markers and instructions are the sample's.
pub fn session_messages(
    codebook: &Codebook,
    options: SessionOptions,
) -> Result<Vec<SampleMessage>, SourceError> {
    let mapping = sample_mapping(codebook)?;
    let m = &mapping.mapping;
    let source = SyntheticSource::new(
        SyntheticOptions {
            embodiments: vec![m.embodiment.clone()],
            episodes: 1,
            seconds: options.seconds,
            fps: 60.0,
            cloud_fps: 10.0,
            cloud_points: options.cloud_points,
            seed: 7,
            include_mimic: false,
            domain: Some(m.domain),
        },
        codebook,
    )?;
    let episode = source.episode(codebook.embodiment(&m.embodiment)?, 0);
    let column: BTreeMap<&str, usize> = episode
        .joint_names
        .iter()
        .enumerate()
        .map(|(c, n)| (n.as_str(), c))
        .collect();
    let mut out: Vec<SampleMessage> = Vec::new();
    let push = |out: &mut Vec<SampleMessage>, topic: &str, ty: &str, log: u64, data: Vec<u8>| {
        out.push((topic.to_string(), ty.to_string(), log, data));
    };

    // JointState: topic k takes the synthetic frames k, k + n, k + 2n, ... (n topics), so topics
    // interleave; each publishes the inverse of its mapping.
    let n_topics = mapping.topics.len();
    for (k, (topic, joints)) in mapping.topics.iter().enumerate() {
        let cols: Vec<usize> = joints
            .iter()
            .map(|j| {
                column.get(j.joint.as_str()).copied().ok_or_else(|| {
                    SourceError::Config(format!(
                        "sample mapping joint {} is not generated (a mimic joint?)",
                        j.joint
                    ))
                })
            })
            .collect::<Result<_, _>>()?;
        let frames: Vec<usize> = (k..episode.frames()).step_by(n_topics).collect();
        for (i, &f) in frames.iter().enumerate() {
            let raw = |frame: usize| -> Vec<f64> {
                joints
                    .iter()
                    .zip(&cols)
                    .map(|(j, &c)| (episode.positions.frame(frame)[c] - j.offset) / j.factor)
                    .collect()
            };
            let position = raw(f);
            // The first topic also publishes velocities (central differences), as arm drivers do.
            let velocity = if k == 0 {
                let (a, b) = (
                    frames[i.saturating_sub(1)],
                    frames[(i + 1).min(frames.len() - 1)],
                );
                let dt = episode.timestamps[b] - episode.timestamps[a];
                let (pa, pb) = (raw(a), raw(b));
                pa.iter()
                    .zip(&pb)
                    .map(|(x, y)| if dt > 0.0 { (y - x) / dt } else { 0.0 })
                    .collect()
            } else {
                Vec::new()
            };
            let stamp = ns(episode.timestamps[f]);
            let msg = JointStateOut {
                header: header(stamp, ""),
                name: joints.iter().map(|j| j.name.clone()).collect(),
                position,
                velocity,
                effort: Vec::new(),
            };
            let latency = 3_000_000 + 2_000_000 * k as u64;
            push(
                &mut out,
                topic,
                "sensor_msgs/msg/JointState",
                stamp + latency,
                cdr(&msg)?,
            );
        }
    }

    // Clouds in the optical frame.
    if let Some(c) = &m.cloud {
        for frame in &episode.clouds {
            let stamp = ns(frame.timestamp);
            let world_from_optical =
                camera_link_pose(frame.timestamp).then_after(&optical_in_link());
            let to_optical = world_from_optical.inverse();
            let mut data = Vec::with_capacity(frame.cloud.len() * 16);
            for (i, p) in frame.cloud.xyz.iter().enumerate() {
                let q = to_optical.apply([f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]);
                for v in q {
                    data.extend((v as f32).to_le_bytes());
                }
                let rgb = frame
                    .cloud
                    .rgb
                    .as_ref()
                    .map(|c| c[i])
                    .unwrap_or([255, 255, 255]);
                let packed =
                    (u32::from(rgb[0]) << 16) | (u32::from(rgb[1]) << 8) | u32::from(rgb[2]);
                data.extend(f32::from_bits(packed).to_le_bytes());
            }
            let field = |name: &str, offset: u32| PointFieldOut {
                name: name.into(),
                offset,
                datatype: 7,
                count: 1,
            };
            let msg = PointCloud2Out {
                header: header(stamp, OPTICAL_FRAME),
                height: 1,
                width: frame.cloud.len() as u32,
                fields: vec![
                    field("x", 0),
                    field("y", 4),
                    field("z", 8),
                    field("rgb", 12),
                ],
                is_bigendian: false,
                point_step: 16,
                row_step: 16 * frame.cloud.len() as u32,
                data,
                is_dense: true,
            };
            push(
                &mut out,
                &c.topic,
                "sensor_msgs/msg/PointCloud2",
                stamp + 20_000_000,
                cdr(&msg)?,
            );
        }
        // The mount's pose at 20 Hz, and the optical frame once on /tf_static.
        let steps = (options.seconds * 20.0).round() as usize;
        for k in 0..=steps {
            let t = k as f64 / 20.0;
            let stamp = ns(t);
            let msg = TfMessageOut {
                transforms: vec![transform_out(
                    "world",
                    CAMERA_LINK,
                    stamp,
                    &camera_link_pose(t),
                )],
            };
            push(
                &mut out,
                &c.tf,
                "tf2_msgs/msg/TFMessage",
                stamp + 1_000_000,
                cdr(&msg)?,
            );
        }
        let msg = TfMessageOut {
            transforms: vec![transform_out(
                CAMERA_LINK,
                OPTICAL_FRAME,
                ns(0.0),
                &optical_in_link(),
            )],
        };
        push(
            &mut out,
            &c.tf_static,
            "tf2_msgs/msg/TFMessage",
            ns(0.0),
            cdr(&msg)?,
        );
    }

    if let Some(topic) = m.instruction.as_ref().and_then(|i| i.topic.as_ref()) {
        for (t, text) in INSTRUCTIONS {
            let msg = StringOut { data: text.into() };
            push(&mut out, topic, "std_msgs/msg/String", ns(t), cdr(&msg)?);
        }
    }
    if let Some(topic) = &m.episodes.topic {
        for (t, text) in MARKERS {
            let msg = StringOut { data: text.into() };
            push(&mut out, topic, "std_msgs/msg/String", ns(t), cdr(&msg)?);
        }
    }
    out.sort_by_key(|m| m.2);
    Ok(out)
}

/// Writes `messages` as an MCAP file (profile ros2, zstd chunks, with a summary). `schemas` maps each ROS2
/// type to its `ros2msg` definition. `chunked = false` writes an unchunked file and `summary = false` an
/// unindexed one (for tests); `compression` picks zstd, lz4 or none.
pub fn write_mcap(
    path: &Path,
    messages: &[SampleMessage],
    schemas: &BTreeMap<String, String>,
    compression: Option<mcap::Compression>,
    chunked: bool,
    summary: bool,
) -> Result<(), SourceError> {
    let err = |e: mcap::McapError| SourceError::format(path, format!("writing MCAP: {e}"));
    let file = std::fs::File::create(path).map_err(SourceError::io(path))?;
    let mut options = mcap::WriteOptions::new()
        .profile("ros2")
        .library("satdata")
        .compression(compression)
        .use_chunks(chunked);
    if !summary {
        options = options
            .emit_summary_records(false)
            .emit_summary_offsets(false)
            .emit_message_indexes(false)
            .emit_chunk_indexes(false)
            .emit_statistics(false)
            .repeat_channels(false)
            .repeat_schemas(false);
    }
    let mut w = options.create(std::io::BufWriter::new(file)).map_err(err)?;
    let mut channels: BTreeMap<String, u16> = BTreeMap::new();
    for (k, (topic, ty, log, data)) in messages.iter().enumerate() {
        let id = match channels.get(topic) {
            Some(id) => *id,
            None => {
                let def = schemas.get(ty).ok_or_else(|| {
                    SourceError::Config(format!("no message definition for {ty}"))
                })?;
                let schema = w.add_schema(ty, "ros2msg", def.as_bytes()).map_err(err)?;
                let id = w
                    .add_channel(schema, topic, "cdr", &BTreeMap::new())
                    .map_err(err)?;
                channels.insert(topic.clone(), id);
                id
            }
        };
        let sequence = u32::try_from(k + 1)
            .map_err(|_| SourceError::Config("more than 2^32 messages".into()))?;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence,
                log_time: *log,
                publish_time: *log,
            },
            data,
        )
        .map_err(err)?;
    }
    w.finish().map_err(err)?;
    Ok(())
}

/// Writes the sample session into `dir`: `mcap/pick_place.mcap`, `ros1/pick_place.bag` and the rosbag2
/// directory `ros2/pick_place/`. Returns the files written.
#[cfg(feature = "rosbags")]
pub fn write_samples(
    dir: &Path,
    codebook: &Codebook,
) -> Result<Vec<std::path::PathBuf>, SourceError> {
    write_session(dir, codebook, SessionOptions::SAMPLE)
}

/// Writes a session (see [`session_messages`]) into `dir` like [`write_samples`].
#[cfg(feature = "rosbags")]
pub fn write_session(
    dir: &Path,
    codebook: &Codebook,
    options: SessionOptions,
) -> Result<Vec<std::path::PathBuf>, SourceError> {
    let messages = session_messages(codebook, options)?;
    let mut types: Vec<&str> = messages.iter().map(|m| m.1.as_str()).collect();
    types.sort_unstable();
    types.dedup();
    let defs = super::rosbags::msgdefs(&types).map_err(|e| SourceError::format(dir, e))?;
    let schemas: BTreeMap<String, String> = types.iter().map(|t| t.to_string()).zip(defs).collect();
    let (mcap_dir, ros1_dir, ros2_dir) = (dir.join("mcap"), dir.join("ros1"), dir.join("ros2"));
    for d in [&mcap_dir, &ros1_dir, &ros2_dir] {
        std::fs::create_dir_all(d).map_err(SourceError::io(d))?;
    }
    let mcap_path = mcap_dir.join(format!("{SAMPLE_NAME}.mcap"));
    write_mcap(
        &mcap_path,
        &messages,
        &schemas,
        Some(mcap::Compression::Zstd),
        true,
        true,
    )?;
    let bag = ros1_dir.join(format!("{SAMPLE_NAME}.bag"));
    let rosbag2 = ros2_dir.join(SAMPLE_NAME);
    for old in [&bag, &rosbag2] {
        if old.is_dir() {
            std::fs::remove_dir_all(old).map_err(SourceError::io(old))?;
        } else if old.exists() {
            std::fs::remove_file(old).map_err(SourceError::io(old))?;
        }
    }
    super::rosbags::write_samples(&bag, &rosbag2, &messages)
        .map_err(|e| SourceError::format(dir, e))?;
    Ok(vec![mcap_path, bag, rosbag2])
}

/// Without the `rosbags` feature the sample logs cannot be written.
#[cfg(not(feature = "rosbags"))]
pub fn write_samples(
    dir: &Path,
    _codebook: &Codebook,
) -> Result<Vec<std::path::PathBuf>, SourceError> {
    Err(SourceError::format(
        dir,
        format!(
            "the robot samples are written through rosbags. {}",
            super::rosbags::INSTALL_HINT
        ),
    ))
}
