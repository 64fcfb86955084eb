//! The `human` source: human demonstrations (MANO parameter sequences and 21-point hand keypoints, with
//! RGB-D point clouds) as episodes of the codebook's MANO hands (`mano_right`, `mano_left`).
//!
//! Formats ([`HumanFormat`], detected from the input or forced):
//!
//! | format | input | hand data | frame |
//! |---|---|---|---|
//! | `hoi4d` | HOI4D root (`handpose/`, `HOI4D_release/`, `camera_params/`, `HOI4D_annotations/`) | MANO pickles per frame | world of `3Dseg/output.log` if present, else camera |
//! | `arctic` | `*.mano.npy` | MANO (rot, pose, trans) | ARCTIC world |
//! | `mano-npz` | `*.npz` (documented in [`mano`]) | MANO axis-angle or PCA | as recorded |
//! | `dexycb` | a camera directory of `labels_*.npz` | MANO PCA `pose_m` (needs `--mano-model`) | that camera |
//! | `aria` | MPS `hand_tracking_results*.csv` (v1, v2) | 21 landmarks | Aria device |
//! | `egoexo4d` | Ego-Exo4D hand annotation `*.json` | 21 keypoints | take world |
//! | `keypoints-npy` | `*.npy` (T, 21, 3) | 21 keypoints | as recorded |
//! | `dexcap` | a recording of `frame_<N>/` directories | 21 joints + depth | as recorded; clouds by `pose.txt` |
//!
//! Every hand becomes its own episode (`<input>/right`, `<input>/left`) with the channels of the codebook
//! hand: the 9 floating-wrist channels (wrist position, then the first two columns of the wrist frame's
//! rotation, see [`hand_model`]) followed by bend / splay / twist of the 15 MANO joints. Keypoint formats
//! cannot observe twist, so their episodes carry bend and splay only (39 channels). Frames without a
//! visible hand (no pickle, zero pose, Aria confidence below `--min-confidence`, a missing Ego-Exo4D hand,
//! an all-NaN npy frame) are left out, never filled: the pipeline interpolates short gaps and splits the
//! episode at gaps longer than `--max-gap`.

pub mod depth;
pub mod hand_model;
pub mod keypoints;
pub mod mano;
pub mod pickle;
pub mod samples;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use glam::{DMat3, DMat4, DVec3};
use serde::{Deserialize, Serialize};

use self::depth::{DepthOptions, Intrinsics};
use self::hand_model::{HandSkeleton, JOINTS, Side};
use self::keypoints::KeypointTrack;
use self::mano::{ManoModels, ManoTrack};
use super::{EpisodeKey, Source, SourceError};
use crate::codebook::FLOATING_WRIST_CHANNELS;
use crate::episode::{CloudFrame, Domain, Episode, JointMatrix};

/// The input layouts the human source reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HumanFormat {
    /// HOI4D: per-frame MANO pickles, depth PNGs, intrinsics, camera poses, task definitions.
    Hoi4d,
    /// ARCTIC `*.mano.npy`.
    Arctic,
    /// The project's generic MANO npz.
    ManoNpz,
    /// DexYCB `labels_*.npz` (PCA poses).
    Dexycb,
    /// Aria MPS `hand_tracking_results` CSV.
    Aria,
    /// Ego-Exo4D 3D hand annotation JSON.
    Egoexo4d,
    /// NumPy keypoints (T, 21, 3).
    KeypointsNpy,
    /// DexCap raw frames.
    Dexcap,
}

impl HumanFormat {
    /// All formats.
    pub const ALL: [HumanFormat; 8] = [
        HumanFormat::Hoi4d,
        HumanFormat::Arctic,
        HumanFormat::ManoNpz,
        HumanFormat::Dexycb,
        HumanFormat::Aria,
        HumanFormat::Egoexo4d,
        HumanFormat::KeypointsNpy,
        HumanFormat::Dexcap,
    ];
    /// The name used on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            HumanFormat::Hoi4d => "hoi4d",
            HumanFormat::Arctic => "arctic",
            HumanFormat::ManoNpz => "mano-npz",
            HumanFormat::Dexycb => "dexycb",
            HumanFormat::Aria => "aria",
            HumanFormat::Egoexo4d => "egoexo4d",
            HumanFormat::KeypointsNpy => "keypoints-npy",
            HumanFormat::Dexcap => "dexcap",
        }
    }
}

impl std::str::FromStr for HumanFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        HumanFormat::ALL
            .into_iter()
            .find(|f| f.as_str() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = HumanFormat::ALL.iter().map(|f| f.as_str()).collect();
                format!("unknown format `{s}`: expected one of {}", names.join(", "))
            })
    }
}

impl std::fmt::Display for HumanFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Options of the human source.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HumanOptions {
    /// Force a format instead of detecting it.
    pub format: Option<HumanFormat>,
    /// Frame rate of formats with numbered frames (default: `human/datasets.toml`, 30 for npy).
    pub rate: Option<f64>,
    /// The hand of single-hand inputs (npy keypoints, DexYCB); default right (npy: `left`/`right` in the
    /// file name).
    pub side: Option<Side>,
    /// Hands to keep.
    pub hands: Vec<Side>,
    /// Aria: frames whose tracking confidence is below this have no hand (MPS writes -1 for invalid).
    pub min_confidence: f64,
    /// The user's MANO model files (PCA bases, ARCTIC's mean pose).
    pub mano_models: Vec<PathBuf>,
    /// Instruction for every episode (overrides HOI4D's task definitions).
    pub instruction: Option<String>,
    /// Read depth images into point clouds where the layout has them.
    pub clouds: bool,
    /// Depth scale, range and pixel stride (`stride` 0 = automatic, about 20,000 pixels per image).
    pub depth: DepthOptions,
    /// Intrinsics that override the layout's.
    pub intrinsics: Option<Intrinsics>,
}

impl Default for HumanOptions {
    fn default() -> Self {
        Self {
            format: None,
            rate: None,
            side: None,
            hands: Side::BOTH.to_vec(),
            min_confidence: 0.5,
            mano_models: Vec::new(),
            instruction: None,
            clouds: true,
            depth: DepthOptions {
                stride: 0,
                ..DepthOptions::default()
            },
            intrinsics: None,
        }
    }
}

/// Pixels an automatic depth stride aims for.
pub const AUTO_STRIDE_PIXELS: usize = 20_000;

/// The stride that keeps about [`AUTO_STRIDE_PIXELS`] pixels of a `width` x `height` image.
pub fn auto_stride(width: usize, height: usize) -> usize {
    (((width * height) as f64 / AUTO_STRIDE_PIXELS as f64)
        .sqrt()
        .round() as usize)
        .max(1)
}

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

/// One loadable unit: a file or directory of one format.
#[derive(Debug, Clone, PartialEq)]
struct Unit {
    format: HumanFormat,
    path: PathBuf,
    id: String,
    /// HOI4D: the root and the hand (one unit per sequence and hand).
    hoi4d: Option<(PathBuf, Side)>,
}

/// Reads human demonstrations.
pub struct HumanSource {
    inputs: Vec<PathBuf>,
    options: HumanOptions,
    models: ManoModels,
    units: Vec<Unit>,
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default()
}

/// Detects the format of a file from its name.
pub fn detect_file(path: &Path) -> Option<HumanFormat> {
    let name = file_name(path).to_lowercase();
    if name.ends_with(".mano.npy") {
        Some(HumanFormat::Arctic)
    } else if name.ends_with(".timestamps.npy") {
        None
    } else if name.ends_with(".npz") {
        Some(if name.starts_with("labels_") {
            HumanFormat::Dexycb
        } else {
            HumanFormat::ManoNpz
        })
    } else if name.ends_with(".npy") {
        Some(HumanFormat::KeypointsNpy)
    } else if name.ends_with(".csv") {
        Some(HumanFormat::Aria)
    } else if name.ends_with(".json") {
        Some(HumanFormat::Egoexo4d)
    } else {
        None
    }
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>, SourceError> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(SourceError::io(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    v.sort();
    Ok(v)
}

/// Detects the format of a directory that is itself one unit.
pub fn detect_dir(dir: &Path) -> Option<HumanFormat> {
    if dir.join("handpose").is_dir() {
        return Some(HumanFormat::Hoi4d);
    }
    let entries = sorted_entries(dir).ok()?;
    if entries.iter().any(|p| {
        p.is_file() && file_name(p).starts_with("labels_") && file_name(p).ends_with(".npz")
    }) {
        return Some(HumanFormat::Dexycb);
    }
    if entries
        .iter()
        .any(|p| p.is_dir() && frame_number(p, "frame_").is_some() && is_dexcap_frame(p))
    {
        return Some(HumanFormat::Dexcap);
    }
    None
}

fn is_dexcap_frame(p: &Path) -> bool {
    [
        "depth_image.png",
        "right_hand_joint.txt",
        "left_hand_joint.txt",
    ]
    .iter()
    .any(|f| p.join(f).is_file())
}

/// The number in `<prefix><N>` (a file stem or directory name).
fn frame_number(p: &Path, prefix: &str) -> Option<usize> {
    let name = file_name(p);
    let stem = name.split('.').next()?;
    stem.strip_prefix(prefix)?.parse().ok()
}

/// Names that appear beside real inputs and are not inputs (skipped while walking directories).
fn is_companion_file(path: &Path) -> bool {
    let name = file_name(path).to_lowercase();
    name == "summary.json" || name.starts_with("wrist_and_palm_poses") || name.starts_with('.')
}

impl HumanSource {
    /// A source over `inputs` (files or directories); scans them and loads the MANO model files.
    pub fn new(inputs: Vec<PathBuf>, options: HumanOptions) -> Result<HumanSource, SourceError> {
        if let Some(r) = options.rate
            && !(r > 0.0 && r.is_finite())
        {
            return Err(SourceError::Config(format!(
                "--rate must be positive, got {r}"
            )));
        }
        if options.hands.is_empty() {
            return Err(SourceError::Config(
                "--hands must name right and/or left".into(),
            ));
        }
        let models = ManoModels::load(&options.mano_models)?;
        let mut units = Vec::new();
        for input in &inputs {
            let before = units.len();
            scan(input, input, &options, &mut units)?;
            if units.len() == before {
                return Err(SourceError::format(
                    input,
                    match options.format {
                        Some(f) => format!("no {f} input found here"),
                        None => "no human-demonstration input found here (HOI4D root, *.mano.npy, *.npz, labels_*.npz, *.csv, *.json, *.npy, or a DexCap recording)".into(),
                    },
                ));
            }
        }
        Ok(HumanSource {
            inputs,
            options,
            models,
            units,
        })
    }

    fn rate(&self, format: HumanFormat) -> f64 {
        self.options.rate.unwrap_or_else(|| {
            let f = facts();
            match format {
                HumanFormat::Hoi4d => f.hoi4d.rate,
                HumanFormat::Arctic => f.arctic.rate,
                HumanFormat::Egoexo4d => f.egoexo4d.rate,
                HumanFormat::Dexycb => f.dexycb.rate,
                HumanFormat::Dexcap => f.dexcap.rate,
                _ => 30.0,
            }
        })
    }

    fn load_unit(&self, unit: &Unit) -> Result<Vec<Episode>, SourceError> {
        let skeleton = HandSkeleton::builtin();
        let path = &unit.path;
        let mut base = BTreeMap::new();
        base.insert("format".to_string(), unit.format.as_str().to_string());
        base.insert("input".to_string(), path.display().to_string());
        let mut episodes = Vec::new();
        match unit.format {
            HumanFormat::Hoi4d => {
                let (root, side) = unit.hoi4d.clone().ok_or_else(|| {
                    SourceError::Config(format!("hoi4d unit {} has no root", unit.id))
                })?;
                episodes.push(self.load_hoi4d(&root, &unit.id, side, path)?);
            }
            HumanFormat::Arctic => {
                for t in mano::read_arctic(path, self.rate(unit.format), &self.models)? {
                    let mut meta = base.clone();
                    meta.insert("frame".into(), "ARCTIC world frame (m)".into());
                    episodes.push(self.mano_episode(unit, t, Vec::new(), None, meta, path)?);
                }
            }
            HumanFormat::ManoNpz => {
                for t in mano::read_mano_npz(path, &self.models)? {
                    let mut meta = base.clone();
                    meta.insert("frame".into(), "as recorded (m)".into());
                    episodes.push(self.mano_episode(unit, t, Vec::new(), None, meta, path)?);
                }
            }
            HumanFormat::Dexycb => {
                let mut files: Vec<(usize, PathBuf)> = sorted_entries(path)?
                    .into_iter()
                    .filter(|p| file_name(p).ends_with(".npz"))
                    .filter_map(|p| frame_number(&p, "labels_").map(|n| (n, p)))
                    .collect();
                files.sort();
                let side = self.options.side.unwrap_or(Side::Right);
                let t = mano::read_dexycb(&files, side, self.rate(unit.format), &self.models)?;
                let mut meta = base.clone();
                meta.insert(
                    "frame".into(),
                    "the DexYCB camera of this directory (m)".into(),
                );
                episodes.push(self.mano_episode(unit, t, Vec::new(), None, meta, path)?);
            }
            HumanFormat::Aria => {
                for t in keypoints::read_aria_csv(path, self.options.min_confidence, skeleton)? {
                    episodes.push(self.keypoint_episode(
                        unit,
                        t,
                        Vec::new(),
                        base.clone(),
                        path,
                    )?);
                }
            }
            HumanFormat::Egoexo4d => {
                for t in keypoints::read_egoexo_json(path, self.rate(unit.format))? {
                    episodes.push(self.keypoint_episode(
                        unit,
                        t,
                        Vec::new(),
                        base.clone(),
                        path,
                    )?);
                }
            }
            HumanFormat::KeypointsNpy => {
                let side = self.options.side.unwrap_or_else(|| {
                    if file_name(path).to_lowercase().contains("left") {
                        Side::Left
                    } else {
                        Side::Right
                    }
                });
                let t = keypoints::read_keypoints_npy(path, side, self.rate(unit.format))?;
                episodes.push(self.keypoint_episode(unit, t, Vec::new(), base.clone(), path)?);
            }
            HumanFormat::Dexcap => {
                episodes.extend(self.load_dexcap(unit, base)?);
            }
        }
        Ok(episodes
            .into_iter()
            .filter(|e| {
                self.options
                    .hands
                    .iter()
                    .any(|s| s.embodiment() == e.embodiment)
            })
            .collect())
    }

    /// One HOI4D sequence and hand.
    fn load_hoi4d(
        &self,
        root: &Path,
        sequence: &str,
        side: Side,
        dir: &Path,
    ) -> Result<Episode, SourceError> {
        let rate = self.rate(HumanFormat::Hoi4d);
        let mut files: Vec<(usize, PathBuf)> = sorted_entries(dir)?
            .into_iter()
            .filter(|p| file_name(p).ends_with(".pickle"))
            .filter_map(|p| frame_number(&p, "").map(|n| (n, p)))
            .collect();
        files.sort();
        let mut frames = Vec::with_capacity(files.len());
        let mut betas = None;
        for (n, p) in &files {
            let (f, beta) = mano::read_hoi4d_frame(p, *n, *n as f64 / rate)?;
            betas.get_or_insert(beta);
            frames.push(f);
        }
        let mut meta = BTreeMap::new();
        meta.insert("format".into(), "hoi4d".into());
        meta.insert("sequence".into(), sequence.to_string());
        if let Some(b) = betas.filter(|b| !b.is_empty()) {
            meta.insert("mano_betas".into(), mano::format_values(&b));
        }
        let poses_path = root
            .join("HOI4D_annotations")
            .join(sequence)
            .join("3Dseg/output.log");
        let poses = if poses_path.is_file() {
            Some(depth::read_trajectory_log(&poses_path)?)
        } else {
            None
        };
        meta.insert(
            "frame".into(),
            if poses.is_some() {
                "world frame of HOI4D_annotations/<sequence>/3Dseg/output.log (m)".into()
            } else {
                "camera frame of each video frame (m)".into()
            },
        );
        // Depth clouds for every hand frame.
        let depth_dir = root
            .join("HOI4D_release")
            .join(sequence)
            .join("align_depth");
        let mut clouds = Vec::new();
        if self.options.clouds && depth_dir.is_dir() {
            let camera = sequence.split('/').next().unwrap_or_default();
            let k = match self.options.intrinsics {
                Some(k) => k,
                None => {
                    let p = root.join("camera_params").join(camera).join("intrin.npy");
                    let m = crate::sources::npy::read_npy(&p)?;
                    Intrinsics::from_matrix(&p, &m.values)?
                }
            };
            for f in &frames {
                let png = depth_dir.join(format!("{:05}.png", f.index));
                if !png.is_file() {
                    return Err(SourceError::format(
                        &png,
                        format!(
                            "frame {}: missing depth frame (hand pose {}.pickle has no depth image)",
                            f.index, f.index
                        ),
                    ));
                }
                let pose = match &poses {
                    Some(p) => Some(*p.get(f.index).ok_or_else(|| {
                        SourceError::format(
                            &poses_path,
                            format!(
                                "frame {}: no camera pose ({} poses in the log)",
                                f.index,
                                p.len()
                            ),
                        )
                    })?),
                    None => None,
                };
                clouds.push(CloudFrame {
                    timestamp: f.time,
                    cloud: self.depth_cloud(&png, &k, pose.as_ref())?,
                });
            }
            meta.insert(
                "clouds".into(),
                format!(
                    "align_depth back-projected, fx {:.1} fy {:.1} cx {:.1} cy {:.1}",
                    k.fx, k.fy, k.cx, k.cy
                ),
            );
        }
        let instruction = match (&self.options.instruction, hoi4d_instruction(sequence)) {
            (Some(i), _) => Some(i.clone()),
            (None, Some((category, task))) => {
                meta.insert("hoi4d_category".into(), category);
                Some(task)
            }
            (None, None) => None,
        };
        let track = ManoTrack {
            side,
            frames,
            metadata: BTreeMap::new(),
        };
        let unit = Unit {
            format: HumanFormat::Hoi4d,
            path: dir.to_path_buf(),
            id: sequence.to_string(),
            hoi4d: None,
        };
        let mut e = self.mano_episode(&unit, track, clouds, poses.as_deref(), meta, dir)?;
        e.instruction = instruction;
        Ok(e)
    }

    fn depth_cloud(
        &self,
        png: &Path,
        k: &Intrinsics,
        pose: Option<&DMat4>,
    ) -> Result<crate::episode::PointCloud, SourceError> {
        let image = depth::read_depth_png(png)?;
        let mut o = self.options.depth;
        if o.stride == 0 {
            o.stride = auto_stride(image.width, image.height);
        }
        Ok(depth::back_project(&image, k, pose, &o))
    }

    fn load_dexcap(
        &self,
        unit: &Unit,
        base: BTreeMap<String, String>,
    ) -> Result<Vec<Episode>, SourceError> {
        let rate = self.rate(HumanFormat::Dexcap);
        let k = self.options.intrinsics.unwrap_or(facts().dexcap.intrinsics);
        let mut dirs: Vec<(usize, PathBuf)> = sorted_entries(&unit.path)?
            .into_iter()
            .filter(|p| p.is_dir())
            .filter_map(|p| frame_number(&p, "frame_").map(|n| (n, p)))
            .collect();
        dirs.sort();
        let mut tracks: Vec<KeypointTrack> = Side::BOTH
            .iter()
            .map(|&side| KeypointTrack {
                side,
                frames: Vec::new(),
                metadata: BTreeMap::from([(
                    "frame".to_string(),
                    "DexCap world frame as recorded (m)".to_string(),
                )]),
            })
            .collect();
        let mut clouds = Vec::new();
        for (n, dir) in &dirs {
            let time = *n as f64 / rate;
            for t in tracks.iter_mut() {
                let p = dir.join(format!("{}_hand_joint.txt", t.side.as_str()));
                if p.is_file() {
                    t.frames.push(keypoints::KeypointFrame {
                        index: *n,
                        time,
                        points: keypoints::read_dexcap_joints(&p, *n)?,
                    });
                }
            }
            let png = dir.join("depth_image.png");
            if self.options.clouds && png.is_file() {
                let pose_path = dir.join("pose.txt");
                let pose = if pose_path.is_file() {
                    Some(depth::read_pose_txt(&pose_path)?)
                } else {
                    None
                };
                clouds.push(CloudFrame {
                    timestamp: time,
                    cloud: self.depth_cloud(&png, &k, pose.as_ref())?,
                });
            }
        }
        let mut out = Vec::new();
        for t in tracks.into_iter().filter(|t| !t.frames.is_empty()) {
            let mut meta = base.clone();
            meta.insert(
                "clouds".into(),
                "depth_image.png back-projected, moved by pose.txt (camera to world)".into(),
            );
            out.push(self.keypoint_episode(unit, t, clouds.clone(), meta, &unit.path)?);
        }
        if out.is_empty() {
            return Err(SourceError::format(
                &unit.path,
                "no frame_<N>/{right,left}_hand_joint.txt: no hand to ingest",
            ));
        }
        Ok(out)
    }

    /// A MANO track as an episode; `poses` (camera -> world per frame index) move it into a world frame.
    fn mano_episode(
        &self,
        unit: &Unit,
        track: ManoTrack,
        clouds: Vec<CloudFrame>,
        poses: Option<&[DMat4]>,
        mut meta: BTreeMap<String, String>,
        path: &Path,
    ) -> Result<Episode, SourceError> {
        let skeleton = HandSkeleton::builtin();
        let side = track.side;
        meta.extend(track.metadata);
        meta.insert("side".into(), side.as_str().into());
        meta.insert(
            "wrist_translation".into(),
            "MANO trans (the wrist joint is at trans + J_0(beta))".into(),
        );
        let mut samples = Vec::with_capacity(track.frames.len());
        for f in &track.frames {
            let pose = match poses {
                Some(poses) => Some(poses.get(f.index).ok_or_else(|| {
                    SourceError::format(path, format!("frame {}: no camera pose", f.index))
                })?),
                None => None,
            };
            samples.push(mano_sample(skeleton, f, side, pose));
        }
        build_episode(unit, side, samples, true, clouds, meta, path)
    }

    fn keypoint_episode(
        &self,
        unit: &Unit,
        track: KeypointTrack,
        clouds: Vec<CloudFrame>,
        mut meta: BTreeMap<String, String>,
        path: &Path,
    ) -> Result<Episode, SourceError> {
        let skeleton = HandSkeleton::builtin();
        let side = track.side;
        meta.extend(track.metadata);
        meta.insert("side".into(), side.as_str().into());
        meta.insert(
            "twist".into(),
            "not observable from keypoints: no twist channels".into(),
        );
        let mut samples = Vec::with_capacity(track.frames.len());
        for f in &track.frames {
            samples.push(keypoint_sample(skeleton, f, side).map_err(|e| {
                SourceError::format(
                    path,
                    format!("frame {}: {} hand: {e}", f.index, side.as_str()),
                )
            })?);
        }
        build_episode(unit, side, samples, false, clouds, meta, path)
    }
}

/// The channels of one MANO frame; `camera_pose` (camera -> world) moves the wrist into a world frame.
pub fn mano_sample(
    skeleton: &HandSkeleton,
    f: &mano::ManoFrame,
    side: Side,
    camera_pose: Option<&DMat4>,
) -> HandSample {
    let global = hand_model::rotation_from_axis_angle(f.global);
    let rotations: [DMat3; JOINTS] = std::array::from_fn(|j| {
        hand_model::rotation_from_axis_angle(DVec3::new(
            f.pose[3 * j],
            f.pose[3 * j + 1],
            f.pose[3 * j + 2],
        ))
    });
    let angles = skeleton.angles_from_mano(&rotations, side);
    let mut frame = skeleton.wrist_frame_from_global(&global, side);
    let mut position = f.trans;
    if let Some(pose) = camera_pose {
        frame = DMat3::from_mat4(*pose) * frame;
        position = pose.transform_point3(position);
    }
    HandSample {
        time: f.time,
        wrist: hand_model::wrist_channels(&frame, position),
        angles,
    }
}

/// The channels of one keypoint frame (twist is zero: keypoints do not observe it).
pub fn keypoint_sample(
    skeleton: &HandSkeleton,
    f: &keypoints::KeypointFrame,
    side: Side,
) -> Result<HandSample, hand_model::KeypointError> {
    let angles = skeleton.angles_from_keypoints(&f.points, side)?;
    let frame = hand_model::wrist_frame(&f.points, side)?;
    Ok(HandSample {
        time: f.time,
        wrist: hand_model::wrist_channels(&frame, f.points[hand_model::WRIST]),
        angles,
    })
}

/// One frame of a hand episode.
#[derive(Debug, Clone, PartialEq)]
pub struct HandSample {
    /// Seconds.
    pub time: f64,
    /// The 9 floating-wrist channels.
    pub wrist: [f64; 9],
    /// Joint angles.
    pub angles: hand_model::HandAngles,
}

/// The joint names of a hand episode: the wrist channels, then bend, splay (and twist) per MANO joint.
pub fn episode_joint_names(twist: bool) -> Vec<String> {
    let mut names: Vec<String> = FLOATING_WRIST_CHANNELS
        .iter()
        .map(|(name, _)| name.to_string())
        .collect();
    for j in 0..JOINTS {
        for c in 0..if twist { 3 } else { 2 } {
            names.push(hand_model::joint_name(j, c));
        }
    }
    names
}

fn build_episode(
    unit: &Unit,
    side: Side,
    samples: Vec<HandSample>,
    twist: bool,
    clouds: Vec<CloudFrame>,
    metadata: BTreeMap<String, String>,
    path: &Path,
) -> Result<Episode, SourceError> {
    if samples.is_empty() {
        return Err(SourceError::format(
            path,
            format!("no frame with a visible {} hand", side.as_str()),
        ));
    }
    let names = episode_joint_names(twist);
    let channels = if twist { 3 } else { 2 };
    let mut positions = JointMatrix::new(names.len());
    let mut row = Vec::with_capacity(names.len());
    for s in &samples {
        row.clear();
        row.extend_from_slice(&s.wrist);
        for a in &s.angles {
            row.extend_from_slice(&a[..channels]);
        }
        positions.push_frame(&row);
    }
    let episode = Episode {
        id: format!("{}/{}", unit.id, side.as_str()),
        source: "human".into(),
        domain: Domain::Human,
        embodiment: side.embodiment().into(),
        joint_names: names,
        timestamps: samples.iter().map(|s| s.time).collect(),
        positions,
        actions: None,
        clouds,
        instruction: None,
        metadata,
    };
    episode
        .check()
        .map_err(|e| SourceError::format(path, e.message))?;
    Ok(episode)
}

/// Finds the units under `path` (recursing through plain directories).
fn scan(
    input: &Path,
    path: &Path,
    options: &HumanOptions,
    units: &mut Vec<Unit>,
) -> Result<(), SourceError> {
    let rel_id = |p: &Path| -> String {
        let rel = p
            .strip_prefix(input)
            .ok()
            .filter(|r| !r.as_os_str().is_empty());
        let name = rel
            .map(|r| r.to_string_lossy().to_string())
            .unwrap_or_else(|| file_name(p));
        name.trim_end_matches(".mano.npy")
            .trim_end_matches(".npz")
            .trim_end_matches(".npy")
            .trim_end_matches(".csv")
            .trim_end_matches(".json")
            .replace('\\', "/")
    };
    let wanted = |f: HumanFormat| options.format.is_none_or(|o| o == f);
    if path.is_file() {
        let format = match options.format {
            Some(f) if path == input => Some(f),
            _ => detect_file(path).filter(|f| wanted(*f)),
        };
        match format {
            Some(HumanFormat::Dexycb) => {
                let dir = path.parent().unwrap_or(Path::new("."));
                if !units.iter().any(|u| u.path == dir) {
                    units.push(Unit {
                        format: HumanFormat::Dexycb,
                        path: dir.to_path_buf(),
                        id: file_name(dir),
                        hoi4d: None,
                    });
                }
            }
            Some(HumanFormat::Hoi4d | HumanFormat::Dexcap) => {
                return Err(SourceError::format(
                    path,
                    "hoi4d and dexcap inputs are directories (a HOI4D root, a DexCap recording)",
                ));
            }
            Some(format) => units.push(Unit {
                format,
                path: path.to_path_buf(),
                id: rel_id(path),
                hoi4d: None,
            }),
            None => {}
        }
        return Ok(());
    }
    if !path.is_dir() {
        return Err(SourceError::format(path, "no such file or directory"));
    }
    let detected = detect_dir(path);
    match detected.filter(|f| wanted(*f)) {
        Some(HumanFormat::Hoi4d) => return scan_hoi4d(path, options, units),
        Some(format @ (HumanFormat::Dexycb | HumanFormat::Dexcap)) => {
            units.push(Unit {
                format,
                path: path.to_path_buf(),
                id: if path == input {
                    file_name(path)
                } else {
                    rel_id(path)
                },
                hoi4d: None,
            });
            return Ok(());
        }
        _ => {}
    }
    for entry in sorted_entries(path)? {
        if entry.is_file() && is_companion_file(&entry) {
            continue;
        }
        scan(input, &entry, options, units)?;
    }
    Ok(())
}

/// Every `handpose/refinehandpose_{right,left}/<sequence>/` directory with pickles under a HOI4D root.
fn scan_hoi4d(
    root: &Path,
    options: &HumanOptions,
    units: &mut Vec<Unit>,
) -> Result<(), SourceError> {
    for side in Side::BOTH {
        if !options.hands.contains(&side) {
            continue;
        }
        let hand_root = root
            .join("handpose")
            .join(format!("refinehandpose_{}", side.as_str()));
        if !hand_root.is_dir() {
            continue;
        }
        let mut stack = vec![hand_root.clone()];
        let mut found = Vec::new();
        while let Some(d) = stack.pop() {
            let entries = sorted_entries(&d)?;
            if entries.iter().any(|p| file_name(p).ends_with(".pickle")) {
                found.push(d.clone());
            }
            stack.extend(entries.into_iter().filter(|p| p.is_dir()));
        }
        found.sort();
        for dir in found {
            let sequence = dir
                .strip_prefix(&hand_root)
                .map(|r| r.to_string_lossy().replace('\\', "/"))
                .unwrap_or_default();
            units.push(Unit {
                format: HumanFormat::Hoi4d,
                path: dir,
                id: sequence,
                hoi4d: Some((root.to_path_buf(), side)),
            });
        }
    }
    Ok(())
}

impl Source for HumanSource {
    fn name(&self) -> &str {
        "human"
    }
    fn inputs(&self) -> Vec<String> {
        crate::sources::display_paths(&self.inputs)
    }
    fn options(&self) -> serde_json::Value {
        serde_json::to_value(&self.options).unwrap_or_default()
    }
    fn list(&self) -> Result<Vec<EpisodeKey>, SourceError> {
        Ok(self
            .units
            .iter()
            .enumerate()
            .map(|(index, u)| EpisodeKey {
                id: match &u.hoi4d {
                    Some((_, side)) => format!("{}/{}", u.id, side.as_str()),
                    None => u.id.clone(),
                },
                index,
                path: Some(u.path.clone()),
            })
            .collect())
    }
    fn load(&self, key: &EpisodeKey) -> Result<Vec<Episode>, SourceError> {
        let unit = self
            .units
            .get(key.index)
            .ok_or_else(|| SourceError::Config(format!("human: no unit {}", key.index)))?;
        self.load_unit(unit)
    }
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
        assert_eq!(episode_joint_names(true).len(), 54);
        assert_eq!(episode_joint_names(false).len(), 39);
        assert_eq!(episode_joint_names(true)[9], "index1.bend");
        assert_eq!(episode_joint_names(true)[53], "thumb3.twist");
    }

    #[test]
    fn auto_stride_keeps_about_20k_pixels() {
        assert_eq!(auto_stride(640, 480), 4);
        assert_eq!(auto_stride(1280, 720), 7);
        assert_eq!(auto_stride(64, 48), 1);
    }

    #[test]
    fn formats_parse_and_detect() {
        for f in HumanFormat::ALL {
            assert_eq!(f.as_str().parse::<HumanFormat>().unwrap(), f);
        }
        assert!(
            "hoi"
                .parse::<HumanFormat>()
                .unwrap_err()
                .contains("hoi4d, arctic")
        );
        assert_eq!(
            detect_file(Path::new("a/box_grab_01.mano.npy")),
            Some(HumanFormat::Arctic)
        );
        assert_eq!(
            detect_file(Path::new("labels_000001.npz")),
            Some(HumanFormat::Dexycb)
        );
        assert_eq!(detect_file(Path::new("x.timestamps.npy")), None);
        assert_eq!(
            detect_file(Path::new("hand_tracking_results.csv")),
            Some(HumanFormat::Aria)
        );
    }
}
