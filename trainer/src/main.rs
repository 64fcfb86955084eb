//! `satdata-trainer`: the training side of satdata.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// Trains the Structural Action Transformer on satdata datasets.
#[derive(Debug, Parser)]
#[command(name = "satdata-trainer", version)]
struct Cli {
    /// Print JSON instead of text.
    #[arg(long, global = true)]
    json: bool,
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
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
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
    }
    Ok(())
}
