//! The information eigenvalues of the extrinsic (rotation block in rad⁻², translation block in
//! m⁻², each conditioned on the other), log scale, with the relative weak threshold
//! (`observability_threshold` × the block's largest): bars under the line, red, are weak
//! directions, held and reported.

use super::{colors, err, DrawError, Plot, FONT};
use plotters::coord::Shift;
use plotters::prelude::*;

/// The eigenvalues and the threshold.
#[derive(Clone, Debug, PartialEq)]
pub struct InformationPlot {
    /// Rotation block eigenvalues.
    pub rotation: [f64; 3],
    /// Translation block eigenvalues.
    pub translation: [f64; 3],
    /// Relative threshold.
    pub threshold: f64,
    /// Weak rotation / translation directions reported.
    pub weak: (usize, usize),
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    values: &[f64; 3],
    threshold: f64,
    weak: usize,
    y_desc: &str,
    colour: RGBColor,
) -> Result<(), DrawError> {
    let mut sorted: Vec<f64> = values.iter().map(|v| v.max(1e-300)).collect();
    sorted.sort_by(f64::total_cmp);
    let max = sorted.last().copied().unwrap_or(1.0).max(1e-300);
    let line = threshold * max;
    let lo = sorted.first().copied().unwrap_or(1.0).min(line).max(1e-300) / 10.0;
    let hi = max * 10.0;
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(65)
        .build_cartesian_2d(-0.5..2.5, (lo..hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(3)
        .x_label_formatter(&|x: &f64| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && (0.0..=2.0).contains(&i) {
                format!("λ{}", i as usize + 1)
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|y| format!("{y:.0e}"))
        .y_desc(y_desc)
        .label_style((FONT, 13))
        .draw()
        .map_err(err)?;
    // Smallest first: the weakest `weak` bars are the reported weak directions.
    chart
        .draw_series(sorted.iter().enumerate().map(|(i, &v)| {
            let c = if i < weak || v < line { colors::RED } else { colour };
            Rectangle::new([(i as f64 - 0.3, lo), (i as f64 + 0.3, v)], c.filled())
        }))
        .map_err(err)?
        .label("eigenvalue")
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled()));
    chart
        .draw_series(LineSeries::new([(-0.5, line), (2.5, line)], colors::GREEN.stroke_width(2)))
        .map_err(err)?
        .label(format!("weak threshold ({threshold:.0e} × largest)"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colors::GREEN.stroke_width(2)));
    chart
        .configure_series_labels()
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(err)?;
    Ok(())
}

impl Plot for InformationPlot {
    fn name(&self) -> &'static str {
        "information"
    }

    fn caption(&self) -> String {
        format!(
            "Information eigenvalues of the extrinsic (log scale) with the weak threshold; {} weak rotation and {} \
             weak translation direction(s) (red).",
            self.weak.0, self.weak.1
        )
    }

    fn size(&self) -> (u32, u32) {
        (900, 400)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let root = root.titled("observability: information eigenvalues", (FONT, 18)).map_err(err)?;
        let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);
        panel(&left, &self.rotation, self.threshold, self.weak.0, "rotation (rad⁻²)", colors::BLUE)?;
        panel(&right, &self.translation, self.threshold, self.weak.1, "translation (m⁻²)", colors::ORANGE)?;
        Ok(())
    }
}
