//! The `robot` source: recordings + a mapping file -> [`Episode`]s.
//!
//! `list` finds the recordings (files, rosbag2 directories, directories of them) and splits each into
//! episode windows (log time); `load` reads one window, decodes the mapped topics and builds the episode:
//! the first joint topic's stamps are the frames, other joint topics are interpolated to them (frames they
//! do not cover are dropped and reported, never filled), clouds are brought into the target frame, and
//! times are seconds from the first frame. Resampling to the dataset rate is the pipeline's.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use super::decode::{self, Message, MessageType};
use super::mapping::{Clock, Mapping, ResolvedMapping, SplitMode};
use super::recording::{RawMessage, ReadRequest, ReadResult, Recording, TopicTypes};
use super::tf::{Rigid, TfTree};
use crate::codebook::Codebook;
use crate::episode::{CloudFrame, Episode, JointMatrix, PointCloud};
use crate::sources::{EpisodeKey, Source, SourceError};

/// File extensions taken as recordings when a directory is searched.
const EXTENSIONS: [&str; 3] = ["mcap", "bag", "db3"];

/// One listed unit: an episode window of a recording, or an error to report for that input.
#[derive(Debug, Clone)]
enum Entry {
    Window {
        recording: Recording,
        /// Log-time window `[start, end)`, `None` for the whole recording.
        window: Option<(u64, u64)>,
    },
    Failed {
        path: PathBuf,
        error: String,
    },
}

/// Robot logs (MCAP, ROS1 bags, ROS2 .db3) through a mapping file.
pub struct RobotSource {
    inputs: Vec<PathBuf>,
    mapping: ResolvedMapping,
    entries: Mutex<Vec<Entry>>,
    notes: Mutex<BTreeMap<String, String>>,
}

impl RobotSource {
    /// A source over `inputs` with the mapping file at `mapping` (checked against `codebook`).
    pub fn new(
        inputs: Vec<PathBuf>,
        mapping: &Path,
        codebook: &Codebook,
    ) -> Result<Self, SourceError> {
        Ok(Self::with_mapping(
            inputs,
            Mapping::load(mapping, codebook)?,
        ))
    }

    /// A source with an already resolved mapping.
    pub fn with_mapping(inputs: Vec<PathBuf>, mapping: ResolvedMapping) -> Self {
        Self {
            inputs,
            mapping,
            entries: Mutex::new(Vec::new()),
            notes: Mutex::new(BTreeMap::new()),
        }
    }

    /// What the last run reported besides errors (frames dropped in alignment), one line per episode.
    pub fn notes(&self) -> Vec<String> {
        self.notes
            .lock()
            .map(|n| n.iter().map(|(k, v)| format!("{k}: {v}")).collect())
            .unwrap_or_default()
    }

    fn recordings(&self) -> Result<Vec<PathBuf>, SourceError> {
        let mut out = Vec::new();
        for input in &self.inputs {
            if !input.exists() {
                return Err(SourceError::format(input, "no such file or directory"));
            }
            collect(input, &mut out)?;
        }
        let mut seen = BTreeSet::new();
        out.retain(|p| seen.insert(p.clone()));
        Ok(out)
    }

    fn windows(&self, recording: &Recording) -> Result<Vec<Option<(u64, u64)>>, SourceError> {
        let m = &self.mapping.mapping;
        match m.episodes.split {
            SplitMode::File => Ok(vec![None]),
            SplitMode::Gap => {
                let topic = &m.joints[0].topic;
                let read = recording.read(&ReadRequest {
                    whole: [topic.clone()].into(),
                    ..ReadRequest::default()
                })?;
                require_topic(recording, &read.topics, topic, "first [[joints]] topic")?;
                let gap = (m.episodes.gap.unwrap_or(1.0) * 1e9) as u64;
                let times: Vec<u64> = read.messages.iter().map(|r| r.log_time).collect();
                let mut out = Vec::new();
                let mut start = match times.first() {
                    Some(t) => *t,
                    None => return Ok(Vec::new()),
                };
                for w in times.windows(2) {
                    if w[1].saturating_sub(w[0]) > gap {
                        out.push(Some((start, w[0] + 1)));
                        start = w[1];
                    }
                }
                out.push(Some((start, times[times.len() - 1] + 1)));
                Ok(out)
            }
            SplitMode::Markers => {
                let topic = m.episodes.topic.clone().unwrap_or_default();
                let read = recording.read(&ReadRequest {
                    whole: [topic.clone()].into(),
                    ..ReadRequest::default()
                })?;
                require_topic(recording, &read.topics, &topic, "[episodes] marker topic")?;
                let ty = &read.topics[&topic].0;
                require_type(recording, &topic, ty, MessageType::String)?;
                let mut out = Vec::new();
                let mut open: Option<u64> = None;
                for (k, raw) in read.messages.iter().enumerate() {
                    let text = match decode::decode(MessageType::String, &raw.data, raw.encoding)
                        .map_err(|e| message_error(recording, &topic, k, raw.log_time, e))?
                    {
                        Message::String(s) => s.data,
                        _ => unreachable!("decoded as std_msgs/String"),
                    };
                    let text = text.trim();
                    if text == m.episodes.start {
                        if let Some(s) = open.take() {
                            out.push(Some((s, raw.log_time)));
                        }
                        open = Some(raw.log_time);
                    } else if text == m.episodes.stop
                        && let Some(s) = open.take()
                    {
                        out.push(Some((s, raw.log_time + 1)));
                    }
                }
                if let Some(s) = open {
                    out.push(Some((s, u64::MAX)));
                }
                Ok(out)
            }
        }
    }

    fn load_window(
        &self,
        recording: &Recording,
        window: Option<(u64, u64)>,
        id: &str,
    ) -> Result<Episode, SourceError> {
        let m = &self.mapping.mapping;
        let mut request = ReadRequest {
            window,
            ..ReadRequest::default()
        };
        for (topic, _) in &self.mapping.topics {
            request.windowed.insert(topic.clone());
        }
        for (topic, _) in &self.mapping.poses {
            request.windowed.insert(topic.clone());
        }
        let cloud = m.cloud.as_ref();
        if let Some(c) = cloud {
            request.windowed.insert(c.topic.clone());
            if c.frame.is_some() {
                // Read whole: a cloud near the start of an episode needs the transforms before it.
                request.whole.insert(c.tf.clone());
                request.whole.insert(c.tf_static.clone());
            }
        }
        let instruction_topic = m.instruction.as_ref().and_then(|i| i.topic.clone());
        if let Some(t) = &instruction_topic {
            request.whole.insert(t.clone());
        }
        let read = recording.read(&request)?;
        let by_topic = group(&read);
        let mut damaged = Vec::new();
        if recording.container == super::recording::Container::Mcap {
            for f in &recording.files {
                if let Some(note) = super::mcap::damage_note(f)? {
                    damaged.push(note);
                }
            }
        }

        // Joints: one stream per publisher of a topic (the set of mapped names its messages carry), each
        // filling its own episode columns.
        let mut streams: Vec<(JointStream, Vec<usize>, String)> = Vec::new();
        let mut first_col = 0usize;
        for (topic, joints) in &self.mapping.topics {
            require_topic(recording, &read.topics, topic, "[[joints]] topic")?;
            require_type(
                recording,
                topic,
                &read.topics[topic].0,
                MessageType::JointState,
            )?;
            let msgs = by_topic
                .get(topic.as_str())
                .map(Vec::as_slice)
                .unwrap_or(&[]);
            for (stream, cols) in self.joint_streams(recording, topic, joints, msgs)? {
                let cols = cols.iter().map(|c| first_col + c).collect();
                streams.push((stream, cols, topic.clone()));
            }
            first_col += joints.len();
        }
        for (p, (topic, _)) in m.poses.iter().zip(&self.mapping.poses) {
            require_topic(recording, &read.topics, topic, "[[poses]] topic")?;
            let ty = &read.topics[topic].0;
            let kind = match MessageType::from_name(ty) {
                Some(k @ (MessageType::PoseStamped | MessageType::TransformStamped)) => k,
                _ => {
                    return Err(SourceError::format(
                        &recording.path,
                        format!(
                            "topic {topic} has type `{ty}`, expected {} or {}",
                            MessageType::PoseStamped.name(),
                            MessageType::TransformStamped.name()
                        ),
                    ));
                }
            };
            let msgs = by_topic
                .get(topic.as_str())
                .map(Vec::as_slice)
                .unwrap_or(&[]);
            let stream = self.pose_stream(recording, topic, kind, p.extrinsic, msgs)?;
            let cols = (first_col..first_col + stream.width).collect();
            first_col += stream.width;
            streams.push((stream, cols, topic.clone()));
        }
        let ((reference, reference_cols, _), others) = streams
            .split_first()
            .expect("the mapping has a joint topic");
        if reference.times.is_empty() {
            return Err(SourceError::format(
                &recording.path,
                format!(
                    "episode {id}: topic {} has no messages{}",
                    self.mapping.topics[0].0,
                    if window.is_some() {
                        " in this episode"
                    } else {
                        ""
                    }
                ),
            ));
        }
        let d: usize = first_col;
        let mut times = Vec::with_capacity(reference.times.len());
        let mut values = Vec::with_capacity(reference.times.len() * d);
        let mut dropped: BTreeMap<&str, usize> = BTreeMap::new();
        let max_ns = (m.max_interval * 1e9) as i64;
        let mut row = vec![0.0; d];
        let mut tmp = vec![0.0; d];
        'frames: for (k, &t) in reference.times.iter().enumerate() {
            let w = reference.width;
            for (c, v) in reference_cols
                .iter()
                .zip(&reference.values[k * w..(k + 1) * w])
            {
                row[*c] = *v;
            }
            for (s, cols, topic) in others {
                if !s.sample(t, max_ns, &mut tmp[..s.width]) {
                    *dropped.entry(topic.as_str()).or_insert(0) += 1;
                    continue 'frames;
                }
                for (c, v) in cols.iter().zip(&tmp[..s.width]) {
                    row[*c] = *v;
                }
            }
            times.push(t);
            values.extend_from_slice(&row);
        }
        if !dropped.is_empty() {
            let what: Vec<String> = dropped
                .iter()
                .map(|(t, n)| format!("{n} without a sample of {t} within {} s", m.max_interval))
                .collect();
            damaged.push(format!(
                "{} of {} frames of {} dropped ({})",
                reference.times.len() - times.len(),
                reference.times.len(),
                self.mapping.topics[0].0,
                what.join("; ")
            ));
        }
        if !damaged.is_empty()
            && let Ok(mut n) = self.notes.lock()
        {
            n.insert(id.to_string(), damaged.join("; "));
        }
        let Some(&t0) = times.first() else {
            return Err(SourceError::format(
                &recording.path,
                format!(
                    "episode {id}: no frame where every joint topic has data ({})",
                    dropped
                        .iter()
                        .map(|(t, n)| format!("{t}: {n} frames uncovered"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        };
        let seconds = |t: i64| (t - t0) as f64 * 1e-9;

        // Clouds.
        let mut clouds = Vec::new();
        if let Some(c) = cloud {
            require_topic(recording, &read.topics, &c.topic, "[cloud] topic")?;
            require_type(
                recording,
                &c.topic,
                &read.topics[&c.topic].0,
                MessageType::PointCloud2,
            )?;
            let mut tree = TfTree::default();
            if c.frame.is_some() {
                for (topic, is_static) in [(&c.tf_static, true), (&c.tf, false)] {
                    let Some(msgs) = by_topic.get(topic.as_str()) else {
                        continue;
                    };
                    require_type(
                        recording,
                        topic,
                        &read.topics[topic].0,
                        MessageType::TfMessage,
                    )?;
                    for (k, raw) in msgs.iter().enumerate() {
                        match decode::decode(MessageType::TfMessage, &raw.data, raw.encoding)
                            .map_err(|e| message_error(recording, topic, k, raw.log_time, e))?
                        {
                            Message::TfMessage(tf) => {
                                for t in &tf.transforms {
                                    tree.add(t, is_static);
                                }
                            }
                            _ => unreachable!("decoded as tf2_msgs/TFMessage"),
                        }
                    }
                }
            }
            let fixed = c.extrinsic.map(|x| {
                Rigid::from_transform(&decode::Transform {
                    translation: x.translation,
                    rotation: x.rotation,
                })
            });
            let tolerance = (c.tf_tolerance * 1e9) as i64;
            let msgs = by_topic
                .get(c.topic.as_str())
                .map(Vec::as_slice)
                .unwrap_or(&[]);
            let mut last: Option<i64> = None;
            for (k, raw) in msgs.iter().enumerate() {
                let err = |e: Problem| message_error(recording, &c.topic, k, raw.log_time, e);
                let msg = match decode::decode(MessageType::PointCloud2, &raw.data, raw.encoding)
                    .map_err(|e| err(e.into()))?
                {
                    Message::PointCloud2(p) => p,
                    _ => unreachable!("decoded as sensor_msgs/PointCloud2"),
                };
                let t = message_time(m.clock, msg.header.stamp, raw.log_time)
                    .map_err(|e| err(e.into()))?;
                if let Some(prev) = last
                    && t < prev
                {
                    return Err(err(format!(
                        "stamps must not go back: {:.6} s follows {:.6} s",
                        t as f64 * 1e-9,
                        prev as f64 * 1e-9
                    )
                    .into()));
                }
                last = Some(t);
                let mut points = decode::decode_points(&msg).map_err(|e| err(e.into()))?;
                let transform = match (&c.frame, fixed) {
                    (_, Some(x)) => Some(x),
                    (Some(target), None) => Some(
                        tree.lookup(target, &msg.header.frame_id, t, tolerance)
                            .map_err(|e| err(e.into()))?,
                    ),
                    (None, None) => None,
                };
                if let Some(x) = transform {
                    transform_points(&mut points, &x);
                }
                clouds.push(CloudFrame {
                    timestamp: seconds(t),
                    cloud: points,
                });
            }
        }

        // Instruction.
        let instruction = match &m.instruction {
            None => None,
            Some(i) if i.text.is_some() => i.text.clone(),
            Some(_) => {
                let topic = instruction_topic.clone().unwrap_or_default();
                require_topic(recording, &read.topics, &topic, "[instruction] topic")?;
                require_type(
                    recording,
                    &topic,
                    &read.topics[&topic].0,
                    MessageType::String,
                )?;
                let msgs = by_topic
                    .get(topic.as_str())
                    .map(Vec::as_slice)
                    .unwrap_or(&[]);
                let start = window.map(|w| w.0).unwrap_or(0);
                let pick = msgs
                    .iter()
                    .enumerate()
                    .rev()
                    .find(|(_, r)| r.log_time <= start)
                    .or_else(|| msgs.iter().enumerate().find(|(_, r)| r.log_time > start));
                match pick {
                    None => None,
                    Some((k, raw)) => {
                        match decode::decode(MessageType::String, &raw.data, raw.encoding)
                            .map_err(|e| message_error(recording, &topic, k, raw.log_time, e))?
                        {
                            Message::String(s) => Some(s.data),
                            _ => unreachable!("decoded as std_msgs/String"),
                        }
                    }
                }
            }
        };

        let mut metadata = BTreeMap::new();
        metadata.insert("recording".into(), recording.path.display().to_string());
        metadata.insert("container".into(), recording.container.as_str().to_string());
        metadata.insert("start_time_ns".into(), t0.to_string());
        metadata.insert("mapping".into(), self.mapping.path.display().to_string());
        if !damaged.is_empty() {
            metadata.insert("notes".into(), damaged.join("; "));
        }
        let episode = Episode {
            id: id.to_string(),
            source: "robot".into(),
            domain: m.domain,
            embodiment: m.embodiment.clone(),
            joint_names: self.mapping.joint_names(),
            timestamps: times.iter().map(|&t| seconds(t)).collect(),
            positions: JointMatrix::from_values(d, values),
            actions: None,
            clouds,
            instruction,
            metadata,
        };
        episode
            .check()
            .map_err(|e| SourceError::format(&recording.path, e.to_string()))?;
        Ok(episode)
    }

    /// A pose topic as a nine-channel stream: wrist translation (m) and 6D rotation, in the dataset frame.
    fn pose_stream(
        &self,
        recording: &Recording,
        topic: &str,
        kind: MessageType,
        extrinsic: Option<super::mapping::Extrinsic>,
        msgs: &[&RawMessage],
    ) -> Result<JointStream, SourceError> {
        let clock = self.mapping.mapping.clock;
        let fixed = extrinsic.map(|x| {
            Rigid::from_transform(&decode::Transform {
                translation: x.translation,
                rotation: x.rotation,
            })
        });
        let mut s = JointStream {
            width: 9,
            times: Vec::with_capacity(msgs.len()),
            values: Vec::with_capacity(msgs.len() * 9),
            pose: true,
            angle: vec![false; 9],
        };
        for (k, raw) in msgs.iter().enumerate() {
            let (header, pose) = match decode::decode(kind, &raw.data, raw.encoding)
                .map_err(|e| message_error(recording, topic, k, raw.log_time, e))?
            {
                Message::PoseStamped(p) => (p.header, p.pose),
                Message::TransformStamped(t) => (t.header, t.transform),
                _ => unreachable!("decoded as a pose"),
            };
            let at = |what: Problem| message_error(recording, topic, k, raw.log_time, what);
            let t = message_time(clock, header.stamp, raw.log_time).map_err(|e| at(e.into()))?;
            s.check_next(t, clock).map_err(|e| at(e.into()))?;
            let n = pose.rotation.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !(n > 1e-6 && n.is_finite()) || pose.translation.iter().any(|v| !v.is_finite()) {
                return Err(at(format!(
                    "pose needs a finite position and a non-zero orientation quaternion, got position {:?}, orientation {:?}",
                    pose.translation, pose.rotation
                ).into()));
            }
            let mut x = Rigid::from_transform(&pose);
            if let Some(f) = &fixed {
                x = f.then_after(&x);
            }
            s.values.extend_from_slice(&x.translation);
            s.values.extend_from_slice(&x.rot6d());
            s.times.push(t);
        }
        Ok(s)
    }

    /// A JointState topic's samples, one stream per publisher: messages are grouped by the set of mapped
    /// names they carry (an arm driver and a gripper driver on one `/joint_states` each publish a subset),
    /// and each mapped name is taken from the first group (in order of first message) that carries it.
    /// Returns the streams with the topic columns (indices into `joints`) each fills; the stream holding
    /// the topic's first mapped joint comes first.
    fn joint_streams(
        &self,
        recording: &Recording,
        topic: &str,
        joints: &[super::mapping::ResolvedJoint],
        msgs: &[&RawMessage],
    ) -> Result<Vec<(JointStream, Vec<usize>)>, SourceError> {
        let clock = self.mapping.mapping.clock;
        // Per group (keyed by the mapped columns present, in mapping order): its samples.
        let mut groups: Vec<(Vec<usize>, JointStream)> = Vec::new();
        // Message columns of each mapped joint, cached while the message's names stay the same.
        let mut names: Vec<String> = Vec::new();
        let mut present: Vec<(usize, usize)> = Vec::new();
        let mut seen_names: BTreeSet<String> = BTreeSet::new();
        for (k, raw) in msgs.iter().enumerate() {
            let js = match decode::decode(MessageType::JointState, &raw.data, raw.encoding)
                .map_err(|e| message_error(recording, topic, k, raw.log_time, e))?
            {
                Message::JointState(j) => j,
                _ => unreachable!("decoded as sensor_msgs/JointState"),
            };
            let at = |what: Problem| message_error(recording, topic, k, raw.log_time, what);
            if js.position.len() != js.name.len() {
                return Err(at(format!(
                    "{} positions for {} names",
                    js.position.len(),
                    js.name.len()
                )
                .into()));
            }
            if js.name != names {
                present = joints
                    .iter()
                    .enumerate()
                    .filter_map(|(j, rj)| {
                        js.name.iter().position(|n| *n == rj.name).map(|c| (j, c))
                    })
                    .collect();
                names = js.name.clone();
                if seen_names.len() < 4096 {
                    seen_names.extend(js.name.iter().cloned());
                }
            }
            if present.is_empty() {
                continue; // a publisher of names this mapping does not use
            }
            let key: Vec<usize> = present.iter().map(|p| p.0).collect();
            let g = match groups.iter().position(|(k, _)| *k == key) {
                Some(g) => g,
                None => {
                    groups.push((
                        key.clone(),
                        JointStream {
                            width: key.len(),
                            times: Vec::new(),
                            values: Vec::new(),
                            pose: false,
                            angle: key.iter().map(|&j| joints[j].continuous).collect(),
                        },
                    ));
                    groups.len() - 1
                }
            };
            let s = &mut groups[g].1;
            let t = message_time(clock, js.header.stamp, raw.log_time).map_err(|e| at(e.into()))?;
            s.check_next(t, clock).map_err(|e| at(e.into()))?;
            for &(j, c) in &present {
                let v = js.position[c];
                if !v.is_finite() {
                    return Err(at(
                        format!("joint `{}` position is {v}", joints[j].name).into()
                    ));
                }
                s.values.push(joints[j].factor * v + joints[j].offset);
            }
            s.times.push(t);
        }
        if msgs.is_empty() {
            // No messages in this window: an empty stream, reported by the caller.
            let all: Vec<usize> = (0..joints.len()).collect();
            let stream = JointStream {
                width: joints.len(),
                times: Vec::new(),
                values: Vec::new(),
                pose: false,
                angle: joints.iter().map(|j| j.continuous).collect(),
            };
            return Ok(vec![(stream, all)]);
        }
        // Each mapped joint from the first group that carries it.
        let mut owner: Vec<Option<usize>> = vec![None; joints.len()];
        for (g, (key, _)) in groups.iter().enumerate() {
            for &j in key {
                owner[j].get_or_insert(g);
            }
        }
        if let Some(j) = owner.iter().position(Option::is_none) {
            let mut have: Vec<&str> = seen_names.iter().map(String::as_str).collect();
            have.truncate(64);
            return Err(SourceError::format(
                &recording.path,
                format!(
                    "topic {topic}: joint `{}` (mapped to `{}`) is in no message{}; the names its messages carry: {}",
                    joints[j].name,
                    joints[j].joint,
                    if msgs.is_empty() {
                        " (the topic has no messages here)"
                    } else {
                        ""
                    },
                    if have.is_empty() {
                        "none".to_string()
                    } else {
                        have.join(", ")
                    }
                ),
            ));
        }
        let mut out = Vec::new();
        for (g, (key, stream)) in groups.into_iter().enumerate() {
            let keep: Vec<usize> = (0..key.len())
                .filter(|&i| owner[key[i]] == Some(g))
                .collect();
            if keep.is_empty() {
                continue;
            }
            let cols: Vec<usize> = keep.iter().map(|&i| key[i]).collect();
            let stream = if keep.len() == key.len() {
                stream
            } else {
                stream.select(&keep)
            };
            out.push((stream, cols));
        }
        // The stream with the topic's first mapped joint first (it times the episode for the first topic).
        if let Some(first) = out.iter().position(|(_, cols)| cols.contains(&0)) {
            let s = out.remove(first);
            out.insert(0, s);
        }
        Ok(out)
    }
}

/// One joint or pose topic's samples: stamps (ns) and mapped values (`width` per sample).
struct JointStream {
    width: usize,
    times: Vec<i64>,
    values: Vec<f64>,
    /// A pose stream: translation, then a 6D rotation that is re-orthonormalized after interpolation.
    pose: bool,
    /// Per column: a continuous joint's angle, interpolated the short way round (as the resampler
    /// unwraps it: the step between two samples is taken modulo 2 pi into [-pi, pi]).
    angle: Vec<bool>,
}

impl JointStream {
    /// The stream of columns `keep` only.
    fn select(&self, keep: &[usize]) -> JointStream {
        let w = self.width;
        JointStream {
            width: keep.len(),
            times: self.times.clone(),
            values: self
                .values
                .chunks_exact(w.max(1))
                .flat_map(|row| keep.iter().map(move |&i| row[i]))
                .collect(),
            pose: self.pose,
            angle: keep.iter().map(|&i| self.angle[i]).collect(),
        }
    }

    /// Checks that a sample at `t` may follow the ones so far: stamps must increase.
    fn check_next(&self, t: i64, clock: Clock) -> Result<(), TimeError> {
        match self.times.last() {
            Some(&prev) if t <= prev => Err(TimeError::NotIncreasing {
                clock: match clock {
                    Clock::Header => "header",
                    Clock::Log => "log",
                },
                t: t as f64 * 1e-9,
                prev: prev as f64 * 1e-9,
            }),
            _ => Ok(()),
        }
    }

    /// Values at `t`, interpolated between the samples around it if they are at most `max_ns` apart;
    /// false if the stream does not cover `t`.
    fn sample(&self, t: i64, max_ns: i64, out: &mut [f64]) -> bool {
        let i = self.times.partition_point(|&s| s <= t);
        let w = self.width;
        if i > 0 && self.times[i - 1] == t {
            out.copy_from_slice(&self.values[(i - 1) * w..i * w]);
            return true;
        }
        if i == 0 || i == self.times.len() {
            return false;
        }
        let (t0, t1) = (self.times[i - 1], self.times[i]);
        if t1 - t0 > max_ns {
            return false;
        }
        let a = (t - t0) as f64 / (t1 - t0) as f64;
        let (v0, v1) = (
            &self.values[(i - 1) * w..i * w],
            &self.values[i * w..(i + 1) * w],
        );
        for k in 0..w {
            let mut step = v1[k] - v0[k];
            if self.angle[k] {
                step -= std::f64::consts::TAU * (step / std::f64::consts::TAU).round();
            }
            out[k] = v0[k] + step * a;
        }
        if self.pose {
            orthonormalize_rot6d(&mut out[3..9]);
        }
        true
    }
}

/// Gram-Schmidt on the two columns of a 6D rotation.
fn orthonormalize_rot6d(r: &mut [f64]) {
    let norm = |v: &[f64]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let na = norm(&r[0..3]);
    if na < 1e-12 {
        return;
    }
    r[0..3].iter_mut().for_each(|v| *v /= na);
    let dot = r[0] * r[3] + r[1] * r[4] + r[2] * r[5];
    for k in 0..3 {
        r[3 + k] -= dot * r[k];
    }
    let nb = norm(&r[3..6]);
    if nb >= 1e-12 {
        r[3..6].iter_mut().for_each(|v| *v /= nb);
    }
}

fn transform_points(points: &mut PointCloud, x: &Rigid) {
    for p in &mut points.xyz {
        let q = x.apply([f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]);
        *p = [q[0] as f32, q[1] as f32, q[2] as f32];
    }
}

fn message_time(clock: Clock, stamp: decode::Stamp, log_time: u64) -> Result<i64, TimeError> {
    match clock {
        Clock::Log => Ok(log_time as i64),
        Clock::Header if stamp.is_zero() => Err(TimeError::ZeroStamp),
        Clock::Header => Ok(stamp.nanos()),
    }
}

fn group(read: &ReadResult) -> BTreeMap<&str, Vec<&RawMessage>> {
    let mut out: BTreeMap<&str, Vec<&RawMessage>> = BTreeMap::new();
    for m in &read.messages {
        out.entry(m.topic.as_ref()).or_default().push(m);
    }
    out
}

fn require_topic(
    recording: &Recording,
    topics: &TopicTypes,
    topic: &str,
    role: &str,
) -> Result<(), SourceError> {
    if topics.contains_key(topic) {
        return Ok(());
    }
    let have: Vec<&str> = topics.keys().map(String::as_str).collect();
    Err(SourceError::format(
        &recording.path,
        format!(
            "topic {topic} ({role} of the mapping file) is not in the recording; its topics: {}",
            if have.is_empty() {
                "none".to_string()
            } else {
                have.join(", ")
            }
        ),
    ))
}

fn require_type(
    recording: &Recording,
    topic: &str,
    ty: &str,
    want: MessageType,
) -> Result<(), SourceError> {
    if MessageType::from_name(ty) == Some(want) {
        return Ok(());
    }
    Err(SourceError::format(
        &recording.path,
        format!("topic {topic} has type `{ty}`, expected {}", want.name()),
    ))
}

fn message_error(
    recording: &Recording,
    topic: &str,
    k: usize,
    log_time: u64,
    e: impl Into<Problem>,
) -> SourceError {
    SourceError::Invalid {
        path: recording.path.clone(),
        context: format!(
            "topic {topic}: message {k} (log time {:.3} s): ",
            log_time as f64 * 1e-9
        ),
        source: e.into(),
    }
}

/// What is wrong with one message: a typed error, or a message text.
type Problem = Box<dyn std::error::Error + Send + Sync>;

/// Why a message's time cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimeError {
    /// The stamps of a stream do not increase.
    #[error("{clock} stamps must increase: {t:.6} s follows {prev:.6} s")]
    NotIncreasing {
        /// `header` or `log`.
        clock: &'static str,
        /// This message's time (s).
        t: f64,
        /// The previous message's time (s).
        prev: f64,
    },
    /// A header stamp of 0.
    #[error(
        "header stamp is 0 (unset by the publisher): set clock = \"log\" in the mapping file to use log times"
    )]
    ZeroStamp,
}

/// Adds the recordings under `path`: a recording file, a rosbag2 directory, or a directory searched
/// recursively (in name order).
fn collect(path: &Path, out: &mut Vec<PathBuf>) -> Result<(), SourceError> {
    if path.is_file() || path.join(super::recording::ROSBAG2_METADATA).is_file() {
        out.push(path.to_path_buf());
        return Ok(());
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(SourceError::io(path))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            collect(&p, out)?;
        } else if p
            .extension()
            .is_some_and(|x| EXTENSIONS.iter().any(|e| x == *e))
        {
            out.push(p);
        }
    }
    Ok(())
}

impl Source for RobotSource {
    fn name(&self) -> &str {
        "robot"
    }
    fn inputs(&self) -> Vec<String> {
        crate::sources::display_paths(&self.inputs)
    }
    fn options(&self) -> serde_json::Value {
        serde_json::json!({
            "mapping": self.mapping.path.display().to_string(),
            "embodiment": self.mapping.mapping.embodiment,
            "split": self.mapping.mapping.episodes.split,
            "clock": self.mapping.mapping.clock,
        })
    }
    fn list(&self) -> Result<Vec<EpisodeKey>, SourceError> {
        let mut entries = Vec::new();
        let mut keys = Vec::new();
        for path in self.recordings()? {
            let name = path
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_else(|| path.display().to_string());
            let opened = Recording::open(&path).and_then(|r| {
                let w = self.windows(&r)?;
                Ok((r, w))
            });
            match opened {
                Ok((recording, windows)) if windows.is_empty() => {
                    let e = &self.mapping.mapping.episodes;
                    let why = match e.split {
                        SplitMode::Markers => format!(
                            "no episode: no `{}` marker on {}",
                            e.start,
                            e.topic.as_deref().unwrap_or_default()
                        ),
                        _ => format!("no episode: no messages on {}", self.mapping.topics[0].0),
                    };
                    keys.push(EpisodeKey {
                        id: recording.name(),
                        index: entries.len(),
                        path: Some(path.clone()),
                    });
                    entries.push(Entry::Failed { path, error: why });
                }
                Ok((recording, windows)) => {
                    let split = self.mapping.mapping.episodes.split != SplitMode::File;
                    let name = recording.name();
                    for (k, window) in windows.into_iter().enumerate() {
                        let id = if split {
                            format!("{name}/ep{k:04}")
                        } else {
                            name.clone()
                        };
                        keys.push(EpisodeKey {
                            id,
                            index: entries.len(),
                            path: Some(path.clone()),
                        });
                        entries.push(Entry::Window {
                            recording: recording.clone(),
                            window,
                        });
                    }
                }
                Err(e) => {
                    keys.push(EpisodeKey {
                        id: name,
                        index: entries.len(),
                        path: Some(path.clone()),
                    });
                    let (path, mut error) = match e {
                        SourceError::Format { path, message } => (path, message),
                        SourceError::Invalid {
                            path,
                            context,
                            source,
                        } => (path, format!("{context}{source}")),
                        other => (path, other.to_string()),
                    };
                    // A recording cut short that yields too little to list: say so.
                    if let Ok(Some(note)) = super::mcap::damage_note(&path) {
                        error = format!("{error} ({note})");
                    }
                    entries.push(Entry::Failed { path, error });
                }
            }
        }
        if let Ok(mut e) = self.entries.lock() {
            *e = entries;
        }
        Ok(keys)
    }
    fn load(&self, key: &EpisodeKey) -> Result<Vec<Episode>, SourceError> {
        let entry = self
            .entries
            .lock()
            .ok()
            .and_then(|e| e.get(key.index).cloned())
            .ok_or_else(|| {
                SourceError::Config(format!("robot: episode {} was not listed", key.id))
            })?;
        match entry {
            Entry::Failed { path, error } => Err(SourceError::Format {
                path,
                message: error,
            }),
            Entry::Window { recording, window } => {
                Ok(vec![self.load_window(&recording, window, &key.id)?])
            }
        }
    }
}
