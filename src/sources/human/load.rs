//! The per-format loaders: each unit becomes episodes (HOI4D with its depth clouds and camera poses,
//! ARCTIC, the generic npz, DexYCB, Aria MPS, Ego-Exo4D, keypoint npy, DexCap).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::DMat4;

use super::adt;
use super::assemble::{HandTrack, hand_episode};
use super::depth::{self, Intrinsics};
use super::dexcap;
use super::facts::{default_rate, dexcap_intrinsics, hoi4d_instruction};
use super::hand_model::{HandSkeleton, Side};
use super::keypoints::{self, KeypointTrack};
use super::mano::{self, ManoTrack};
use super::scan::{Unit, file_name, frame_number, sorted_entries};
use super::{HumanFormat, HumanSource};
use crate::episode::{CloudFrame, Episode};
use crate::sources::SourceError;

/// Pixels an automatic depth stride aims for.
pub const AUTO_STRIDE_PIXELS: usize = 20_000;

/// The stride that keeps about [`AUTO_STRIDE_PIXELS`] pixels of a `width` x `height` image.
pub fn auto_stride(width: usize, height: usize) -> usize {
    (((width * height) as f64 / AUTO_STRIDE_PIXELS as f64)
        .sqrt()
        .round() as usize)
        .max(1)
}

impl HumanSource {
    /// A MANO track on the rest geometry of the user's model for its hand and shape, when one is given.
    fn mano_track(&self, mut track: ManoTrack) -> HandTrack {
        let note = match self.models.get(track.side) {
            Some(m) => match &m.shape {
                Ok(shape) => {
                    track.geometry = Some(Box::new(shape.rest_geometry(&track.betas, track.side)));
                    format!(
                        "J_regressor . (v_template + shapedirs . beta) of {} ({} betas)",
                        m.path.display(),
                        track.betas.len()
                    )
                }
                Err(e) => format!(
                    "MANO's mean-shape template (human/hand_skeleton.toml): the shape of {} could not be read: {e}",
                    m.path.display()
                ),
            },
            None => "MANO's mean-shape template (human/hand_skeleton.toml)".into(),
        };
        track.metadata.insert("joint_frames".into(), note);
        HandTrack::Mano(track)
    }

    /// One episode without clouds per MANO track, its metadata `base` plus the coordinate `frame`.
    fn cloudless_mano_episodes(
        &self,
        unit: &Unit,
        tracks: Vec<ManoTrack>,
        base: &BTreeMap<String, String>,
        frame: &str,
    ) -> Result<Vec<Episode>, SourceError> {
        tracks
            .into_iter()
            .map(|t| {
                let mut meta = base.clone();
                meta.insert("frame".into(), frame.into());
                hand_episode(
                    unit,
                    self.mano_track(t),
                    Vec::new(),
                    None,
                    meta,
                    &unit.path,
                    self.options.distal_splay,
                )
            })
            .collect()
    }

    pub(super) fn rate(&self, format: HumanFormat) -> f64 {
        self.options.rate.unwrap_or_else(|| default_rate(format))
    }

    pub(super) fn load_unit(&self, unit: &Unit) -> Result<Vec<Episode>, SourceError> {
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
                let tracks = mano::read_arctic(
                    path,
                    self.rate(unit.format),
                    &self.models,
                    self.options.arctic_without_mean,
                    &self.options.hands,
                )?;
                episodes.extend(self.cloudless_mano_episodes(
                    unit,
                    tracks,
                    &base,
                    "ARCTIC world frame (m)",
                )?);
            }
            HumanFormat::ManoNpz => {
                let tracks = mano::read_mano_npz(path, &self.models)?;
                episodes.extend(self.cloudless_mano_episodes(
                    unit,
                    tracks,
                    &base,
                    "as recorded (m)",
                )?);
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
                episodes.push(hand_episode(
                    unit,
                    self.mano_track(t),
                    Vec::new(),
                    None,
                    meta,
                    path,
                    self.options.distal_splay,
                )?);
            }
            HumanFormat::Aria => {
                for t in keypoints::read_aria_csv(path, self.options.min_confidence, skeleton)? {
                    episodes.push(hand_episode(
                        unit,
                        HandTrack::Keypoints(t),
                        Vec::new(),
                        None,
                        base.clone(),
                        path,
                        self.options.distal_splay,
                    )?);
                }
            }
            HumanFormat::Egoexo4d => {
                for t in keypoints::read_egoexo_json(path, self.rate(unit.format))? {
                    episodes.push(hand_episode(
                        unit,
                        HandTrack::Keypoints(t),
                        Vec::new(),
                        None,
                        base.clone(),
                        path,
                        self.options.distal_splay,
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
                episodes.push(hand_episode(
                    unit,
                    HandTrack::Keypoints(t),
                    Vec::new(),
                    None,
                    base.clone(),
                    path,
                    self.options.distal_splay,
                )?);
            }
            HumanFormat::Adt => {
                for t in adt::read_adt_skeleton(path)? {
                    if t.frames.is_empty() {
                        continue; // this hand never appears (a one-handed capture)
                    }
                    episodes.push(hand_episode(
                        unit,
                        HandTrack::Keypoints(t),
                        Vec::new(),
                        None,
                        base.clone(),
                        path,
                        self.options.distal_splay,
                    )?);
                }
                if episodes.is_empty() {
                    return Err(SourceError::format(
                        path,
                        "no frame with a hand (both hands' joints are zero or outside the trajectory's time range)",
                    ));
                }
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
        let betas = betas.unwrap_or_default();
        if !betas.is_empty() {
            meta.insert("mano_betas".into(), mano::format_values(&betas));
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
            betas,
            geometry: None,
        };
        let unit = Unit {
            format: HumanFormat::Hoi4d,
            path: dir.to_path_buf(),
            id: sequence.to_string(),
            hoi4d: None,
        };
        let mut e = hand_episode(
            &unit,
            self.mano_track(track),
            clouds,
            poses.as_deref(),
            meta,
            dir,
            self.options.distal_splay,
        )?;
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
        let k = self.options.intrinsics.unwrap_or_else(dexcap_intrinsics);
        let mut dirs: Vec<(usize, PathBuf)> = sorted_entries(&unit.path)?
            .into_iter()
            .filter(|p| p.is_dir())
            .filter_map(|p| frame_number(&p, "frame_").map(|n| (n, p)))
            .collect();
        dirs.sort();
        let calibration = dexcap::Calibration::for_recording(&unit.path)?;
        let mut tracks =
            KeypointTrack::both("DexCap T265 world, registered as DexCap's visualizer does (m)");
        let mut clouds = Vec::new();
        for (n, dir) in &dirs {
            let time = *n as f64 / rate;
            for t in tracks.iter_mut() {
                let side = t.side.as_str();
                let p = dir.join(format!("{side}_hand_joint.txt"));
                if !p.is_file() {
                    continue;
                }
                let raw = keypoints::read_dexcap_joints(&p, *n)?;
                let ori = dir.join(format!("{side}_hand_joint_ori.txt"));
                let camera = dir.join(match t.side {
                    Side::Left => "pose_2.txt",
                    Side::Right => "pose_3.txt",
                });
                for f in [&ori, &camera] {
                    if !f.is_file() {
                        return Err(SourceError::format(
                            f,
                            format!(
                                "frame {n}: missing: the {side} hand is registered with its wrist orientation ({side}_hand_joint_ori.txt) and its tracking camera (pose_2.txt left, pose_3.txt right)"
                            ),
                        ));
                    }
                }
                let q = dexcap::read_wrist_quaternion(&ori, *n)?;
                let hand_pose = depth::read_pose_txt(&camera)?;
                let map = dexcap::glove_to_world(t.side, q, &hand_pose, &calibration);
                t.frames.push(keypoints::KeypointFrame {
                    index: *n,
                    time,
                    points: dexcap::register(&raw, &map),
                });
            }
            let png = dir.join("depth_image.png");
            if self.options.clouds && png.is_file() {
                let pose_path = dir.join("pose.txt");
                if !pose_path.is_file() {
                    return Err(SourceError::format(
                        &pose_path,
                        format!(
                            "frame {n}: missing: the chest camera pose that places depth_image.png in the T265 world"
                        ),
                    ));
                }
                let pose = dexcap::camera_to_world(&depth::read_pose_txt(&pose_path)?);
                clouds.push(CloudFrame {
                    timestamp: time,
                    cloud: self.depth_cloud(&png, &k, Some(&pose))?,
                });
            }
        }
        let mut out = Vec::new();
        for t in tracks.into_iter().filter(|t| !t.frames.is_empty()) {
            let mut meta = base.clone();
            meta.insert(
                "clouds".into(),
                "depth_image.png back-projected, moved by pose.txt @ between_cam".into(),
            );
            meta.insert("dexcap_calibration".into(), calibration.source.into());
            out.push(hand_episode(
                unit,
                HandTrack::Keypoints(t),
                clouds.clone(),
                None,
                meta,
                &unit.path,
                self.options.distal_splay,
            )?);
        }
        if out.is_empty() {
            return Err(SourceError::format(
                &unit.path,
                "no frame_<N>/{right,left}_hand_joint.txt: no hand to ingest",
            ));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_stride_keeps_about_20k_pixels() {
        assert_eq!(auto_stride(640, 480), 4);
        assert_eq!(auto_stride(1280, 720), 7);
        assert_eq!(auto_stride(64, 48), 1);
    }
}
