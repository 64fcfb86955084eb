//! `satdata stats --codebook` and `satdata stats DATASET...`

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use satdata::stats::Format;
use satdata::stats::frequency::{FrequencyTable, Grouping, codebook_frequency};
use satdata::stats::plot::{Bar, BarChart};

use super::{Cli, Output};

/// Statistics of the codebook and of datasets.
///
/// With --codebook: joint-type frequency across codebook embodiments: for each (function, rotation) pair,
/// how many joints (all, and independent = not coupled to another joint), their share and how many
/// embodiments have it; --plot FILE.svg|png draws it.
///
/// With DATASET...: composition (samples, episodes, frames, hours by source, domain or embodiment),
/// data-weighted joint-type frequency beside the codebook-level one, exact normalization statistics per
/// (embodiment, joint) (count, min, max, mean, std, q01, q50, q99 of positions, actions and per-step action
/// deltas) written to DATASET/stats/normalization.json, and chunk health (padding, D_a histogram, point and
/// instruction coverage, non-finite values). Several datasets are one mixture. --plot DIR writes
/// composition, joint-type and per-embodiment range charts (SVG and PNG). Needs the `stats` feature.
#[derive(Debug, Args)]
pub struct StatsCommand {
    /// Datasets to summarise (one mixture).
    datasets: Vec<PathBuf>,
    /// Joint-type frequency over codebook embodiments.
    #[arg(long)]
    codebook: bool,
    /// Embodiments for --codebook (names or @collections, comma-separated) [default: @common_hands].
    #[arg(long, value_delimiter = ',')]
    embodiments: Vec<String>,
    /// Group joint types by type (MCP, PIP, ...) or by exact function (index_MCP, ...), for --codebook.
    #[arg(long, default_value = "type", value_parser = ["type", "function"])]
    group: String,
    /// Composition grouping for datasets: source, domain or embodiment.
    #[arg(long, default_value = "source")]
    by: String,
    /// Output format: table, md, csv or json.
    #[arg(long, default_value = "table")]
    format: Format,
    /// Chart output: a file (.svg or .png) with --codebook, a directory with datasets.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Go on when shards listed in a manifest are missing (they are reported).
    #[arg(long)]
    allow_missing: bool,
    /// Where to write the normalization statistics [default: DATASET/stats/normalization.json for one
    /// dataset; not written for a mixture unless given].
    #[arg(long)]
    normalization: Option<PathBuf>,
    /// Split run: compute only the value pass of part I of N of the row groups, into --partial-out.
    #[arg(long, value_name = "I/N", requires = "partial_out")]
    part: Option<satdata::plan::PartSpec>,
    /// Where --part writes its partial statistics.
    #[arg(long, value_name = "FILE")]
    partial_out: Option<PathBuf>,
    /// Split run: take the value pass from these partial statistics files (all N parts) instead of
    /// reading the values here; the result is the same.
    #[arg(long, value_name = "FILE", num_args = 1.., conflicts_with = "part")]
    from_partials: Vec<PathBuf>,
    /// Values per (embodiment, joint, kind) up to which quantiles are exact; a longer stream is summarised
    /// by a streaming sketch (each order statistic within max(2^-8 |x|, 2^-134) of the exact one) and its
    /// values are not kept, which bounds memory to about 4 bytes times this per stream. A split run's
    /// --part and --from-partials runs must use the same value.
    #[arg(long, value_name = "VALUES", default_value_t = satdata::stats::DEFAULT_EXACT_LIMIT)]
    sketch_above: u64,
    /// Values held exactly over all streams together: streams are kept exact shortest first while they fit,
    /// the longer ones are sketched, so memory stays flat however large the datasets (about 4 bytes times
    /// this, plus one sketch of at most 1 MiB per sketched stream). A split run's parts must use the same
    /// value.
    #[arg(long, value_name = "VALUES", default_value_t = satdata::stats::DEFAULT_EXACT_BUDGET)]
    exact_budget: u64,
}

pub fn run(cli: &Cli, cmd: &StatsCommand, out: &Output) -> anyhow::Result<ExitCode> {
    let format = if out.json { Format::Json } else { cmd.format };
    if cmd.datasets.is_empty() {
        if !cmd.codebook {
            anyhow::bail!(
                "name datasets to summarise, or pass --codebook (see `satdata stats --help`)"
            );
        }
        return codebook_stats(cli, cmd, format, out);
    }
    dataset_stats(cmd, format, out)
}

fn frequency_chart(table: &FrequencyTable, n: usize) -> BarChart {
    BarChart {
        title: format!(
            "Joint types over {n} embodiments ({} joints)",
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
    }
}

fn codebook_stats(
    cli: &Cli,
    cmd: &StatsCommand,
    format: Format,
    out: &Output,
) -> anyhow::Result<ExitCode> {
    let cb = cli.codebook()?;
    let names = if cmd.embodiments.is_empty() {
        vec!["@common_hands".to_string()]
    } else {
        cmd.embodiments.clone()
    };
    let selected = cb.select(&names)?;
    let grouping = if cmd.group == "function" {
        Grouping::Function
    } else {
        Grouping::JointType
    };
    let table = codebook_frequency(cb.vocabulary(), &selected, grouping);
    if !out.quiet || out.json {
        print!("{}", table.render(format));
    }
    if let Some(path) = &cmd.plot {
        frequency_chart(&table, selected.len()).write(path)?;
        if !out.json {
            out.say(format!("chart written to {}", path.display()));
        }
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(not(feature = "stats"))]
fn dataset_stats(cmd: &StatsCommand, _format: Format, _out: &Output) -> anyhow::Result<ExitCode> {
    let _ = (
        &cmd.part,
        &cmd.partial_out,
        &cmd.from_partials,
        cmd.sketch_above,
        cmd.exact_budget,
    );
    anyhow::bail!(
        "statistics over datasets need the `stats` feature (polars): build with `cargo build --features stats` \
         (or `cargo install satdata --features stats`)"
    )
}

#[cfg(feature = "stats")]
fn dataset_stats(cmd: &StatsCommand, format: Format, out: &Output) -> anyhow::Result<ExitCode> {
    use satdata::stats::dataset::{DatasetStats, StatsOptions, compute, write_normalization};
    use satdata::stats::render_rows;

    let by = cmd.by.parse().map_err(anyhow::Error::msg)?;
    let started = std::time::Instant::now();
    let options = StatsOptions {
        by,
        allow_missing: cmd.allow_missing,
        exact_limit: cmd.sketch_above,
        exact_budget: cmd.exact_budget,
    };
    if let (Some(part), Some(path)) = (cmd.part, &cmd.partial_out) {
        let partial = satdata::stats::dataset::compute_partial(
            &cmd.datasets,
            &options,
            part.index,
            part.count,
        )?;
        partial.write(path)?;
        if out.json {
            out.json_value(serde_json::json!({
                "part": part.to_string(),
                "file": path,
                "row_groups": partial.row_groups(),
                "samples": partial.samples(),
                "seconds": started.elapsed().as_secs_f64(),
            }))?;
        } else {
            out.say(format!(
                "part {part}: {} row groups, {} samples -> {} ({:.2} s)",
                partial.row_groups(),
                partial.samples(),
                path.display(),
                started.elapsed().as_secs_f64()
            ));
        }
        return Ok(ExitCode::SUCCESS);
    }
    let stats: DatasetStats = if cmd.from_partials.is_empty() {
        compute(&cmd.datasets, &options).map_err(|e| match e {
            satdata::stats::StatsError::Missing { .. } => {
                anyhow::anyhow!("{e} (pass --allow-missing to go on without it)")
            }
            e => e.into(),
        })?
    } else {
        let parts = cmd
            .from_partials
            .iter()
            .map(|p| satdata::stats::partial::PartialStats::read(p))
            .collect::<Result<Vec<_>, _>>()?;
        satdata::stats::dataset::compute_from_partials(&cmd.datasets, &options, parts)?
    };
    let seconds = started.elapsed().as_secs_f64();
    for m in &stats.missing_shards {
        eprintln!("satdata: missing shard skipped: {m}");
    }
    let normalization_path = match (&cmd.normalization, cmd.datasets.as_slice()) {
        (Some(p), _) => {
            let mut text = serde_json::to_string_pretty(&stats.normalization)?;
            text.push('\n');
            satdata::fsio::write_atomic(p, text.as_bytes())?;
            Some(p.clone())
        }
        (None, [one]) => Some(write_normalization(one, &stats.normalization)?),
        (None, _) => None,
    };

    // The codebook-level frequency over the embodiments present in the data, beside the data-weighted one:
    // their definitions come from the datasets' own codebook snapshots.
    let present: Vec<&satdata::codebook::Embodiment> = stats.embodiments.iter().collect();
    let codebook_table = codebook_frequency(&stats.vocabulary, &present, Grouping::JointType);

    if format == Format::Json {
        out.json_value(serde_json::json!({
            "stats": stats,
            "codebook_frequency": codebook_table,
            "normalization_file": normalization_path,
            "seconds": seconds,
        }))?;
    } else if !out.quiet {
        let section = |title: &str| match format {
            Format::Csv => format!("# {title}\n"),
            Format::Markdown => format!("\n### {title}\n\n"),
            _ => format!("\n{title}\n"),
        };
        let mut text = String::new();
        text.push_str(&section(&format!("composition by {}", cmd.by)));
        let mut rows = vec![
            [
                "group",
                "samples",
                "share",
                "episodes",
                "frames",
                "hours",
                "hour_share",
            ]
            .map(String::from)
            .to_vec(),
        ];
        for r in &stats.composition {
            rows.push(vec![
                r.group.clone(),
                r.samples.to_string(),
                format!("{:.3}", r.sample_share),
                r.episodes.to_string(),
                r.frames.to_string(),
                format!("{:.4}", r.hours),
                format!("{:.3}", r.hour_share),
            ]);
        }
        text.push_str(&render_rows(&rows, format));

        text.push_str(&section("joint types: data tokens beside codebook joints"));
        let mut rows = vec![
            [
                "function",
                "rotation",
                "tokens",
                "share",
                "codebook_joints",
                "codebook_share",
                "embodiments",
            ]
            .map(String::from)
            .to_vec(),
        ];
        for r in &stats.frequency {
            let c = codebook_table
                .rows
                .iter()
                .find(|c| c.function == r.function && c.rotation == r.rotation);
            rows.push(vec![
                r.function.clone(),
                r.rotation.clone(),
                r.tokens.to_string(),
                format!("{:.3}", r.share),
                c.map_or("0".into(), |c| c.joints.to_string()),
                c.map_or("0.000".into(), |c| format!("{:.3}", c.share)),
                r.embodiments.join(" "),
            ]);
        }
        text.push_str(&render_rows(&rows, format));

        text.push_str(&section(
            "normalization (positions; actions and deltas in the JSON file)",
        ));
        let mut rows = vec![
            [
                "embodiment",
                "joint",
                "count",
                "min",
                "max",
                "mean",
                "std",
                "q01",
                "q50",
                "q99",
                "lower",
                "upper",
            ]
            .map(String::from)
            .to_vec(),
        ];
        for e in &stats.normalization.embodiments {
            for j in &e.joints {
                let p = &j.position;
                let f = |v: f64| format!("{v:.4}");
                rows.push(vec![
                    e.name.clone(),
                    j.name.clone(),
                    p.count.to_string(),
                    f(p.min),
                    f(p.max),
                    f(p.mean),
                    f(p.std),
                    f(p.q01),
                    f(p.q50),
                    f(p.q99),
                    f(j.lower),
                    f(j.upper),
                ]);
            }
        }
        text.push_str(&render_rows(&rows, format));

        let h = &stats.health;
        text.push_str(&section("health"));
        let hist: Vec<String> = h
            .joint_count_histogram
            .iter()
            .map(|(d, n)| format!("{d}:{n}"))
            .collect();
        let rows = vec![
            vec!["measure".into(), "value".into()],
            vec!["samples".into(), h.samples.to_string()],
            vec![
                "padded_step_share".into(),
                format!("{:.4}", h.padded_step_share),
            ],
            vec!["D_a histogram".into(), hist.join(" ")],
            vec![
                "point_cloud_coverage".into(),
                format!("{:.4}", h.point_cloud_coverage),
            ],
            vec![
                "empty_frame_share".into(),
                format!("{:.4}", h.empty_frame_share),
            ],
            vec!["point_fill".into(), format!("{:.4}", h.point_fill)],
            vec![
                "instruction_coverage".into(),
                format!("{:.4}", h.instruction_coverage),
            ],
            vec!["instructions".into(), h.instructions.to_string()],
            vec!["non_finite".into(), h.non_finite.to_string()],
        ];
        text.push_str(&render_rows(&rows, format));
        print!("{text}");
        eprintln!(
            "satdata: scanned {} rows, {:.1} MB in {:.2} s ({:.0} rows/s, {:.1} MB/s){}",
            stats.rows,
            stats.bytes as f64 / 1e6,
            seconds,
            stats.rows as f64 / seconds,
            stats.bytes as f64 / 1e6 / seconds,
            normalization_path
                .as_ref()
                .map(|p| format!("; normalization written to {}", p.display()))
                .unwrap_or_default()
        );
    }
    if let Some(dir) = &cmd.plot {
        let written = plots(&stats, &codebook_table, present.len(), &cmd.by, dir)?;
        if !out.json {
            out.say(format!("{} charts written to {}", written, dir.display()));
        }
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(feature = "stats")]
fn plots(
    stats: &satdata::stats::dataset::DatasetStats,
    codebook_table: &FrequencyTable,
    embodiments: usize,
    by: &str,
    dir: &std::path::Path,
) -> anyhow::Result<usize> {
    use satdata::stats::plot::{RangeChart, RangeRow};
    std::fs::create_dir_all(dir)?;
    let mut written = 0;
    let composition = BarChart {
        title: format!(
            "Samples by {by} ({} samples, {:.2} h)",
            stats.rows,
            stats.composition.iter().map(|r| r.hours).sum::<f64>()
        ),
        value_label: "share of samples".into(),
        part_legend: String::new(),
        rest_legend: String::new(),
        bars: stats
            .composition
            .iter()
            .map(|r| Bar {
                label: format!("{} ({:.1}%)", r.group, 100.0 * r.sample_share),
                total: r.sample_share,
                part: r.sample_share,
            })
            .collect(),
    };
    let data_freq = BarChart {
        title: format!(
            "Joint tokens in the data by type ({} tokens)",
            stats.frequency.iter().map(|r| r.tokens).sum::<u64>()
        ),
        value_label: "joint tokens".into(),
        part_legend: String::new(),
        rest_legend: String::new(),
        bars: stats
            .frequency
            .iter()
            .map(|r| Bar {
                label: format!("{} {}", r.function, r.rotation),
                total: r.tokens as f64,
                part: r.tokens as f64,
            })
            .collect(),
    };
    for ext in ["svg", "png"] {
        composition.write(&dir.join(format!("composition_by_{by}.{ext}")))?;
        data_freq.write(&dir.join(format!("joint_types_data.{ext}")))?;
        frequency_chart(codebook_table, embodiments)
            .write(&dir.join(format!("joint_types_codebook.{ext}")))?;
        written += 3;
        for e in &stats.normalization.embodiments {
            let chart = RangeChart {
                title: format!(
                    "{}: joint positions (1-99% blue, min-max line) over limits (grey)",
                    e.name
                ),
                value_label: "rad / m".into(),
                rows: e
                    .joints
                    .iter()
                    .map(|j| RangeRow {
                        label: j.name.clone(),
                        limits: (j.lower, j.upper),
                        extremes: (j.position.min, j.position.max),
                        band: (j.position.q01, j.position.q99),
                        median: j.position.q50,
                    })
                    .collect(),
            };
            chart.write(&dir.join(format!("ranges_{}.{ext}", e.name)))?;
            written += 1;
        }
    }
    Ok(written)
}
