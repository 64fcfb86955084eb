//! Facts about the upstream layouts that the data files carry: frame rates of numbered-frame formats and
//! DexCap's intrinsics (`human/datasets.toml`), and HOI4D's task definitions (`human/hoi4d_tasks.toml`).

use std::collections::BTreeMap;
use std::sync::OnceLock;

use serde::Deserialize;

use super::HumanFormat;
use super::depth::Intrinsics;

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct Rate {
    rate: f64,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct DexcapFacts {
    rate: f64,
    intrinsics: Intrinsics,
    registration: DexcapRegistrationFacts,
}

/// DexCap's registration constants (`[dexcap.registration]` of `human/datasets.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DexcapRegistrationFacts {
    /// Translation of `between_cam` (its rotation is diag(1, -1, -1)).
    pub camera_translation: [f64; 3],
    /// Translation of `between_cam_2` (left hand tracking camera).
    pub left_translation: [f64; 3],
    /// Translation of `between_cam_3` (right hand tracking camera).
    pub right_translation: [f64; 3],
    /// Default right-hand translation offset (m).
    pub right_offset: [f64; 3],
    /// Default right-hand rotation offset (transforms3d 'sxyz' Euler angles, rad).
    pub right_ori_offset: [f64; 3],
    /// Default left-hand translation offset (m).
    pub left_offset: [f64; 3],
    /// Default left-hand rotation offset (rad).
    pub left_ori_offset: [f64; 3],
}

/// `human/datasets.toml`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct DatasetFacts {
    hoi4d: Rate,
    arctic: Rate,
    egoexo4d: Rate,
    dexycb: Rate,
    dexcap: DexcapFacts,
}

const DATASETS_TOML: &str = include_str!("../../../human/datasets.toml");
const HOI4D_TASKS_TOML: &str = include_str!("../../../human/hoi4d_tasks.toml");

fn facts() -> &'static DatasetFacts {
    static FACTS: OnceLock<DatasetFacts> = OnceLock::new();
    FACTS.get_or_init(|| toml::from_str(DATASETS_TOML).expect("human/datasets.toml is valid"))
}

#[derive(Debug, Clone, Deserialize)]
struct TaskCategory {
    category: String,
    #[serde(flatten)]
    tasks: BTreeMap<String, String>,
}

fn hoi4d_tasks() -> &'static BTreeMap<String, TaskCategory> {
    static TASKS: OnceLock<BTreeMap<String, TaskCategory>> = OnceLock::new();
    TASKS.get_or_init(|| toml::from_str(HOI4D_TASKS_TOML).expect("human/hoi4d_tasks.toml is valid"))
}

/// HOI4D's category name and instruction for a sequence path (`.../C<k>/.../T<k>`).
pub fn hoi4d_instruction(sequence: &str) -> Option<(String, String)> {
    let part = |prefix: char| {
        sequence.split('/').find(|p| {
            p.len() > 1 && p.starts_with(prefix) && p[1..].bytes().all(|b| b.is_ascii_digit())
        })
    };
    let c = hoi4d_tasks().get(part('C')?)?;
    let t = c.tasks.get(part('T')?)?;
    Some((c.category.clone(), t.clone()))
}
/// The frame rate of a format's numbered frames (`human/datasets.toml`; 30 for the others).
pub(super) fn default_rate(format: HumanFormat) -> f64 {
    let f = facts();
    match format {
        HumanFormat::Hoi4d => f.hoi4d.rate,
        HumanFormat::Arctic => f.arctic.rate,
        HumanFormat::Egoexo4d => f.egoexo4d.rate,
        HumanFormat::Dexycb => f.dexycb.rate,
        HumanFormat::Dexcap => f.dexcap.rate,
        _ => 30.0,
    }
}

/// DexCap's registration constants.
pub fn dexcap_registration() -> DexcapRegistrationFacts {
    facts().dexcap.registration
}

/// DexCap's chest-camera depth intrinsics.
pub(super) fn dexcap_intrinsics() -> Intrinsics {
    facts().dexcap.intrinsics
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn data_files_parse() {
        let f = facts();
        assert_eq!(f.hoi4d.rate, 15.0);
        assert_eq!(f.dexcap.intrinsics.fx, 898.2);
        assert_eq!(
            hoi4d_instruction("ZY20210800001/H1/C1/N19/S100/s02/T2"),
            Some(("toy car".into(), "push the toy car".into()))
        );
        assert_eq!(
            hoi4d_instruction("ZY20210800001/H1/C10/N19/S100/s02/T2"),
            None
        );
    }
}
