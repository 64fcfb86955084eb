//! `satdata ingest SOURCE ...`

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Context;
use clap::{Args, Subcommand};
use satdata::episode::Domain;
use satdata::joint_limits::LimitPolicy;
use satdata::pipeline::{self, IngestOptions, RunSummary};
use satdata::sources::Source;
use satdata::sources::human::depth::{DepthOptions, Intrinsics};
use satdata::sources::human::hand_model::Side;
use satdata::sources::human::{HumanFormat, HumanOptions, HumanSource};
use satdata::sources::npy::NpySource;
use satdata::sources::robot::RobotSource;
use satdata::sources::sim::{FilterCounts, SimOptions, SimSource, SuccessRule};
use satdata::sources::synthetic::{SyntheticOptions, SyntheticSource};

use super::pipeline_args::PipelineArgs;
use super::progress::Bar;
use super::{Cli, Output};

/// Reads a source and writes a dataset: DIR/manifest.json, DIR/shards/shard-NNNNN.parquet, DIR/stats/.
#[derive(Debug, Args)]
pub struct IngestCommand {
    #[command(subcommand)]
    pub(super) source: SourceCommand,
}

#[derive(Debug, Subcommand)]
pub(super) enum SourceCommand {
    /// Deterministic generated episodes for any codebook embodiment (smooth joint motion within limits,
    /// a simple table scene as point clouds).
    Synthetic {
        /// Embodiment names or @collections (repeatable, or comma-separated).
        #[arg(
            long = "embodiment",
            short = 'e',
            required = true,
            value_delimiter = ','
        )]
        embodiments: Vec<String>,
        /// Episodes per embodiment.
        #[arg(long, default_value_t = SyntheticOptions::default().episodes)]
        episodes: usize,
        /// Length of each episode in seconds.
        #[arg(long, default_value_t = SyntheticOptions::default().seconds)]
        seconds: f64,
        /// Joint sample rate of the generated data (Hz); --fps sets the dataset rate.
        #[arg(long, default_value_t = SyntheticOptions::default().fps)]
        rate: f64,
        /// Point-cloud rate (Hz); 0 for no clouds.
        #[arg(long, default_value_t = SyntheticOptions::default().cloud_fps)]
        cloud_rate: f64,
        /// Points per generated cloud.
        #[arg(long, default_value_t = SyntheticOptions::default().cloud_points)]
        cloud_points: usize,
        /// Random seed.
        #[arg(long, default_value_t = SyntheticOptions::default().seed)]
        seed: u64,
        /// Also generate mimic (coupled) joints.
        #[arg(long)]
        include_mimic: bool,
        /// Domain to record: human, robot or sim (default: human for human hands, sim otherwise).
        #[arg(long)]
        domain: Option<Domain>,
        #[command(flatten)]
        common: CommonArgs,
    },
    /// Episode directories of NumPy arrays: episode.json, timestamps.npy (F,), positions.npy (F, D),
    /// optional actions.npy, cloud_timestamps.npy (C,) and clouds.npy (C, P, 3|6). INPUT is one episode
    /// directory or a directory of them.
    Npy {
        /// Episode directories, or directories holding them.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        #[command(flatten)]
        common: CommonArgs,
    },
    /// Simulated expert rollouts: DP3 / 3D ManiFlow zarr stores (data/action, data/state,
    /// data/point_cloud, meta/episode_ends) and Minari / D4RL HDF5 datasets (the latter with the `hdf5`
    /// feature). A preset per benchmark task (Adroit, DexArt, Bi-DexHands) maps action columns to codebook
    /// joints; HDF5 episodes are filtered for success.
    Sim {
        /// Zarr store directories, Minari dataset directories or .hdf5 files.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Built-in preset name (see presets/sim/) or a preset TOML file [default: picked by store name].
        #[arg(long)]
        preset: Option<String>,
        /// Keep every HDF5 episode (no success filtering).
        #[arg(long)]
        keep_all: bool,
        /// Least steps with the success signal set for an HDF5 episode to count as successful.
        #[arg(long, default_value_t = 1)]
        success_steps: usize,
        /// Reward rule: keep HDF5 episodes whose return (sum of rewards) is at least this.
        #[arg(long, allow_negative_numbers = true)]
        min_return: Option<f64>,
        /// Keep cloud points at exactly (0, 0, 0) (by default they are dropped as DP3's zero padding).
        #[arg(long)]
        keep_origin_points: bool,
        #[command(flatten)]
        common: CommonArgs,
    },
    /// Human demonstrations as mano_right / mano_left episodes: MANO sequences (HOI4D root, ARCTIC
    /// *.mano.npy, the generic MANO *.npz, DexYCB labels_*.npz) and 21 hand keypoints (Aria MPS
    /// hand_tracking_results*.csv, Ego-Exo4D hand *.json, *.npy (T, 21, 3), DexCap frame_<N>/ recordings, Aria Digital Twin Skeleton_*.json),
    /// with point clouds from depth images where the layout has them (HOI4D, DexCap). The format is
    /// detected from each input (directories are searched) unless --format is given.
    Human {
        /// Files or directories.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Force the format: hoi4d, arctic, mano-npz, dexycb, aria, egoexo4d, keypoints-npy, dexcap, adt.
        #[arg(long)]
        format: Option<HumanFormat>,
        /// Frame rate of numbered frames (Hz) [default: per format, see human/datasets.toml; npy 30].
        #[arg(long)]
        rate: Option<f64>,
        /// The hand of single-hand inputs (npy keypoints, DexYCB): right or left [default: right; npy:
        /// `left` in the file name means left].
        #[arg(long)]
        side: Option<Side>,
        /// Hands to ingest.
        #[arg(long, value_delimiter = ',', default_value = "right,left")]
        hands: Vec<Side>,
        /// Aria MPS: frames whose tracking confidence is below this have no hand (MPS writes -1).
        #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
        min_confidence: f64,
        /// Your MANO model file(s) (MANO_RIGHT.pkl, MANO_LEFT.pkl, or their directory): needed for PCA
        /// poses (DexYCB, npz *_pose_pca); adds ARCTIC's mean pose. Never needed for axis-angle poses.
        #[arg(long = "mano-model")]
        mano_models: Vec<PathBuf>,
        /// Instruction for every episode (overrides HOI4D's task definitions).
        #[arg(long)]
        instruction: Option<String>,
        /// Do not read depth images.
        #[arg(long)]
        no_clouds: bool,
        /// Metres per depth unit.
        #[arg(long, default_value_t = 0.001)]
        depth_scale: f64,
        /// Depth range kept: near,far (m).
        #[arg(long, value_delimiter = ',', num_args = 2, default_values_t = [0.1, 2.0])]
        depth_range: Vec<f64>,
        /// Keep every N-th depth pixel in both directions; 0 = automatic (about 20,000 pixels per image).
        #[arg(long, default_value_t = 0)]
        depth_stride: usize,
        /// Depth camera intrinsics fx,fy,cx,cy (pixels), overriding the layout's.
        #[arg(long, value_delimiter = ',', num_args = 4)]
        intrinsics: Option<Vec<f64>>,
        /// Keypoint formats: also write PIP / DIP (thumb MCP / IP) splay, an estimate keypoints do not
        /// determine (it reads the parent joint's twist as splay).
        #[arg(long)]
        keypoint_distal_splay: bool,
        /// ARCTIC without --mano-model: read the poses anyway, relative to MANO's mean pose (wrong by that
        /// pose); without this flag such input is refused.
        #[arg(long)]
        arctic_without_mean: bool,
        #[command(flatten)]
        common: CommonArgs,
    },
    /// Robot logs through a mapping file of the recording setup (topics, JointState names -> codebook
    /// joints, point-cloud frames, instruction, episode splitting): MCAP files, ROS1 .bag, ROS2 .db3,
    /// rosbag2 directories, or directories searched for them. .bag and .db3 need the `rosbags` feature and
    /// the rosbags Python package.
    Robot {
        /// Recordings, rosbag2 directories, or directories holding them.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// The mapping file (TOML) of the recording setup.
        #[arg(long, short = 'm')]
        mapping: PathBuf,
        #[command(flatten)]
        common: CommonArgs,
    },
    /// LeRobot datasets (v2.1 and v3.0: meta/info.json, the episodes and tasks files, data Parquet files)
    /// through a mapping file (feature elements -> codebook joints, scale, sign, offset). Videos are not
    /// decoded: episodes have no point clouds. Pass --fps equal to info.json's fps to keep every frame.
    Lerobot {
        #[command(flatten)]
        args: super::interop::LerobotArgs,
        #[command(flatten)]
        common: CommonArgs,
    },
    /// DexCap processed HDF5 (data/demo_N: obs/robot0_eef_pos, _quat, _hand, obs/pointcloud, actions) onto
    /// the `dexcap` embodiment (two floating wrists + two LEAP hands). Needs the `hdf5` feature.
    Dexcap {
        #[command(flatten)]
        args: super::interop::DexcapArgs,
        #[command(flatten)]
        common: CommonArgs,
    },
    /// Fourier ActionNet <ULID>.hdf5 episodes (/state/robot, /action/robot, /state/hand, /action/hand,
    /// /timestamp; metadata.json prompts) onto fourier_gr1 (32 joints) or fourier_gr2 (29), with 6-DoF hands
    /// (12 hand columns) or, as fourier_gr1_12dof / fourier_gr2_12dof, 12-DoF hands (24); legs, waist and
    /// head are left out. depth.mkv is not decoded: no clouds. Needs the `hdf5` feature.
    Actionnet {
        #[command(flatten)]
        args: super::interop::ActionnetArgs,
        #[command(flatten)]
        common: CommonArgs,
    },
}

/// Dataset-shaping flags shared by all sources.
#[derive(Debug, Args)]
pub(super) struct CommonArgs {
    /// Output dataset directory.
    #[arg(long, short)]
    out: PathBuf,
    /// Replace an existing dataset in --out.
    #[arg(long)]
    overwrite: bool,
    #[command(flatten)]
    pipeline: PipelineArgs,
    /// Exit with an error if any episode is skipped.
    #[arg(long)]
    strict: bool,
    /// Go on from an interrupted ingest into --out (same inputs and options): completed shards are kept,
    /// and the result is byte-identical to an uninterrupted run.
    #[arg(long)]
    resume: bool,
    /// Largest allocation (MiB) that a size read from an input file may cause; a file claiming more is
    /// refused with an error naming the file and field.
    #[arg(long, default_value_t = satdata::limits::DEFAULT_MEMORY_BUDGET >> 20)]
    memory_budget: u64,
    /// Convert only part I of N (0-based) of the units of work, into a partial dataset for `satdata
    /// merge` (see `satdata plan`).
    #[arg(long, value_name = "I/N")]
    part: Option<satdata::plan::PartSpec>,
}

impl CommonArgs {
    fn options(&self) -> anyhow::Result<IngestOptions> {
        let mut options = self.pipeline.options(self.overwrite)?;
        options.resume = self.resume;
        Ok(options)
    }
}

impl SourceCommand {
    fn common(&self) -> &CommonArgs {
        match self {
            SourceCommand::Synthetic { common, .. }
            | SourceCommand::Npy { common, .. }
            | SourceCommand::Sim { common, .. }
            | SourceCommand::Human { common, .. }
            | SourceCommand::Robot { common, .. }
            | SourceCommand::Actionnet { common, .. }
            | SourceCommand::Dexcap { common, .. }
            | SourceCommand::Lerobot { common, .. } => common,
        }
    }
}

pub fn run(cli: &Cli, cmd: &IngestCommand, out: &Output) -> anyhow::Result<ExitCode> {
    satdata::limits::set_memory_budget(cmd.source.common().memory_budget.saturating_mul(1 << 20));
    let OpenedSource {
        source,
        common,
        codebook,
        robot,
        human,
        interop,
        filter,
    } = open_source(cli, cmd)?;
    let options = common.options()?;
    let progress = progress_bar(out);
    let summary = match common.part {
        None => pipeline::ingest(
            &[source.as_ref()],
            &codebook,
            &common.out,
            &options,
            &progress,
        )
        .with_context(|| format!("ingest into {}", common.out.display()))?,
        Some(part) => {
            satdata::plan::ingest_part(
                &[source.as_ref()],
                &codebook,
                &common.out,
                &options,
                part,
                &progress,
            )
            .with_context(|| format!("ingest part {part} into {}", common.out.display()))?
            .0
        }
    };
    progress.finish();
    report(&summary, filter.as_ref(), out, common.part.is_some())?;
    if let Some(r) = &robot
        && !out.quiet
    {
        for note in r.notes() {
            eprintln!("satdata: robot: {note}");
        }
    }
    if let Some(h) = &human
        && !out.quiet
    {
        for note in h.cloud_notes(options.resample.fps, options.chunk.obs_horizon) {
            eprintln!("satdata: human: {}", super::in_flag_words(&note));
        }
    }
    if let Some(i) = &interop
        && !out.quiet
    {
        for note in i.notes() {
            eprintln!("satdata: {}: {note}", source.name());
        }
    }
    // A part may hold no episode (more parts than units, or all of its episodes failed); the merge
    // judges the whole run.
    let empty = summary.episodes == 0 && common.part.is_none();
    Ok(if empty || (common.strict && !summary.skipped.is_empty()) {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

/// A source built from the command line, with the flags shared by all sources and the codebook it
/// tags with (a LeRobot mapping may add user embodiments).
pub(super) struct OpenedSource<'a> {
    pub source: Arc<dyn Source>,
    pub common: &'a CommonArgs,
    pub codebook: satdata::codebook::Codebook,
    robot: Option<Arc<RobotSource>>,
    human: Option<Arc<HumanSource>>,
    interop: Option<super::interop::Built>,
    filter: Option<FilterCounts>,
}

/// Builds the source that `cmd` names.
pub(super) fn open_source<'a>(
    cli: &Cli,
    cmd: &'a IngestCommand,
) -> anyhow::Result<OpenedSource<'a>> {
    let mut codebook = cli.codebook()?;
    let mut interop: Option<super::interop::Built> = None;
    let mut robot: Option<Arc<RobotSource>> = None;
    let mut human: Option<Arc<HumanSource>> = None;
    let mut filter: Option<FilterCounts> = None;
    let (source, common): (Arc<dyn Source>, &CommonArgs) = match &cmd.source {
        SourceCommand::Synthetic {
            embodiments,
            episodes,
            seconds,
            rate,
            cloud_rate,
            cloud_points,
            seed,
            include_mimic,
            domain,
            common,
        } => {
            let opts = SyntheticOptions {
                embodiments: embodiments.clone(),
                episodes: *episodes,
                seconds: *seconds,
                fps: *rate,
                cloud_fps: *cloud_rate,
                cloud_points: *cloud_points,
                seed: *seed,
                include_mimic: *include_mimic,
                domain: *domain,
            };
            (Arc::new(SyntheticSource::new(opts, &codebook)?), common)
        }
        SourceCommand::Npy { inputs, common } => (Arc::new(NpySource::new(inputs.clone())), common),
        SourceCommand::Robot {
            inputs,
            mapping,
            common,
        } => {
            let s = Arc::new(RobotSource::new(inputs.clone(), mapping, &codebook)?);
            robot = Some(s.clone());
            (s, common)
        }
        SourceCommand::Sim {
            inputs,
            preset,
            keep_all,
            success_steps,
            min_return,
            keep_origin_points,
            common,
        } => {
            let source = SimSource::new(
                SimOptions {
                    inputs: inputs.clone(),
                    preset: preset.clone(),
                    success: SuccessRule {
                        keep_all: *keep_all,
                        min_success_steps: *success_steps,
                        min_return: *min_return,
                    },
                    keep_origin_points: *keep_origin_points,
                },
                &codebook,
            )?;
            filter = Some(source.filter_counts());
            (Arc::new(source), common)
        }
        SourceCommand::Human {
            inputs,
            format,
            rate,
            side,
            hands,
            min_confidence,
            mano_models,
            instruction,
            no_clouds,
            depth_scale,
            depth_range,
            depth_stride,
            intrinsics,
            keypoint_distal_splay,
            arctic_without_mean,
            common,
        } => {
            let intrinsics = match intrinsics.as_deref() {
                None => None,
                Some([fx, fy, cx, cy]) if *fx > 0.0 && *fy > 0.0 => Some(Intrinsics {
                    fx: *fx,
                    fy: *fy,
                    cx: *cx,
                    cy: *cy,
                }),
                Some(v) => anyhow::bail!(
                    "--intrinsics takes fx,fy,cx,cy with positive focal lengths, got {v:?}"
                ),
            };
            let (min_depth, max_depth) = match depth_range.as_slice() {
                [a, b] if *a >= 0.0 && b > a => (*a, *b),
                v => anyhow::bail!("--depth-range takes near,far with 0 <= near < far, got {v:?}"),
            };
            let opts = HumanOptions {
                format: *format,
                rate: *rate,
                side: *side,
                hands: hands.clone(),
                min_confidence: *min_confidence,
                mano_models: mano_models.clone(),
                instruction: instruction.clone(),
                clouds: !no_clouds,
                depth: DepthOptions {
                    scale: *depth_scale,
                    min_depth,
                    max_depth,
                    stride: *depth_stride,
                },
                intrinsics,
                distal_splay: *keypoint_distal_splay,
                arctic_without_mean: *arctic_without_mean,
            };
            let s = Arc::new(HumanSource::new(inputs.clone(), opts)?);
            human = Some(s.clone());
            (s, common)
        }
        SourceCommand::Actionnet { args, common } => {
            let built = args.build(cli)?;
            let source = built.source.clone();
            interop = Some(built);
            (source, common)
        }
        SourceCommand::Dexcap { args, common } => {
            let built = args.build(cli)?;
            let source = built.source.clone();
            interop = Some(built);
            (source, common)
        }
        SourceCommand::Lerobot { args, common } => {
            let built = args.build(cli)?;
            codebook = built.codebook.clone();
            let source = built.source.clone();
            interop = Some(built);
            (source, common)
        }
    };
    Ok(OpenedSource {
        source,
        common,
        codebook,
        robot,
        human,
        interop,
        filter,
    })
}

fn progress_bar(out: &Output) -> Bar {
    Bar::new(
        out,
        "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} episodes, {msg} (eta {eta})",
    )
}

fn report(
    s: &RunSummary,
    filter: Option<&FilterCounts>,
    out: &Output,
    part: bool,
) -> anyhow::Result<()> {
    if out.json {
        let mut v = serde_json::to_value(s)?;
        v["skipped"] = super::skips_in_flag_words(&s.skipped)?;
        if let (Some(f), Some(obj)) = (filter, v.as_object_mut()) {
            obj.insert("success_filter".into(), serde_json::to_value(f)?);
        }
        return out.json_value(v);
    }
    for skip in &s.skipped {
        eprintln!(
            "satdata: skipped {} episode {}: {}",
            skip.source,
            skip.episode,
            super::in_flag_words(&skip.reason)
        );
    }
    out.say(format!(
        "wrote {}: {} episodes, {} samples in {} shard(s), {:.1} MiB; {} frames, {} gap(s), {} frame(s) without a fresh cloud; {} skipped; {:.2} s",
        s.dataset.display(),
        s.episodes,
        s.samples,
        s.shards,
        s.bytes as f64 / (1 << 20) as f64,
        s.frames,
        s.gaps,
        s.frames_without_cloud,
        s.skipped.len(),
        s.seconds
    ));
    if s.limits.values > 0 {
        let mut worst: Vec<(&String, &u64)> = s.limits.per_joint.iter().collect();
        worst.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
        let list: Vec<String> = worst
            .iter()
            .take(8)
            .map(|(j, n)| format!("{j} {n}"))
            .collect();
        out.say(format!(
            "joint limits: {} value(s) beyond the codebook limits in {} joint(s), {} ({}{})",
            s.limits.values,
            s.limits.per_joint.len(),
            match s.limits.policy {
                LimitPolicy::Clamp => "clamped (--limits keep writes them as recorded)",
                LimitPolicy::Keep => "kept as recorded",
            },
            list.join(", "),
            if worst.len() > 8 { ", ..." } else { "" }
        ));
    }
    if let Some(f) = filter {
        out.say(format!(
            "success filter: kept {} episode(s), dropped {} unsuccessful",
            f.kept, f.dropped
        ));
    }
    if s.episodes == 0 && !part {
        eprintln!("satdata: error: no episode could be written");
    }
    Ok(())
}
