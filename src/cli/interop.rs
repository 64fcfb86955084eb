//! Arguments of the interop sources (`ingest lerobot`, `ingest dexcap`, `ingest actionnet`): they turn into
//! the library's source options; the sources do the work.

use std::path::PathBuf;
use std::sync::Arc;

use clap::Args;
use satdata::codebook::Codebook;
use satdata::sources::Source;
use satdata::sources::lerobot::{LerobotMapping, LerobotSource};

use super::Cli;

/// `ingest lerobot` arguments.
#[derive(Debug, Args)]
pub struct LerobotArgs {
    /// LeRobot dataset roots (each with meta/info.json), v2.1 or v3.0.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// The mapping file (TOML): feature elements -> codebook joints (see mappings/lerobot/).
    #[arg(long, short = 'm')]
    mapping: PathBuf,
}

/// A source built from interop arguments, with what it wants said after the run.
pub struct Built {
    /// The source.
    pub source: Arc<dyn Source>,
    /// The codebook to tag with (the CLI's, plus a mapping's embodiment directory).
    pub codebook: Codebook,
    notes: Box<dyn Fn() -> Vec<String>>,
}

impl Built {
    /// Lines to print after the run.
    pub fn notes(&self) -> Vec<String> {
        (self.notes)()
    }
}

impl LerobotArgs {
    /// Builds the source.
    pub fn build(&self, cli: &Cli) -> anyhow::Result<Built> {
        let mapping = LerobotMapping::read(&self.mapping)?;
        let mut dirs = cli.embodiment_dirs.clone();
        dirs.extend(mapping.embodiment_dir(&self.mapping));
        let codebook = Codebook::with_user_dirs_and_env(&dirs)?;
        let source = Arc::new(LerobotSource::new(
            self.inputs.clone(),
            &self.mapping,
            &codebook,
        )?);
        let s = source.clone();
        Ok(Built {
            source,
            codebook,
            notes: Box::new(move || s.notes()),
        })
    }
}

/// `ingest dexcap` arguments.
#[derive(Debug, Args)]
pub struct DexcapArgs {
    /// DexCap processed HDF5 files (data/demo_N/...), or directories of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Frame rate of the demos (Hz): the HDF5 has no times (30 Hz capture / action_gap 5 by default).
    #[arg(long, default_value_t = satdata::sources::dexcap::DEFAULT_RATE)]
    rate: f64,
    /// Instruction for every episode.
    #[arg(long)]
    instruction: Option<String>,
    /// Do not read obs/pointcloud.
    #[arg(long)]
    no_clouds: bool,
}

impl DexcapArgs {
    /// Builds the source.
    pub fn build(&self, cli: &Cli) -> anyhow::Result<Built> {
        let codebook = cli.codebook()?;
        let source = Arc::new(satdata::sources::dexcap::DexcapSource::new(
            self.inputs.clone(),
            satdata::sources::dexcap::DexcapOptions {
                rate: self.rate,
                instruction: self.instruction.clone(),
                clouds: !self.no_clouds,
            },
            &codebook,
        )?);
        Ok(Built {
            source,
            codebook,
            notes: Box::new(Vec::new),
        })
    }
}

/// `ingest actionnet` arguments.
#[derive(Debug, Args)]
pub struct ActionnetArgs {
    /// Fourier ActionNet <ULID>.hdf5 files, or directories of them (with metadata.json).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Instruction for every episode (overrides metadata.json's prompts).
    #[arg(long)]
    instruction: Option<String>,
}

impl ActionnetArgs {
    /// Builds the source.
    pub fn build(&self, cli: &Cli) -> anyhow::Result<Built> {
        let codebook = cli.codebook()?;
        let source = Arc::new(satdata::sources::actionnet::ActionnetSource::new(
            self.inputs.clone(),
            satdata::sources::actionnet::ActionnetOptions {
                instruction: self.instruction.clone(),
            },
            &codebook,
        )?);
        let s = source.clone();
        Ok(Built {
            source,
            codebook,
            notes: Box::new(move || s.notes()),
        })
    }
}
