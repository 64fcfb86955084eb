//! `satdata-trainer`: the training side of satdata. The CLI parses arguments and calls the library.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use satdata_trainer::loader::{LoaderOptions, Mixture, NormalizationMode, Remainder, ShardCheck};
use satdata_trainer::train::Weights;
use satdata_trainer::train::session::{SampleOptions, TrainRequest, eval_run, predict_run, train};
use satdata_trainer::train::validate::HeldoutScore;
use satdata_trainer::train::{StepStats, TrainObserver};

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
    /// Train (or resume, or fine-tune) a policy; writes checkpoints, metrics.jsonl and loss.svg to the run.
    Train {
        /// Dataset directories (each with stats/normalization.json).
        #[arg(long = "data", required = true, num_args = 1..)]
        datasets: Vec<PathBuf>,
        /// Config file (trainer/configs/sat-d16.toml, ...); not needed with --resume.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Run directory to write.
        #[arg(long, required_unless_present = "resume")]
        out: Option<PathBuf>,
        /// Continue this run exactly from its latest checkpoint.
        #[arg(long, conflicts_with = "out")]
        resume: Option<PathBuf>,
        /// Start from this run's latest weights at the fine-tune learning rate.
        #[arg(long)]
        finetune: Option<PathBuf>,
        /// T5 directory (config.json, model.safetensors, tokenizer.json); without it, a learned embedding per
        /// instruction.
        #[arg(long)]
        t5: Option<PathBuf>,
        /// Total steps to reach (default: the config's).
        #[arg(long)]
        steps: Option<u64>,
        /// Normalization statistics for every dataset (`satdata stats DS... --normalization FILE`); default:
        /// each dataset's stats/normalization.json.
        #[arg(long)]
        normalization: Option<PathBuf>,
    },
    /// Measure training samples/s, achieved FLOP/s against candle's matmul peak (same run) and the sampling
    /// latency for K = 10 and K = 1, on synthetic batches of mixed D_a; prints JSON.
    PolicyBench {
        /// Config file.
        #[arg(long, default_value = "trainer/configs/sat-d64.toml")]
        config: PathBuf,
        /// Samples per training batch.
        #[arg(long, default_value_t = 64)]
        batch_size: usize,
        /// Timed training steps.
        #[arg(long, default_value_t = 5)]
        steps: usize,
        /// Timed samplings per K.
        #[arg(long, default_value_t = 10)]
        reps: usize,
        /// Measure on the CPU even in a CUDA build (which otherwise measures its GPU).
        #[arg(long)]
        cpu: bool,
    },
    /// Evaluate a run on held-out episodes: flow loss and sampled-action MSE against two baselines.
    Eval {
        /// Run directory.
        run: PathBuf,
        /// Dataset directories.
        #[arg(long = "data", required = true, num_args = 1..)]
        datasets: Vec<PathBuf>,
        #[command(flatten)]
        sampling: SampleArgs,
    },
    /// Sample action chunks for dataset rows and write them as Parquet.
    Predict {
        /// Run directory.
        run: PathBuf,
        /// Dataset directories.
        #[arg(long = "data", required = true, num_args = 1..)]
        datasets: Vec<PathBuf>,
        /// Sample ids of the first dataset (default: all), e.g. --rows 0,5,9.
        #[arg(long, value_delimiter = ',')]
        rows: Vec<u64>,
        /// Output Parquet file.
        #[arg(long, default_value = "predictions.parquet")]
        out: PathBuf,
        #[command(flatten)]
        sampling: SampleArgs,
    },
}

/// How `eval` and `predict` sample.
#[derive(Args, Debug)]
struct SampleArgs {
    /// Euler steps K of the sampler (default: the run's `sample_steps`).
    #[arg(long = "sample-steps")]
    sample_steps: Option<usize>,
    /// Scale of the sampler's starting noise (default: the run's `sample_noise`, 1; 0 samples
    /// deterministically from the noise mean).
    #[arg(long = "sample-noise")]
    sample_noise: Option<f32>,
    /// Sample with the optimizer's raw weights instead of their moving average (`[train.ema]`).
    #[arg(long = "raw-weights")]
    raw_weights: bool,
}

impl SampleArgs {
    fn options(&self) -> SampleOptions {
        SampleOptions {
            sample_steps: self.sample_steps,
            sample_noise: self.sample_noise,
            weights: match self.raw_weights {
                true => Weights::Raw,
                false => Weights::Ema,
            },
        }
    }
}

/// Progress bar and Ctrl-C for a training run.
struct Progress {
    bar: ProgressBar,
    stop: Arc<AtomicBool>,
}

impl TrainObserver for Progress {
    fn on_start(&mut self, done: u64, until: u64) {
        self.bar.set_length(until);
        self.bar.set_position(done);
        self.bar.reset_eta();
    }
    fn on_step(&mut self, s: &StepStats, samples_per_s: f64) {
        self.bar.set_position(s.step);
        self.bar.set_message(format!(
            "loss {:.4}  lr {:.2e}  {:.0} samples/s",
            s.loss, s.lr, samples_per_s
        ));
    }
    fn on_validation(&mut self, step: u64, score: &HeldoutScore) {
        self.bar.println(format!(
            "step {step}: held-out flow loss {:.4}, one-step sampled MSE {:.4} ({} samples)",
            score.flow_loss, score.mse, score.samples
        ));
    }
    fn should_stop(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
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
    /// Also print a SHA-256 of every batch served (to compare runs; hashing slows the loop).
    #[arg(long)]
    digest: bool,
    /// First stream one epoch untimed, with a loader of the same options (page cache, decoding threads,
    /// allocator warm), as the read-only comparisons of `bench/run.sh loader` do.
    #[arg(long)]
    warmup: bool,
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
    let mut digest = a.digest.then(satdata_trainer::bench::BatchDigest::default);
    if a.warmup {
        satdata_trainer::bench::warm_up(&mixture, LoaderOptions::from(a))?;
    }
    let report = satdata_trainer::bench::run(
        &mixture,
        LoaderOptions::from(a),
        a.epochs,
        !a.no_shuffle_quality,
        |b| {
            bar.inc(b.size as u64);
            if let Some(d) = digest.as_mut() {
                d.update(b);
            }
        },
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
    if let (Some(c), Some(us), Some(o)) = (
        report.cpu_seconds,
        report.cpu_us_per_row,
        report.open_cpu_seconds,
    ) {
        println!("CPU {c:.2} s streaming ({us:.1} us per row, all threads), {o:.2} s opening");
    }
    if let Some(rss) = report.peak_rss_mib {
        println!("peak RSS {rss:.0} MiB");
    }
    if let (Some(s), Some(f)) = (report.same_episode_share, report.full_shuffle_share) {
        println!("consecutive samples from the same episode: {s:.4} (full shuffle: {f:.4})");
    }
    if let Some(d) = digest {
        println!("batches SHA-256 {}", d.finish());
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
    match cli.command {
        Command::Info { .. } | Command::LoaderBench(_) => satdata_trainer::loader::tune_allocator(),
        _ => satdata_trainer::train::tune_allocator(),
    }
    // CPU in the default build; GPU 0 in the CUDA build (trainer/cuda), where candle has its CUDA backend.
    // Opened only by the commands that run the model, so `info` and `loader-bench` work without a GPU.
    let device = || candle_core::Device::cuda_if_available(0).context("opening the CUDA device");
    match cli.command {
        Command::Info { datasets } => {
            for d in datasets {
                let info = satdata_trainer::dataset_info(&d)?;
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
        Command::LoaderBench(a) => bench(&a, cli.json, cli.quiet)?,
        Command::Train {
            datasets,
            config,
            out,
            resume,
            finetune,
            t5,
            steps,
            normalization,
        } => {
            let stop = Arc::new(AtomicBool::new(false));
            let flag = stop.clone();
            ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
                .context("installing the Ctrl-C handler")?;
            let req = TrainRequest {
                datasets,
                config,
                out: resume.clone().or(out).unwrap_or_default(),
                resume: resume.is_some(),
                finetune,
                t5,
                steps,
                normalization,
            };
            let bar = if cli.quiet || cli.json {
                ProgressBar::hidden()
            } else {
                let b = ProgressBar::new(steps.unwrap_or(0));
                b.set_style(
                    ProgressStyle::with_template("{bar:30} {pos}/{len} steps  {msg}  ETA {eta}")
                        .unwrap_or_else(|_| ProgressStyle::default_bar()),
                );
                b
            };
            let mut progress = Progress { bar, stop };
            let summary = train(&req, &device()?, &mut progress)
                .with_context(|| format!("training into {}", req.out.display()))?;
            progress.bar.finish_and_clear();
            if cli.json {
                println!("{}", serde_json::to_string_pretty(&summary)?);
            } else {
                println!(
                    "{} at step {} ({} steps this run): loss {:.4} -> {:.4}, {:.1} samples/s; checkpoint {}",
                    if summary.interrupted {
                        "interrupted"
                    } else {
                        "done"
                    },
                    summary.step,
                    summary.steps_this_run,
                    summary.first_loss,
                    summary.last_loss,
                    summary.samples_per_s,
                    summary
                        .checkpoint
                        .as_ref()
                        .map_or("none".into(), |p| p.display().to_string())
                );
                if let Some(h) = summary.heldout {
                    println!(
                        "last validation: held-out flow loss {:.4}, one-step sampled MSE {:.4} ({} samples)",
                        h.flow_loss, h.mse, h.samples
                    );
                }
            }
        }
        Command::PolicyBench {
            config,
            batch_size,
            steps,
            reps,
            cpu,
        } => {
            let cfg = satdata_trainer::train::RunConfig::read(&config)?;
            let dev = if cpu {
                candle_core::Device::Cpu
            } else {
                device()?
            };
            let report = satdata_trainer::train::speed::run(&cfg, batch_size, steps, reps, &dev)?;
            println!("{}", serde_json::to_string_pretty(&report)?);
        }
        Command::Eval {
            run,
            datasets,
            sampling,
        } => {
            let report = eval_run(&run, &datasets, sampling.options(), &device()?)
                .with_context(|| format!("evaluating {}", run.display()))?;
            if cli.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                let weights = match report.weights {
                    Weights::Ema => "moving average",
                    Weights::Raw => "raw",
                };
                println!(
                    "{weights} weights, K = {} Euler steps from noise x {}",
                    report.sample_steps, report.sample_noise
                );
                println!(
                    "{:<24} {:>7} {:>9} {:>9} {:>10} {:>10} {:>12}",
                    "group", "samples", "flow", "mse", "hold-state", "mean-chunk", "mse (units)"
                );
                let rows = std::iter::once(("overall".to_string(), &report.overall))
                    .chain(report.per_embodiment.iter().map(|(k, v)| (k.clone(), v)))
                    .chain(
                        report
                            .per_domain
                            .iter()
                            .map(|(k, v)| (format!("domain {k}"), v)),
                    );
                for (name, m) in rows {
                    println!(
                        "{name:<24} {:>7} {:>9.4} {:>9.4} {:>10.4} {:>10.4} {:>12.6}",
                        m.samples,
                        m.flow_loss,
                        m.mse,
                        m.hold_state_mse,
                        m.mean_chunk_mse,
                        m.mse_joint_units
                    );
                }
            }
        }
        Command::Predict {
            run,
            datasets,
            rows,
            out,
            sampling,
        } => {
            let n = predict_run(&run, &datasets, &rows, &out, sampling.options(), &device()?)
                .with_context(|| format!("predicting with {}", run.display()))?;
            if cli.json {
                println!("{}", serde_json::json!({"rows": n, "out": out}));
            } else {
                println!("{n} chunk(s) written to {}", out.display());
            }
        }
    }
    Ok(())
}
