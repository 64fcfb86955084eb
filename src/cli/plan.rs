//! `satdata plan SOURCE ARGS... --parts N`: the units of work of an ingest, split into N balanced parts.

use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use satdata::plan::{EstimateKind, Plan};

use super::ingest::{IngestCommand, open_source};
use super::{Cli, Output};

/// Lists the independent units of work of an ingest (episodes, files, rosbag2 directories, zarr episodes)
/// and splits them into N parts of about equal estimated frames, deterministically. Takes the ingest
/// command line as it is (`--out` included, which plan does not touch); then run
/// `satdata ingest ... --part I/N` for each part and `satdata merge`.
#[derive(Debug, Args)]
pub struct PlanCommand {
    /// Number of parts.
    #[arg(long, global = true, value_name = "N")]
    parts: Option<usize>,
    #[command(flatten)]
    ingest: IngestCommand,
}

pub fn run(cli: &Cli, cmd: &PlanCommand, out: &Output) -> anyhow::Result<ExitCode> {
    let parts = cmd
        .parts
        .context("pass --parts N, the number of parts to split the run into")?;
    let opened = open_source(cli, &cmd.ingest)?;
    let plan = Plan::build(&[opened.source.as_ref()], parts)?;
    if out.json {
        out.json(&plan)?;
        return Ok(ExitCode::SUCCESS);
    }
    let kind = match plan.units.first().map(|u| u.kind) {
        Some(EstimateKind::Frames) | None => "frames (estimated)",
        Some(EstimateKind::Bytes) => "bytes of input",
        Some(EstimateKind::Units) => "units",
    };
    out.say(format!(
        "{} units of {} in {} parts, weighed by {kind}; plan {}",
        plan.units.len(),
        opened.source.name(),
        plan.count,
        &plan.plan_hash[..16.min(plan.plan_hash.len())]
    ));
    out.say("part  units  estimate  first .. last unit");
    for p in &plan.parts {
        let id = |u: Option<&usize>| u.map_or("-", |&u| plan.units[u].id.as_str()).to_string();
        out.say(format!(
            "{:>4}  {:>5}  {:>8}  {} .. {}",
            p.part,
            p.units.len(),
            p.estimate,
            id(p.units.first()),
            id(p.units.last())
        ));
    }
    Ok(ExitCode::SUCCESS)
}
