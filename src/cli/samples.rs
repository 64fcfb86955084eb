//! `satdata samples generate DIR`: writes the committed sample inputs (deterministic).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;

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

pub fn run(cli: &Cli, cmd: &SamplesCommand, out: &Output) -> anyhow::Result<ExitCode> {
    let SamplesCommand::Generate { dir } = cmd;
    let codebook = cli.codebook()?;
    let written = satdata::sample_inputs::generate(dir, &codebook)?;
    for p in &written.paths {
        out.say(format!("wrote {}", p.display()));
    }
    if let Some(why) = &written.robot_skipped {
        eprintln!("satdata: skipped the robot samples: {why}");
    }
    Ok(ExitCode::SUCCESS)
}
