//! `satdata retarget INPUT...`: hand tracking to robot joint trajectories, and optionally a dataset.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use satdata::chunk::ChunkOptions;
use satdata::codebook::{Codebook, Embodiment};
use satdata::episode::{Domain, Episode};
use satdata::pipeline::{self, IngestOptions, RunSummary};
use satdata::resample::ResampleOptions;
use satdata::retarget::config::{self, Method, RetargetConfig};
use satdata::retarget::inputs::{self, InputFormat, InputOptions, Recording};
use satdata::retarget::kinematics::RobotModel;
use satdata::retarget::retargeter::Retargeter;
use satdata::retarget::synthetic::{self, SyntheticHand, SyntheticOptions};
use satdata::retarget::trajectory::{
    self, JointOrder, Stats, Trajectory, TrajectorySummary, retarget_track,
};
use satdata::retarget::{Hand, KEYPOINTS};
use satdata::sources::{EpisodeKey, Source, SourceError};
use serde::Serialize;

use super::{Cli, Output};

/// Retargets hand tracking to a robot hand (AnyTeleop-style vector retargeting, or DexPilot, or position
/// matching): per input file and hand, a joint trajectory by joint name (CSV and Parquet) with per-frame
/// residuals; with --dataset, the trajectories also go through the dataset pipeline (one episode per file:
/// bimanual when both hands are tracked and the robot has a bimanual embodiment).
#[derive(Debug, Args)]
pub struct RetargetCommand {
    /// Inputs: OpenXR hand recordings (.xrhands), Quest hand-tracking-streamer logs, MANO-21 keypoint
    /// arrays (.npy, shape (T, 21, 3)). The format is detected unless --format is given.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Robot: a built-in config with or without its side (xhand, xhand_right, allegro, shadow, leap,
    /// inspire, ability, svh); without a side each tracked hand goes to its own side's config.
    #[arg(long, default_value = "xhand")]
    robot: String,
    /// Retargeting config files instead of the built-in ones (repeatable; each config's embodiment
    /// decides the hand it serves).
    #[arg(long = "config", value_name = "FILE")]
    configs: Vec<PathBuf>,
    /// URDF to use instead of the config's (only with a single config).
    #[arg(long)]
    urdf: Option<PathBuf>,
    /// Method instead of the config's: vector, dexpilot or position.
    #[arg(long)]
    method: Option<Method>,
    /// Input format: openxr, streamer or mano.
    #[arg(long)]
    format: Option<InputFormat>,
    /// Sample rate (Hz) of inputs without timestamps (MANO arrays, which default to 30; streamer logs
    /// without `t = ...`).
    #[arg(long)]
    rate: Option<f64>,
    /// The hand of MANO arrays.
    #[arg(long, default_value = "right")]
    mano_hand: Hand,
    /// Retarget only this hand (left or right).
    #[arg(long)]
    hand: Option<Hand>,
    /// Directory for the trajectories: NAME.HAND.csv, NAME.HAND.parquet and summary.json.
    #[arg(long, short)]
    out: Option<PathBuf>,
    /// Column order of the trajectory files: codebook (the embodiment's order) or sdk (the robot SDK's,
    /// e.g. the xHand joint ids 0..11).
    #[arg(long, default_value = "codebook")]
    joint_order: JointOrder,
    /// Override the config's scaling (robot size / human size).
    #[arg(long)]
    scaling: Option<f64>,
    /// Override the config's smoothing weight lambda.
    #[arg(long)]
    smoothing: Option<f64>,
    /// Override the config's output low-pass alpha (1 = off).
    #[arg(long)]
    low_pass_alpha: Option<f64>,
    /// Also write a dataset here (resampled, chunked Parquet shards, as `satdata ingest` writes).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// One episode per hand even when both hands are tracked.
    #[arg(long)]
    separate_hands: bool,
    /// Domain recorded in the dataset.
    #[arg(long, default_value = "robot")]
    domain: Domain,
    /// Language instruction of the episodes.
    #[arg(long)]
    instruction: Option<String>,
    /// Replace an existing dataset.
    #[arg(long)]
    overwrite: bool,
    /// Dataset frame rate (Hz).
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Action horizon T.
    #[arg(long, short = 'T', default_value_t = 16)]
    horizon: usize,
    /// Observation history T_o.
    #[arg(long, default_value_t = 2)]
    obs_horizon: usize,
    /// Frames between sample anchors.
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// Longest tracking gap that is interpolated (s); longer gaps split the episode.
    #[arg(long, default_value_t = 0.25)]
    max_gap: f64,
    /// Exit with an error if any input or episode fails.
    #[arg(long)]
    strict: bool,
}

/// A retargeting setup for one hand: the config, its model and its embodiment.
struct HandSetup {
    config: RetargetConfig,
    model: Arc<RobotModel>,
    embodiment: Embodiment,
}

fn resolve_setups(
    cmd: &RetargetCommand,
    codebook: &Codebook,
) -> anyhow::Result<Vec<(Hand, HandSetup)>> {
    let mut configs: Vec<RetargetConfig> = Vec::new();
    if cmd.configs.is_empty() {
        let names: Vec<String> = if cmd.robot.ends_with("_left") || cmd.robot.ends_with("_right") {
            vec![cmd.robot.clone()]
        } else {
            vec![
                format!("{}_left", cmd.robot),
                format!("{}_right", cmd.robot),
            ]
        };
        for n in names {
            configs.push(RetargetConfig::builtin(&n).with_context(|| {
                format!(
                    "--robot {}: built-in robots are {}",
                    cmd.robot,
                    config::builtin_names().join(", ")
                )
            })?);
        }
    } else {
        for p in &cmd.configs {
            configs.push(RetargetConfig::load(p)?);
        }
    }
    if cmd.urdf.is_some() && configs.len() != 1 {
        anyhow::bail!(
            "--urdf needs a single config (got {}): name the side, e.g. --robot {}_right",
            configs.len(),
            cmd.robot
        );
    }
    let mut setups = Vec::new();
    for mut config in configs {
        config.urdf_override = cmd.urdf.clone();
        if let Some(s) = cmd.scaling {
            anyhow::ensure!(
                s > 0.0 && s.is_finite(),
                "--scaling must be positive, got {s}"
            );
            config.scaling = s;
        }
        if let Some(s) = cmd.smoothing {
            anyhow::ensure!(
                s >= 0.0 && s.is_finite(),
                "--smoothing must be 0 or positive, got {s}"
            );
            config.smoothing = s;
        }
        if let Some(a) = cmd.low_pass_alpha {
            anyhow::ensure!(
                a > 0.0 && a <= 1.0,
                "--low-pass-alpha must be in (0, 1], got {a}"
            );
            config.low_pass_alpha = a;
        }
        let embodiment = codebook.embodiment(&config.embodiment)?.clone();
        let hand = match embodiment.side {
            satdata::codebook::Side::Left => Hand::Left,
            satdata::codebook::Side::Right => Hand::Right,
            satdata::codebook::Side::None => anyhow::bail!(
                "{}: embodiment `{}` has no side",
                config.file,
                embodiment.name
            ),
        };
        if setups.iter().any(|(h, _)| *h == hand) {
            anyhow::bail!("two configs for the {hand} hand");
        }
        let model = Arc::new(config.load_model(&embodiment)?);
        // Build one retargeter now so that config errors show before any input is read.
        Retargeter::new(&config, model.clone(), &embodiment, cmd.method)?;
        setups.push((
            hand,
            HandSetup {
                config,
                model,
                embodiment,
            },
        ));
    }
    setups.sort_by_key(|(h, _)| *h);
    Ok(setups)
}

#[derive(Debug, Serialize)]
struct FailedInput {
    input: String,
    error: String,
}

#[derive(Debug, Serialize)]
struct Report {
    trajectories: Vec<TrajectorySummary>,
    failed: Vec<FailedInput>,
    frames: usize,
    residual_mm: Stats,
    solve_seconds: f64,
    frames_per_second: f64,
    written: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    dataset: Option<RunSummary>,
}

fn file_stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "input".into())
}

pub fn run(cli: &Cli, cmd: &RetargetCommand, out: &Output) -> anyhow::Result<ExitCode> {
    let codebook = cli.codebook()?;
    let setups = resolve_setups(cmd, &codebook)?;
    if let Some(r) = cmd.rate {
        anyhow::ensure!(r > 0.0 && r.is_finite(), "--rate must be positive, got {r}");
    }
    let progress = progress_bar(out, cmd.inputs.len() as u64);

    // Read every input (in parallel); a bad file fails alone.
    let options = |path: &Path| -> anyhow::Result<InputOptions> {
        let format = match cmd.format {
            Some(f) => f,
            None => inputs::detect(path)?,
        };
        Ok(InputOptions {
            rate: match (format, cmd.rate) {
                (_, Some(r)) => Some(r),
                (InputFormat::Mano, None) => Some(30.0),
                _ => None,
            },
            mano_hand: cmd.mano_hand,
        })
    };
    let recordings: Vec<Result<Recording, String>> = cmd
        .inputs
        .par_iter()
        .map(|p| {
            let r = options(p)
                .and_then(|o| Ok(inputs::read(p, cmd.format, &o)?))
                .map_err(|e| format!("{e:#}"));
            progress.inc(1);
            r
        })
        .collect();

    // One job per (file, hand) that a config serves.
    let mut failed = Vec::new();
    let mut jobs: Vec<(usize, usize, usize)> = Vec::new(); // (file, track, setup)
    for (f, r) in recordings.iter().enumerate() {
        match r {
            Err(e) => failed.push(FailedInput {
                input: cmd.inputs[f].display().to_string(),
                error: e.clone(),
            }),
            Ok(rec) => {
                let mut any = false;
                for (t, track) in rec.hands.iter().enumerate() {
                    if cmd.hand.is_some_and(|h| h != track.hand) {
                        continue;
                    }
                    if let Some(s) = setups.iter().position(|(h, _)| *h == track.hand) {
                        jobs.push((f, t, s));
                        any = true;
                    }
                }
                if !any {
                    let have: Vec<&str> = rec.hands.iter().map(|h| h.hand.as_str()).collect();
                    failed.push(FailedInput {
                        input: cmd.inputs[f].display().to_string(),
                        error: format!(
                            "no tracked hand to retarget (recorded: {}; configured: {})",
                            if have.is_empty() {
                                "none".into()
                            } else {
                                have.join(", ")
                            },
                            setups
                                .iter()
                                .map(|(h, _)| h.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    });
                }
            }
        }
    }
    let total_frames: u64 = jobs
        .iter()
        .map(|&(f, t, _)| match &recordings[f] {
            Ok(r) => r.hands[t].timestamps.len() as u64,
            Err(_) => 0,
        })
        .sum();
    progress.set_position(0);
    progress.set_length(total_frames);
    progress.set_message("frames retargeted");

    // Retarget in parallel over files and hands; each hand runs its frames in order.
    let results: Vec<anyhow::Result<Trajectory>> = jobs
        .par_iter()
        .map(|&(f, t, s)| {
            let Ok(rec) = &recordings[f] else {
                unreachable!("jobs are only made for recordings that were read")
            };
            let (_, setup) = &setups[s];
            let mut r = Retargeter::new(
                &setup.config,
                setup.model.clone(),
                &setup.embodiment,
                cmd.method,
            )?;
            let track = &rec.hands[t];
            let traj = retarget_track(
                &mut r,
                track,
                &rec.path,
                &setup.config.name,
                &setup.embodiment.name,
                setup.config.sdk_joint_order.clone(),
            );
            progress.inc(track.timestamps.len() as u64);
            Ok(traj)
        })
        .collect();
    progress.finish_and_clear();
    let mut trajectories: Vec<(usize, Trajectory)> = Vec::new();
    for (&(f, _, _), r) in jobs.iter().zip(results) {
        match r {
            Ok(t) => trajectories.push((f, t)),
            Err(e) => failed.push(FailedInput {
                input: cmd.inputs[f].display().to_string(),
                error: format!("{e:#}"),
            }),
        }
    }

    // Trajectory files.
    let mut written = Vec::new();
    if let Some(dir) = &cmd.out {
        std::fs::create_dir_all(dir).with_context(|| format!("create {}", dir.display()))?;
        let mut used: BTreeMap<String, usize> = BTreeMap::new();
        for (f, t) in &trajectories {
            let mut stem = file_stem(&cmd.inputs[*f]);
            let n = used.entry(format!("{stem}.{}", t.hand)).or_insert(0);
            *n += 1;
            if *n > 1 {
                stem = format!("{stem}-{n}");
            }
            for ext in ["csv", "parquet"] {
                let p = dir.join(format!("{stem}.{}.{ext}", t.hand));
                if ext == "csv" {
                    t.write_csv(&p, cmd.joint_order)?;
                } else {
                    t.write_parquet(&p, cmd.joint_order)?;
                }
                written.push(p.display().to_string());
            }
        }
    }

    // Dataset.
    let dataset = match &cmd.dataset {
        Some(dir) => Some(write_dataset(cmd, &codebook, &trajectories, dir)?),
        None => None,
    };

    let all_residuals: Vec<f64> = trajectories
        .iter()
        .flat_map(|(_, t)| t.residual_mm.iter().copied())
        .collect();
    let frames: usize = trajectories.iter().map(|(_, t)| t.frames()).sum();
    let solve_seconds: f64 = trajectories.iter().map(|(_, t)| t.solve_seconds).sum();
    let report = Report {
        trajectories: trajectories.iter().map(|(_, t)| t.summary()).collect(),
        failed,
        frames,
        residual_mm: Stats::of(&all_residuals),
        solve_seconds,
        frames_per_second: if solve_seconds > 0.0 {
            frames as f64 / solve_seconds
        } else {
            0.0
        },
        written,
        dataset,
    };
    if let Some(dir) = &cmd.out {
        // The file leaves out wall-clock figures, so the same inputs and flags give the same bytes.
        let p = dir.join("summary.json");
        let mut value = serde_json::to_value(&report)?;
        strip_timings(&mut value);
        let mut text = serde_json::to_string_pretty(&value)?;
        text.push('\n');
        satdata::fsio::write_atomic(&p, text.as_bytes())
            .with_context(|| format!("write {}", p.display()))?;
    }
    print_report(&report, out)?;
    let dataset_failed = report
        .dataset
        .as_ref()
        .is_some_and(|d| d.episodes == 0 || (cmd.strict && !d.skipped.is_empty()));
    Ok(
        if report.trajectories.is_empty()
            || dataset_failed
            || (cmd.strict && !report.failed.is_empty())
        {
            ExitCode::FAILURE
        } else {
            ExitCode::SUCCESS
        },
    )
}

/// Removes the wall-clock fields (`solve_seconds`, `frames_per_second`, `seconds`) everywhere.
fn strip_timings(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(map) => {
            for key in ["solve_seconds", "frames_per_second", "seconds"] {
                map.remove(key);
            }
            map.values_mut().for_each(strip_timings);
        }
        serde_json::Value::Array(items) => items.iter_mut().for_each(strip_timings),
        _ => {}
    }
}

fn print_report(r: &Report, out: &Output) -> anyhow::Result<()> {
    if out.json {
        return out.json(r);
    }
    for f in &r.failed {
        eprintln!("satdata: skipped {}: {}", f.input, f.error);
    }
    for t in &r.trajectories {
        out.say(format!(
            "{} {} -> {} ({}): {} frames ({} without valid tracking); residual mean {:.2} mm, p95 {:.2} mm, max {:.2} mm; {:.1} iterations/frame",
            t.input,
            t.hand,
            t.embodiment,
            t.method.as_str(),
            t.frames,
            t.frames_invalid,
            t.residual_mm.mean,
            t.residual_mm.p95,
            t.residual_mm.max,
            t.iterations_mean
        ));
    }
    out.say(format!(
        "retargeted {} frames in {} trajectories: residual mean {:.2} mm, p95 {:.2} mm, max {:.2} mm; {:.0} frames/s per thread; {} input(s) failed",
        r.frames,
        r.trajectories.len(),
        r.residual_mm.mean,
        r.residual_mm.p95,
        r.residual_mm.max,
        r.frames_per_second,
        r.failed.len()
    ));
    if !r.written.is_empty() {
        out.say(format!("wrote {} files", r.written.len()));
    }
    if let Some(d) = &r.dataset {
        for skip in &d.skipped {
            eprintln!(
                "satdata: skipped {} episode {}: {}",
                skip.source, skip.episode, skip.reason
            );
        }
        out.say(format!(
            "wrote dataset {}: {} episodes, {} samples in {} shard(s); {} frames, {} gap(s); {} skipped",
            d.dataset.display(),
            d.episodes,
            d.samples,
            d.shards,
            d.frames,
            d.gaps,
            d.skipped.len()
        ));
    }
    Ok(())
}

/// Yields the retargeted episodes to the dataset pipeline.
struct RetargetSource {
    inputs: Vec<String>,
    options: serde_json::Value,
    episodes: Vec<Episode>,
}

impl Source for RetargetSource {
    fn name(&self) -> &str {
        "retarget"
    }
    fn inputs(&self) -> Vec<String> {
        self.inputs.clone()
    }
    fn options(&self) -> serde_json::Value {
        self.options.clone()
    }
    fn list(&self) -> Result<Vec<EpisodeKey>, SourceError> {
        Ok(self
            .episodes
            .iter()
            .enumerate()
            .map(|(index, e)| EpisodeKey {
                id: e.id.clone(),
                index,
                path: e.metadata.get("input").map(PathBuf::from),
            })
            .collect())
    }
    fn load(&self, key: &EpisodeKey) -> Result<Vec<Episode>, SourceError> {
        let e = self
            .episodes
            .get(key.index)
            .ok_or_else(|| SourceError::Config(format!("no retargeted episode {}", key.index)))?;
        if e.frames() == 0 {
            return Err(SourceError::Config(format!(
                "episode {}: no frame with valid tracking of every hand",
                e.id
            )));
        }
        Ok(vec![e.clone()])
    }
}

fn median_interval(t: &[f64]) -> f64 {
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    if d.is_empty() {
        return 0.0;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

fn write_dataset(
    cmd: &RetargetCommand,
    codebook: &Codebook,
    trajectories: &[(usize, Trajectory)],
    dir: &Path,
) -> anyhow::Result<RunSummary> {
    let mut episodes = Vec::new();
    let mut by_file: BTreeMap<usize, Vec<&Trajectory>> = BTreeMap::new();
    for (f, t) in trajectories {
        by_file.entry(*f).or_default().push(t);
    }
    for (f, ts) in by_file {
        let stem = file_stem(&cmd.inputs[f]);
        let left = ts.iter().find(|t| t.hand == Hand::Left);
        let right = ts.iter().find(|t| t.hand == Hand::Right);
        let bimanual = bimanual_name(codebook, left, right);
        match (left, right, bimanual) {
            (Some(l), Some(r), Some(name)) if !cmd.separate_hands => {
                let tolerance = 0.5 * median_interval(&r.timestamps).max(1e-6);
                let mut e = trajectory::bimanual_episode(
                    l, r, &name, &stem, "retarget", cmd.domain, tolerance,
                );
                e.instruction = cmd.instruction.clone();
                episodes.push(e);
            }
            _ => {
                for t in ts {
                    let mut e = t.to_episode(&format!("{stem}.{}", t.hand), "retarget", cmd.domain);
                    e.instruction = cmd.instruction.clone();
                    episodes.push(e);
                }
            }
        }
    }
    let source = RetargetSource {
        inputs: cmd.inputs.iter().map(|p| p.display().to_string()).collect(),
        options: serde_json::json!({
            "robot": cmd.robot,
            "configs": cmd.configs,
            "method": cmd.method.map(Method::as_str),
            "domain": cmd.domain,
        }),
        episodes,
    };
    let mut options = IngestOptions {
        resample: ResampleOptions {
            fps: cmd.fps,
            max_gap: cmd.max_gap,
            cloud_staleness: 0.1,
        },
        chunk: ChunkOptions {
            horizon: cmd.horizon,
            obs_horizon: cmd.obs_horizon,
            stride: cmd.stride,
            max_pad: cmd.horizon.saturating_sub(1),
        },
        ..IngestOptions::default()
    };
    options.overwrite = cmd.overwrite;
    pipeline::ingest(
        &[&source as &dyn Source],
        codebook,
        dir,
        &options,
        &ProgressBar::hidden(),
    )
    .with_context(|| format!("write dataset {}", dir.display()))
}

/// The bimanual embodiment for a left and a right trajectory: `NAME_bimanual` for embodiments
/// `NAME_left` and `NAME_right`, when the codebook has it and it is made of exactly those two hands.
fn bimanual_name(
    codebook: &Codebook,
    left: Option<&&Trajectory>,
    right: Option<&&Trajectory>,
) -> Option<String> {
    let (l, r) = (left?, right?);
    let base = l.embodiment.strip_suffix("_left")?;
    if r.embodiment.strip_suffix("_right")? != base {
        return None;
    }
    let name = format!("{base}_bimanual");
    let e = codebook.embodiment(&name).ok()?;
    let mut expected: Vec<&String> = l.joint_names.iter().collect();
    expected.extend(r.joint_names.iter());
    let names: Vec<&String> = e.joints.iter().map(|j| &j.name).collect();
    (names == expected).then_some(name)
}

fn progress_bar(out: &Output, len: u64) -> ProgressBar {
    if out.quiet || out.json {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} {msg} (eta {eta})",
        )
        .expect("valid template"),
    );
    bar.set_message("inputs read");
    bar
}

/// Writes the retargeting sample inputs into `dir` (samples/quest): an OpenXR recording and a
/// hand-tracking-streamer log of both hands (with tracking gaps), and a MANO-21 keypoint array of a right
/// hand with its ground-truth xHand joint angles (the benchmark's recording). All are made from the xHand
/// models by [`synthetic`], deterministically.
pub fn write_samples(dir: &Path, codebook: &Codebook, out: &Output) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("create {}", dir.display()))?;
    let hand = |name: &str,
                hand: Hand,
                frames: usize,
                seed: u64,
                noise: f64|
     -> anyhow::Result<SyntheticHand> {
        let config = RetargetConfig::builtin(name)?;
        let embodiment = codebook.embodiment(&config.embodiment)?;
        let model = config.load_model(embodiment)?;
        Ok(synthetic::synthetic_hand(
            &config,
            &model,
            hand,
            &SyntheticOptions {
                frames,
                rate: 30.0,
                seed,
                noise,
            },
        )?)
    };

    // Both hands, 2 s at 30 Hz: the right hand loses tracking for 0.4 s (frames 30-41, a gap that splits
    // the episode), the left hand for 0.1 s (frames 20-22, interpolated); 1 mm tracking noise.
    let mut left = hand("xhand_left", Hand::Left, 60, 11, 0.001)?;
    let mut right = hand("xhand_right", Hand::Right, 60, 12, 0.001)?;
    right.valid[30..42].iter_mut().for_each(|v| *v = false);
    left.valid[20..23].iter_mut().for_each(|v| *v = false);
    let mut recording =
        synthetic::openxr_recording(&[&left, &right], "satdata synthetic (xHand models)");
    // One frame where a single keypoint joint (the right index tip) has no valid position: invalid too.
    let index_tip = 10;
    recording.frames[50].hands[1].joints[index_tip].flags &=
        !satdata::retarget::inputs::openxr::POSITION_VALID;
    let p = dir.join("bimanual_pick.xrhands");
    recording.write(&p)?;
    out.say(format!("wrote {}", p.display()));

    // The streamer log: both hands, the right hand untracked for frames 40-44.
    let left = hand("xhand_left", Hand::Left, 60, 21, 0.001)?;
    let mut right = hand("xhand_right", Hand::Right, 60, 22, 0.001)?;
    right.valid[40..45].iter_mut().for_each(|v| *v = false);
    let mut text = String::from(
        "# Quest hand-tracking-streamer log (synthetic, written by `satdata samples generate`)\n",
    );
    text.push_str(&synthetic::streamer_log(
        &[&left, &right],
        1_000_000_000_000,
    ));
    let p = dir.join("bimanual_wave_streamer.log");
    satdata::fsio::write_atomic(&p, text.as_bytes())
        .with_context(|| format!("write {}", p.display()))?;
    out.say(format!("wrote {}", p.display()));

    // The benchmark recording: a right hand, 8 s at 30 Hz, human-sized keypoints in the xHand root
    // frame with 1 mm noise, and the ground truth.
    let bench = hand("xhand_right", Hand::Right, 240, 7, 0.0)?;
    let mut rng = synthetic::SplitMix64(99);
    let keypoints: Vec<f32> = bench
        .robot_frame
        .iter()
        .flat_map(|k| k.iter().flatten().copied().collect::<Vec<f64>>())
        .map(|v| (v + 0.001 * rng.normal()) as f32)
        .collect();
    let p = dir.join("xhand_right_keypoints.npy");
    satdata::sources::npy::write_npy(&p, &[bench.robot_frame.len(), KEYPOINTS, 3], &keypoints)?;
    out.say(format!("wrote {}", p.display()));
    // Ground truth in the codebook's (= the xHand SDK's) joint order.
    let config = RetargetConfig::builtin("xhand_right")?;
    let embodiment = codebook.embodiment(&config.embodiment)?;
    let model = config.load_model(embodiment)?;
    let columns: Vec<usize> = embodiment
        .joints
        .iter()
        .map(|j| {
            model
                .dof_index(&j.name)
                .with_context(|| format!("xHand joint {} is not a degree of freedom", j.name))
        })
        .collect::<anyhow::Result<_>>()?;
    let q: Vec<f32> = bench
        .dofs
        .iter()
        .flat_map(|row| columns.iter().map(|&c| row[c] as f32).collect::<Vec<_>>())
        .collect();
    let p = dir.join("xhand_right_keypoints_q.npy");
    satdata::sources::npy::write_npy(&p, &[bench.dofs.len(), columns.len()], &q)?;
    out.say(format!("wrote {}", p.display()));
    Ok(())
}
