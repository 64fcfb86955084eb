//! The element rule shared by the mapping files (the robot recording mapping and the LeRobot mapping):
//! one source element (a JointState name, a LeRobot feature element by name or index) becomes a codebook
//! joint as `joint = sign * scale * value + offset`, each of the three falling back to a default given
//! for a whole topic or file (then to 1, 1, 0).

use serde::{Deserialize, Serialize};

use crate::codebook::Embodiment;

/// One source element mapped to a codebook joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointMapElement {
    /// The element's name (a JointState name, or an entry of a LeRobot feature's `names`).
    #[serde(default)]
    pub name: Option<String>,
    /// The element's 0-based index (LeRobot features only).
    #[serde(default)]
    pub index: Option<usize>,
    /// Codebook joint of the embodiment.
    pub joint: String,
    /// +1 or -1.
    #[serde(default)]
    pub sign: Option<f64>,
    /// Multiplier (e.g. degrees to radians).
    #[serde(default)]
    pub scale: Option<f64>,
    /// Added after scaling (rad or m).
    #[serde(default)]
    pub offset: Option<f64>,
}

/// Defaults of sign, scale and offset for the elements of a topic or file.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ElementDefaults {
    /// Default sign.
    pub sign: Option<f64>,
    /// Default scale.
    pub scale: Option<f64>,
    /// Default offset.
    pub offset: Option<f64>,
}

/// How an element is found in its source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElementRef<'a> {
    /// By name.
    Name(&'a str),
    /// By index.
    Index(usize),
}

impl std::fmt::Display for ElementRef<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ElementRef::Name(n) => write!(f, "`{n}`"),
            ElementRef::Index(i) => write!(f, "index {i}"),
        }
    }
}

/// The checked rule of an element: `joint = factor * value + offset`, with `joint_index` the joint's place
/// in the embodiment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElementRule {
    /// Index of the codebook joint in the embodiment.
    pub joint_index: usize,
    /// `sign * scale`.
    pub factor: f64,
    /// Offset.
    pub offset: f64,
}

/// Why a map element is not a valid rule; each names the joint.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JointMapError {
    /// Neither or both of `name` and `index`.
    #[error("joint `{joint}`: give exactly one of `name` and `index`")]
    Element {
        /// The codebook joint.
        joint: String,
    },
    /// The embodiment has no such joint.
    #[error(
        "{element} -> joint `{joint}`, which embodiment `{embodiment}` does not have (its joints: {known})"
    )]
    UnknownJoint {
        /// The element (`name `x``, `index 3`, or `an entry`).
        element: String,
        /// The codebook joint.
        joint: String,
        /// The embodiment.
        embodiment: String,
        /// The embodiment's joints, comma separated.
        known: String,
    },
    /// A sign other than 1 or -1.
    #[error("joint `{joint}`: sign must be 1 or -1, got {sign}")]
    Sign {
        /// The codebook joint.
        joint: String,
        /// The sign given.
        sign: f64,
    },
    /// A zero or non-finite scale, or a non-finite offset.
    #[error("joint `{joint}`: scale must be finite and non-zero and offset finite")]
    Scale {
        /// The codebook joint.
        joint: String,
    },
}

impl JointMapElement {
    /// How the element is found: exactly one of `name` and `index`.
    pub fn element(&self) -> Result<ElementRef<'_>, JointMapError> {
        match (&self.name, self.index) {
            (Some(n), None) => Ok(ElementRef::Name(n)),
            (None, Some(i)) => Ok(ElementRef::Index(i)),
            _ => Err(JointMapError::Element {
                joint: self.joint.clone(),
            }),
        }
    }

    /// Checks the element against `emb` and `defaults`: the joint exists, sign is +-1, scale finite and
    /// non-zero, offset finite. Errors name the element and the joint (the caller adds file and topic).
    pub fn rule(
        &self,
        emb: &Embodiment,
        defaults: &ElementDefaults,
    ) -> Result<ElementRule, JointMapError> {
        let Some(joint_index) = emb.joint_index(&self.joint) else {
            let known: Vec<&str> = emb.joints.iter().map(|j| j.name.as_str()).collect();
            let element = self
                .element()
                .map(|e| e.to_string())
                .unwrap_or_else(|_| "an entry".into());
            return Err(JointMapError::UnknownJoint {
                element,
                joint: self.joint.clone(),
                embodiment: emb.name.clone(),
                known: known.join(", "),
            });
        };
        let sign = self.sign.or(defaults.sign).unwrap_or(1.0);
        let scale = self.scale.or(defaults.scale).unwrap_or(1.0);
        let offset = self.offset.or(defaults.offset).unwrap_or(0.0);
        if sign != 1.0 && sign != -1.0 {
            return Err(JointMapError::Sign {
                joint: self.joint.clone(),
                sign,
            });
        }
        if !(scale.is_finite() && scale != 0.0 && offset.is_finite()) {
            return Err(JointMapError::Scale {
                joint: self.joint.clone(),
            });
        }
        Ok(ElementRule {
            joint_index,
            factor: sign * scale,
            offset,
        })
    }
}
