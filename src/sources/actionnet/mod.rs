//! Fourier ActionNet episodes (`<ULID>.hdf5`, FFTAI/fourier-lerobot DATASET.md and
//! scripts/convert_hdf5_to_lerobot.py) onto `fourier_gr1` (32 robot joints: GR1-T1/T2) or `fourier_gr2`
//! (29 robot joints) with 6-DoF hands, or `fourier_gr1_12dof` / `fourier_gr2_12dof` with 12-DoF hands.
//! Needs the `hdf5` feature.
//!
//! Keys read (each (T, D), or (D, T) as DATASET.md draws them, recognised by the known widths):
//! - `/state/robot`, `/action/robot`: (T, 32) GR1 in the converter's `STATE_JOINT_NAMES` order (legs 0-11,
//!   waist 12-14, head 15-17, left arm 18-24, right arm 25-31), or (T, 29) GR2 in the GR2 urdf order
//!   (legs 0-11, waist 12, head 13-14, left arm 15-21, right arm 22-28);
//! - `/state/hand`, `/action/hand`: (T, 12) 6-DoF hands, per side L_ then R_: pinky, ring, middle, index
//!   proximal, thumb proximal pitch, thumb proximal yaw (the converter's `STATE_HAND6DOF_NAMES`); or (T, 24)
//!   12-DoF hands, per side L_ then R_ in [`HAND12_JOINTS`] order (an assumption, see there);
//! - `/state/pose` (T, 27): checked for its shape; not stored, since the end-link poses follow from the arm
//!   joints (the embodiments have no floating channels);
//! - `/timestamp` (T,): seconds; frames whose stamp does not increase are dropped (the converter drops
//!   them too) and counted;
//! - `metadata.json` beside the files (`[{"id": ULID, "prompt": ...}]`): the prompt is the instruction.
//!
//! Legs, waist and head are not codebook joints of these embodiments and are left out (the converter also
//! drops the legs). `<ULID>/top/depth.mkv` (z16 depth) would give point clouds with a video decoder, which
//! satdata does not have: episodes have no clouds, and the source's notes say so.

#[cfg(feature = "hdf5")]
mod read;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::codebook::Codebook;
use crate::episode::{Episode, JointMatrix};
use crate::sources::{EpisodeKey, Source, SourceError};

/// GR1-T1/T2 robot joints, in the order of `/state/robot` (fourier-lerobot `STATE_JOINT_NAMES`).
pub const GR1_JOINTS: [&str; 32] = [
    "left_hip_roll_joint",
    "left_hip_yaw_joint",
    "left_hip_pitch_joint",
    "left_knee_pitch_joint",
    "left_ankle_pitch_joint",
    "left_ankle_roll_joint",
    "right_hip_roll_joint",
    "right_hip_yaw_joint",
    "right_hip_pitch_joint",
    "right_knee_pitch_joint",
    "right_ankle_pitch_joint",
    "right_ankle_roll_joint",
    "waist_yaw_joint",
    "waist_pitch_joint",
    "waist_roll_joint",
    "head_yaw_joint",
    "head_roll_joint",
    "head_pitch_joint",
    "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint",
    "left_shoulder_yaw_joint",
    "left_elbow_pitch_joint",
    "left_wrist_yaw_joint",
    "left_wrist_roll_joint",
    "left_wrist_pitch_joint",
    "right_shoulder_pitch_joint",
    "right_shoulder_roll_joint",
    "right_shoulder_yaw_joint",
    "right_elbow_pitch_joint",
    "right_wrist_yaw_joint",
    "right_wrist_roll_joint",
    "right_wrist_pitch_joint",
];

/// GR2 robot joints, in urdf order (FFTAI fourier_aurora_sdk GR2 robot specs).
pub const GR2_JOINTS: [&str; 29] = [
    "left_hip_pitch_joint",
    "left_hip_roll_joint",
    "left_hip_yaw_joint",
    "left_knee_pitch_joint",
    "left_ankle_pitch_joint",
    "left_ankle_roll_joint",
    "right_hip_pitch_joint",
    "right_hip_roll_joint",
    "right_hip_yaw_joint",
    "right_knee_pitch_joint",
    "right_ankle_pitch_joint",
    "right_ankle_roll_joint",
    "waist_yaw_joint",
    "head_yaw_joint",
    "head_pitch_joint",
    "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint",
    "left_shoulder_yaw_joint",
    "left_elbow_pitch_joint",
    "left_wrist_yaw_joint",
    "left_wrist_pitch_joint",
    "left_wrist_roll_joint",
    "right_shoulder_pitch_joint",
    "right_shoulder_roll_joint",
    "right_shoulder_yaw_joint",
    "right_elbow_pitch_joint",
    "right_wrist_yaw_joint",
    "right_wrist_pitch_joint",
    "right_wrist_roll_joint",
];

/// 6-DoF hand columns of `/state/hand` (fourier-lerobot `STATE_HAND6DOF_NAMES`).
pub const HAND6_JOINTS: [&str; 12] = [
    "L_pinky_proximal_joint",
    "L_ring_proximal_joint",
    "L_middle_proximal_joint",
    "L_index_proximal_joint",
    "L_thumb_proximal_pitch_joint",
    "L_thumb_proximal_yaw_joint",
    "R_pinky_proximal_joint",
    "R_ring_proximal_joint",
    "R_middle_proximal_joint",
    "R_index_proximal_joint",
    "R_thumb_proximal_pitch_joint",
    "R_thumb_proximal_yaw_joint",
];

/// 12-DoF hand columns of a (T, 24) `/state/hand`, left hand then right hand.
///
/// No published ActionNet file or converter names these 24 columns (DATASET.md only says "12 for each
/// hand"), so the order is an assumption from FFTAI/teleoperation, the recorder that writes these files:
/// - it stores `np.hstack([left, right])` of the two hands' SDK positions (`player.py` `observe`,
///   `data_collection.py`), hence left then right;
/// - for the 6-DoF hand, the column names fourier-lerobot publishes (`STATE_HAND6DOF_NAMES`: pinky, ring,
///   middle, index, thumb pitch, thumb yaw) are exactly the `target_joint_names` of that repository's 6-DoF
///   hand configs (`configs/hand/fourier.yaml`, `fourier_dexpilot.yaml`); by the same convention the
///   12-DoF columns are the `target_joint_names` of its 12-DoF configs (`fourier_12dof.yaml`,
///   `fourier_12dof_dexpilot.yaml`, both the same list), used here;
/// - those configs' SDK ranges (`range_max`: 800 steps at the third place, 5300 for the long finger
///   joints) fit that order: the third joint is the index metacarpal, the small sideways splay.
///
/// Values are taken as joint angles in radians, as for the 6-DoF hand; values outside the URDF limits are
/// caught by the ingest's limits check.
pub const HAND12_JOINTS: [&str; 24] = [
    "L_index_intermediate_joint",
    "L_index_proximal_joint",
    "L_index_metacarpal_joint",
    "L_middle_intermediate_joint",
    "L_middle_proximal_joint",
    "L_ring_intermediate_joint",
    "L_ring_proximal_joint",
    "L_pinky_intermediate_joint",
    "L_pinky_proximal_joint",
    "L_thumb_distal_joint",
    "L_thumb_proximal_pitch_joint",
    "L_thumb_proximal_yaw_joint",
    "R_index_intermediate_joint",
    "R_index_proximal_joint",
    "R_index_metacarpal_joint",
    "R_middle_intermediate_joint",
    "R_middle_proximal_joint",
    "R_ring_intermediate_joint",
    "R_ring_proximal_joint",
    "R_pinky_intermediate_joint",
    "R_pinky_proximal_joint",
    "R_thumb_distal_joint",
    "R_thumb_proximal_pitch_joint",
    "R_thumb_proximal_yaw_joint",
];

/// Most frames of one episode that are read.
pub const MAX_FRAMES: usize = 1 << 22;

/// One episode's arrays as read (row-major, frame-major).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ActionnetArrays {
    /// Frames.
    pub frames: usize,
    /// Columns of the robot arrays (32 or 29).
    pub robot_width: usize,
    /// Columns of the hand arrays (12 or 24).
    pub hand_width: usize,
    /// `/state/robot`.
    pub state_robot: Vec<f64>,
    /// `/action/robot`, when present.
    pub action_robot: Option<Vec<f64>>,
    /// `/state/hand`.
    pub state_hand: Vec<f64>,
    /// `/action/hand`, when present.
    pub action_hand: Option<Vec<f64>>,
    /// `/timestamp` (s).
    pub timestamp: Vec<f64>,
}

/// Options of the ActionNet source.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ActionnetOptions {
    /// Instruction for every episode (overrides metadata.json).
    pub instruction: Option<String>,
}

/// The ActionNet source.
pub struct ActionnetSource {
    inputs: Vec<PathBuf>,
    files: Vec<PathBuf>,
    prompts: BTreeMap<PathBuf, BTreeMap<String, String>>,
    options: ActionnetOptions,
    /// Independent joints of each embodiment, by (robot width, hand width).
    joints: BTreeMap<(usize, usize), (&'static str, Vec<String>)>,
    notes: Mutex<BTreeMap<String, String>>,
}

/// The embodiment and column names of an episode with `robot` and `hand` columns.
fn columns(
    robot: usize,
    hand: usize,
) -> Option<(
    &'static str,
    &'static [&'static str],
    &'static [&'static str],
)> {
    Some(match (robot, hand) {
        (32, 12) => ("fourier_gr1", &GR1_JOINTS, &HAND6_JOINTS),
        (29, 12) => ("fourier_gr2", &GR2_JOINTS, &HAND6_JOINTS),
        (32, 24) => ("fourier_gr1_12dof", &GR1_JOINTS, &HAND12_JOINTS),
        (29, 24) => ("fourier_gr2_12dof", &GR2_JOINTS, &HAND12_JOINTS),
        _ => return None,
    })
}

/// The (robot width, hand width) pairs read.
const LAYOUTS: [(usize, usize); 4] = [(32, 12), (29, 12), (32, 24), (29, 24)];

/// The episode's codebook joints and, for each, (is hand, column).
fn layout(robot: &[&str], hand: &[&str], keep: &[String]) -> Vec<(String, bool, usize)> {
    let mut out = Vec::new();
    for name in keep {
        if let Some(c) = robot.iter().position(|r| r == name) {
            out.push((name.clone(), false, c));
        } else if let Some(c) = hand.iter().position(|h| h == name) {
            out.push((name.clone(), true, c));
        }
    }
    out
}

/// Independent joints of `embodiment` that the ActionNet columns fill, in codebook order.
fn mapped_joints(
    codebook: &Codebook,
    embodiment: &str,
    robot: &[&str],
    hand: &[&str],
) -> Result<Vec<String>, SourceError> {
    let emb = codebook.embodiment(embodiment)?;
    let names: Vec<String> = emb
        .joints
        .iter()
        .filter(|j| j.is_independent())
        .map(|j| j.name.clone())
        .collect();
    for n in &names {
        if !robot.contains(&n.as_str()) && !hand.contains(&n.as_str()) {
            return Err(SourceError::Config(format!(
                "actionnet: joint `{n}` of `{embodiment}` has no ActionNet column"
            )));
        }
    }
    Ok(names)
}

impl ActionnetSource {
    /// Lists `<ULID>.hdf5` files of `inputs` (files, or directories searched for `*.hdf5`) and reads the
    /// `metadata.json` of each directory.
    pub fn new(
        inputs: Vec<PathBuf>,
        options: ActionnetOptions,
        codebook: &Codebook,
    ) -> Result<ActionnetSource, SourceError> {
        let mut joints = BTreeMap::new();
        for (r, h) in LAYOUTS {
            if let Some((emb, robot, hand)) = columns(r, h) {
                joints.insert((r, h), (emb, mapped_joints(codebook, emb, robot, hand)?));
            }
        }
        let mut files = Vec::new();
        for input in &inputs {
            if input.is_dir() {
                let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                    .map_err(SourceError::io(input))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "hdf5"))
                    .collect();
                found.sort();
                if found.is_empty() {
                    return Err(SourceError::format(input, "no <ULID>.hdf5 file"));
                }
                files.extend(found);
            } else {
                files.push(input.clone());
            }
        }
        let mut prompts = BTreeMap::new();
        for f in &files {
            let dir = f.parent().unwrap_or(Path::new(".")).to_path_buf();
            if prompts.contains_key(&dir) {
                continue;
            }
            prompts.insert(dir.clone(), read_prompts(&dir.join("metadata.json"))?);
        }
        Ok(ActionnetSource {
            inputs,
            files,
            prompts,
            options,
            joints,
            notes: Mutex::new(BTreeMap::new()),
        })
    }

    /// Facts worth telling the user (no clouds, dropped frames), one line each.
    pub fn notes(&self) -> Vec<String> {
        self.notes
            .lock()
            .map(|n| n.values().cloned().collect())
            .unwrap_or_default()
    }

    fn note(&self, key: String, text: String) {
        if let Ok(mut n) = self.notes.lock() {
            n.insert(key, text);
        }
    }

    fn episode(&self, file: &Path, id: &str) -> Result<Episode, SourceError> {
        let a = read_arrays(file)?;
        let (Some((embodiment, robot, hand)), Some((_, keep))) = (
            columns(a.robot_width, a.hand_width),
            self.joints.get(&(a.robot_width, a.hand_width)),
        ) else {
            return Err(SourceError::format(
                file,
                format!(
                    "/state/robot, /state/hand: {} and {} columns, expected 32 (GR1) or 29 (GR2) and 12 (6-DoF hands) or 24 (12-DoF hands)",
                    a.robot_width, a.hand_width
                ),
            ));
        };
        let cols = layout(robot, hand, keep);
        // Keep the first frame of each run of equal (or decreasing) stamps.
        let mut rows = Vec::with_capacity(a.frames);
        let mut last = f64::NEG_INFINITY;
        for (k, t) in a.timestamp.iter().enumerate() {
            if !t.is_finite() {
                return Err(SourceError::format(
                    file,
                    format!("/timestamp: frame {k} is {t}"),
                ));
            }
            if *t > last {
                rows.push(k);
                last = *t;
            }
        }
        let dropped = a.frames - rows.len();
        if dropped > 0 {
            self.note(
                format!("{id}: stamps"),
                format!(
                    "{id}: {dropped} of {} frames dropped: /timestamp did not increase",
                    a.frames
                ),
            );
        }
        let t0 = rows.first().map_or(0.0, |&k| a.timestamp[k]);
        let pick = |robot_v: &[f64], hand_v: &[f64]| -> JointMatrix {
            let mut m = JointMatrix::new(cols.len());
            let mut frame = vec![0.0; cols.len()];
            for &k in &rows {
                for (i, (_, hand, c)) in cols.iter().enumerate() {
                    frame[i] = if *hand {
                        hand_v[k * a.hand_width + c]
                    } else {
                        robot_v[k * a.robot_width + c]
                    };
                }
                m.push_frame(&frame);
            }
            m
        };
        let positions = pick(&a.state_robot, &a.state_hand);
        let actions = match (&a.action_robot, &a.action_hand) {
            (Some(r), Some(h)) => Some(pick(r, h)),
            _ => None,
        };
        let dir = file.parent().unwrap_or(Path::new("."));
        let stem = file
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        let instruction = self
            .options
            .instruction
            .clone()
            .or_else(|| self.prompts.get(dir).and_then(|p| p.get(&stem)).cloned());
        let depth = dir.join(&stem).join("top").join("depth.mkv");
        self.note(
            "clouds".into(),
            if depth.is_file() {
                "episodes have no point clouds: <ULID>/top/depth.mkv (z16 video) needs a video decoder, which satdata does not have".into()
            } else {
                "episodes have no point clouds (no <ULID>/top/depth.mkv, and no video decoder)".into()
            },
        );
        self.note(
            format!("{embodiment}: dropped"),
            format!(
                "{embodiment}: the legs, waist and head columns of /state/robot have no codebook joints and are left out"
            ),
        );
        let mut metadata = BTreeMap::new();
        metadata.insert("file".into(), file.display().to_string());
        metadata.insert("ulid".into(), stem);
        Ok(Episode {
            id: id.to_string(),
            source: "actionnet".into(),
            domain: crate::episode::Domain::Robot,
            embodiment: embodiment.into(),
            joint_names: cols.iter().map(|(n, _, _)| n.clone()).collect(),
            timestamps: rows.iter().map(|&k| a.timestamp[k] - t0).collect(),
            positions,
            actions,
            clouds: Vec::new(),
            instruction,
            metadata,
        })
    }
}

/// `metadata.json`: `[{"id": ..., "prompt": ...}]` (absent: no prompts).
fn read_prompts(path: &Path) -> Result<BTreeMap<String, String>, SourceError> {
    let mut out = BTreeMap::new();
    if !path.is_file() {
        return Ok(out);
    }
    let text = std::fs::read_to_string(path).map_err(SourceError::io(path))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(SourceError::invalid(path, "not valid JSON: "))?;
    let Some(items) = v.as_array() else {
        return Err(SourceError::format(
            path,
            "expected a list of {\"id\", \"prompt\"} objects",
        ));
    };
    for (k, item) in items.iter().enumerate() {
        match (
            item.get("id").and_then(|x| x.as_str()),
            item.get("prompt").and_then(|x| x.as_str()),
        ) {
            (Some(id), Some(p)) => {
                out.insert(id.to_string(), p.to_string());
            }
            _ => {
                return Err(SourceError::format(
                    path,
                    format!("entry {k}: needs string `id` and `prompt`"),
                ));
            }
        }
    }
    Ok(out)
}

#[cfg(feature = "hdf5")]
fn read_arrays(file: &Path) -> Result<ActionnetArrays, SourceError> {
    read::read_arrays(file)
}

#[cfg(not(feature = "hdf5"))]
fn read_arrays(file: &Path) -> Result<ActionnetArrays, SourceError> {
    Err(SourceError::format(
        file,
        "reading ActionNet HDF5 needs satdata built with the `hdf5` feature (cargo build --features hdf5)",
    ))
}

impl Source for ActionnetSource {
    fn name(&self) -> &str {
        "actionnet"
    }
    fn inputs(&self) -> Vec<String> {
        crate::sources::display_paths(&self.inputs)
    }
    fn options(&self) -> serde_json::Value {
        serde_json::json!({ "instruction": self.options.instruction })
    }
    fn list(&self) -> Result<Vec<EpisodeKey>, SourceError> {
        Ok(self
            .files
            .iter()
            .enumerate()
            .map(|(i, f)| EpisodeKey {
                id: f
                    .file_stem()
                    .map(|s| s.to_string_lossy().to_string())
                    .unwrap_or_default(),
                index: i,
                path: Some(f.clone()),
            })
            .collect())
    }
    fn load(&self, key: &EpisodeKey) -> Result<Vec<Episode>, SourceError> {
        let f = self
            .files
            .get(key.index)
            .ok_or_else(|| SourceError::Config(format!("actionnet: no episode {}", key.id)))?;
        Ok(vec![self.episode(f, &key.id)?])
    }
}
