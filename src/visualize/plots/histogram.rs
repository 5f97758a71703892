//! Histograms of the hand-eye residuals (rotation, translation): kept pairs blue, rejected
//! pairs (RANSAC or χ²) red stacked on top; the last bin holds everything beyond the 99th
//! percentile of the kept pairs.

use super::{colors, err, DrawError, Plot, FONT};
use crate::calibrate::pipeline::PairResidual;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Number of bins per histogram.
pub const BINS: usize = 20;

/// One histogram: bin width and per-bin counts of kept and rejected pairs.
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    /// Bin width (degrees or millimetres).
    pub width: f64,
    /// Kept pairs per bin.
    pub kept: Vec<usize>,
    /// Rejected pairs per bin.
    pub rejected: Vec<usize>,
}

impl Histogram {
    /// Bins `values` (value, kept) into [`BINS`] bins from 0.
    pub fn new(values: &[(f64, bool)]) -> Self {
        let mut kept_values: Vec<f64> = values.iter().filter(|v| v.1 && v.0.is_finite()).map(|v| v.0).collect();
        kept_values.sort_by(f64::total_cmp);
        let top = if kept_values.is_empty() {
            values.iter().map(|v| v.0).filter(|v| v.is_finite()).fold(0.0, f64::max)
        } else {
            kept_values[((kept_values.len() - 1) as f64 * 0.99).round() as usize]
        };
        let width = if top > 0.0 { top * 1.05 / BINS as f64 } else { 1.0 / BINS as f64 };
        let (mut kept, mut rejected) = (vec![0; BINS], vec![0; BINS]);
        for &(v, k) in values {
            let bin = if v.is_finite() { ((v / width).floor().max(0.0) as usize).min(BINS - 1) } else { BINS - 1 };
            if k {
                kept[bin] += 1;
            } else {
                rejected[bin] += 1;
            }
        }
        Self { width, kept, rejected }
    }
}

/// The two histograms.
#[derive(Clone, Debug, PartialEq)]
pub struct HistogramPlot {
    /// Rotation residuals, degrees.
    pub rotation: Histogram,
    /// Translation residuals, millimetres.
    pub translation: Histogram,
}

impl HistogramPlot {
    /// From the pipeline's residuals.
    pub fn new(pairs: &[PairResidual]) -> Self {
        let r: Vec<(f64, bool)> = pairs.iter().map(|p| (p.rotation_deg, p.inlier)).collect();
        let t: Vec<(f64, bool)> = pairs.iter().map(|p| (p.translation_m * 1e3, p.inlier)).collect();
        Self { rotation: Histogram::new(&r), translation: Histogram::new(&t) }
    }
}

fn panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, h: &Histogram, x_desc: &str) -> Result<(), DrawError> {
    let top = h.kept.iter().zip(&h.rejected).map(|(a, b)| a + b).max().unwrap_or(1).max(1);
    let x1 = h.width * BINS as f64;
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..x1, 0.0..(top as f64 * 1.1))
        .map_err(err)?;
    chart.configure_mesh().x_desc(x_desc).y_desc("pairs").label_style((FONT, 13)).draw().map_err(err)?;
    let bar = |i: usize, lo: usize, hi: usize, c: RGBColor| {
        let x = i as f64 * h.width;
        Rectangle::new([(x + 0.05 * h.width, lo as f64), (x + 0.95 * h.width, hi as f64)], c.filled())
    };
    chart
        .draw_series((0..BINS).filter(|&i| h.kept[i] > 0).map(|i| bar(i, 0, h.kept[i], colors::BLUE)))
        .map_err(err)?
        .label("kept")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colors::BLUE.filled()));
    chart
        .draw_series(
            (0..BINS).filter(|&i| h.rejected[i] > 0).map(|i| bar(i, h.kept[i], h.kept[i] + h.rejected[i], colors::RED)),
        )
        .map_err(err)?
        .label("rejected")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colors::RED.filled()));
    chart
        .configure_series_labels()
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    Ok(())
}

impl Plot for HistogramPlot {
    fn name(&self) -> &'static str {
        "histograms"
    }

    fn caption(&self) -> String {
        "Histograms of the hand-eye residuals (the last bin holds everything beyond the 99th percentile of the kept \
         pairs)."
            .into()
    }

    fn size(&self) -> (u32, u32) {
        (1000, 420)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let root = root.titled("residual histograms", (FONT, 18)).map_err(err)?;
        let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);
        panel(&left, &self.rotation, "rotation residual (deg)")?;
        panel(&right, &self.translation, "translation residual (mm)")?;
        Ok(())
    }
}
