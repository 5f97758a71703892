//! The angular-speed cross-correlation curve of the first time offset, with its peak and the
//! final estimate (and its 3σ band, when estimated in the graph).

use super::{colors, err, padded_range, DrawError, Plot, FONT};
use plotters::coord::Shift;
use plotters::prelude::*;

/// The curve and the estimates.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeOffsetPlot {
    /// `(δ, correlation)`, seconds.
    pub curve: Vec<(f64, f64)>,
    /// The final `δ`, seconds.
    pub estimate_s: f64,
    /// Its σ, seconds.
    pub std_s: Option<f64>,
}

impl TimeOffsetPlot {
    /// The curve's peak `(δ, correlation)`.
    pub fn peak(&self) -> Option<(f64, f64)> {
        self.curve.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1))
    }
}

impl Plot for TimeOffsetPlot {
    fn name(&self) -> &'static str {
        "time_offset"
    }

    fn caption(&self) -> String {
        format!(
            "Cross-correlation of the angular speeds against the time offset δ (t_lidar = t_camera + δ): peak at {}; \
             final estimate {:.2} ms.",
            self.peak().map(|p| format!("{:.2} ms (correlation {:.3})", p.0 * 1e3, p.1)).unwrap_or_default(),
            self.estimate_s * 1e3
        )
    }

    fn size(&self) -> (u32, u32) {
        (900, 420)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let ms: Vec<(f64, f64)> = self.curve.iter().map(|(d, c)| (d * 1e3, *c)).collect();
        let (x0, x1) = padded_range(ms.iter().map(|p| p.0).chain([self.estimate_s * 1e3]), 0.02);
        let (y0, y1) = padded_range(ms.iter().map(|p| p.1), 0.08);
        let mut chart = ChartBuilder::on(root)
            .caption("time offset: angular-speed cross-correlation", (FONT, 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart.configure_mesh().x_desc("δ (ms)").y_desc("correlation").label_style((FONT, 13)).draw().map_err(err)?;
        if let Some(sd) = self.std_s.filter(|s| s.is_finite() && *s > 0.0) {
            let (a, b) = ((self.estimate_s - 3.0 * sd) * 1e3, (self.estimate_s + 3.0 * sd) * 1e3);
            chart
                .draw_series(std::iter::once(Rectangle::new([(a, y0), (b, y1)], colors::GREEN.mix(0.2).filled())))
                .map_err(err)?
                .label("final ±3σ")
                .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colors::GREEN.mix(0.2).filled()));
        }
        chart
            .draw_series(LineSeries::new(ms.iter().copied(), colors::BLUE.stroke_width(2)))
            .map_err(err)?
            .label("correlation")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colors::BLUE.stroke_width(2)));
        if let Some((d, c)) = self.peak() {
            chart
                .draw_series(std::iter::once(Circle::new((d * 1e3, c), 5, colors::RED.filled())))
                .map_err(err)?
                .label("peak (first value)")
                .legend(|(x, y)| Circle::new((x + 8, y), 4, colors::RED.filled()));
        }
        let e = self.estimate_s * 1e3;
        chart
            .draw_series(LineSeries::new([(e, y0), (e, y1)], colors::GREEN.stroke_width(2)))
            .map_err(err)?
            .label("final estimate")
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
}
