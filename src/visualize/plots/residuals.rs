//! The hand-eye residual of every motion pair over time (rotation in degrees, translation in
//! millimetres), one marker per pair at its mid time: kept pairs blue, pairs RANSAC rejected
//! red, pairs the χ² test of the refinement rejected purple.

use super::{colors, err, padded_range, DrawError, Plot, FONT};
use crate::calibrate::pipeline::PairResidual;
use plotters::coord::Shift;
use plotters::prelude::*;

/// The residuals to plot.
#[derive(Clone, Debug, PartialEq)]
pub struct ResidualTimePlot {
    /// Per pair, in time order.
    pub pairs: Vec<PairResidual>,
    /// Time origin (the first pair's start), seconds.
    pub t0: f64,
}

/// A kind of pair: its legend label, colour and membership test.
type Kind = (&'static str, RGBColor, fn(&PairResidual) -> bool);

/// The three kinds of pair and their colours.
pub(crate) fn kinds() -> [Kind; 3] {
    [
        ("kept", colors::BLUE, |p| p.inlier),
        ("rejected by RANSAC", colors::RED, |p| !p.ransac_inlier),
        ("rejected by the χ² test", colors::PURPLE, |p| p.ransac_inlier && !p.inlier),
    ]
}

impl ResidualTimePlot {
    /// From the pipeline's residuals.
    pub fn new(pairs: &[PairResidual]) -> Self {
        let t0 = pairs.iter().map(|p| p.t_start).fold(f64::INFINITY, f64::min);
        Self { pairs: pairs.to_vec(), t0: if t0.is_finite() { t0 } else { 0.0 } }
    }

    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        y_desc: &str,
        value: fn(&PairResidual) -> f64,
    ) -> Result<(), DrawError> {
        let mid = |p: &PairResidual| 0.5 * (p.t_start + p.t_end) - self.t0;
        let (x0, x1) = padded_range(self.pairs.iter().map(mid), 0.02);
        let (_, y1) = padded_range(self.pairs.iter().map(value).chain([0.0]), 0.08);
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(55)
            .build_cartesian_2d(x0..x1, 0.0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("time since the first pair (s)")
            .y_desc(y_desc)
            .label_style((FONT, 13))
            .draw()
            .map_err(err)?;
        for (label, colour, pick) in kinds() {
            let points: Vec<(f64, f64)> = self.pairs.iter().filter(|p| pick(p)).map(|p| (mid(p), value(p))).collect();
            let count = points.len();
            chart
                .draw_series(points.into_iter().map(|xy| Circle::new(xy, 3, colour.filled())))
                .map_err(err)?
                .label(format!("{label} ({count})"))
                .legend(move |(x, y)| Circle::new((x + 8, y), 3, colour.filled()));
        }
        chart
            .configure_series_labels()
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
        Ok(())
    }
}

impl Plot for ResidualTimePlot {
    fn name(&self) -> &'static str {
        "residuals"
    }

    fn caption(&self) -> String {
        let rejected = self.pairs.iter().filter(|p| !p.inlier).count();
        format!(
            "Hand-eye residual of each of the {} motion pairs at the estimate, over time ({rejected} rejected: red by \
             RANSAC, purple by the χ² test of the refinement).",
            self.pairs.len()
        )
    }

    fn size(&self) -> (u32, u32) {
        (1000, 560)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let root = root.titled("hand-eye residuals per motion pair", (FONT, 18)).map_err(err)?;
        let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 / 2);
        self.panel(&top, "rotation (deg)", |p| p.rotation_deg)?;
        self.panel(&bottom, "translation (mm)", |p| p.translation_m * 1e3)?;
        Ok(())
    }
}
