//! `satdata retarget INPUT...`: hand tracking to robot joint trajectories, and optionally a dataset.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use satdata::episode::Domain;
use satdata::retarget::batch::{
    self, BatchObserver, BatchOptions, BatchReport, ConfigOverrides, DatasetOptions, RobotChoice,
    Stage,
};
use satdata::retarget::config::Method;
use satdata::retarget::inputs::InputFormat;
use satdata::retarget::trajectory::JointOrder;
use satdata::retarget::{Hand, RetargetError};

use super::pipeline_args::PipelineArgs;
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
    #[arg(long, default_value_t = RobotChoice::default().robot)]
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
    #[arg(long, default_value_t = BatchOptions::default().mano_hand)]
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
    /// Dataset flags (with --dataset), as `satdata ingest` takes them.
    #[command(flatten)]
    pipeline: PipelineArgs,
    /// Exit with an error if any input or episode fails.
    #[arg(long)]
    strict: bool,
}

impl RetargetCommand {
    /// The library options these flags give.
    fn options(&self) -> anyhow::Result<BatchOptions> {
        let dataset = match &self.dataset {
            Some(dir) => Some(DatasetOptions {
                dir: dir.clone(),
                separate_hands: self.separate_hands,
                domain: self.domain,
                instruction: self.instruction.clone(),
                ingest: self.pipeline.options(self.overwrite)?,
            }),
            None => None,
        };
        Ok(BatchOptions {
            robot: RobotChoice {
                robot: self.robot.clone(),
                configs: self.configs.clone(),
                urdf: self.urdf.clone(),
            },
            overrides: ConfigOverrides {
                method: self.method,
                scaling: self.scaling,
                smoothing: self.smoothing,
                low_pass_alpha: self.low_pass_alpha,
            },
            format: self.format,
            rate: self.rate,
            mano_hand: self.mano_hand,
            hand: self.hand,
            out: self.out.clone(),
            joint_order: self.joint_order,
            dataset,
        })
    }
}

/// Words library errors with the flags that caused them.
fn flag_error(e: RetargetError) -> anyhow::Error {
    match e {
        RetargetError::InvalidOption {
            option,
            value,
            expected,
        } => anyhow::anyhow!(
            "--{} {value}: expected {expected}",
            option.replace('_', "-")
        ),
        RetargetError::UnknownRobot { robot, builtin } => {
            anyhow::anyhow!("--robot {robot}: built-in robots are {builtin}")
        }
        RetargetError::UrdfNeedsOneConfig { configs, robot } => anyhow::anyhow!(
            "--urdf needs a single config (got {configs}): name the side, e.g. --robot {robot}_right"
        ),
        other => other.into(),
    }
}

pub fn run(cli: &Cli, cmd: &RetargetCommand, out: &Output) -> anyhow::Result<ExitCode> {
    let codebook = cli.codebook()?;
    let options = cmd.options()?;
    let progress = Progress(progress_bar(out));
    let report = batch::run(&cmd.inputs, &options, &codebook, &progress).map_err(flag_error)?;
    print_report(&report, out)?;
    Ok(if report.failed(cmd.strict) {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

fn print_report(r: &BatchReport, out: &Output) -> anyhow::Result<()> {
    if out.json {
        let mut v = serde_json::to_value(r)?;
        if let Some(d) = &r.dataset {
            v["dataset"]["skipped"] = super::skips_in_flag_words(&d.skipped)?;
        }
        return out.json(&v);
    }
    for f in &r.failed {
        let hint = if f.needs_rate {
            " (pass --rate HZ)"
        } else {
            ""
        };
        eprintln!("satdata: skipped {}: {}{hint}", f.input, f.error);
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
                skip.source,
                skip.episode,
                super::in_flag_words(&skip.reason)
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

/// The indicatif adapter of [`BatchObserver`].
struct Progress(ProgressBar);

impl BatchObserver for Progress {
    fn stage(&self, stage: Stage, total: u64) {
        self.0.set_position(0);
        self.0.set_length(total);
        self.0.set_message(match stage {
            Stage::Reading => "inputs read",
            Stage::Retargeting => "frames retargeted",
        });
    }
    fn advance(&self, n: u64) {
        self.0.inc(n);
    }
    fn finish(&self) {
        self.0.finish_and_clear();
    }
}

fn progress_bar(out: &Output) -> ProgressBar {
    if out.quiet || out.json {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} {msg} (eta {eta})",
        )
        .expect("valid template"),
    );
    bar
}

#[cfg(test)]
mod tests {
    use clap::Parser;
    use satdata::pipeline::IngestOptions;

    use super::super::{Cli, Command};

    fn parse(args: &[&str]) -> super::RetargetCommand {
        let cli = Cli::try_parse_from(args).expect("parses");
        match cli.command {
            Command::Retarget(c) => *c,
            other => panic!("not retarget: {other:?}"),
        }
    }

    #[test]
    fn dataset_flags_are_the_ingest_pipeline_flags_with_library_defaults() {
        let cmd = parse(&["satdata", "retarget", "a.npy", "--dataset", "ds"]);
        let d = cmd.options().unwrap().dataset.unwrap();
        assert_eq!(d.ingest, IngestOptions::default());
        let cmd = parse(&[
            "satdata",
            "retarget",
            "a.npy",
            "--dataset",
            "ds",
            "--overwrite",
            "-N",
            "256",
            "-T",
            "8",
            "--max-pad",
            "3",
            "--row-group-rows",
            "32",
            "--shard-mib",
            "8",
            "--zstd-level",
            "5",
            "--cloud-staleness",
            "0.2",
            "--fps",
            "50",
            "--voxel",
            "0.01",
        ]);
        let d = cmd.options().unwrap().dataset.unwrap().ingest;
        let mut want = IngestOptions::default();
        want.clouds.points = 256;
        want.clouds.voxel = Some(0.01);
        want.chunk.horizon = 8;
        want.chunk.max_pad = 3;
        want.writer.row_group_rows = 32;
        want.writer.max_shard_bytes = 8 << 20;
        want.writer.zstd_level = 5;
        want.resample.cloud_staleness = 0.2;
        want.resample.fps = 50.0;
        want.overwrite = true;
        assert_eq!(d, want);
        // Without --dataset there is no dataset; an unknown flag is an error.
        assert!(
            parse(&["satdata", "retarget", "a.npy"])
                .options()
                .unwrap()
                .dataset
                .is_none()
        );
        assert!(Cli::try_parse_from(["satdata", "retarget", "a.npy", "--nope"]).is_err());
    }
}
