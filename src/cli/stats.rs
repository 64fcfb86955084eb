//! `satdata stats --codebook`

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use satdata::stats::Format;
use satdata::stats::frequency::{Grouping, codebook_frequency};
use satdata::stats::plot::{Bar, BarChart};

use super::{Cli, Output};

/// Joint-type frequency across codebook embodiments: for each (function, rotation) pair, how many joints
/// (all, and independent = not coupled to another joint), their share and how many embodiments have it.
#[derive(Debug, Args)]
pub struct StatsCommand {
    /// Count over the codebook's embodiments (dataset statistics come with the dataset stats command).
    #[arg(long, required = true)]
    codebook: bool,
    /// Embodiments to count (names or @collections, comma-separated) [default: @common_hands].
    #[arg(long, value_delimiter = ',')]
    embodiments: Vec<String>,
    /// Group by joint type (MCP, PIP, ...) or by exact function (index_MCP, ...).
    #[arg(long, default_value = "type", value_parser = ["type", "function"])]
    by: String,
    /// Output format: table, md, csv or json.
    #[arg(long, default_value = "table")]
    format: Format,
    /// Also draw a bar chart to this file (.svg or .png).
    #[arg(long)]
    plot: Option<PathBuf>,
}

pub fn run(cli: &Cli, cmd: &StatsCommand, out: &Output) -> anyhow::Result<ExitCode> {
    debug_assert!(cmd.codebook);
    let cb = cli.codebook()?;
    let names = if cmd.embodiments.is_empty() {
        vec!["@common_hands".to_string()]
    } else {
        cmd.embodiments.clone()
    };
    let selected = cb.select(&names)?;
    let grouping = if cmd.by == "function" {
        Grouping::Function
    } else {
        Grouping::JointType
    };
    let table = codebook_frequency(cb.vocabulary(), &selected, grouping);
    let format = if out.json { Format::Json } else { cmd.format };
    if !out.quiet || out.json {
        print!("{}", table.render(format));
    }
    if let Some(path) = &cmd.plot {
        let chart = BarChart {
            title: format!(
                "Joint types over {} embodiments ({} joints)",
                selected.len(),
                table.total_joints
            ),
            value_label: "joints".into(),
            part_legend: "independent joints".into(),
            rest_legend: "coupled (mimic) joints".into(),
            bars: table
                .rows
                .iter()
                .map(|r| Bar {
                    label: format!("{} {}", r.function, r.rotation),
                    total: r.joints as f64,
                    part: r.independent as f64,
                })
                .collect(),
        };
        chart.write(path)?;
        if !out.json {
            out.say(format!("chart written to {}", path.display()));
        }
    }
    Ok(ExitCode::SUCCESS)
}
