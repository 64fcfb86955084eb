//! `satdata-trainer`: the training side of satdata.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use satdata_trainer::train::session::{TrainRequest, eval_run, predict_run, train};
use satdata_trainer::train::{StepStats, TrainObserver};

/// Trains the Structural Action Transformer on satdata datasets.
#[derive(Debug, Parser)]
#[command(name = "satdata-trainer", version)]
struct Cli {
    /// Print JSON instead of text.
    #[arg(long, global = true)]
    json: bool,
    /// No progress bar.
    #[arg(long, global = true)]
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
    },
    /// Evaluate a run on held-out episodes: flow loss and sampled-action MSE against two baselines.
    Eval {
        /// Run directory.
        run: PathBuf,
        /// Dataset directories.
        #[arg(long = "data", required = true, num_args = 1..)]
        datasets: Vec<PathBuf>,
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
    },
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
    fn should_stop(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    // CPU in the default build; GPU 0 in the CUDA build (trainer/cuda), where candle has its CUDA backend.
    let device = candle_core::Device::cuda_if_available(0).context("opening the CUDA device")?;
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
        Command::Train {
            datasets,
            config,
            out,
            resume,
            finetune,
            t5,
            steps,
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
            let summary = train(&req, &device, &mut progress)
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
            }
        }
        Command::Eval { run, datasets } => {
            let report = eval_run(&run, &datasets, &device)
                .with_context(|| format!("evaluating {}", run.display()))?;
            if cli.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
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
        } => {
            let n = predict_run(&run, &datasets, &rows, &out, &device)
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
