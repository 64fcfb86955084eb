//! `satdata samples generate DIR`: writes the committed sample inputs (deterministic).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;
use satdata::episode::{Domain, Episode, JointMatrix};
use satdata::sources::npy::write_episode;
use satdata::sources::synthetic::{SyntheticOptions, SyntheticSource};

use super::{Cli, Output};

#[derive(Debug, Subcommand)]
pub enum SamplesCommand {
    /// Write the sample inputs into DIR (the repository keeps them in samples/; a test regenerates them
    /// and compares byte for byte).
    Generate {
        /// Output directory.
        dir: PathBuf,
    },
}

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

pub fn run(cli: &Cli, cmd: &SamplesCommand, out: &Output) -> anyhow::Result<ExitCode> {
    let SamplesCommand::Generate { dir } = cmd;
    let codebook = cli.codebook()?;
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
            &codebook,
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
        out.say(format!("wrote {}", npy.join(name).display()));
    }
    // Quest hand tracking recordings for retargeting.
    super::retarget::write_samples(&dir.join("quest"), &codebook, out)?;
    // Robot logs: the same session as MCAP, ROS1 bag and ROS2 sqlite3 (needs the rosbags feature).
    match satdata::sources::robot::samples::write_samples(&dir.join("robot"), &codebook) {
        Ok(files) => {
            for f in files {
                out.say(format!("wrote {}", f.display()));
            }
        }
        Err(e) => eprintln!("satdata: skipped the robot samples: {e}"),
    }
    // Human demonstrations in the upstream layouts (HOI4D, ARCTIC, npz, Aria, Ego-Exo4D, npy, DexCap).
    for path in satdata::sources::human::samples::generate(&dir.join("human"))? {
        out.say(format!("wrote {}", path.display()));
    }
    Ok(ExitCode::SUCCESS)
}

/// Drops the joint samples strictly between `from` and `to` seconds (a tracking dropout).
fn cut_gap(e: &mut Episode, from: f64, to: f64) {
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
fn add_next_position_actions(e: &mut Episode) {
    let n = e.frames();
    let d = e.positions.joints;
    let values = (0..n)
        .flat_map(|k| e.positions.frame((k + 1).min(n - 1)).to_vec())
        .collect();
    e.actions = Some(JointMatrix::from_values(d, values));
}
