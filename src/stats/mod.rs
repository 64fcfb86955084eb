//! Statistics: joint-type frequency over codebook embodiments ([`frequency`]), statistics over datasets
//! (`dataset`, with the `stats` feature: polars scans) and charts ([`plot`]).

#[cfg(feature = "stats")]
pub mod dataset;
pub mod frequency;
#[cfg(feature = "stats")]
pub mod partial;
pub mod plot;
#[cfg(feature = "stats")]
pub mod sketch;
#[cfg(feature = "stats")]
mod values;

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::shard::ShardError;

/// Values per stream up to which quantiles are exact by default (4 MiB of f32 per stream).
pub const DEFAULT_EXACT_LIMIT: u64 = 1 << 20;
/// Values held exactly over all streams by default (16 MiB of f32): a dataset's joint positions stay exact
/// up to a few GB of 30 KB samples, and the value pass's memory is flat from there on.
pub const DEFAULT_EXACT_BUDGET: u64 = 1 << 22;

/// Errors of computing dataset statistics; each names the dataset or shard file at fault.
#[derive(Debug, thiserror::Error)]
pub enum StatsError {
    /// The dataset or a shard could not be opened.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// A shard is listed in the manifest but absent.
    #[error("{path}: shard listed in the manifest is missing")]
    Missing {
        /// The shard file.
        path: PathBuf,
    },
    /// A shard was written by another format version.
    #[error("{path}: shard format version {found}, this satdata reads version {expected}")]
    Version {
        /// The shard file.
        path: PathBuf,
        /// Version found in the shard's metadata.
        found: String,
        /// Version this build reads.
        expected: u32,
    },
    /// A statistics input is inconsistent (a partial file that does not match its dataset).
    #[error("{path}: {message}")]
    Query {
        /// The file (or dataset directory).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A polars query over a shard (or a group of shards) failed.
    #[cfg(feature = "stats")]
    #[error("{path}: {source}")]
    Polars {
        /// The shard file (or dataset directory when no single file is at fault).
        path: PathBuf,
        /// What polars reported.
        source: polars::prelude::PolarsError,
    },
    /// A stream of a partial statistics file is malformed.
    #[cfg(feature = "stats")]
    #[error("{path}: {source}")]
    Partial {
        /// The partial statistics file.
        path: PathBuf,
        /// What is wrong.
        source: partial::StreamError,
    },
    /// Writing a statistics file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Nothing to compute on.
    #[error("no shards to read")]
    Empty,
}

/// Summary statistics of one value stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Finite values counted.
    pub count: u64,
    /// Minimum.
    pub min: f64,
    /// Maximum.
    pub max: f64,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (ddof = 1; 0 for a single value).
    pub std: f64,
    /// 1% quantile (exact, linear interpolation; estimated when `sketched`).
    pub q01: f64,
    /// Median.
    pub q50: f64,
    /// 99% quantile.
    pub q99: f64,
    /// The quantiles come from the streaming sketch (`stats::sketch`: the stream held more values than the
    /// exact limit), within its stated error bound; absent (false) when they are exact.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub sketched: bool,
}

/// Chunk-level health of the data.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Health {
    /// Samples.
    pub samples: u64,
    /// Share of action steps that are padding.
    pub padded_step_share: f64,
    /// Samples per D_a.
    pub joint_count_histogram: BTreeMap<u16, u64>,
    /// Share of samples with point clouds.
    pub point_cloud_coverage: f64,
    /// Share of observation frames without a fresh cloud (among samples with clouds).
    pub empty_frame_share: f64,
    /// Mean real points per non-empty frame divided by N.
    pub point_fill: f64,
    /// Share of samples with an instruction.
    pub instruction_coverage: f64,
    /// Distinct instructions.
    pub instructions: u64,
    /// Non-finite values in actions and state.
    pub non_finite: u64,
}

/// How a table is printed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Aligned text for a terminal.
    Table,
    /// GitHub-flavoured Markdown.
    Markdown,
    /// Comma-separated values with a header line.
    Csv,
    /// JSON.
    Json,
}

impl std::str::FromStr for Format {
    type Err = crate::UnknownValue;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "table" => Ok(Format::Table),
            "md" | "markdown" => Ok(Format::Markdown),
            "csv" => Ok(Format::Csv),
            "json" => Ok(Format::Json),
            other => Err(crate::UnknownValue::new(
                "format",
                other,
                "table, md, csv or json",
            )),
        }
    }
}

/// Renders rows of cells (first row = header) as an aligned table, Markdown or CSV.
pub fn render_rows(rows: &[Vec<String>], format: Format) -> String {
    let mut out = String::new();
    match format {
        Format::Csv => {
            for r in rows {
                let cells: Vec<String> = r
                    .iter()
                    .map(|c| {
                        if c.contains([',', '"', '\n']) {
                            format!("\"{}\"", c.replace('"', "\"\""))
                        } else {
                            c.clone()
                        }
                    })
                    .collect();
                out.push_str(&cells.join(","));
                out.push('\n');
            }
        }
        Format::Markdown => {
            for (i, r) in rows.iter().enumerate() {
                out.push_str(&format!("| {} |\n", r.join(" | ")));
                if i == 0 {
                    out.push_str(&format!(
                        "|{}\n",
                        r.iter().map(|_| "---|").collect::<String>()
                    ));
                }
            }
        }
        Format::Table | Format::Json => {
            let cols = rows.iter().map(Vec::len).max().unwrap_or(0);
            let widths: Vec<usize> = (0..cols)
                .map(|c| {
                    rows.iter()
                        .filter_map(|r| r.get(c))
                        .map(|s| s.chars().count())
                        .max()
                        .unwrap_or(0)
                })
                .collect();
            for (i, r) in rows.iter().enumerate() {
                let line: Vec<String> = r
                    .iter()
                    .enumerate()
                    .map(|(c, s)| {
                        let pad = widths[c] - s.chars().count();
                        // Numbers right-aligned, text left-aligned.
                        if i > 0 && s.parse::<f64>().is_ok() {
                            format!("{}{s}", " ".repeat(pad))
                        } else {
                            format!("{s}{}", " ".repeat(pad))
                        }
                    })
                    .collect();
                out.push_str(line.join("  ").trim_end());
                out.push('\n');
                if i == 0 {
                    out.push_str(
                        &widths
                            .iter()
                            .map(|w| "-".repeat(*w))
                            .collect::<Vec<_>>()
                            .join("  "),
                    );
                    out.push('\n');
                }
            }
        }
    }
    out
}
