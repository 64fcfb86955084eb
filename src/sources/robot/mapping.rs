//! The mapping file of a recording setup (TOML): which topics hold what, how JointState names become
//! codebook joints, where point clouds are, the instruction, and how a recording splits into episodes.
//!
//! ```toml
//! embodiment = "xarm7_xhand_right"    # codebook embodiment the joints belong to
//! clock = "header"                    # time of a message: "header" (header.stamp) or "log" (receive time)
//! max_interval = 0.1                  # a second joint topic is interpolated to the first topic's stamps
//!                                     # only between samples at most this far apart (s); else the frame
//!                                     # is dropped and reported
//!
//! [[joints]]                          # one table per JointState topic; many topics fill one embodiment
//! topic = "/xarm/joint_states"
//! map = [
//!   # value = sign * scale * position + offset  (defaults 1, 1, 0; a topic may set its own defaults)
//!   { name = "joint1", joint = "arm_joint1" },
//!   { name = "joint2", joint = "arm_joint2", sign = -1, offset = 0.1 },
//! ]
//!
//! [cloud]                             # optional PointCloud2 topic
//! topic = "/camera/depth/points"
//! frame = "world"                     # resolve header.frame_id to this frame through /tf and /tf_static
//! # extrinsic = { translation = [0.5, 0.0, 0.6], rotation = [0.0, 0.0, 0.0, 1.0] }  # fixed, x y z w
//!
//! [instruction]                       # optional: fixed text, or a std_msgs/String topic
//! text = "pick up the red ball"
//!
//! [episodes]                          # how a recording splits: "file" (default), "gap" or "markers"
//! split = "markers"
//! topic = "/episode/marker"           # std_msgs/String; `start` opens an episode, `stop` closes it
//! ```

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::codebook::{Codebook, FLOATING_WRIST_CHANNELS};
use crate::episode::Domain;
use crate::sources::SourceError;
use crate::sources::joint_map::{ElementDefaults, ElementRef, JointMapElement};

/// Which time a message carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Clock {
    /// `header.stamp` (when the data was measured); String messages, which have no header, use log time.
    #[default]
    Header,
    /// The recording's log (receive) time.
    Log,
}

/// A mapping file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mapping {
    /// Codebook embodiment name.
    pub embodiment: String,
    /// Domain recorded in the dataset (default robot).
    #[serde(default = "default_domain")]
    pub domain: Domain,
    /// Which time messages carry.
    #[serde(default)]
    pub clock: Clock,
    /// Longest interval between two samples of a second joint topic that is interpolated to a stamp of the
    /// first topic (s).
    #[serde(default = "default_max_interval")]
    pub max_interval: f64,
    /// JointState topics; the first is the reference whose stamps become the episode's frames.
    pub joints: Vec<JointTopic>,
    /// Pose topics that drive floating wrists (interpolated to the reference stamps like a second joint
    /// topic).
    #[serde(default)]
    pub poses: Vec<PoseTopic>,
    /// Point clouds.
    #[serde(default)]
    pub cloud: Option<CloudTopic>,
    /// The instruction.
    #[serde(default)]
    pub instruction: Option<InstructionSource>,
    /// Episode splitting.
    #[serde(default)]
    pub episodes: Splitting,
}

fn default_domain() -> Domain {
    Domain::Robot
}

fn default_max_interval() -> f64 {
    0.1
}

/// One JointState topic and its names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointTopic {
    /// Topic name.
    pub topic: String,
    /// Default sign of this topic's entries.
    #[serde(default)]
    pub sign: Option<f64>,
    /// Default scale of this topic's entries.
    #[serde(default)]
    pub scale: Option<f64>,
    /// Default offset of this topic's entries.
    #[serde(default)]
    pub offset: Option<f64>,
    /// JointState name -> codebook joint.
    pub map: Vec<JointEntry>,
}

impl JointTopic {
    /// The topic's defaults for its entries.
    pub fn defaults(&self) -> ElementDefaults {
        ElementDefaults {
            sign: self.sign,
            scale: self.scale,
            offset: self.offset,
        }
    }
}

/// One JointState name mapped to a codebook joint (`joint = sign * scale * position + offset`): the shared
/// mapping element, matched by `name` (`index` is for LeRobot features and is refused here).
pub type JointEntry = JointMapElement;

/// A `geometry_msgs/PoseStamped` or `TransformStamped` topic giving the pose of a floating wrist: it fills
/// the embodiment's nine channels `{prefix}wrist_tx`, `_ty`, `_tz` (m) and `{prefix}wrist_rot6d_0` .. `_5`
/// (the first two columns of the rotation matrix), as the `floating_wrist_6d` part names them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseTopic {
    /// Topic name.
    pub topic: String,
    /// Prefix of the wrist channels in the embodiment (`left_` for `left_wrist_tx`, ...; empty for none).
    #[serde(default)]
    pub prefix: String,
    /// A fixed transform applied to every pose (dataset frame from the pose's frame).
    #[serde(default)]
    pub extrinsic: Option<Extrinsic>,
}

/// A fixed transform: translation (m) and rotation quaternion (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Extrinsic {
    /// Translation (m).
    pub translation: [f64; 3],
    /// Rotation quaternion (x, y, z, w).
    pub rotation: [f64; 4],
}

/// The PointCloud2 topic and how its points reach the dataset frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CloudTopic {
    /// Topic name.
    pub topic: String,
    /// Target frame, resolved from each cloud's `header.frame_id` through the tf topics.
    #[serde(default)]
    pub frame: Option<String>,
    /// Fixed transform from the cloud's frame to the dataset frame (instead of `frame`).
    #[serde(default)]
    pub extrinsic: Option<Extrinsic>,
    /// Dynamic transforms topic.
    #[serde(default = "default_tf")]
    pub tf: String,
    /// Static transforms topic.
    #[serde(default = "default_tf_static")]
    pub tf_static: String,
    /// How far (s) a cloud's stamp may lie outside the span of a dynamic transform's samples.
    #[serde(default = "default_tf_tolerance")]
    pub tf_tolerance: f64,
}

fn default_tf() -> String {
    "/tf".into()
}
fn default_tf_static() -> String {
    "/tf_static".into()
}
fn default_tf_tolerance() -> f64 {
    0.1
}

/// Fixed instruction text or a std_msgs/String topic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstructionSource {
    /// Fixed text.
    #[serde(default)]
    pub text: Option<String>,
    /// Topic: an episode gets the last message at or before its start (else the first one in it).
    #[serde(default)]
    pub topic: Option<String>,
}

/// How a recording splits into episodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SplitMode {
    /// One recording, one episode.
    #[default]
    File,
    /// A new episode after every pause of the first joint topic longer than `gap` seconds.
    Gap,
    /// Marker messages (std_msgs/String) start and stop episodes.
    Markers,
}

/// Episode splitting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Splitting {
    /// The mode.
    #[serde(default)]
    pub split: SplitMode,
    /// `gap`: pause (s, log time of the first joint topic) that separates episodes.
    #[serde(default)]
    pub gap: Option<f64>,
    /// `markers`: the std_msgs/String topic.
    #[serde(default)]
    pub topic: Option<String>,
    /// `markers`: text that starts an episode.
    #[serde(default = "default_start")]
    pub start: String,
    /// `markers`: text that ends one (without it, an episode runs to the next start).
    #[serde(default = "default_stop")]
    pub stop: String,
}

fn default_start() -> String {
    "start".into()
}
fn default_stop() -> String {
    "stop".into()
}

impl Default for Splitting {
    fn default() -> Self {
        Splitting {
            split: SplitMode::File,
            gap: None,
            topic: None,
            start: default_start(),
            stop: default_stop(),
        }
    }
}

/// A JointState name resolved against the codebook.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedJoint {
    /// Name in the messages.
    pub name: String,
    /// Codebook joint name.
    pub joint: String,
    /// `sign * scale`.
    pub factor: f64,
    /// Offset.
    pub offset: f64,
    /// The codebook joint is continuous (its angle wraps at +-pi): interpolated the short way round.
    pub continuous: bool,
}

/// A checked mapping, ready to use.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedMapping {
    /// The mapping file.
    pub path: PathBuf,
    /// As written.
    pub mapping: Mapping,
    /// Per joint topic (in file order): its resolved names.
    pub topics: Vec<(String, Vec<ResolvedJoint>)>,
    /// Per pose topic (in file order): the nine codebook joints it fills.
    pub poses: Vec<(String, Vec<String>)>,
}

impl ResolvedMapping {
    /// Codebook joint names, in mapping order: joint topic by joint topic, then pose topic by pose topic.
    pub fn joint_names(&self) -> Vec<String> {
        self.topics
            .iter()
            .flat_map(|(_, js)| js.iter().map(|j| j.joint.clone()))
            .chain(self.poses.iter().flat_map(|(_, js)| js.iter().cloned()))
            .collect()
    }
}

impl Mapping {
    /// Parses a mapping file (errors name the file, line and field).
    pub fn parse(path: &Path, text: &str) -> Result<Mapping, SourceError> {
        toml::from_str(text)
            .map_err(|e| SourceError::format(path, format!("mapping file: {e}").trim_end()))
    }

    /// Reads and checks a mapping file against the codebook.
    pub fn load(path: &Path, codebook: &Codebook) -> Result<ResolvedMapping, SourceError> {
        let text = crate::limits::read_text(path).map_err(SourceError::io(path))?;
        Self::parse(path, &text)?.resolve(path, codebook)
    }

    /// Checks the mapping against the codebook: the embodiment and every joint exist, no joint is mapped
    /// twice, the numbers make sense.
    pub fn resolve(self, path: &Path, codebook: &Codebook) -> Result<ResolvedMapping, SourceError> {
        let bad = |m: String| Err(SourceError::format(path, format!("mapping file: {m}")));
        let emb = codebook
            .embodiment(&self.embodiment)
            .map_err(|e| SourceError::format(path, format!("mapping file: embodiment: {e}")))?;
        if self.joints.is_empty() {
            return bad(
                "no [[joints]] topic: map at least one sensor_msgs/JointState topic".into(),
            );
        }
        if !(self.max_interval > 0.0 && self.max_interval.is_finite()) {
            return bad(format!(
                "max_interval must be a positive number of seconds, got {}",
                self.max_interval
            ));
        }
        let mut seen_joints: BTreeMap<String, String> = BTreeMap::new();
        let mut seen_topics = BTreeSet::new();
        let mut topics = Vec::new();
        for t in &self.joints {
            if !seen_topics.insert(t.topic.as_str()) {
                return bad(format!("topic {} is listed twice in [[joints]]", t.topic));
            }
            if t.map.is_empty() {
                return bad(format!("topic {}: `map` is empty", t.topic));
            }
            let mut names = BTreeSet::new();
            let mut resolved = Vec::new();
            for e in &t.map {
                let name = match e.element() {
                    Ok(ElementRef::Name(n)) => n,
                    Ok(ElementRef::Index(_)) | Err(_) => {
                        return bad(format!(
                            "topic {}: joint `{}`: give the JointState `name` (`index` is only for LeRobot mappings)",
                            t.topic, e.joint
                        ));
                    }
                };
                if !names.insert(name) {
                    return bad(format!("topic {}: name `{name}` is mapped twice", t.topic));
                }
                let rule = match e.rule(emb, &t.defaults()) {
                    Ok(r) => r,
                    Err(m) => return bad(format!("topic {}: {m}", t.topic)),
                };
                if let Some(prev) = seen_joints.insert(e.joint.clone(), t.topic.clone()) {
                    return bad(format!(
                        "joint `{}` is mapped twice (topics {prev} and {})",
                        e.joint, t.topic
                    ));
                }
                let continuous = emb.joints[rule.joint_index].continuous;
                resolved.push(ResolvedJoint {
                    name: name.to_string(),
                    joint: e.joint.clone(),
                    factor: rule.factor,
                    offset: rule.offset,
                    continuous,
                });
            }
            topics.push((t.topic.clone(), resolved));
        }
        let mut poses = Vec::new();
        for p in &self.poses {
            if !seen_topics.insert(p.topic.as_str()) {
                return bad(format!(
                    "topic {} is listed twice in [[joints]] and [[poses]]",
                    p.topic
                ));
            }
            if let Some(x) = &p.extrinsic {
                check_extrinsic(x).map_err(SourceError::invalid(
                    path,
                    format!("mapping file: [[poses]] {}: ", p.topic),
                ))?;
            }
            let mut names = Vec::new();
            for (channel, axis) in FLOATING_WRIST_CHANNELS {
                let name = format!("{}{channel}", p.prefix);
                let Some(j) = emb.joint_index(&name).map(|i| &emb.joints[i]) else {
                    return bad(format!(
                        "[[poses]] {}: embodiment `{}` has no joint `{name}` (prefix `{}`): a pose needs the nine floating-wrist channels {}",
                        p.topic,
                        emb.name,
                        p.prefix,
                        FLOATING_WRIST_CHANNELS
                            .map(|(c, _)| format!("{}{c}", p.prefix))
                            .join(", ")
                    ));
                };
                let tagged = codebook
                    .vocabulary()
                    .rotation(j.rotation)
                    .map(|r| r.name.as_str());
                if tagged != Some(axis) {
                    return bad(format!(
                        "[[poses]] {}: joint `{name}` has rotation axis `{}`, expected `{axis}`",
                        p.topic,
                        tagged.unwrap_or("?")
                    ));
                }
                if let Some(prev) = seen_joints.insert(name.clone(), p.topic.clone()) {
                    return bad(format!(
                        "joint `{name}` is mapped twice (topics {prev} and {})",
                        p.topic
                    ));
                }
                names.push(name);
            }
            poses.push((p.topic.clone(), names));
        }
        if let Some(c) = &self.cloud {
            if c.frame.is_some() && c.extrinsic.is_some() {
                return bad(format!(
                    "[cloud] {}: give `frame` (resolved through tf) or `extrinsic`, not both",
                    c.topic
                ));
            }
            if let Some(x) = &c.extrinsic {
                check_extrinsic(x).map_err(SourceError::invalid(
                    path,
                    format!("mapping file: [cloud] {}: ", c.topic),
                ))?;
            }
            if c.tf_tolerance.is_nan() || c.tf_tolerance < 0.0 {
                return bad("[cloud] tf_tolerance must not be negative".into());
            }
        }
        if let Some(i) = &self.instruction
            && i.text.is_some() == i.topic.is_some()
        {
            return bad("[instruction] needs exactly one of `text` and `topic`".into());
        }
        match self.episodes.split {
            SplitMode::Gap if !self.episodes.gap.is_some_and(|g| g > 0.0) => {
                return bad("[episodes] split = \"gap\" needs `gap` (seconds, positive)".into());
            }
            SplitMode::Markers if self.episodes.topic.is_none() => {
                return bad(
                    "[episodes] split = \"markers\" needs `topic` (a std_msgs/String topic)".into(),
                );
            }
            _ => {}
        }
        Ok(ResolvedMapping {
            path: path.to_path_buf(),
            mapping: self,
            topics,
            poses,
        })
    }
}

/// An extrinsic that is not a rigid transform.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("extrinsic needs a finite translation and a non-zero rotation quaternion (x, y, z, w)")]
pub struct ExtrinsicError;

fn check_extrinsic(x: &Extrinsic) -> Result<(), ExtrinsicError> {
    let n = x.rotation.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(n > 1e-9 && n.is_finite()) || x.translation.iter().any(|v| !v.is_finite()) {
        return Err(ExtrinsicError);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
embodiment = "xarm7_xhand_right"
[[joints]]
topic = "/arm"
map = [ { name = "j1", joint = "arm_joint1" }, { name = "j2", joint = "arm_joint2", sign = -1, offset = 0.5 } ]
[[joints]]
topic = "/hand"
scale = 2.0
map = [ { name = "tb", joint = "right_hand_thumb_bend_joint" } ]
[cloud]
topic = "/points"
frame = "world"
[episodes]
split = "gap"
gap = 1.5
"#;

    fn resolve(text: &str) -> Result<ResolvedMapping, String> {
        let cb = Codebook::builtin().unwrap();
        let p = Path::new("setup.toml");
        Mapping::parse(p, text)
            .and_then(|m| m.resolve(p, &cb))
            .map_err(|e| e.to_string())
    }

    #[test]
    fn resolves_signs_scales_and_topics() {
        let m = resolve(GOOD).unwrap();
        assert_eq!(
            m.joint_names(),
            ["arm_joint1", "arm_joint2", "right_hand_thumb_bend_joint"]
        );
        assert_eq!(m.topics[0].1[1].factor, -1.0);
        assert_eq!(m.topics[0].1[1].offset, 0.5);
        assert_eq!(m.topics[1].1[0].factor, 2.0);
        assert_eq!(m.mapping.episodes.split, SplitMode::Gap);
        assert_eq!(m.mapping.cloud.as_ref().unwrap().tf_static, "/tf_static");
        assert_eq!(m.mapping.clock, Clock::Header);
    }

    #[test]
    fn errors_name_the_file_and_the_joint() {
        let e = resolve(&GOOD.replace("arm_joint2", "arm_joint9")).unwrap_err();
        assert!(
            e.contains("setup.toml") && e.contains("arm_joint9") && e.contains("/arm"),
            "{e}"
        );
        let e = resolve(&GOOD.replace(
            "\"tb\", joint = \"right_hand_thumb_bend_joint\"",
            "\"tb\", joint = \"arm_joint1\"",
        ))
        .unwrap_err();
        assert!(e.contains("mapped twice"), "{e}");
        let e = resolve(&GOOD.replace("sign = -1", "sign = 2")).unwrap_err();
        assert!(e.contains("sign must be 1 or -1"), "{e}");
        let e = resolve(&GOOD.replace("gap = 1.5", "")).unwrap_err();
        assert!(e.contains("needs `gap`"), "{e}");
        let e = resolve(&GOOD.replace(
            "frame = \"world\"",
            "frame = \"world\"\nextrinsic = { translation = [0, 0, 0], rotation = [0, 0, 0, 1] }",
        ))
        .unwrap_err();
        assert!(e.contains("not both"), "{e}");
        let e = resolve(&GOOD.replace("topic = \"/points\"", "topic = \"/points\"\ncolour = true"))
            .unwrap_err();
        assert!(e.contains("setup.toml") && e.contains("colour"), "{e}");
    }
}
