//! Episode assembly: a hand track (MANO parameters or keypoints) becomes the codebook hand's channels.

use std::collections::BTreeMap;
use std::path::Path;

use glam::{DMat3, DMat4, DVec3};

use super::hand_model::{self, HandSkeleton, JOINTS, Side};
use super::keypoints::{self, KeypointTrack};
use super::mano::{self, ManoTrack};
use super::scan::Unit;
use crate::codebook::FLOATING_WRIST_CHANNELS;
use crate::episode::{CloudFrame, Domain, Episode, JointMatrix};
use crate::sources::SourceError;

/// The hand data of one episode, before it becomes channels.
#[derive(Debug, Clone, PartialEq)]
pub enum HandTrack {
    /// MANO parameters (rotations: twist is observed).
    Mano(ManoTrack),
    /// 21 keypoints (no twist).
    Keypoints(KeypointTrack),
}

impl HandTrack {
    fn side(&self) -> Side {
        match self {
            HandTrack::Mano(t) => t.side,
            HandTrack::Keypoints(t) => t.side,
        }
    }
}

/// What channels a hand episode carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Channels {
    /// MANO rotations: bend, splay and twist of every joint.
    pub mano: bool,
    /// Keypoints: also write the PIP / DIP (thumb MCP / IP) splay estimate, which keypoints do not
    /// determine (see [`hand_model::DISTAL_SPLAY_NOTE`]).
    pub distal_splay: bool,
    /// Keypoints with fingertips: the DIP (thumb IP) bend is observed.
    pub dip: bool,
}

impl Channels {
    /// The (MANO joint, channel) pairs written after the wrist channels, in order. MANO tracks carry all
    /// three channels of every joint; keypoint tracks carry what keypoints determine: bend and splay of
    /// each finger's first joint (MCP, thumb CMC) and the bend of the other two, plus their splay
    /// estimate when `distal_splay` is set.
    pub fn joint_channels(self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for j in 0..JOINTS {
            for c in 0..3 {
                let observed = self.mano || j % 3 != 2 || self.dip;
                let keep = self.mano
                    || (observed && (c == 0 || (c == 1 && (j % 3 == 0 || self.distal_splay))));
                if keep {
                    out.push((j, c));
                }
            }
        }
        out
    }
}

/// A hand track as an episode; `poses` (camera -> world per frame index) move a MANO track into a world
/// frame.
pub(super) fn hand_episode(
    unit: &Unit,
    track: HandTrack,
    clouds: Vec<CloudFrame>,
    poses: Option<&[DMat4]>,
    mut meta: BTreeMap<String, String>,
    path: &Path,
    distal_splay: bool,
) -> Result<Episode, SourceError> {
    let owned;
    let skeleton = match &track {
        HandTrack::Mano(ManoTrack {
            geometry: Some(g), ..
        }) => {
            owned = HandSkeleton::from_rest(g).map_err(|e| {
                SourceError::format(path, format!("the MANO model's rest geometry: {e}"))
            })?;
            &owned
        }
        _ => HandSkeleton::builtin(),
    };
    let side = track.side();
    let (samples, channels) = match track {
        HandTrack::Mano(track) => {
            meta.extend(track.metadata);
            meta.insert("side".into(), side.as_str().into());
            meta.insert(
                "wrist_translation".into(),
                "the MANO wrist joint, trans + J_0 (J_0 of the joint frames' rest geometry)".into(),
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
            (
                samples,
                Channels {
                    mano: true,
                    distal_splay: false,
                    dip: true,
                },
            )
        }
        HandTrack::Keypoints(track) => {
            let dip = track.tips;
            meta.extend(track.metadata);
            meta.insert("side".into(), side.as_str().into());
            meta.insert(
                "twist".into(),
                "not observable from keypoints: no twist channels".into(),
            );
            meta.insert(
                "distal_splay".into(),
                if distal_splay {
                    hand_model::DISTAL_SPLAY_NOTE.into()
                } else {
                    "not determined by keypoints: PIP/DIP (thumb MCP/IP) carry bend only".into()
                },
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
            (
                samples,
                Channels {
                    mano: false,
                    distal_splay,
                    dip,
                },
            )
        }
    };
    build_episode(unit, side, samples, channels, clouds, meta, path)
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
    // MANO rotates the hand about its rest wrist J_0 and then adds trans: the wrist is at trans + J_0.
    let mut position = f.trans + skeleton.rest_wrist(side);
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

/// The joint names of a hand episode: the wrist channels, then the joint channels of `channels`.
pub fn episode_joint_names(channels: Channels) -> Vec<String> {
    let mut names: Vec<String> = FLOATING_WRIST_CHANNELS
        .iter()
        .map(|(name, _)| name.to_string())
        .collect();
    for (j, c) in channels.joint_channels() {
        names.push(hand_model::joint_name(j, c));
    }
    names
}

fn build_episode(
    unit: &Unit,
    side: Side,
    samples: Vec<HandSample>,
    channels: Channels,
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
    let names = episode_joint_names(channels);
    let selected = channels.joint_channels();
    let mut positions = JointMatrix::new(names.len());
    let mut row = Vec::with_capacity(names.len());
    for s in &samples {
        row.clear();
        row.extend_from_slice(&s.wrist);
        row.extend(selected.iter().map(|&(j, c)| s.angles[j][c]));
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
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_names_follow_the_codebook() {
        let mano = Channels {
            mano: true,
            distal_splay: false,
            dip: true,
        };
        let kp = Channels {
            mano: false,
            distal_splay: false,
            dip: true,
        };
        let kp_all = Channels {
            mano: false,
            distal_splay: true,
            dip: true,
        };
        let no_tips = Channels {
            mano: false,
            distal_splay: false,
            dip: false,
        };
        assert_eq!(episode_joint_names(no_tips).len(), 9 + 5 * 3);
        assert!(!episode_joint_names(no_tips).contains(&"index3.bend".to_string()));
        assert_eq!(episode_joint_names(mano).len(), 54);
        assert_eq!(episode_joint_names(kp).len(), 9 + 5 * 4);
        assert_eq!(episode_joint_names(kp_all).len(), 39);
        assert_eq!(episode_joint_names(mano)[9], "index1.bend");
        assert_eq!(episode_joint_names(mano)[53], "thumb3.twist");
        assert_eq!(
            episode_joint_names(kp)[9..14],
            [
                "index1.bend",
                "index1.splay",
                "index2.bend",
                "index3.bend",
                "middle1.bend"
            ]
        );
    }
}
