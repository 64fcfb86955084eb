//! The Embodied Joint Codebook: every joint of every embodiment tagged with a triplet
//! (embodiment id, functional category id, rotation axis id).
//!
//! The data lives in `codebook/` (vocabulary, one file per embodiment, collections); [`load`] parses and
//! validates it, [`Codebook`] answers questions about it.

mod load;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

pub use load::{CodebookError, Location};

/// Environment variable with extra embodiment directories (`:`-separated).
pub const EMBODIMENTS_ENV: &str = "SATDATA_EMBODIMENTS";

/// The compiled-in vocabulary file.
pub(crate) const BUILTIN_VOCABULARY: &str = include_str!("../../../codebook/vocabulary.toml");
/// The compiled-in collections file.
pub(crate) const BUILTIN_COLLECTIONS: &str = include_str!("../../../codebook/collections.toml");
include!(concat!(env!("OUT_DIR"), "/builtin_codebook.rs"));

/// A functional category (the `f` of the triplet), e.g. `index_MCP`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FunctionCategory {
    /// Stable id (1-based; 0 is padding).
    pub id: u16,
    /// Name, e.g. `index_MCP`.
    pub name: String,
    /// Joint type shared across fingers, e.g. `MCP` (used by the frequency tables).
    #[serde(rename = "type")]
    pub joint_type: String,
    /// The digit, where there is one (`thumb`, `index`, ..., `fingerA`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finger: Option<String>,
    /// What the category means.
    pub description: String,
}

/// What a rotation axis entry measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AxisKind {
    /// An angle in radians.
    Rotation,
    /// A length in metres.
    Translation,
    /// One component of a continuous 6D rotation (unitless).
    Rotation6d,
}

/// A rotation axis (the `r` of the triplet), e.g. `flexion_extension`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RotationAxis {
    /// Stable id (1-based; 0 is padding).
    pub id: u16,
    /// Name, e.g. `abduction_adduction`.
    pub name: String,
    /// Angle, length or 6D-rotation component.
    pub kind: AxisKind,
    /// For `rotation6d` axes: which of the six components (0-2 first column, 3-5 second column).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub component: Option<u8>,
    /// What the axis means.
    pub description: String,
}

/// The vocabulary of functional categories and rotation axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Vocabulary {
    /// Vocabulary version.
    pub version: u32,
    /// Functional categories, by id.
    #[serde(rename = "function")]
    pub functions: Vec<FunctionCategory>,
    /// Rotation axes, by id.
    #[serde(rename = "rotation")]
    pub rotations: Vec<RotationAxis>,
}

impl Vocabulary {
    /// The functional category with this id.
    pub fn function(&self, id: u16) -> Option<&FunctionCategory> {
        self.functions.iter().find(|f| f.id == id)
    }
    /// The rotation axis with this id.
    pub fn rotation(&self, id: u16) -> Option<&RotationAxis> {
        self.rotations.iter().find(|r| r.id == id)
    }
    /// For a 6D-rotation axis, its component index (0..6).
    pub fn rot6d_component(&self, rotation_id: u16) -> Option<usize> {
        self.rotation(rotation_id)
            .filter(|r| r.kind == AxisKind::Rotation6d)
            .and_then(|r| r.component)
            .map(usize::from)
    }
    /// The functional category with this name.
    pub fn function_by_name(&self, name: &str) -> Option<&FunctionCategory> {
        self.functions.iter().find(|f| f.name == name)
    }
    /// The rotation axis with this name.
    pub fn rotation_by_name(&self, name: &str) -> Option<&RotationAxis> {
        self.rotations.iter().find(|r| r.name == name)
    }
}

/// Which side of the body a joint (or an embodiment) belongs to.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, Default,
)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// Not sided (an arm of a single-arm robot, a gripper).
    #[default]
    None,
    /// Left.
    Left,
    /// Right.
    Right,
}

impl Side {
    /// Numeric code stored in shards: 0 none, 1 left, 2 right.
    pub fn code(self) -> u8 {
        match self {
            Side::None => 0,
            Side::Left => 1,
            Side::Right => 2,
        }
    }
    /// Name as written in files.
    pub fn as_str(self) -> &'static str {
        match self {
            Side::None => "none",
            Side::Left => "left",
            Side::Right => "right",
        }
    }
}

/// What an embodiment is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EmbodimentKind {
    /// A robot hand.
    Hand,
    /// A human hand model (MANO).
    HumanHand,
    /// A robot arm.
    Arm,
    /// A gripper.
    Gripper,
    /// A floating frame (a free wrist or base pose).
    Floating,
    /// Several parts (arm + hand, bimanual).
    Composite,
}

impl EmbodimentKind {
    /// Name as written in files.
    pub fn as_str(self) -> &'static str {
        match self {
            EmbodimentKind::Hand => "hand",
            EmbodimentKind::HumanHand => "human_hand",
            EmbodimentKind::Arm => "arm",
            EmbodimentKind::Gripper => "gripper",
            EmbodimentKind::Floating => "floating",
            EmbodimentKind::Composite => "composite",
        }
    }
}

/// A coupling: the joint's value is `multiplier * q[source] + offset`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mimic {
    /// Name of the source joint.
    pub joint: String,
    /// Index of the source joint in the embodiment.
    pub joint_index: usize,
    /// Multiplier.
    pub multiplier: f64,
    /// Offset (radians or metres).
    pub offset: f64,
}

/// One joint of an embodiment with its codebook tags.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Joint {
    /// Vendor joint name (with the part prefix in composites).
    pub name: String,
    /// Functional category id.
    pub function: u16,
    /// Rotation axis id.
    pub rotation: u16,
    /// Lower limit (radians, metres for translations).
    pub lower: f64,
    /// Upper limit.
    pub upper: f64,
    /// The coupling, when the joint follows another one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mimic: Option<Mimic>,
    /// True for a joint without hard stops whose angle wraps.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub continuous: bool,
    /// Body side.
    pub side: Side,
}

impl Joint {
    /// True when the joint moves on its own (is not a mimic of another joint).
    pub fn is_independent(&self) -> bool {
        self.mimic.is_none()
    }
}

/// The (e, f, r) triplet of a joint token.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct Triplet {
    /// Embodiment id.
    pub embodiment: u16,
    /// Functional category id.
    pub function: u16,
    /// Rotation axis id.
    pub rotation: u16,
}

/// A robot, hand model or composite with its joints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Embodiment {
    /// Stable embodiment id.
    pub id: u16,
    /// Unique name.
    pub name: String,
    /// Human-readable name.
    pub display_name: String,
    /// What it is.
    pub kind: EmbodimentKind,
    /// Side of the whole embodiment.
    pub side: Side,
    /// Maker, where there is one.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub vendor: String,
    /// Where the joint facts come from.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub facts: String,
    /// Joints; the position in this list is the joint index.
    pub joints: Vec<Joint>,
}

impl Embodiment {
    /// Index of the joint with this name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }
    /// The triplet of joint `index`.
    pub fn triplet(&self, index: usize) -> Option<Triplet> {
        self.joints.get(index).map(|j| Triplet {
            embodiment: self.id,
            function: j.function,
            rotation: j.rotation,
        })
    }
    /// Number of joints that move on their own.
    pub fn independent_joint_count(&self) -> usize {
        self.joints.iter().filter(|j| j.is_independent()).count()
    }
    /// Groups of six consecutive joints that hold one 6D rotation (components 0..5 in order), by joint index.
    pub fn rot6d_groups(&self, vocabulary: &Vocabulary) -> Vec<[usize; 6]> {
        rot6d_groups(
            &self.joints.iter().map(|j| j.rotation).collect::<Vec<_>>(),
            vocabulary,
        )
    }
}

/// Where an embodiment was defined (for error messages and `codebook show`).
#[derive(Debug, Clone, PartialEq)]
pub struct Origin {
    /// File the embodiment came from (repository-relative for built-in files).
    pub file: String,
    /// True for the files compiled into satdata.
    pub builtin: bool,
    /// Where each joint is declared: its own line (for mirrored hands, its line in the mirrored file).
    pub joint_locations: Vec<Location>,
    /// For joints of composites: the line of the part that brought the joint in.
    pub part_locations: Vec<Option<Location>>,
}

/// The loaded, validated codebook.
#[derive(Debug, Clone)]
pub struct Codebook {
    vocabulary: Vocabulary,
    embodiments: Vec<Embodiment>,
    origins: Vec<Origin>,
    collections: BTreeMap<String, Vec<String>>,
}

/// A serializable copy of the parts of a codebook a dataset uses (stored in the manifest).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CodebookSnapshot {
    /// The full vocabulary.
    pub vocabulary: Vocabulary,
    /// The embodiments, by id.
    pub embodiments: Vec<Embodiment>,
}

impl CodebookSnapshot {
    /// SHA-256 (hex) of the snapshot's canonical JSON form.
    pub fn hash(&self) -> String {
        let json = serde_json::to_vec(self).expect("snapshot serializes");
        hex(&Sha256::digest(&json))
    }
    /// The embodiment with this id.
    pub fn embodiment(&self, id: u16) -> Option<&Embodiment> {
        self.embodiments.iter().find(|e| e.id == id)
    }
}

/// The joints of the `floating_wrist_6d` part, in order, as (joint name, rotation axis): the channels that
/// sources with wrist poses fill (human hands, robot pose topics), after the part's prefix.
pub const FLOATING_WRIST_CHANNELS: [(&str, &str); 9] = [
    ("wrist_tx", "translation_x"),
    ("wrist_ty", "translation_y"),
    ("wrist_tz", "translation_z"),
    ("wrist_rot6d_0", "rot6d_0"),
    ("wrist_rot6d_1", "rot6d_1"),
    ("wrist_rot6d_2", "rot6d_2"),
    ("wrist_rot6d_3", "rot6d_3"),
    ("wrist_rot6d_4", "rot6d_4"),
    ("wrist_rot6d_5", "rot6d_5"),
];

/// Finds runs of six rotation ids that are the 6D components 0..5 in order; returns their positions.
pub fn rot6d_groups(rotations: &[u16], vocabulary: &Vocabulary) -> Vec<[usize; 6]> {
    let mut out = Vec::new();
    let mut i = 0;
    while i + 6 <= rotations.len() {
        if (0..6).all(|k| vocabulary.rot6d_component(rotations[i + k]) == Some(k)) {
            out.push([i, i + 1, i + 2, i + 3, i + 4, i + 5]);
            i += 6;
        } else {
            i += 1;
        }
    }
    out
}

/// Lower-case hex of bytes.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl Codebook {
    /// The built-in codebook only.
    pub fn builtin() -> Result<Codebook, CodebookError> {
        Self::with_user_dirs(&[])
    }

    /// The built-in codebook plus the embodiment files (`*.toml`) of each directory.
    pub fn with_user_dirs(dirs: &[PathBuf]) -> Result<Codebook, CodebookError> {
        let mut files: Vec<load::SourceFile> = BUILTIN_EMBODIMENTS
            .iter()
            .map(|(name, text)| load::SourceFile {
                path: (*name).to_string(),
                text: (*text).to_string(),
                builtin: true,
            })
            .collect();
        for dir in dirs {
            files.extend(load::read_dir(dir)?);
        }
        load::build(
            load::SourceFile {
                path: "codebook/vocabulary.toml".into(),
                text: BUILTIN_VOCABULARY.into(),
                builtin: true,
            },
            load::SourceFile {
                path: "codebook/collections.toml".into(),
                text: BUILTIN_COLLECTIONS.into(),
                builtin: true,
            },
            files,
        )
    }

    /// Like [`Codebook::with_user_dirs`], adding the directories named by `SATDATA_EMBODIMENTS`.
    pub fn with_user_dirs_and_env(dirs: &[PathBuf]) -> Result<Codebook, CodebookError> {
        let mut all = env_dirs();
        all.extend(dirs.iter().cloned());
        Self::with_user_dirs(&all)
    }

    /// Loads a complete codebook directory (`vocabulary.toml`, `collections.toml`, `embodiments/`) from disk.
    pub fn from_dir(dir: &Path) -> Result<Codebook, CodebookError> {
        let read = |name: &str| -> Result<load::SourceFile, CodebookError> {
            let path = dir.join(name);
            let text = std::fs::read_to_string(&path).map_err(|source| CodebookError::Io {
                file: path.display().to_string(),
                source,
            })?;
            Ok(load::SourceFile {
                path: path.display().to_string(),
                text,
                builtin: false,
            })
        };
        let vocabulary = read("vocabulary.toml")?;
        let collections = read("collections.toml")?;
        let files = load::read_dir(&dir.join("embodiments"))?;
        load::build(vocabulary, collections, files)
    }

    /// The vocabulary.
    pub fn vocabulary(&self) -> &Vocabulary {
        &self.vocabulary
    }

    /// All embodiments (parts excluded), by id.
    pub fn embodiments(&self) -> &[Embodiment] {
        &self.embodiments
    }

    /// Where the embodiment with this name was defined.
    pub fn origin(&self, name: &str) -> Option<&Origin> {
        self.embodiments
            .iter()
            .position(|e| e.name == name)
            .map(|i| &self.origins[i])
    }

    /// The embodiment with this name.
    pub fn embodiment(&self, name: &str) -> Result<&Embodiment, CodebookError> {
        self.embodiments
            .iter()
            .find(|e| e.name == name)
            .ok_or_else(|| CodebookError::UnknownEmbodiment {
                name: name.to_string(),
                known: self.names_hint(name),
            })
    }

    /// The embodiment with this id.
    pub fn embodiment_by_id(&self, id: u16) -> Option<&Embodiment> {
        self.embodiments.iter().find(|e| e.id == id)
    }

    /// Named groups of embodiments (`collections.toml`).
    pub fn collections(&self) -> &BTreeMap<String, Vec<String>> {
        &self.collections
    }

    /// Resolves names and `@collection` references into embodiments, in the order given, without repeats.
    pub fn select(&self, names: &[String]) -> Result<Vec<&Embodiment>, CodebookError> {
        let mut out: Vec<&Embodiment> = Vec::new();
        for name in names {
            let members: Vec<&str> = match name.strip_prefix('@') {
                Some(group) => self
                    .collections
                    .get(group)
                    .ok_or_else(|| CodebookError::UnknownCollection {
                        name: group.to_string(),
                        known: self
                            .collections
                            .keys()
                            .cloned()
                            .collect::<Vec<_>>()
                            .join(", "),
                    })?
                    .iter()
                    .map(String::as_str)
                    .collect(),
                None => vec![name.as_str()],
            };
            for m in members {
                let e = self.embodiment(m)?;
                if !out.iter().any(|o| o.id == e.id) {
                    out.push(e);
                }
            }
        }
        Ok(out)
    }

    /// A snapshot holding the vocabulary and the embodiments with these ids.
    pub fn snapshot(&self, embodiment_ids: &[u16]) -> CodebookSnapshot {
        let mut ids = embodiment_ids.to_vec();
        ids.sort_unstable();
        ids.dedup();
        CodebookSnapshot {
            vocabulary: self.vocabulary.clone(),
            embodiments: ids
                .iter()
                .filter_map(|id| self.embodiment_by_id(*id).cloned())
                .collect(),
        }
    }

    fn names_hint(&self, wanted: &str) -> String {
        let lower = wanted.to_ascii_lowercase();
        let stem = lower.split('_').next().unwrap_or("");
        let close: Vec<&str> = self
            .embodiments
            .iter()
            .map(|e| e.name.as_str())
            .filter(|n| !stem.is_empty() && n.contains(stem))
            .collect();
        if close.is_empty() {
            "run `satdata codebook list` for the known names".to_string()
        } else {
            format!("did you mean {}?", close.join(", "))
        }
    }
}

/// Directories named by `SATDATA_EMBODIMENTS`.
pub fn env_dirs() -> Vec<PathBuf> {
    std::env::var_os(EMBODIMENTS_ENV)
        .map(|v| {
            std::env::split_paths(&v)
                .filter(|p| !p.as_os_str().is_empty())
                .collect()
        })
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floating_wrist_channels_are_the_parts_joints() {
        let cb = Codebook::builtin().expect("built-in codebook is valid");
        for (embodiment, prefix) in [
            ("mano_right", ""),
            ("dexcap", "left_"),
            ("dexcap", "right_"),
        ] {
            let e = cb.embodiment(embodiment).expect("embodiment");
            for (name, axis) in FLOATING_WRIST_CHANNELS {
                let name = format!("{prefix}{name}");
                let j = &e.joints[e.joint_index(&name).expect(&name)];
                let tagged = cb
                    .vocabulary()
                    .rotation(j.rotation)
                    .map(|r| r.name.as_str());
                assert_eq!(tagged, Some(axis), "{embodiment} {name}");
            }
        }
    }

    #[test]
    fn builtin_codebook_loads_and_ids_are_stable() {
        let cb = Codebook::builtin().expect("built-in codebook is valid");
        let v = cb.vocabulary();
        assert_eq!(v.function_by_name("thumb_CMC").map(|f| f.id), Some(1));
        assert_eq!(v.function_by_name("index_MCP").map(|f| f.id), Some(7));
        assert_eq!(v.function_by_name("wrist").map(|f| f.id), Some(26));
        assert_eq!(
            v.rotation_by_name("flexion_extension").map(|r| r.id),
            Some(1)
        );
        assert_eq!(v.rotation_by_name("rot6d_5").map(|r| r.id), Some(15));
        let x = cb.embodiment("xhand_right").expect("xhand_right");
        assert_eq!(x.id, 3);
        assert_eq!(x.joints.len(), 12);
        assert_eq!(
            x.triplet(0),
            Some(Triplet {
                embodiment: 3,
                function: 1,
                rotation: 2
            })
        );
    }

    #[test]
    fn snapshot_hash_is_stable_for_equal_input() {
        let cb = Codebook::builtin().expect("codebook");
        let a = cb.snapshot(&[3, 1]);
        let b = cb.snapshot(&[1, 3, 3]);
        assert_eq!(a, b);
        assert_eq!(a.hash(), b.hash());
        assert_ne!(a.hash(), cb.snapshot(&[3]).hash());
    }
}
