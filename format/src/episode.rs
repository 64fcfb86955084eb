//! `Episode`: the one in-memory form that every source produces and the pipeline consumes.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

/// Where data comes from, as the dataset's `domain` column records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Domain {
    /// Human demonstrations (MANO poses, hand keypoints).
    Human,
    /// Real robot logs and teleoperation.
    Robot,
    /// Simulated rollouts.
    Sim,
}

impl Domain {
    /// Name as stored in shards.
    pub fn as_str(self) -> &'static str {
        match self {
            Domain::Human => "human",
            Domain::Robot => "robot",
            Domain::Sim => "sim",
        }
    }
}

impl fmt::Display for Domain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Domain {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "human" => Ok(Domain::Human),
            "robot" => Ok(Domain::Robot),
            "sim" => Ok(Domain::Sim),
            other => Err(format!(
                "unknown domain `{other}`: expected human, robot or sim"
            )),
        }
    }
}

/// A point cloud: positions in metres and optional colours.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud {
    /// Point positions (metres, in the frame the source documents).
    pub xyz: Vec<[f32; 3]>,
    /// Per-point colours (0-255), when the source has them.
    pub rgb: Option<Vec<[u8; 3]>>,
}

impl PointCloud {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.xyz.len()
    }
    /// True without points.
    pub fn is_empty(&self) -> bool {
        self.xyz.is_empty()
    }
}

/// One point-cloud observation with its time.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudFrame {
    /// Seconds, on the same clock as the episode's joint timestamps.
    pub timestamp: f64,
    /// The cloud.
    pub cloud: PointCloud,
}

/// A row-major matrix of frames x joints.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointMatrix {
    /// Number of joints (columns).
    pub joints: usize,
    /// Values, `frames * joints` long, frame-major.
    pub values: Vec<f64>,
}

impl JointMatrix {
    /// An empty matrix with `joints` columns.
    pub fn new(joints: usize) -> Self {
        Self {
            joints,
            values: Vec::new(),
        }
    }
    /// Builds a matrix from frame-major values.
    pub fn from_values(joints: usize, values: Vec<f64>) -> Self {
        Self { joints, values }
    }
    /// Number of frames (rows).
    pub fn frames(&self) -> usize {
        self.values.len().checked_div(self.joints).unwrap_or(0)
    }
    /// The joint values of one frame.
    pub fn frame(&self, k: usize) -> &[f64] {
        &self.values[k * self.joints..(k + 1) * self.joints]
    }
    /// Appends one frame.
    pub fn push_frame(&mut self, frame: &[f64]) {
        debug_assert_eq!(frame.len(), self.joints);
        self.values.extend_from_slice(frame);
    }
}

/// An episode: one continuous demonstration of one embodiment.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// Unique within the source (e.g. `xhand_right/ep0003`).
    pub id: String,
    /// Source name (`synthetic`, `npy`, ...).
    pub source: String,
    /// Human, robot or sim.
    pub domain: Domain,
    /// Codebook embodiment name.
    pub embodiment: String,
    /// Names of the joints in `positions` columns (codebook joint names).
    pub joint_names: Vec<String>,
    /// Joint sample times in seconds, strictly increasing.
    pub timestamps: Vec<f64>,
    /// Measured joint positions (radians / metres), one row per timestamp.
    pub positions: JointMatrix,
    /// Commanded joint targets, one row per timestamp, when the source records them.
    pub actions: Option<JointMatrix>,
    /// Point-cloud observations, in time order.
    pub clouds: Vec<CloudFrame>,
    /// Language instruction.
    pub instruction: Option<String>,
    /// Free-form facts about the episode (task, file, operator).
    pub metadata: BTreeMap<String, String>,
}

/// Why an episode is malformed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("episode {episode}: {message}")]
pub struct EpisodeError {
    /// The episode id.
    pub episode: String,
    /// What is wrong.
    pub message: String,
}

impl Episode {
    /// Number of joint frames.
    pub fn frames(&self) -> usize {
        self.timestamps.len()
    }

    fn err(&self, message: impl Into<String>) -> EpisodeError {
        EpisodeError {
            episode: self.id.clone(),
            message: message.into(),
        }
    }

    /// Checks shapes, ordering and finiteness, naming the frame and joint at fault.
    pub fn check(&self) -> Result<(), EpisodeError> {
        let d = self.joint_names.len();
        if d == 0 {
            return Err(self.err("no joints"));
        }
        let mut seen = std::collections::BTreeSet::new();
        for n in &self.joint_names {
            if !seen.insert(n.as_str()) {
                return Err(self.err(format!("joint `{n}` listed twice")));
            }
        }
        if self.positions.joints != d {
            return Err(self.err(format!(
                "positions have {} columns, expected {d} (one per joint name)",
                self.positions.joints
            )));
        }
        let n = self.timestamps.len();
        if self.positions.frames() != n || self.positions.values.len() != n * d {
            return Err(self.err(format!(
                "positions have {} values, expected {n} frames x {d} joints",
                self.positions.values.len()
            )));
        }
        if let Some(a) = &self.actions
            && (a.joints != d || a.values.len() != n * d)
        {
            return Err(self.err(format!(
                "actions have {} values in {} columns, expected {n} frames x {d} joints",
                a.values.len(),
                a.joints
            )));
        }
        for (k, t) in self.timestamps.iter().enumerate() {
            if !t.is_finite() {
                return Err(self.err(format!("timestamp of frame {k} is not finite")));
            }
            if k > 0 && *t <= self.timestamps[k - 1] {
                return Err(self.err(format!(
                    "timestamps must increase: frame {k} at {t} s follows {} s",
                    self.timestamps[k - 1]
                )));
            }
        }
        for (name, m) in [
            ("positions", Some(&self.positions)),
            ("actions", self.actions.as_ref()),
        ] {
            let Some(m) = m else { continue };
            if let Some(i) = m.values.iter().position(|v| !v.is_finite()) {
                return Err(self.err(format!(
                    "{name}: value of joint `{}` at frame {} is {}",
                    self.joint_names[i % d],
                    i / d,
                    m.values[i]
                )));
            }
        }
        for (k, c) in self.clouds.iter().enumerate() {
            if !c.timestamp.is_finite() {
                return Err(self.err(format!("point cloud {k}: timestamp is not finite")));
            }
            if k > 0 && c.timestamp < self.clouds[k - 1].timestamp {
                return Err(self.err(format!(
                    "point cloud {k}: timestamp {} s is earlier than the previous cloud's",
                    c.timestamp
                )));
            }
            if let Some(rgb) = &c.cloud.rgb
                && rgb.len() != c.cloud.xyz.len()
            {
                return Err(self.err(format!(
                    "point cloud {k}: {} colours for {} points",
                    rgb.len(),
                    c.cloud.xyz.len()
                )));
            }
            if let Some(p) = c
                .cloud
                .xyz
                .iter()
                .position(|p| p.iter().any(|v| !v.is_finite()))
            {
                return Err(self.err(format!("point cloud {k}: point {p} is not finite")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode() -> Episode {
        Episode {
            id: "e0".into(),
            source: "test".into(),
            domain: Domain::Sim,
            embodiment: "xhand_right".into(),
            joint_names: vec!["a".into(), "b".into()],
            timestamps: vec![0.0, 0.1, 0.2],
            positions: JointMatrix::from_values(2, vec![0.0, 1.0, 0.1, 1.1, 0.2, 1.2]),
            actions: None,
            clouds: vec![],
            instruction: None,
            metadata: BTreeMap::new(),
        }
    }

    #[test]
    fn check_names_frame_and_joint() {
        assert!(episode().check().is_ok());
        let mut e = episode();
        e.positions.values[3] = f64::NAN;
        let msg = e.check().unwrap_err().to_string();
        assert!(msg.contains("joint `b` at frame 1"), "{msg}");
        let mut e = episode();
        e.timestamps[2] = 0.1;
        assert!(e.check().unwrap_err().to_string().contains("frame 2"));
        let mut e = episode();
        e.joint_names[1] = "a".into();
        assert!(e.check().unwrap_err().to_string().contains("twice"));
        assert_eq!(episode().positions.frame(2), &[0.2, 1.2]);
    }
}
