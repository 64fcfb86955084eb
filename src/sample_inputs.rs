//! The committed sample inputs of every family (`samples/`), written deterministically: satdata episode
//! directories (`npy/`), Quest hand tracking for retargeting (`quest/`), robot logs (`robot/`, through
//! rosbags: only with the `rosbags` feature) and human demonstrations in their upstream layouts
//! (`human/`). `satdata samples generate DIR` calls [`generate`]; a test regenerates them and compares
//! byte for byte.

use std::path::{Path, PathBuf};

use crate::codebook::{Codebook, CodebookError};
use crate::episode::{Domain, Episode, JointMatrix};
use crate::retarget::RetargetError;
use crate::sources::SourceError;
use crate::sources::npy::write_episode;
use crate::sources::synthetic::{SyntheticOptions, SyntheticSource};

/// Errors of writing the sample inputs.
#[derive(Debug, thiserror::Error)]
pub enum SampleInputsError {
    /// A source-side sample failed (episode directories, robot logs, human layouts).
    #[error(transparent)]
    Source(#[from] SourceError),
    /// A retargeting sample failed.
    #[error(transparent)]
    Retarget(#[from] RetargetError),
    /// A codebook lookup failed.
    #[error(transparent)]
    Codebook(#[from] CodebookError),
}

/// What [`generate`] wrote.
#[derive(Debug, Clone, Default)]
pub struct Written {
    /// Files and episode directories written, in order.
    pub paths: Vec<PathBuf>,
    /// Set when the robot logs were not written because this build lacks the `rosbags` feature (the only
    /// reason they are skipped; any other failure is an error).
    pub robot_skipped: Option<String>,
}

/// The message of [`Written::robot_skipped`].
pub const ROBOT_SKIPPED: &str =
    "this satdata was built without the `rosbags` feature, which writes the robot samples";

/// One sample episode: (directory name, embodiment, seconds, sample rate, cloud rate, domain).
const EPISODES: [(&str, &str, f64, f64, f64, Domain); 4] = [
    (
        "xhand_right_pick",
        "xhand_right",
        2.0,
        30.0,
        10.0,
        Domain::Robot,
    ),
    ("sat_rig_wave", "sat_rig", 2.0, 50.0, 0.0, Domain::Robot),
    (
        "mano_right_gap",
        "mano_right",
        3.0,
        30.0,
        0.0,
        Domain::Human,
    ),
    (
        "allegro_right_actions",
        "allegro_right",
        2.0,
        30.0,
        10.0,
        Domain::Sim,
    ),
];

/// Writes every sample family into `dir` (`npy/`, `quest/`, `robot/`, `human/`).
pub fn generate(dir: &Path, codebook: &Codebook) -> Result<Written, SampleInputsError> {
    let mut written = Written::default();
    let npy = dir.join("npy");
    for (name, embodiment, seconds, rate, cloud_rate, domain) in EPISODES {
        let source = SyntheticSource::new(
            SyntheticOptions {
                embodiments: vec![embodiment.to_string()],
                episodes: 1,
                seconds,
                fps: rate,
                cloud_fps: cloud_rate,
                cloud_points: 768,
                seed: 7,
                include_mimic: false,
                domain: Some(domain),
            },
            codebook,
        )?;
        let mut episode = source.episode(codebook.embodiment(embodiment)?, 0);
        episode.id = name.to_string();
        episode.metadata.insert("sample".into(), name.into());
        if name.ends_with("_gap") {
            cut_gap(&mut episode, 1.0, 1.5);
        }
        if name.ends_with("_actions") {
            add_next_position_actions(&mut episode);
        }
        write_episode(&npy.join(name), &episode)?;
        written.paths.push(npy.join(name));
    }
    // Quest hand tracking recordings for retargeting.
    written.paths.extend(crate::retarget::sample_inputs::write(
        &dir.join("quest"),
        codebook,
    )?);
    // Robot logs: the same session as MCAP, ROS1 bag and ROS2 sqlite3 (needs the rosbags feature).
    if cfg!(feature = "rosbags") {
        written
            .paths
            .extend(crate::sources::robot::samples::write_samples(
                &dir.join("robot"),
                codebook,
            )?);
    } else {
        written.robot_skipped = Some(ROBOT_SKIPPED.to_string());
    }
    // Human demonstrations in the upstream layouts (HOI4D, ARCTIC, npz, Aria, Ego-Exo4D, npy, DexCap).
    written
        .paths
        .extend(crate::sources::human::samples::generate(
            &dir.join("human"),
        )?);
    Ok(written)
}

/// Drops the joint samples strictly between `from` and `to` seconds (a tracking dropout).
pub fn cut_gap(e: &mut Episode, from: f64, to: f64) {
    let keep: Vec<usize> = (0..e.frames())
        .filter(|&k| e.timestamps[k] <= from || e.timestamps[k] >= to)
        .collect();
    let d = e.positions.joints;
    e.timestamps = keep.iter().map(|&k| e.timestamps[k]).collect();
    e.positions = JointMatrix::from_values(
        d,
        keep.iter()
            .flat_map(|&k| e.positions.frame(k).to_vec())
            .collect(),
    );
    e.metadata
        .insert("gap".into(), format!("{from}..{to} s removed"));
}

/// Records commanded actions: each frame's target is the next frame's position (held at the end).
pub fn add_next_position_actions(e: &mut Episode) {
    let n = e.frames();
    if n == 0 {
        return;
    }
    let d = e.positions.joints;
    let values = (0..n)
        .flat_map(|k| e.positions.frame((k + 1).min(n - 1)).to_vec())
        .collect();
    e.actions = Some(JointMatrix::from_values(d, values));
}
