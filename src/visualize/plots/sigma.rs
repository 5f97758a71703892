//! 3σ per axis of the extrinsic (rotation in degrees, translation in millimetres, camera-frame
//! axes of the right perturbation `[ω; v]`), with the per-axis error against the truth as green
//! markers when the recording has one: a sound estimate has its errors inside the bars.

use super::{colors, err, DrawError, Plot, FONT};
use plotters::coord::Shift;
use plotters::prelude::*;

/// The bars and the optional truth errors.
#[derive(Clone, Debug, PartialEq)]
pub struct SigmaPlot {
    /// 3σ rotation per axis, degrees.
    pub rotation_deg: [f64; 3],
    /// 3σ translation per axis, millimetres.
    pub translation_mm: [f64; 3],
    /// `|Log(X̂⁻¹ X_true)|` per axis (degrees, millimetres), when the truth is known.
    pub truth_error: Option<([f64; 3], [f64; 3])>,
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    bars: &[f64; 3],
    error: Option<&[f64; 3]>,
    names: [&str; 3],
    y_desc: &str,
    colour: RGBColor,
) -> Result<(), DrawError> {
    let top = bars.iter().chain(error.into_iter().flatten()).copied().filter(|v| v.is_finite()).fold(0.0, f64::max);
    let top = if top > 0.0 { top * 1.15 } else { 1.0 };
    let mut chart = ChartBuilder::on(area)
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(55)
        .build_cartesian_2d(-0.5..2.5, 0.0..top)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(3)
        .x_label_formatter(&|x: &f64| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && (0.0..=2.0).contains(&i) {
                names[i as usize].to_string()
            } else {
                String::new()
            }
        })
        .y_desc(y_desc)
        .label_style((FONT, 13))
        .draw()
        .map_err(err)?;
    chart
        .draw_series(
            bars.iter()
                .enumerate()
                .map(|(i, &v)| Rectangle::new([(i as f64 - 0.3, 0.0), (i as f64 + 0.3, v.max(0.0))], colour.filled())),
        )
        .map_err(err)?
        .label("3σ")
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled()));
    if let Some(e) = error {
        chart
            .draw_series(e.iter().enumerate().map(|(i, &v)| {
                EmptyElement::at((i as f64, v)) + TriangleMarker::new((0, 0), 7, colors::GREEN.filled())
            }))
            .map_err(err)?
            .label("|error| against the truth")
            .legend(|(x, y)| TriangleMarker::new((x + 6, y), 6, colors::GREEN.filled()));
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    Ok(())
}

impl Plot for SigmaPlot {
    fn name(&self) -> &'static str {
        "sigma"
    }

    fn caption(&self) -> String {
        format!(
            "3σ per axis of the extrinsic (right perturbation [ω; v], camera-frame axes){}.",
            if self.truth_error.is_some() { ", with the per-axis error against the truth" } else { "" }
        )
    }

    fn size(&self) -> (u32, u32) {
        (900, 400)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError> {
        let root = root.titled("extrinsic uncertainty (3σ per axis)", (FONT, 18)).map_err(err)?;
        let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);
        let e = self.truth_error.as_ref();
        panel(&left, &self.rotation_deg, e.map(|e| &e.0), ["ω_x", "ω_y", "ω_z"], "rotation (deg)", colors::BLUE)?;
        panel(
            &right,
            &self.translation_mm,
            e.map(|e| &e.1),
            ["v_x", "v_y", "v_z"],
            "translation (mm)",
            colors::ORANGE,
        )?;
        Ok(())
    }
}
