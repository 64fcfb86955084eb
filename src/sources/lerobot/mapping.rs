//! The LeRobot mapping file (TOML): which feature holds the joint state and which the action, and how each
//! element (by name or index) becomes a codebook joint, with the robot mapping file's conventions
//! (`joint = sign * scale * value + offset`; file-wide defaults that entries may override).
//!
//! ```toml
//! embodiment = "so101"                  # codebook embodiment (built in, or from embodiment_dir)
//! embodiment_dir = "embodiments"        # optional: user embodiment files, relative to this file
//! state = "observation.state"           # default
//! action = "action"                     # default; "" for none (actions become next-frame positions)
//! scale = 0.017453292519943295          # file-wide default: degrees -> radians
//! map = [
//!   { name = "shoulder_pan.pos", joint = "shoulder_pan" },
//!   { index = 5, joint = "gripper", scale = 0.01 },
//! ]
//! ```

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::meta::Info;
use crate::codebook::Codebook;
use crate::episode::Domain;
use crate::sources::SourceError;
use crate::sources::joint_map::{ElementDefaults, ElementRef, JointMapElement};

/// A LeRobot mapping file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LerobotMapping {
    /// Codebook embodiment name.
    pub embodiment: String,
    /// Directory of user embodiment files, relative to the mapping file.
    #[serde(default)]
    pub embodiment_dir: Option<PathBuf>,
    /// Domain recorded in the dataset (default robot).
    #[serde(default = "default_domain")]
    pub domain: Domain,
    /// The joint-state feature.
    #[serde(default = "default_state")]
    pub state: String,
    /// The action feature (empty: none).
    #[serde(default = "default_action")]
    pub action: String,
    /// Default sign of the entries.
    #[serde(default)]
    pub sign: Option<f64>,
    /// Default scale of the entries.
    #[serde(default)]
    pub scale: Option<f64>,
    /// Default offset of the entries.
    #[serde(default)]
    pub offset: Option<f64>,
    /// Feature element -> codebook joint.
    pub map: Vec<LerobotEntry>,
}

fn default_domain() -> Domain {
    Domain::Robot
}
fn default_state() -> String {
    "observation.state".into()
}
fn default_action() -> String {
    "action".into()
}

/// One feature element mapped to a codebook joint, by `name` (the feature's `names`) or by `index`: the
/// mapping element shared with the robot mapping file.
pub type LerobotEntry = JointMapElement;

/// A joint of the checked mapping.
#[derive(Debug, Clone, PartialEq)]
pub struct MappedJoint {
    /// Codebook joint name.
    pub joint: String,
    /// Its index in the embodiment.
    pub joint_index: usize,
    /// How the entry names the element (for errors).
    pub element: String,
    /// `sign * scale`.
    pub factor: f64,
    /// Offset.
    pub offset: f64,
}

/// A mapping checked against the codebook (not yet against a dataset).
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedLerobotMapping {
    /// The mapping file.
    pub path: PathBuf,
    /// As written.
    pub mapping: LerobotMapping,
    /// Mapped joints, in embodiment order.
    pub joints: Vec<MappedJoint>,
}

impl LerobotMapping {
    /// Reads a mapping file (errors name the file, line and field).
    pub fn read(path: &Path) -> Result<LerobotMapping, SourceError> {
        let text = std::fs::read_to_string(path).map_err(SourceError::io(path))?;
        toml::from_str(&text)
            .map_err(|e| SourceError::format(path, format!("mapping file: {e}").trim_end()))
    }

    /// The file-wide defaults of the entries.
    pub fn defaults(&self) -> ElementDefaults {
        ElementDefaults {
            sign: self.sign,
            scale: self.scale,
            offset: self.offset,
        }
    }

    /// The user embodiment directory, resolved against the mapping file's directory.
    pub fn embodiment_dir(&self, path: &Path) -> Option<PathBuf> {
        self.embodiment_dir
            .as_ref()
            .map(|d| path.parent().unwrap_or(Path::new(".")).join(d))
    }

    /// Checks the mapping against the codebook.
    pub fn resolve(
        self,
        path: &Path,
        codebook: &Codebook,
    ) -> Result<ResolvedLerobotMapping, SourceError> {
        let bad = |m: String| SourceError::format(path, format!("mapping file: {m}"));
        let emb = codebook
            .embodiment(&self.embodiment)
            .map_err(|e| bad(format!("embodiment: {e}")))?;
        if self.map.is_empty() {
            return Err(bad("`map` is empty".into()));
        }
        let mut joints = Vec::new();
        let mut seen = BTreeSet::new();
        let defaults = self.defaults();
        for e in &self.map {
            let element = e
                .element()
                .map_err(SourceError::invalid(path, "mapping file: "))?
                .to_string();
            let rule = e
                .rule(emb, &defaults)
                .map_err(SourceError::invalid(path, "mapping file: "))?;
            if !seen.insert(e.joint.clone()) {
                return Err(bad(format!("joint `{}` is mapped twice", e.joint)));
            }
            joints.push(MappedJoint {
                joint: e.joint.clone(),
                joint_index: rule.joint_index,
                element,
                factor: rule.factor,
                offset: rule.offset,
            });
        }
        joints.sort_by_key(|j| j.joint_index);
        Ok(ResolvedLerobotMapping {
            path: path.to_path_buf(),
            mapping: self,
            joints,
        })
    }
}

impl ResolvedLerobotMapping {
    /// Column of each mapped joint (in `joints` order) in `feature` of a dataset: by name through the
    /// feature's `names`, or by index; checked against the feature's width.
    pub fn columns(&self, info: &Info, feature: &str) -> Result<Vec<usize>, SourceError> {
        let f = info.feature(feature)?;
        let width = f.width();
        let bad = |m: String| SourceError::format(&info.path, format!("features.{feature}: {m}"));
        if !matches!(f.dtype.as_str(), "float32" | "float64") || f.shape.len() != 1 {
            return Err(bad(format!(
                "is {} of shape {:?}, expected a 1-D float32 or float64 vector",
                f.dtype, f.shape
            )));
        }
        let mut out = Vec::new();
        for (j, e) in self.joints.iter().zip(self.entries_in_joint_order()) {
            let col = match e.element() {
                Ok(ElementRef::Name(n)) => {
                    let names = f.names.as_ref().ok_or_else(|| {
                        bad(format!("has no `names`, so `{n}` (joint `{}`) cannot be found; map it by index", j.joint))
                    })?;
                    names.iter().position(|x| x == n).ok_or_else(|| {
                        bad(format!(
                            "no element `{n}` (joint `{}`); its names: {}",
                            j.joint,
                            names.join(", ")
                        ))
                    })?
                }
                Ok(ElementRef::Index(i)) => i,
                Err(e) => {
                    return Err(SourceError::invalid(
                        &info.path,
                        format!("features.{feature}: "),
                    )(e));
                }
            };
            if col >= width {
                return Err(bad(format!(
                    "{} (joint `{}`) is past its {width} elements",
                    j.element, j.joint
                )));
            }
            out.push(col);
        }
        Ok(out)
    }

    fn entries_in_joint_order(&self) -> Vec<&LerobotEntry> {
        self.joints
            .iter()
            .map(|j| {
                self.mapping
                    .map
                    .iter()
                    .find(|e| e.joint == j.joint)
                    .expect("every mapped joint has its entry")
            })
            .collect()
    }
}
