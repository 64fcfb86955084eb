//! Statistics: joint-type frequency over codebook embodiments ([`frequency`]), statistics over datasets
//! (`dataset`, with the `stats` feature: polars scans) and charts ([`plot`]).

#[cfg(feature = "stats")]
pub mod dataset;
pub mod frequency;
#[cfg(feature = "stats")]
pub mod partial;
pub mod plot;
#[cfg(feature = "stats")]
mod values;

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
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "table" => Ok(Format::Table),
            "md" | "markdown" => Ok(Format::Markdown),
            "csv" => Ok(Format::Csv),
            "json" => Ok(Format::Json),
            other => Err(format!(
                "unknown format `{other}`: expected table, md, csv or json"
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
