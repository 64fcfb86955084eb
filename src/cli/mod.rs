//! Command-line interface: one module per subcommand.

mod codebook;
mod export;
mod ingest;
mod inspect;
mod interop;
mod merge;
mod pipeline_args;
mod plan;
mod progress;
mod retarget;
#[cfg(feature = "samples")]
mod samples;
mod stats;
mod validate;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// satdata builds structural-action datasets for dexterous manipulation: robot, human and simulated
/// demonstrations become (D_a, T) joint-wise action chunks, each joint tagged with its Embodied Joint
/// Codebook triplet (embodiment, function, rotation axis), with point clouds and instructions, in Parquet
/// shards.
#[derive(Debug, Parser)]
#[command(
    name = "satdata",
    version,
    propagate_version = true,
    max_term_width = 110
)]
pub struct Cli {
    /// Extra directory of embodiment files (*.toml) to load besides the built-in codebook (repeatable).
    #[arg(long = "embodiment-dir", global = true, value_name = "DIR")]
    embodiment_dirs: Vec<PathBuf>,
    /// Print nothing but errors.
    #[arg(long, short, global = true)]
    quiet: bool,
    /// Print machine-readable JSON on stdout instead of text.
    #[arg(long, global = true)]
    json: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Turn a source into a dataset directory (manifest + Parquet shards).
    Ingest(ingest::IngestCommand),
    /// List, show and validate codebook embodiments.
    #[command(subcommand)]
    Codebook(codebook::CodebookCommand),
    /// Joint-type frequency tables and charts.
    Stats(stats::StatsCommand),
    /// Retarget hand tracking (OpenXR, Quest streamer logs, MANO-21 keypoints) to robot hand joints.
    Retarget(Box<retarget::RetargetCommand>),
    /// Check a dataset: schema, shapes, NaN/Inf, joint limits, masks, manifest checksums.
    Validate(validate::ValidateCommand),
    /// Topics, types, counts and time range of robot logs (MCAP, ROS1 .bag, ROS2 .db3, rosbag2 directories).
    Inspect(inspect::InspectCommand),
    /// Write a dataset as LeRobot v3.0 or as an MCAP recording for Foxglove.
    Export(export::ExportCommand),
    /// Split an ingest's units of work into N balanced parts (for `ingest --part I/N` and `merge`).
    Plan(plan::PlanCommand),
    /// Join the partial datasets of `ingest --part I/N` into the dataset one ingest writes.
    Merge(merge::MergeCommand),
    /// Regenerate the committed sample inputs in samples/ (built with the `samples` feature).
    #[cfg(feature = "samples")]
    #[command(subcommand)]
    Samples(samples::SamplesCommand),
}

/// Output settings shared by all commands.
pub struct Output {
    pub quiet: bool,
    pub json: bool,
}

impl Output {
    /// Prints a line unless quiet or JSON.
    pub fn say(&self, text: impl AsRef<str>) {
        if !self.quiet && !self.json {
            println!("{}", text.as_ref());
        }
    }
    /// Prints a JSON value as pretty JSON, every object's keys sorted (whatever serde_json's map order:
    /// `zarrs` turns its `preserve_order` feature on for the whole build).
    pub fn json_value(&self, value: serde_json::Value) -> anyhow::Result<()> {
        self.json(&satdata::fsio::sorted_json(value))
    }
    /// Prints a value as pretty JSON.
    pub fn json(&self, value: &impl serde::Serialize) -> anyhow::Result<()> {
        println!("{}", serde_json::to_string_pretty(value)?);
        Ok(())
    }
}

impl Cli {
    fn codebook(&self) -> anyhow::Result<satdata::codebook::Codebook> {
        Ok(satdata::codebook::Codebook::with_user_dirs_and_env(
            &self.embodiment_dirs,
        )?)
    }
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let out = Output {
        quiet: cli.quiet,
        json: cli.json,
    };
    let result = match &cli.command {
        Command::Ingest(c) => ingest::run(&cli, c, &out),
        Command::Codebook(c) => codebook::run(&cli, c, &out),
        Command::Stats(c) => stats::run(&cli, c, &out),
        Command::Validate(c) => validate::run(c, &out),
        Command::Inspect(c) => inspect::run(c, &out),
        Command::Retarget(c) => retarget::run(&cli, c, &out),
        #[cfg(feature = "samples")]
        Command::Samples(c) => samples::run(&cli, c, &out),
        Command::Export(c) => export::run(c, &out),
        Command::Plan(c) => plan::run(&cli, c, &out),
        Command::Merge(c) => merge::run(c, &out),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            // The chain, without a cause whose text an outer message already shows.
            let mut text = e.to_string();
            for cause in e.chain().skip(1) {
                let c = cause.to_string();
                if !text.contains(&c) {
                    text.push_str(": ");
                    text.push_str(&c);
                }
            }
            // Library options by their flag names.
            for cause in e.chain() {
                if let Some(o) = cause.downcast_ref::<satdata::InvalidOption>() {
                    text = text.replace(&o.to_string(), &flag_wording(o));
                }
            }
            eprintln!("satdata: error: {}", in_flag_words(&text));
            ExitCode::FAILURE
        }
    }
}

/// The flag that sets a library option (the names [`satdata::InvalidOption`] carries).
fn flag(option: &str) -> Option<&'static str> {
    Some(match option {
        "IngestOptions.resample.fps" => "--fps",
        "IngestOptions.chunk.horizon" => "--horizon",
        "IngestOptions.chunk.obs_horizon" => "--obs-horizon",
        "IngestOptions.chunk.stride" => "--stride",
        "IngestOptions.clouds.points" => "--points",
        "IngestOptions.resample.max_gap" => "--max-gap",
        "IngestOptions.resample.cloud_staleness" => "--cloud-staleness",
        "IngestOptions.overwrite" => "--overwrite",
        "SyntheticOptions.seconds" => "--seconds",
        "SyntheticOptions.embodiments" => "--embodiment",
        "HumanOptions.rate" | "SyntheticOptions.fps" => "--rate",
        "HumanOptions.hands" => "--hands",
        "HumanOptions.mano_models" => "--mano-model",
        "HumanOptions.arctic_without_mean" => "--arctic-without-mean",
        "SimOptions.preset" => "--preset",
        "SuccessRule.min_return" => "--min-return",
        "SuccessRule.keep_all" => "--keep-all",
        _ => return None,
    })
}

/// Library text in the CLI's words: each `` `Option.name` `` the library names (in backticks) becomes its
/// flag (`` `HumanOptions.mano_models` `` -> `--mano-model`); other text is unchanged.
pub(crate) fn in_flag_words(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(start) = rest.find('`') {
        out.push_str(&rest[..start]);
        let inner = &rest[start + 1..];
        let Some(end) = inner.find('`') else {
            out.push_str(&rest[start..]);
            return out;
        };
        match flag(&inner[..end]) {
            Some(f) => out.push_str(f),
            None => out.push_str(&rest[start..start + end + 2]),
        }
        rest = &inner[end + 1..];
    }
    out.push_str(rest);
    out
}

/// The skipped episodes of a run for `--json`, each reason in the CLI's words ([`in_flag_words`]); the human
/// output words them the same way.
pub(crate) fn skips_in_flag_words(
    skipped: &[satdata::shard::manifest::SkippedEpisode],
) -> anyhow::Result<serde_json::Value> {
    let worded: Vec<_> = skipped
        .iter()
        .map(|s| satdata::shard::manifest::SkippedEpisode {
            reason: in_flag_words(&s.reason),
            ..s.clone()
        })
        .collect();
    Ok(serde_json::to_value(worded)?)
}

/// An invalid option in the CLI's words: `--fps must be positive, got 0`, `pass --overwrite to replace it`.
fn flag_wording(o: &satdata::InvalidOption) -> String {
    let Some(flag) = flag(o.option) else {
        return o.to_string();
    };
    match (o.value.as_str(), o.expected.strip_prefix("true ")) {
        ("false", Some(why)) => format!("pass {flag} {why}"),
        _ => format!("{flag} must be {}, got {}", o.expected, o.value),
    }
}

#[cfg(test)]
mod tests {
    use super::in_flag_words;

    #[test]
    fn library_option_names_become_flags() {
        assert_eq!(
            in_flag_words(
                "relative to the mean: pass `HumanOptions.mano_models`, or set `HumanOptions.arctic_without_mean`"
            ),
            "relative to the mean: pass --mano-model, or set --arctic-without-mean"
        );
        // Other backticked text, and an unmatched backtick, stay as they are.
        assert_eq!(
            in_flag_words("`poseCoeff`[7] is NaN"),
            "`poseCoeff`[7] is NaN"
        );
        assert_eq!(in_flag_words("a ` alone"), "a ` alone");
        assert_eq!(
            in_flag_words("`SimOptions.preset` and `x`"),
            "--preset and `x`"
        );
    }
}
