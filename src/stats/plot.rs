//! Bar charts (SVG or PNG, chosen by the file extension) drawn with plotters.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;

/// Environment variable naming a TrueType font file for chart text.
pub const FONT_ENV: &str = "SATDATA_FONT";

/// Errors of drawing charts.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// No usable font.
    #[error(
        "charts need a TrueType font for their text: set {FONT_ENV} to a .ttf file, or install fontconfig and a font (e.g. the Debian packages fontconfig and fonts-dejavu-core): {0}"
    )]
    Font(#[source] FontError),
    /// The file name has no supported extension.
    #[error("{0}: unsupported chart file type, expected .svg or .png")]
    Extension(String),
    /// Drawing or writing failed.
    #[error("{path}: {source}")]
    Draw {
        /// The chart file.
        path: String,
        /// What failed (a plotters or I/O error).
        source: DrawError,
    },
}

/// A plotters drawing error or an I/O error of writing the chart.
pub type DrawError = Box<dyn std::error::Error + Send + Sync>;

/// Why no font could be registered (kept for every later chart).
#[derive(Debug, Clone, thiserror::Error)]
pub enum FontError {
    /// `fc-match` could not be run.
    #[error("fc-match: {0}")]
    FcMatch(#[source] std::sync::Arc<std::io::Error>),
    /// `fc-match` named no font.
    #[error("fc-match found no sans-serif font")]
    NoFont,
    /// The font file could not be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The font file.
        path: std::path::PathBuf,
        /// The cause.
        source: std::sync::Arc<std::io::Error>,
    },
    /// The file is not a font plotters can use.
    #[error("{}: not a TrueType/OpenType font", path.display())]
    NotAFont {
        /// The font file.
        path: std::path::PathBuf,
    },
}

/// One bar: a label, its total and the part of it drawn darker (e.g. independent joints).
#[derive(Debug, Clone, PartialEq)]
pub struct Bar {
    /// Category label.
    pub label: String,
    /// Full length.
    pub total: f64,
    /// Highlighted part (at most `total`).
    pub part: f64,
}

/// A horizontal bar chart.
#[derive(Debug, Clone, PartialEq)]
pub struct BarChart {
    /// Title.
    pub title: String,
    /// Axis caption of the values.
    pub value_label: String,
    /// Legend text of the highlighted part (no legend when both legends are empty).
    pub part_legend: String,
    /// Legend text of the rest.
    pub rest_legend: String,
    /// Bars from top to bottom.
    pub bars: Vec<Bar>,
}

static FONT: OnceLock<Result<(), FontError>> = OnceLock::new();

/// Registers a system font with plotters once (from `SATDATA_FONT`, else asks fontconfig's `fc-match`).
fn ensure_font() -> Result<(), PlotError> {
    FONT.get_or_init(|| {
        let path = match std::env::var_os(FONT_ENV) {
            Some(p) => std::path::PathBuf::from(p),
            None => {
                let out = std::process::Command::new("fc-match")
                    .args(["-f", "%{file}", "sans-serif:style=Regular"])
                    .output()
                    .map_err(|e| FontError::FcMatch(e.into()))?;
                let file = String::from_utf8_lossy(&out.stdout).trim().to_string();
                if !out.status.success() || file.is_empty() {
                    return Err(FontError::NoFont);
                }
                std::path::PathBuf::from(file)
            }
        };
        let bytes = std::fs::read(&path).map_err(|e| FontError::Read {
            path: path.clone(),
            source: e.into(),
        })?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| FontError::NotAFont { path: path.clone() })
    })
    .clone()
    .map_err(PlotError::Font)
}

/// Writes a chart drawn by `draw` to `path`, as SVG or PNG by its extension.
fn write_chart(
    path: &Path,
    size: (u32, u32),
    draw_svg: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), DrawError>,
    draw_png: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), DrawError>,
) -> Result<(), PlotError> {
    ensure_font()?;
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let draw_err = |source: DrawError| PlotError::Draw {
        path: path.display().to_string(),
        source,
    };
    // Drawn under a temporary name, then synced and renamed into place (crate::fsio).
    let io_err = |e: std::io::Error| draw_err(Box::new(e));
    match ext.as_str() {
        "svg" => crate::fsio::write_via_path(
            path,
            |tmp| {
                let root = SVGBackend::new(tmp, size).into_drawing_area();
                draw_svg(&root).map_err(draw_err)?;
                root.present().map_err(|e| draw_err(Box::new(e)))
            },
            io_err,
        ),
        "png" => crate::fsio::write_via_path(
            path,
            |tmp| {
                let root = BitMapBackend::new(tmp, size).into_drawing_area();
                draw_png(&root).map_err(draw_err)?;
                root.present().map_err(|e| draw_err(Box::new(e)))
            },
            io_err,
        ),
        _ => Err(PlotError::Extension(path.display().to_string())),
    }
}

impl BarChart {
    /// Writes the chart to `path` (`.svg` or `.png`).
    pub fn write(&self, path: &Path) -> Result<(), PlotError> {
        let height = (120 + 26 * self.bars.len()).max(240) as u32;
        write_chart(path, (1000, height), |r| self.draw(r), |r| self.draw(r))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| -> DrawError { Box::new(x) };
        root.fill(&WHITE).map_err(e)?;
        let n = self.bars.len().max(1);
        let max = self
            .bars
            .iter()
            .map(|b| b.total)
            .fold(0.0, f64::max)
            .max(1.0)
            * 1.08;
        let label_width =
            self.bars.iter().map(|b| b.label.len()).max().unwrap_or(8) as u32 * 8 + 20;
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(label_width)
            .build_cartesian_2d(0f64..max, (0..n).into_segmented())
            .map_err(e)?;
        let labels: Vec<String> = self.bars.iter().map(|b| b.label.clone()).collect();
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(n)
            .y_label_formatter(&|v| match v {
                SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => (n - 1)
                    .checked_sub(*i)
                    .and_then(|k| labels.get(k))
                    .cloned()
                    .unwrap_or_default(),
                SegmentValue::Last => String::new(),
            })
            .x_label_formatter(&|v| {
                if max < 5.0 {
                    format!("{v:.2}")
                } else {
                    format!("{v:.0}")
                }
            })
            .x_desc(self.value_label.as_str())
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(e)?;
        let rest = RGBColor(160, 190, 230);
        let part = RGBColor(40, 90, 170);
        let rect = |i: usize, v: f64, color: RGBColor| {
            let y = n - 1 - i;
            let mut r = Rectangle::new(
                [
                    (0.0, SegmentValue::Exact(y)),
                    (v, SegmentValue::Exact(y + 1)),
                ],
                color.filled(),
            );
            r.set_margin(3, 3, 0, 0);
            r
        };
        chart
            .draw_series(
                self.bars
                    .iter()
                    .enumerate()
                    .map(|(i, b)| rect(i, b.total, rest)),
            )
            .map_err(e)?
            .label(self.rest_legend.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], rest.filled()));
        chart
            .draw_series(
                self.bars
                    .iter()
                    .enumerate()
                    .map(|(i, b)| rect(i, b.part.min(b.total), part)),
            )
            .map_err(e)?
            .label(self.part_legend.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], part.filled()));
        if self.part_legend.is_empty() && self.rest_legend.is_empty() {
            return Ok(());
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(e)?;
        Ok(())
    }
}

/// One row of a range chart: a joint's data range against its limits.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeRow {
    /// Joint label.
    pub label: String,
    /// Joint limits.
    pub limits: (f64, f64),
    /// Smallest and largest value seen.
    pub extremes: (f64, f64),
    /// 1% and 99% quantiles.
    pub band: (f64, f64),
    /// Median.
    pub median: f64,
}

/// Per-joint data ranges drawn over the joint limits: grey = limits, blue = 1-99% of the data,
/// line = min..max (red where it leaves the limits), tick = median.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeChart {
    /// Title.
    pub title: String,
    /// Axis caption.
    pub value_label: String,
    /// Rows from top to bottom.
    pub rows: Vec<RangeRow>,
}

impl RangeChart {
    /// Writes the chart to `path` (`.svg` or `.png`).
    pub fn write(&self, path: &Path) -> Result<(), PlotError> {
        let height = (120 + 22 * self.rows.len()).max(240) as u32;
        write_chart(path, (1000, height), |r| self.draw(r), |r| self.draw(r))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError>
    where
        DB::ErrorType: 'static,
    {
        let e = |x: DrawingAreaErrorKind<DB::ErrorType>| -> DrawError { Box::new(x) };
        root.fill(&WHITE).map_err(e)?;
        let n = self.rows.len().max(1);
        let finite = |v: f64| v.is_finite();
        let values: Vec<f64> = self
            .rows
            .iter()
            .flat_map(|r| [r.limits.0, r.limits.1, r.extremes.0, r.extremes.1])
            .filter(|v| finite(*v))
            .collect();
        let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let (lo, hi) = if lo.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (-1.0, 1.0)
        };
        let pad = 0.04 * (hi - lo);
        let label_width =
            self.rows.iter().map(|r| r.label.len()).max().unwrap_or(8) as u32 * 7 + 20;
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(label_width)
            .build_cartesian_2d((lo - pad)..(hi + pad), 0f64..n as f64)
            .map_err(e)?;
        let labels: Vec<String> = self.rows.iter().map(|r| r.label.clone()).collect();
        chart
            .configure_mesh()
            .disable_y_mesh()
            .y_labels(n * 2 + 1)
            .y_label_formatter(&|y| {
                let k = (y - 0.5).round();
                if ((y - 0.5) - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < n {
                    labels[n - 1 - k as usize].clone()
                } else {
                    String::new()
                }
            })
            .x_desc(self.value_label.as_str())
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(e)?;
        let limit = RGBColor(215, 215, 215);
        let band = RGBColor(60, 110, 190);
        for (i, r) in self.rows.iter().enumerate() {
            let y = (n - 1 - i) as f64;
            if finite(r.limits.0) && finite(r.limits.1) {
                chart
                    .draw_series([Rectangle::new(
                        [(r.limits.0, y + 0.15), (r.limits.1, y + 0.85)],
                        limit.filled(),
                    )])
                    .map_err(e)?;
            }
            if finite(r.band.0) && finite(r.band.1) {
                chart
                    .draw_series([Rectangle::new(
                        [(r.band.0, y + 0.32), (r.band.1, y + 0.68)],
                        band.filled(),
                    )])
                    .map_err(e)?;
            }
            if finite(r.extremes.0) && finite(r.extremes.1) {
                let outside = r.extremes.0 < r.limits.0 - 1e-4 || r.extremes.1 > r.limits.1 + 1e-4;
                let color = if outside { RED } else { BLACK };
                chart
                    .draw_series([PathElement::new(
                        vec![(r.extremes.0, y + 0.5), (r.extremes.1, y + 0.5)],
                        color.stroke_width(2),
                    )])
                    .map_err(e)?;
            }
            if finite(r.median) {
                chart
                    .draw_series([PathElement::new(
                        vec![(r.median, y + 0.25), (r.median, y + 0.75)],
                        WHITE.stroke_width(2),
                    )])
                    .map_err(e)?;
            }
        }
        Ok(())
    }
}
