//! `metrics.jsonl` (one JSON object per logged step) and the SVG loss plot.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::Path;

use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::TrainError;

/// One logged step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricsLine {
    /// Optimizer steps done.
    pub step: u64,
    /// Flow loss of the step's batch.
    pub loss: f64,
    /// Learning rate of the step.
    pub lr: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
    /// Training samples per second since the previous line.
    pub samples_per_s: f64,
    /// Mean per-sample flow loss by embodiment in the step's batch.
    pub per_embodiment: BTreeMap<String, f64>,
    /// The validation of this step, when one ran (`[train.validation]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heldout: Option<super::validate::HeldoutScore>,
}

/// Reads `metrics.jsonl` (lines that fail to parse are skipped: a line cut by a crash).
pub fn read(path: &Path) -> Vec<MetricsLine> {
    fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// Keeps only the lines up to `step` (a resumed run rewrites what follows).
pub fn truncate_after(path: &Path, step: u64) -> Result<(), TrainError> {
    if !path.exists() {
        return Ok(());
    }
    // Keeps the kept lines' text as written (a parse and re-print could change a float's last digit, so a
    // resumed run's file would differ from an uninterrupted run's).
    let old = fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
    let mut text = String::new();
    for line in old.lines() {
        let keep = serde_json::from_str::<MetricsLine>(line).is_ok_and(|l| l.step <= step);
        if keep {
            text.push_str(line);
            text.push('\n');
        }
    }
    super::checkpoint::write_atomic(path, text.as_bytes())
}

/// Appends one line.
pub fn append(path: &Path, line: &MetricsLine) -> Result<(), TrainError> {
    let mut f = fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| TrainError::io(path, e))?;
    let text = serde_json::to_string(line).unwrap_or_default();
    writeln!(f, "{text}").map_err(|e| TrainError::io(path, e))
}

/// Draws the loss curve (plotters, SVG) of `lines` to `path`, the training loss in blue and the held-out
/// flow loss of the validations in red; the caption is written as plain SVG text, so no font is needed.
pub fn plot_loss(path: &Path, lines: &[MetricsLine]) -> Result<(), TrainError> {
    let pts: Vec<(f64, f64)> = lines
        .iter()
        .filter(|l| l.loss.is_finite() && l.loss > 0.0)
        .map(|l| (l.step as f64, l.loss.log10()))
        .collect();
    let heldout: Vec<(f64, f64)> = lines
        .iter()
        .filter_map(|l| l.heldout.map(|h| (l.step, h.flow_loss)))
        .filter(|(_, v)| v.is_finite() && *v > 0.0)
        .map(|(s, v)| (s as f64, v.log10()))
        .collect();
    let (w, h) = (720u32, 420u32);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        let err = |e: String| TrainError::Plot(e);
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let x1 = pts.last().map_or(1.0, |p| p.0.max(1.0));
        let (lo, hi) = pts
            .iter()
            .chain(&heldout)
            .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
        let (lo, hi) = if lo <= hi {
            (lo - 0.05, hi + 0.05)
        } else {
            (-1.0, 1.0)
        };
        let area = root.margin(40, 20, 60, 20);
        let mut chart = ChartBuilder::on(&area)
            .build_cartesian_2d(0f64..x1, lo..hi)
            .map_err(|e| err(e.to_string()))?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_labels(0)
            .draw()
            .map_err(|e| err(e.to_string()))?;
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), &BLUE))
            .map_err(|e| err(e.to_string()))?;
        chart
            .draw_series(LineSeries::new(heldout.iter().copied(), &RED))
            .map_err(|e| err(e.to_string()))?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    let (first, last) = (lines.first(), lines.last());
    let held = match heldout.last() {
        Some(&(_, v)) => format!(", held-out (red) {:.4}", 10f64.powf(v)),
        None => String::new(),
    };
    let caption = format!(
        "<text x=\"60\" y=\"24\" font-family=\"sans-serif\" font-size=\"15\">flow loss (log scale), steps {}..{}: {:.4} -> {:.4}{held}</text></svg>",
        first.map_or(0, |l| l.step),
        last.map_or(0, |l| l.step),
        first.map_or(0.0, |l| l.loss),
        last.map_or(0.0, |l| l.loss)
    );
    let svg = match svg.rfind("</svg>") {
        Some(i) => format!("{}{}", &svg[..i], caption),
        None => svg,
    };
    super::checkpoint::write_atomic(path, svg.as_bytes())
}
