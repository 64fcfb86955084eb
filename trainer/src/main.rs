//! `satdata-trainer`: the training side of satdata. The CLI parses arguments and calls the library.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use satdata_trainer::loader::{LoaderOptions, Mixture, NormalizationMode, Remainder, ShardCheck};

/// Trains the Structural Action Transformer on satdata datasets.
#[derive(Debug, Parser)]
#[command(name = "satdata-trainer", version)]
struct Cli {
    /// Print JSON instead of text.
    #[arg(long, global = true)]
    json: bool,
    /// No progress bar.
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Stream a dataset's shards and print what it holds: rows, embodiments, the range of D_a.
    Info {
        /// Dataset directories.
        #[arg(required = true)]
        datasets: Vec<PathBuf>,
    },
    /// Stream datasets through the loader into shuffled, padded (normalized) batches; print rows/s, MB/s,
    /// peak RSS and the shuffle quality.
    LoaderBench(BenchArgs),
}

#[derive(Debug, Args)]
struct BenchArgs {
    /// Dataset directories or mixture files (JSON).
    #[arg(required = true)]
    datasets: Vec<PathBuf>,
    /// Samples per batch.
    #[arg(long, default_value_t = LoaderOptions::default().batch_size)]
    batch_size: usize,
    /// Epochs to stream.
    #[arg(long, default_value_t = 1)]
    epochs: u64,
    /// Shuffle seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Samples per shuffle window.
    #[arg(long, default_value_t = LoaderOptions::default().window_rows)]
    window_rows: usize,
    /// Windows decoded ahead.
    #[arg(long, default_value_t = LoaderOptions::default().prefetch)]
    prefetch: usize,
    /// Decoding threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Points per frame M (default N).
    #[arg(long)]
    points: Option<usize>,
    /// Also return colours.
    #[arg(long)]
    colors: bool,
    /// Normalize with stats/normalization.json: quantile, min_max or mean_std.
    #[arg(long)]
    normalize: Option<NormalizationMode>,
    /// Normalization file (default: each dataset's stats/normalization.json).
    #[arg(long)]
    normalization: Option<PathBuf>,
    /// This rank.
    #[arg(long, default_value_t = 0)]
    rank: usize,
    /// Number of ranks.
    #[arg(long, default_value_t = 1)]
    world_size: usize,
    /// Pad the epoch's remainder instead of dropping it.
    #[arg(long)]
    pad: bool,
    /// Skip shards that fail their checks (counted in the report) instead of failing.
    #[arg(long)]
    skip_bad_shards: bool,
    /// Check shard sizes and footers only, not their SHA-256.
    #[arg(long)]
    no_checksum: bool,
    /// Do not measure the shuffle quality (it reads every episode id first).
    #[arg(long)]
    no_shuffle_quality: bool,
}

impl From<&BenchArgs> for LoaderOptions {
    fn from(a: &BenchArgs) -> LoaderOptions {
        LoaderOptions {
            batch_size: a.batch_size,
            seed: a.seed,
            rank: a.rank,
            world_size: a.world_size,
            window_rows: a.window_rows,
            prefetch: a.prefetch,
            threads: a.threads,
            points: a.points,
            colors: a.colors,
            normalize: a.normalize,
            normalization_file: a.normalization.clone(),
            remainder: if a.pad {
                Remainder::Pad
            } else {
                Remainder::Drop
            },
            check: if a.no_checksum {
                ShardCheck::Footer
            } else {
                ShardCheck::Sha256
            },
            skip_bad_shards: a.skip_bad_shards,
            ..LoaderOptions::default()
        }
    }
}

fn bench(a: &BenchArgs, json: bool, quiet: bool) -> anyhow::Result<()> {
    let mixture = Mixture::from_paths(&a.datasets)?;
    let bar = if quiet || json {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new_spinner();
        b.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {pos} samples {per_sec} {elapsed}")
                .context("progress style")?,
        );
        b
    };
    let report = satdata_trainer::bench::run(
        &mixture,
        LoaderOptions::from(a),
        a.epochs,
        !a.no_shuffle_quality,
        |b| bar.inc(b.size as u64),
    )?;
    bar.finish_and_clear();
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "{} samples in {} batches over {} epoch(s): {:.0} rows/s, {:.0} MB/s of batch arrays, {:.2} s (open + verify {:.2} s)",
        report.rows,
        report.batches,
        report.epochs,
        report.rows_per_second,
        report.megabytes_per_second,
        report.seconds,
        report.open_seconds
    );
    if let Some(rss) = report.peak_rss_mib {
        println!("peak RSS {rss:.0} MiB");
    }
    if let (Some(s), Some(f)) = (report.same_episode_share, report.full_shuffle_share) {
        println!("consecutive samples from the same episode: {s:.4} (full shuffle: {f:.4})");
    }
    let st = &report.stats;
    if !st.bad_shards.is_empty() || !st.bad_row_groups.is_empty() {
        println!(
            "skipped {} bad shard(s), {} bad row group(s), {} sample(s)",
            st.bad_shards.len(),
            st.bad_row_groups.len(),
            st.skipped_samples
        );
        for b in st.bad_shards.iter().chain(&st.bad_row_groups) {
            println!("  {}: {}", b.path.display(), b.reason);
        }
    }
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match &cli.command {
        Command::Info { datasets } => {
            for d in datasets {
                let info = satdata_trainer::dataset_info(d)?;
                if cli.json {
                    println!("{}", serde_json::to_string_pretty(&info)?);
                    continue;
                }
                println!(
                    "{}: {} samples in {} shard(s); T={}, T_o={}, N={}; D_a {}..{}",
                    d.display(),
                    info.rows,
                    info.shards,
                    info.horizon,
                    info.obs_horizon,
                    info.points,
                    info.min_joints,
                    info.max_joints
                );
                for (name, e) in &info.embodiments {
                    println!(
                        "  {name} (id {}): {} samples, D_a {}..{}",
                        e.id, e.rows, e.min_joints, e.max_joints
                    );
                }
            }
        }
        Command::LoaderBench(a) => bench(a, cli.json, cli.quiet)?,
    }
    Ok(())
}
