//! DexCap's processed robomimic-style HDF5 (`demo_create_hdf5.py` of j96w/DexCap STEP2_build_dataset) onto
//! the codebook's `dexcap` embodiment (two floating wrists and two LEAP hands). Needs the `hdf5` feature.
//!
//! Keys read per `data/demo_N` (N in numeric order):
//! - `obs/robot0_eef_pos` (T, 6): right wrist xyz, then left (metres, robot-table frame);
//! - `obs/robot0_eef_quat` (T, 8): right wrist quaternion, then left, each (w, x, y, z) (transforms3d's
//!   `mat2quat`);
//! - `obs/robot0_eef_hand` (T, 32): right LEAP joints 0..15, then left, each stored as `(q_hw - pi) * 0.5`
//!   where `q_hw` is the LEAP motor position (URDF angle + pi, DexCap's `compute_IK`), so the URDF angle is
//!   `2 * stored`;
//! - `actions` (T, 46): the same three blocks concatenated (6 + 8 + 32), `action_gap` frames ahead;
//! - `obs/pointcloud` (T, P, 6): x y z (metres) + r g b (0..1), P = 10,000 as published; it goes through
//!   the pipeline's FPS with its colours.
//!
//! (These block layouts are those of upstream `dataset_utils.py`'s `process_hdf5`, which concatenates
//! `pos`, `quat` and `hand` blocks, right hand first.) `dones`, `rewards`, `states`, `glove_states`,
//! `agentview_image` and `label` are not read. The file has no times: frames are `1 / rate` apart (each
//! demo keeps every `action_gap`-th captured frame).

#[cfg(feature = "hdf5")]
mod read;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::codebook::Codebook;
use crate::episode::{Episode, JointMatrix};
use crate::sources::{EpisodeKey, Source, SourceError};

/// The codebook embodiment DexCap data goes to.
pub const EMBODIMENT: &str = "dexcap";
/// Frames per second of a demo when none is given: 30 Hz capture / `action_gap` 5.
pub const DEFAULT_RATE: f64 = 6.0;
/// Most frames of one demo that are read.
pub const MAX_FRAMES: usize = 1 << 20;
/// Most points of one cloud that are read.
pub const MAX_POINTS: usize = 1 << 20;

/// Options of the DexCap source.
#[derive(Debug, Clone, PartialEq)]
pub struct DexcapOptions {
    /// Frame rate of the demos (Hz).
    pub rate: f64,
    /// Instruction for every episode.
    pub instruction: Option<String>,
    /// Read the point clouds.
    pub clouds: bool,
}

impl Default for DexcapOptions {
    fn default() -> Self {
        Self {
            rate: DEFAULT_RATE,
            instruction: None,
            clouds: true,
        }
    }
}

/// One demo's arrays, row-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DexcapDemo {
    /// Frames.
    pub frames: usize,
    /// (T, 6).
    pub pos: Vec<f64>,
    /// (T, 8).
    pub quat: Vec<f64>,
    /// (T, 32).
    pub hand: Vec<f64>,
    /// (T, 46), when present.
    pub actions: Option<Vec<f64>>,
    /// Per frame: xyz and rgb (0..1) rows of the cloud.
    pub clouds: Vec<crate::episode::PointCloud>,
}

/// The DexCap source: HDF5 files, one episode per `data/demo_N`.
pub struct DexcapSource {
    inputs: Vec<PathBuf>,
    options: DexcapOptions,
    joint_names: Vec<String>,
    /// (file, demo group name) per key.
    demos: Vec<(PathBuf, String)>,
}

/// Codebook joint names of the 23 values of one hand and wrist block: tx ty tz, rot6d 0..5, LEAP 0..15.
fn names(prefix: &str) -> Vec<String> {
    let mut v: Vec<String> = crate::codebook::FLOATING_WRIST_CHANNELS
        .iter()
        .map(|(c, _)| format!("{prefix}{c}"))
        .collect();
    v.extend((0..16).map(|j| format!("{prefix}{j}")));
    v
}

/// The first two columns of the rotation of a (w, x, y, z) quaternion (normalized first).
pub fn quat_wxyz_to_rot6d(q: [f64; 4]) -> Option<[f64; 6]> {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(n > 1e-9 && n.is_finite()) {
        return None;
    }
    let r = glam::DMat3::from_quat(glam::DQuat::from_xyzw(
        q[1] / n,
        q[2] / n,
        q[3] / n,
        q[0] / n,
    ));
    Some([
        r.x_axis.x, r.x_axis.y, r.x_axis.z, r.y_axis.x, r.y_axis.y, r.y_axis.z,
    ])
}

/// A wrist quaternion that is not a rotation (zero or not finite).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{side} wrist quaternion {quaternion:?} is not a rotation")]
pub struct QuaternionError {
    /// `right` or `left`.
    pub side: &'static str,
    /// The quaternion (w, x, y, z).
    pub quaternion: [f64; 4],
}

/// Turns one frame's pos (6), quat (8), hand (32) into the `dexcap` joint order of [`DexcapSource`]
/// (left wrist 9, left LEAP 16, right wrist 9, right LEAP 16), or says which value is bad.
pub fn frame_values(pos: &[f64], quat: &[f64], hand: &[f64]) -> Result<Vec<f64>, QuaternionError> {
    let mut out = Vec::with_capacity(50);
    // Blocks are right first; the embodiment is left first.
    for side in [1usize, 0] {
        out.extend_from_slice(&pos[side * 3..side * 3 + 3]);
        let q = [
            quat[side * 4],
            quat[side * 4 + 1],
            quat[side * 4 + 2],
            quat[side * 4 + 3],
        ];
        let r = quat_wxyz_to_rot6d(q).ok_or(QuaternionError {
            side: ["right", "left"][side],
            quaternion: q,
        })?;
        out.extend_from_slice(&r);
        out.extend(hand[side * 16..side * 16 + 16].iter().map(|v| 2.0 * v));
    }
    Ok(out)
}

impl DexcapSource {
    /// Lists the demos of `inputs` (HDF5 files, or directories searched for `*.hdf5` / `*.h5`).
    pub fn new(
        inputs: Vec<PathBuf>,
        options: DexcapOptions,
        codebook: &Codebook,
    ) -> Result<DexcapSource, SourceError> {
        if !(options.rate > 0.0 && options.rate.is_finite()) {
            return Err(SourceError::Config(format!(
                "dexcap: the frame rate must be positive, got {}",
                options.rate
            )));
        }
        let emb = codebook.embodiment(EMBODIMENT)?;
        let mut joint_names = names("left_");
        joint_names.extend(names("right_"));
        if let Some(n) = joint_names.iter().find(|n| emb.joint_index(n).is_none()) {
            return Err(SourceError::Config(format!(
                "dexcap: embodiment `{EMBODIMENT}` has no joint `{n}`"
            )));
        }
        let mut files = Vec::new();
        for input in &inputs {
            if input.is_dir() {
                let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                    .map_err(SourceError::io(input))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "hdf5" || x == "h5"))
                    .collect();
                found.sort();
                if found.is_empty() {
                    return Err(SourceError::format(input, "no .hdf5 or .h5 file"));
                }
                files.extend(found);
            } else {
                files.push(input.clone());
            }
        }
        let mut demos = Vec::new();
        for f in files {
            for name in list_demos(&f)? {
                demos.push((f.clone(), name));
            }
        }
        Ok(DexcapSource {
            inputs,
            options,
            joint_names,
            demos,
        })
    }

    fn episode(&self, file: &Path, demo: &str, id: String) -> Result<Episode, SourceError> {
        let d = read_demo(file, demo, self.options.clouds)?;
        let mut positions = JointMatrix::new(50);
        for k in 0..d.frames {
            let v = frame_values(
                &d.pos[k * 6..k * 6 + 6],
                &d.quat[k * 8..k * 8 + 8],
                &d.hand[k * 32..k * 32 + 32],
            )
            .map_err(SourceError::invalid(
                file,
                format!("data/{demo}: obs, frame {k}: "),
            ))?;
            positions.push_frame(&v);
        }
        let actions = match &d.actions {
            Some(a) => {
                let mut m = JointMatrix::new(50);
                for k in 0..d.frames {
                    let r = &a[k * 46..k * 46 + 46];
                    let v = frame_values(&r[0..6], &r[6..14], &r[14..46]).map_err(
                        SourceError::invalid(file, format!("data/{demo}: actions, frame {k}: ")),
                    )?;
                    m.push_frame(&v);
                }
                Some(m)
            }
            None => None,
        };
        let timestamps: Vec<f64> = (0..d.frames)
            .map(|k| k as f64 / self.options.rate)
            .collect();
        let clouds = d
            .clouds
            .into_iter()
            .enumerate()
            .map(|(k, cloud)| crate::episode::CloudFrame {
                timestamp: timestamps[k],
                cloud,
            })
            .collect();
        let mut metadata = BTreeMap::new();
        metadata.insert("file".into(), file.display().to_string());
        metadata.insert("demo".into(), demo.to_string());
        Ok(Episode {
            id,
            source: "dexcap".into(),
            domain: crate::episode::Domain::Robot,
            embodiment: EMBODIMENT.into(),
            joint_names: self.joint_names.clone(),
            timestamps,
            positions,
            actions,
            clouds,
            instruction: self.options.instruction.clone(),
            metadata,
        })
    }
}

#[cfg(feature = "hdf5")]
fn list_demos(file: &Path) -> Result<Vec<String>, SourceError> {
    read::list_demos(file)
}

#[cfg(not(feature = "hdf5"))]
fn list_demos(file: &Path) -> Result<Vec<String>, SourceError> {
    Err(SourceError::format(
        file,
        "reading DexCap HDF5 needs satdata built with the `hdf5` feature (cargo build --features hdf5)",
    ))
}

#[cfg(feature = "hdf5")]
fn read_demo(file: &Path, demo: &str, clouds: bool) -> Result<DexcapDemo, SourceError> {
    read::read_demo(file, demo, clouds)
}

#[cfg(not(feature = "hdf5"))]
fn read_demo(file: &Path, _demo: &str, _clouds: bool) -> Result<DexcapDemo, SourceError> {
    Err(SourceError::format(
        file,
        "reading DexCap HDF5 needs the `hdf5` feature",
    ))
}

impl Source for DexcapSource {
    fn name(&self) -> &str {
        "dexcap"
    }
    fn inputs(&self) -> Vec<String> {
        crate::sources::display_paths(&self.inputs)
    }
    fn options(&self) -> serde_json::Value {
        serde_json::json!({
            "rate": self.options.rate,
            "instruction": self.options.instruction,
            "clouds": self.options.clouds,
        })
    }
    fn list(&self) -> Result<Vec<EpisodeKey>, SourceError> {
        Ok(self
            .demos
            .iter()
            .enumerate()
            .map(|(i, (f, d))| EpisodeKey {
                id: episode_id(f, d),
                index: i,
                path: Some(f.clone()),
            })
            .collect())
    }
    fn load(&self, key: &EpisodeKey) -> Result<Vec<Episode>, SourceError> {
        let (f, d) = self
            .demos
            .get(key.index)
            .ok_or_else(|| SourceError::Config(format!("dexcap: no episode {}", key.id)))?;
        Ok(vec![self.episode(f, d, key.id.clone())?])
    }
}

fn episode_id(file: &Path, demo: &str) -> String {
    let stem = file
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    format!("{stem}/{demo}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_and_block_order() {
        // 90 degrees about z as (w, x, y, z): first column (0, 1, 0), second (-1, 0, 0).
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let r = quat_wxyz_to_rot6d([h, 0.0, 0.0, h]).unwrap();
        for (a, b) in r.iter().zip([0.0, 1.0, 0.0, -1.0, 0.0, 0.0]) {
            assert!((a - b).abs() < 1e-12, "{r:?}");
        }
        assert!(quat_wxyz_to_rot6d([0.0; 4]).is_none());
        let pos = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let quat = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let hand: Vec<f64> = (0..32).map(|k| k as f64).collect();
        let v = frame_values(&pos, &quat, &hand).unwrap();
        assert_eq!(v.len(), 50);
        assert_eq!(&v[0..3], &[4.0, 5.0, 6.0]); // left wrist from the second block
        assert_eq!(v[9], 32.0); // left LEAP 0 = 2 * hand[16]
        assert_eq!(&v[25..28], &[1.0, 2.0, 3.0]);
        assert_eq!(v[34], 0.0);
        assert_eq!(v[49], 30.0);
    }
}
