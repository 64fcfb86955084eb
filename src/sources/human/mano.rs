//! MANO parameter sequences: HOI4D per-frame pickles, ARCTIC `*.mano.npy`, the project's generic npz,
//! DexYCB `labels_*.npz` (PCA poses), and the user's own MANO model file for PCA bases.
//!
//! Every reader yields [`ManoFrame`]s: the global orientation (axis-angle, canonical hand frame -> the
//! recording frame), the 45 articulation parameters as axis-angle in MANO's flat-hand convention
//! (`flat_hand_mean=True`: zero is the flat hand), and MANO's translation `trans`. MANO puts the wrist
//! joint at `trans + J_0(beta)`: the floating-wrist translation channels of MANO sources are that point,
//! with `J_0` from the user's model and the subject's betas when a model is given ([`super::mano_shape`]),
//! else from the mean-shape template.
//!
//! ## The generic npz (`satdata ingest human --format mano-npz`)
//!
//! ```text
//! timestamps            (F,)    seconds, strictly increasing                       required
//! {right,left}_global_orient (F, 3)  axis-angle                                     per hand present
//! {right,left}_pose     (F, 45)  axis-angle, full articulation, flat-hand convention  or
//! {right,left}_pose_pca (F, K)   MANO PCA coefficients (K <= 45; needs --mano-model:
//!                                 pose = hands_mean + coeffs @ hands_components[:K])
//! {right,left}_trans    (F, 3)   metres, in the recording frame
//! {right,left}_valid    (F,)     optional; frames with 0 have no hand and are left out
//! {right,left}_betas    (10,)    optional shape, recorded in the episode metadata
//! ```
//! Any other array name is an error.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use glam::DVec3;

use super::hand_model::Side;
use super::pickle;
use crate::npy_format::NpyArray;
use crate::sources::SourceError;

/// One frame of MANO parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct ManoFrame {
    /// Frame number in the source.
    pub index: usize,
    /// Seconds.
    pub time: f64,
    /// Global orientation, axis-angle.
    pub global: DVec3,
    /// Articulation, axis-angle per joint in MANO joint order (flat-hand convention).
    pub pose: [f64; 45],
    /// MANO translation (m).
    pub trans: DVec3,
}

/// The MANO frames of one hand, in time order, plus facts for the episode metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct ManoTrack {
    /// The hand.
    pub side: Side,
    /// Frames with a hand.
    pub frames: Vec<ManoFrame>,
    /// Metadata (shape, conventions).
    pub metadata: BTreeMap<String, String>,
    /// The subject's shape (MANO betas; empty: the mean shape).
    pub betas: Vec<f64>,
    /// The rest geometry the joint frames are built on (`None`: the mean-shape template).
    pub geometry: Option<Box<super::hand_model::RestGeometry>>,
}

/// More PCA coefficients than the MANO model has components.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{coefficients} PCA coefficients, but the model has {components} components")]
pub struct PcaError {
    /// The coefficients given.
    pub coefficients: usize,
    /// The model's components.
    pub components: usize,
}

/// The parts of a user's MANO model file that poses need.
#[derive(Debug, Clone, PartialEq)]
pub struct ManoModel {
    /// The model file.
    pub path: PathBuf,
    /// PCA basis of the articulation, rows = components (45 x 45).
    pub hands_components: Vec<[f64; 45]>,
    /// Mean articulation (45).
    pub hands_mean: [f64; 45],
    /// The shape part (rest joints of any beta), or why it could not be read.
    pub shape: Result<super::mano_shape::ShapeModel, super::mano_shape::ShapeError>,
}

impl ManoModel {
    /// Reads `hands_components` and `hands_mean` from a MANO model pickle (`MANO_RIGHT.pkl`, `MANO_LEFT.pkl`).
    pub fn read(path: &Path) -> Result<ManoModel, SourceError> {
        let bytes = crate::limits::read_file(path).map_err(SourceError::io(path))?;
        let value = pickle::parse(&bytes).map_err(SourceError::invalid(path, ""))?;
        let entries = pickle::dict_entries(&value).ok_or_else(|| {
            SourceError::format(
                path,
                "expected a MANO model (a pickled dict), found another object",
            )
        })?;
        let get = |name: &str| -> Result<pickle::PyArray, SourceError> {
            let v = entries
                .iter()
                .find(|(k, _)| k == name)
                .map(|(_, v)| *v)
                .ok_or_else(|| {
                    SourceError::format(path, format!("no `{name}` in this MANO model file"))
                })?;
            pickle::array(v).map_err(SourceError::invalid(path, format!("`{name}`: ")))
        };
        let comps = get("hands_components")?;
        let mean = get("hands_mean")?;
        if comps.shape.len() != 2 || comps.shape[1] != 45 || comps.shape[0] == 0 {
            return Err(SourceError::format(
                path,
                format!(
                    "`hands_components` has shape {:?}, expected (45, 45)",
                    comps.shape
                ),
            ));
        }
        if mean.values.len() != 45 {
            return Err(SourceError::format(
                path,
                format!("`hands_mean` has shape {:?}, expected (45,)", mean.shape),
            ));
        }
        Ok(ManoModel {
            path: path.to_path_buf(),
            hands_components: comps
                .values
                .chunks_exact(45)
                .map(|c| std::array::from_fn(|i| c[i]))
                .collect(),
            hands_mean: std::array::from_fn(|i| mean.values[i]),
            shape: super::mano_shape::ShapeModel::from_entries(&entries),
        })
    }

    /// Full articulation from PCA coefficients: `hands_mean + coeffs @ hands_components[:K]`.
    pub fn pose_from_pca(&self, coeffs: &[f64]) -> Result<[f64; 45], PcaError> {
        if coeffs.len() > self.hands_components.len() {
            return Err(PcaError {
                coefficients: coeffs.len(),
                components: self.hands_components.len(),
            });
        }
        let mut pose = self.hands_mean;
        for (c, comp) in coeffs.iter().zip(&self.hands_components) {
            for i in 0..45 {
                pose[i] += c * comp[i];
            }
        }
        Ok(pose)
    }
}

/// The user's MANO models, per hand.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ManoModels {
    /// Right-hand model.
    pub right: Option<ManoModel>,
    /// Left-hand model.
    pub left: Option<ManoModel>,
}

impl ManoModels {
    /// Loads model files: a file is taken for the hand its name says (`right`/`left`, any case); a
    /// directory must hold `MANO_RIGHT.pkl` and/or `MANO_LEFT.pkl`.
    pub fn load(paths: &[PathBuf]) -> Result<ManoModels, SourceError> {
        let mut models = ManoModels::default();
        for p in paths {
            let files: Vec<PathBuf> = if p.is_dir() {
                ["MANO_RIGHT.pkl", "MANO_LEFT.pkl"]
                    .iter()
                    .map(|f| p.join(f))
                    .filter(|f| f.is_file())
                    .collect()
            } else {
                vec![p.clone()]
            };
            if files.is_empty() {
                return Err(SourceError::format(
                    p,
                    "no MANO_RIGHT.pkl or MANO_LEFT.pkl in this directory",
                ));
            }
            for f in files {
                let name = f
                    .file_name()
                    .map(|n| n.to_string_lossy().to_lowercase())
                    .unwrap_or_default();
                let side = if name.contains("left") {
                    Side::Left
                } else if name.contains("right") {
                    Side::Right
                } else {
                    return Err(SourceError::format(
                        &f,
                        "cannot tell the hand of this MANO model: its file name must contain `right` or `left` (MANO_RIGHT.pkl, MANO_LEFT.pkl)",
                    ));
                };
                let model = ManoModel::read(&f)?;
                match side {
                    Side::Right => models.right = Some(model),
                    Side::Left => models.left = Some(model),
                }
            }
        }
        Ok(models)
    }

    /// The model of one hand.
    pub fn get(&self, side: Side) -> Option<&ManoModel> {
        match side {
            Side::Right => self.right.as_ref(),
            Side::Left => self.left.as_ref(),
        }
    }

    /// The model of one hand, or the refusal to read PCA poses without it.
    pub fn require(&self, side: Side, path: &Path, what: &str) -> Result<&ManoModel, SourceError> {
        self.get(side).ok_or_else(|| {
            SourceError::format(
                path,
                format!(
                    "{what} are MANO PCA coefficients: their basis is in the MANO model, which satdata does not ship; pass your own model file as `HumanOptions.mano_models` (MANO_{}.pkl from the MANO website)",
                    side.as_str().to_uppercase()
                ),
            )
        })
    }
}

fn vec3(v: &[f64]) -> DVec3 {
    DVec3::new(v[0], v[1], v[2])
}

fn check_finite(path: &Path, frame: usize, name: &str, values: &[f64]) -> Result<(), SourceError> {
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(SourceError::format(
            path,
            format!("frame {frame}: `{name}`[{i}] is {}", values[i]),
        ));
    }
    Ok(())
}

/// HOI4D keys of a hand-pose pickle.
pub const HOI4D_KEYS: [&str; 4] = ["poseCoeff", "beta", "trans", "kps2D"];

/// Reads one HOI4D hand-pose pickle (`poseCoeff` (48,) = 3 global + 45 axis-angle, `beta` (10,), `trans`
/// (3,) in the camera frame, optional `kps2D`). HOI4D uses MANO with `flat_hand_mean=True`.
pub fn read_hoi4d_frame(
    path: &Path,
    index: usize,
    time: f64,
) -> Result<(ManoFrame, Vec<f64>), SourceError> {
    let bytes = crate::limits::read_file(path).map_err(SourceError::io(path))?;
    let value =
        pickle::parse(&bytes).map_err(SourceError::invalid(path, format!("frame {index}: ")))?;
    let entries = pickle::dict_entries(&value).ok_or_else(|| {
        SourceError::format(
            path,
            format!(
                "frame {index}: expected a dict with {HOI4D_KEYS:?}, found {}",
                pickle::describe(&value)
            ),
        )
    })?;
    let mut arrays: BTreeMap<&str, pickle::PyArray> = BTreeMap::new();
    for (k, v) in &entries {
        let Some(&known) = HOI4D_KEYS.iter().find(|n| *n == k) else {
            return Err(SourceError::format(
                path,
                format!(
                    "frame {index}: unknown key `{k}`: a HOI4D hand-pose pickle has {HOI4D_KEYS:?}"
                ),
            ));
        };
        let a = pickle::array(v).map_err(SourceError::invalid(
            path,
            format!("frame {index}: `{k}`: "),
        ))?;
        arrays.insert(known, a);
    }
    let take = |name: &str, len: usize| -> Result<Vec<f64>, SourceError> {
        let a = arrays.get(name).ok_or_else(|| {
            SourceError::format(
                path,
                format!("frame {index}: no `{name}` (expected {len} values)"),
            )
        })?;
        if a.values.len() != len || a.shape.iter().filter(|&&d| d != 1).count() > 1 {
            return Err(SourceError::format(
                path,
                format!(
                    "frame {index}: `{name}` has shape {:?}, expected ({len},)",
                    a.shape
                ),
            ));
        }
        check_finite(path, index, name, &a.values)?;
        Ok(a.values.clone())
    };
    let pose = take("poseCoeff", 48)?;
    let trans = take("trans", 3)?;
    let beta = arrays
        .get("beta")
        .map(|b| b.values.clone())
        .unwrap_or_default();
    Ok((
        ManoFrame {
            index,
            time,
            global: vec3(&pose[..3]),
            pose: std::array::from_fn(|i| pose[3 + i]),
            trans: vec3(&trans),
        },
        beta,
    ))
}

/// Reads an ARCTIC `*.mano.npy` (a pickled dict `{right, left: {rot (T,3), pose (T,45), trans (T,3),
/// shape (10,), fitting_err (T,)}}`, world frame, metres). ARCTIC fits MANO with `flat_hand_mean=False`:
/// its `pose` is relative to MANO's mean pose, which is added from the hand's model. Without the model the
/// input is refused, unless `without_mean` reads the poses as they are (relative to the mean pose). Only
/// the hands in `wanted` are read.
pub fn read_arctic(
    path: &Path,
    rate: f64,
    models: &ManoModels,
    without_mean: bool,
    wanted: &[Side],
) -> Result<Vec<ManoTrack>, SourceError> {
    let bytes = crate::limits::read_file(path).map_err(SourceError::io(path))?;
    let payload = crate::npy_format::object_payload(&bytes)
        .map_err(|e| SourceError::format(path, e.to_string()))?;
    let value = pickle::parse(payload).map_err(SourceError::invalid(path, ""))?;
    let root = pickle::object_array_items(&value)
        .and_then(|items| items.first())
        .unwrap_or(&value);
    let hands = pickle::dict_entries(root).ok_or_else(|| {
        SourceError::format(
            path,
            "expected a dict {right: {...}, left: {...}} (np.save of a dict)",
        )
    })?;
    let mut tracks = Vec::new();
    for (name, hand) in hands {
        let side: Side = name.parse().map_err(|_| {
            SourceError::format(
                path,
                format!("unknown key `{name}`: expected `right` and `left`"),
            )
        })?;
        let fields = pickle::dict_entries(hand).ok_or_else(|| {
            SourceError::format(
                path,
                format!("`{name}` is {}, expected a dict", pickle::describe(hand)),
            )
        })?;
        let mut arrays = BTreeMap::new();
        for (k, v) in fields {
            if !["rot", "pose", "trans", "shape", "fitting_err"].contains(&k.as_str()) {
                return Err(SourceError::format(
                    path,
                    format!(
                        "`{name}`: unknown key `{k}`: an ARCTIC hand has rot, pose, trans, shape, fitting_err"
                    ),
                ));
            }
            let a =
                pickle::array(v).map_err(SourceError::invalid(path, format!("`{name}.{k}`: ")))?;
            arrays.insert(k, a);
        }
        let get = |k: &str, cols: usize| -> Result<&pickle::PyArray, SourceError> {
            let a = arrays
                .get(k)
                .ok_or_else(|| SourceError::format(path, format!("`{name}` has no `{k}`")))?;
            if a.shape.len() != 2 || a.shape[1] != cols {
                return Err(SourceError::format(
                    path,
                    format!("`{name}.{k}` has shape {:?}, expected (T, {cols})", a.shape),
                ));
            }
            Ok(a)
        };
        let (rot, pose, trans) = (get("rot", 3)?, get("pose", 45)?, get("trans", 3)?);
        let t = rot.shape[0];
        if pose.shape[0] != t || trans.shape[0] != t {
            return Err(SourceError::format(
                path,
                format!(
                    "`{name}`: rot has {t} frames, pose {}, trans {}: expected the same",
                    pose.shape[0], trans.shape[0]
                ),
            ));
        }
        if !wanted.contains(&side) {
            continue;
        }
        let model = models.get(side);
        if model.is_none() && !without_mean {
            return Err(SourceError::format(
                path,
                format!(
                    "`{name}`: ARCTIC poses are relative to MANO's mean pose (flat_hand_mean=False), and that pose is in the MANO model, which satdata does not ship: pass your model as `HumanOptions.mano_models` (MANO_{}.pkl), or set `HumanOptions.arctic_without_mean` to read the poses relative to the mean pose",
                    side.as_str().to_uppercase()
                ),
            ));
        }
        let mut frames = Vec::with_capacity(t);
        for f in 0..t {
            let r = &rot.values[f * 3..f * 3 + 3];
            let p = &pose.values[f * 45..f * 45 + 45];
            let tr = &trans.values[f * 3..f * 3 + 3];
            for (n, v) in [("rot", r), ("pose", p), ("trans", tr)] {
                check_finite(path, f, &format!("{name}.{n}"), v)?;
            }
            let mut articulation: [f64; 45] = std::array::from_fn(|i| p[i]);
            if let Some(m) = model {
                for (a, mean) in articulation.iter_mut().zip(&m.hands_mean) {
                    *a += mean;
                }
            }
            frames.push(ManoFrame {
                index: f,
                time: f as f64 / rate,
                global: vec3(r),
                pose: articulation,
                trans: vec3(tr),
            });
        }
        let mut metadata = BTreeMap::new();
        metadata.insert(
            "mano_pose".into(),
            match model {
                Some(m) => format!("ARCTIC pose + hands_mean of {}", m.path.display()),
                None => "ARCTIC pose relative to MANO's mean pose (hands_mean not added: pass the MANO model as `HumanOptions.mano_models` to add it)".into(),
            },
        );
        let betas = arrays
            .get("shape")
            .map(|s| s.values.iter().take(10).copied().collect())
            .unwrap_or_default();
        if let Some(s) = arrays.get("shape") {
            metadata.insert("mano_betas".into(), format_values(&s.values));
        }
        tracks.push(ManoTrack {
            side,
            frames,
            metadata,
            betas,
            geometry: None,
        });
    }
    tracks.sort_by_key(|t| t.side);
    Ok(tracks)
}

/// Formats numbers compactly for metadata.
pub fn format_values(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.5}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// Reads every array of an `.npz` archive (float, integer and bool arrays, as f64).
pub fn read_npz(path: &Path) -> Result<Vec<(String, NpyArray)>, SourceError> {
    let file = std::fs::File::open(path).map_err(SourceError::io(path))?;
    let mut archive = zip::ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| SourceError::format(path, format!("not an npz (zip) archive: {e}")))?;
    let mut out = Vec::new();
    for i in 0..archive.len() {
        let mut entry = archive
            .by_index(i)
            .map_err(|e| SourceError::format(path, format!("entry {i}: {e}")))?;
        let name = entry.name().to_string();
        let Some(stem) = name.strip_suffix(".npy") else {
            return Err(SourceError::format(
                path,
                format!("entry `{name}` is not a .npy array"),
            ));
        };
        // The entry's claimed size is checked against the budget, and reading stops past it.
        let claimed = crate::limits::check_budget(path, &format!("`{name}` size"), entry.size())
            .map_err(|e| SourceError::format(path, e.to_string()))?;
        let mut bytes = Vec::with_capacity(claimed.min(1 << 20));
        (&mut entry)
            .take(claimed as u64)
            .read_to_end(&mut bytes)
            .map_err(|e| SourceError::format(path, format!("`{name}`: {e}")))?;
        crate::npy_format::check_header(path, &bytes)
            .map_err(|e| SourceError::format(path, format!("`{stem}`: {e}")))?;
        let array = crate::npy_format::parse(&bytes, crate::npy_format::Accept::Numbers)
            .map_err(|e| SourceError::format(path, format!("`{stem}`: {e}")))?;
        out.push((stem.to_string(), array));
    }
    Ok(out)
}

/// Reads the project's generic MANO npz (see the module docs).
pub fn read_mano_npz(path: &Path, models: &ManoModels) -> Result<Vec<ManoTrack>, SourceError> {
    let arrays: BTreeMap<String, NpyArray> = read_npz(path)?.into_iter().collect();
    for name in arrays.keys() {
        let known = name == "timestamps"
            || Side::BOTH.iter().any(|s| {
                [
                    "global_orient",
                    "pose",
                    "pose_pca",
                    "trans",
                    "valid",
                    "betas",
                ]
                .iter()
                .any(|f| *name == format!("{}_{f}", s.as_str()))
            });
        if !known {
            return Err(SourceError::format(
                path,
                format!(
                    "unknown array `{name}`: expected timestamps and {{right,left}}_{{global_orient,pose|pose_pca,trans,valid,betas}}"
                ),
            ));
        }
    }
    let ts = arrays
        .get("timestamps")
        .ok_or_else(|| SourceError::format(path, "no `timestamps` array (F,) in seconds"))?;
    if ts.shape.len() != 1 {
        return Err(SourceError::format(
            path,
            format!("`timestamps` has shape {:?}, expected (F,)", ts.shape),
        ));
    }
    let n = ts.shape[0];
    let mut tracks = Vec::new();
    for side in Side::BOTH {
        let s = side.as_str();
        let get = |f: &str| arrays.get(&format!("{s}_{f}"));
        let (Some(global), Some(trans)) = (get("global_orient"), get("trans")) else {
            if get("pose").is_some() || get("pose_pca").is_some() {
                return Err(SourceError::format(
                    path,
                    format!(
                        "{s} hand: `{s}_global_orient` (F, 3) and `{s}_trans` (F, 3) are required with a pose"
                    ),
                ));
            }
            continue;
        };
        let expect = |a: &NpyArray, name: &str, shape: &[usize]| -> Result<(), SourceError> {
            if a.shape != shape {
                return Err(SourceError::format(
                    path,
                    format!("`{s}_{name}` has shape {:?}, expected {shape:?}", a.shape),
                ));
            }
            Ok(())
        };
        expect(global, "global_orient", &[n, 3])?;
        expect(trans, "trans", &[n, 3])?;
        let model;
        let (pose, pca) = match (get("pose"), get("pose_pca")) {
            (Some(p), None) => {
                expect(p, "pose", &[n, 45])?;
                model = None;
                (p, false)
            }
            (None, Some(p)) => {
                if p.shape.len() != 2 || p.shape[0] != n {
                    return Err(SourceError::format(
                        path,
                        format!("`{s}_pose_pca` has shape {:?}, expected ({n}, K)", p.shape),
                    ));
                }
                model = Some(models.require(side, path, &format!("`{s}_pose_pca`"))?);
                (p, true)
            }
            (Some(_), Some(_)) => {
                return Err(SourceError::format(
                    path,
                    format!("both `{s}_pose` and `{s}_pose_pca`: give one"),
                ));
            }
            (None, None) => {
                return Err(SourceError::format(
                    path,
                    format!("{s} hand: no `{s}_pose` (F, 45) or `{s}_pose_pca` (F, K)"),
                ));
            }
        };
        let valid = match get("valid") {
            Some(v) => {
                expect(v, "valid", &[n])?;
                Some(v)
            }
            None => None,
        };
        let k = pose.shape[1];
        let mut frames = Vec::new();
        for f in 0..n {
            if valid.is_some_and(|v| v.values[f] == 0.0) {
                continue;
            }
            let g = &global.values[f * 3..f * 3 + 3];
            let t = &trans.values[f * 3..f * 3 + 3];
            let p = &pose.values[f * k..f * k + k];
            check_finite(path, f, &format!("{s}_global_orient"), g)?;
            check_finite(path, f, &format!("{s}_trans"), t)?;
            check_finite(path, f, &format!("{s}_pose"), p)?;
            let articulation = match model {
                Some(m) => m
                    .pose_from_pca(p)
                    .map_err(SourceError::invalid(path, format!("frame {f}: ")))?,
                None => std::array::from_fn(|i| p[i]),
            };
            frames.push(ManoFrame {
                index: f,
                time: ts.values[f],
                global: vec3(g),
                pose: articulation,
                trans: vec3(t),
            });
        }
        let mut metadata = BTreeMap::new();
        if pca {
            metadata.insert(
                "mano_pose".into(),
                format!(
                    "PCA ({k} components) of {}",
                    model
                        .map(|m| m.path.display().to_string())
                        .unwrap_or_default()
                ),
            );
        }
        if let Some(b) = get("betas") {
            metadata.insert("mano_betas".into(), format_values(&b.values));
        }
        tracks.push(ManoTrack {
            side,
            frames,
            metadata,
            betas: get("betas").map(|b| b.values.clone()).unwrap_or_default(),
            geometry: None,
        });
    }
    if tracks.is_empty() {
        return Err(SourceError::format(
            path,
            "no hand: expected right_* and/or left_* arrays",
        ));
    }
    Ok(tracks)
}

/// The arrays of a DexYCB `labels_*.npz`.
pub const DEXYCB_KEYS: [&str; 5] = ["seg", "pose_y", "pose_m", "joint_3d", "joint_2d"];

/// Reads a DexYCB camera directory of `labels_<NNNNNN>.npz` files: `pose_m` (1, 51) = 3 global rotation +
/// 45 PCA coefficients + 3 translation, in that camera's frame; all zeros = no hand. DexYCB fits MANO with
/// `flat_hand_mean=False`, so the pose is `hands_mean + coeffs @ hands_components` of the user's model.
pub fn read_dexycb(
    files: &[(usize, PathBuf)],
    side: Side,
    rate: f64,
    models: &ManoModels,
) -> Result<ManoTrack, SourceError> {
    let mut frames = Vec::new();
    let mut model = None;
    for (index, path) in files {
        let arrays = read_npz(path)?;
        let mut pose_m = None;
        for (name, a) in arrays {
            if !DEXYCB_KEYS.contains(&name.as_str()) {
                return Err(SourceError::format(
                    path,
                    format!(
                        "frame {index}: unknown array `{name}`: DexYCB labels have {DEXYCB_KEYS:?}"
                    ),
                ));
            }
            if name == "pose_m" {
                pose_m = Some(a);
            }
        }
        let p = pose_m.ok_or_else(|| {
            SourceError::format(path, format!("frame {index}: no `pose_m` array"))
        })?;
        if p.values.len() != 51 {
            return Err(SourceError::format(
                path,
                format!(
                    "frame {index}: `pose_m` has shape {:?}, expected (1, 51)",
                    p.shape
                ),
            ));
        }
        check_finite(path, *index, "pose_m", &p.values)?;
        if p.values.iter().all(|v| *v == 0.0) {
            continue; // no hand in this frame
        }
        let m = match model {
            Some(m) => m,
            None => {
                let m = models.require(side, path, "DexYCB `pose_m` poses")?;
                model = Some(m);
                m
            }
        };
        let articulation = m
            .pose_from_pca(&p.values[3..48])
            .map_err(SourceError::invalid(path, format!("frame {index}: ")))?;
        frames.push(ManoFrame {
            index: *index,
            time: *index as f64 / rate,
            global: vec3(&p.values[..3]),
            pose: articulation,
            trans: vec3(&p.values[48..51]),
        });
    }
    let mut metadata = BTreeMap::new();
    if let Some(m) = model {
        metadata.insert(
            "mano_pose".into(),
            format!("DexYCB PCA pose_m with {}", m.path.display()),
        );
    }
    Ok(ManoTrack {
        side,
        frames,
        metadata,
        betas: Vec::new(),
        geometry: None,
    })
}

/// One array to write into an npz archive.
pub enum NpzArray<'a> {
    /// float32 values with a shape.
    F32(&'a str, Vec<usize>, Vec<f32>),
    /// float64 values with a shape.
    F64(&'a str, Vec<usize>, Vec<f64>),
    /// uint8 values with a shape.
    U8(&'a str, Vec<usize>, Vec<u8>),
}

/// Writes an uncompressed `.npz` archive (what `np.savez` writes), deterministically.
pub fn write_npz(path: &Path, arrays: &[NpzArray]) -> Result<(), SourceError> {
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Stored)
        .last_modified_time(zip::DateTime::default());
    for a in arrays {
        let (name, bytes) = match a {
            NpzArray::F32(n, s, v) => (n, crate::npy_format::to_bytes(s, v)),
            NpzArray::F64(n, s, v) => (n, crate::npy_format::to_bytes(s, v)),
            NpzArray::U8(n, s, v) => (n, crate::npy_format::to_bytes(s, v)),
        };
        let bytes = bytes.map_err(SourceError::io(path))?;
        zip.start_file(format!("{name}.npy"), options)
            .map_err(|e| SourceError::format(path, e.to_string()))?;
        std::io::Write::write_all(&mut zip, &bytes).map_err(SourceError::io(path))?;
    }
    let bytes = zip
        .finish()
        .map_err(|e| SourceError::format(path, e.to_string()))?
        .into_inner();
    crate::fsio::write_atomic(path, bytes).map_err(SourceError::io(path))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sources::human::pickle::PyValue;

    #[test]
    fn pca_pose_is_mean_plus_components() {
        let mut comps = vec![[0.0; 45]; 45];
        for (i, c) in comps.iter_mut().enumerate() {
            c[i] = 2.0;
        }
        let model = ManoModel {
            path: "m.pkl".into(),
            hands_components: comps,
            hands_mean: [0.1; 45],
            shape: Err(crate::sources::human::mano_shape::ShapeError::Missing {
                name: "v_template".into(),
            }),
        };
        let p = model.pose_from_pca(&[1.0, -0.5]).unwrap();
        assert_eq!((p[0], p[1], p[2]), (2.1, -0.9, 0.1));
        assert!(model.pose_from_pca(&[0.0; 46]).is_err());
    }

    #[test]
    fn hoi4d_frame_errors_name_file_and_frame() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("7.pickle");
        let write = |v: PyValue| std::fs::write(&path, pickle::write(&v)).unwrap();
        let good = |extra: Option<(&str, PyValue)>| {
            let mut e = vec![
                (
                    "poseCoeff".to_string(),
                    PyValue::F32(vec![48], vec![0.1; 48]),
                ),
                ("beta".to_string(), PyValue::F32(vec![10], vec![0.0; 10])),
                (
                    "trans".to_string(),
                    PyValue::F32(vec![3], vec![0.0, 0.1, 0.5]),
                ),
            ];
            if let Some((k, v)) = extra {
                e.push((k.to_string(), v));
            }
            PyValue::Dict(e)
        };
        write(good(None));
        let (f, _) = read_hoi4d_frame(&path, 7, 0.5).unwrap();
        assert!((f.trans.z - 0.5).abs() < 1e-7 && (f.pose[44] - 0.1).abs() < 1e-7);
        write(good(Some(("handedness", PyValue::F32(vec![1], vec![1.0])))));
        let e = read_hoi4d_frame(&path, 7, 0.5).unwrap_err().to_string();
        assert!(
            e.contains("7.pickle")
                && e.contains("frame 7")
                && e.contains("unknown key `handedness`"),
            "{e}"
        );
        write(PyValue::Dict(vec![(
            "poseCoeff".into(),
            PyValue::F32(vec![45], vec![0.0; 45]),
        )]));
        let e = read_hoi4d_frame(&path, 7, 0.5).unwrap_err().to_string();
        assert!(
            e.contains("`poseCoeff` has shape [45], expected (48,)"),
            "{e}"
        );
        let mut nan = vec![0.0f32; 48];
        nan[10] = f32::NAN;
        write(PyValue::Dict(vec![
            ("poseCoeff".into(), PyValue::F32(vec![48], nan)),
            ("trans".into(), PyValue::F32(vec![3], vec![0.0; 3])),
        ]));
        let e = read_hoi4d_frame(&path, 7, 0.5).unwrap_err().to_string();
        assert!(e.contains("frame 7: `poseCoeff`[10] is NaN"), "{e}");
    }
}
