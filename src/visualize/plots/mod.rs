//! The calibration report's plots, each drawn once through [`plotters`] onto any backend and
//! rendered as SVG (inlined in `report.html`) and PNG (beside it).
//!
//! * [`trajectories`]: the LiDAR trajectory and the camera trajectory before and after the
//!   alignment (scaled, mapped through the extrinsic), top view, as Zhang et al.'s Fig. 4.
//! * [`residuals`]: the hand-eye residual of every motion pair over time, rejected pairs
//!   marked.
//! * [`histogram`]: histograms of those residuals, kept and rejected pairs stacked.
//! * [`sigma`]: 3σ per axis of the extrinsic (and the error against the truth, when known).
//! * [`time_offset`]: the angular-speed cross-correlation curve with the estimated offset.
//! * [`information`]: the information eigenvalues of the extrinsic with the weak threshold.
//!
//! Text is drawn with DejaVu Sans embedded in the binary ([`register_font`]): no system font
//! library is used. Colours are fixed ([`colors`]), so that a test can count a series' markers
//! in the SVG by colour.

pub mod histogram;
pub mod information;
pub mod residuals;
pub mod sigma;
pub mod time_offset;
pub mod trajectories;

use image::RgbImage;
use plotters::coord::Shift;
use plotters::prelude::*;

pub use histogram::HistogramPlot;
pub use information::InformationPlot;
pub use residuals::ResidualTimePlot;
pub use sigma::SigmaPlot;
pub use time_offset::TimeOffsetPlot;
pub use trajectories::TrajectoryPlot;

/// The font family name the plots use.
pub const FONT: &str = "sans-serif";

/// The plots' colours (`#rrggbb` in the SVG).
pub mod colors {
    use plotters::style::RGBColor;
    /// LiDAR trajectory, kept pairs, rotation bars.
    pub const BLUE: RGBColor = RGBColor(0x1f, 0x77, 0xb4);
    /// Camera trajectory, translation bars.
    pub const ORANGE: RGBColor = RGBColor(0xff, 0x7f, 0x0e);
    /// Pairs rejected by RANSAC, weak directions.
    pub const RED: RGBColor = RGBColor(0xd6, 0x27, 0x28);
    /// Pairs rejected by the χ² test of the refinement.
    pub const PURPLE: RGBColor = RGBColor(0x94, 0x67, 0xbd);
    /// Errors against the truth, thresholds.
    pub const GREEN: RGBColor = RGBColor(0x2c, 0xa0, 0x2c);
    /// Reference lines.
    pub const GREY: RGBColor = RGBColor(0x7f, 0x7f, 0x7f);

    /// The SVG spelling of a colour (`#rrggbb`, upper case as plotters writes it).
    pub fn svg(c: RGBColor) -> String {
        format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
    }
}

/// Drawing a plot failed.
#[derive(Debug, thiserror::Error)]
#[error("plot `{plot}`: {message}")]
pub struct PlotError {
    /// The plot.
    pub plot: &'static str,
    /// What went wrong.
    pub message: String,
}

/// A plot: its name (file stem), title, size, and how it is drawn.
pub trait Plot {
    /// File stem (`trajectories` → `plot_trajectories.svg`).
    fn name(&self) -> &'static str;
    /// A one-line caption for the report.
    fn caption(&self) -> String;
    /// Size in pixels.
    fn size(&self) -> (u32, u32) {
        (900, 480)
    }
    /// Draws onto `root`.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), DrawError>;
}

/// Drawing onto a backend failed: the plotters error's message.
#[derive(Clone, Debug, thiserror::Error)]
#[error("{0}")]
pub struct DrawError(pub String);

/// Maps a plotters error to a [`DrawError`].
pub(crate) fn err<E: std::fmt::Display>(e: E) -> DrawError {
    DrawError(e.to_string())
}

/// Registers the embedded DejaVu Sans as [`FONT`] (once; later calls do nothing).
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The embedded font is a valid TTF: registering it cannot fail.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold());
    });
}

/// A rendered plot.
#[derive(Clone, Debug)]
pub struct Figure {
    /// File stem.
    pub name: &'static str,
    /// Caption.
    pub caption: String,
    /// The SVG document.
    pub svg: String,
    /// The PNG bytes.
    pub png: Vec<u8>,
}

/// The plot as an SVG document.
pub fn render_svg(plot: &impl Plot) -> Result<String, PlotError> {
    register_font();
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, plot.size()).into_drawing_area();
        let e = |message: String| PlotError { plot: plot.name(), message };
        root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
        plot.draw(&root).map_err(|x| e(x.0))?;
        root.present().map_err(|x| PlotError { plot: plot.name(), message: x.to_string() })?;
    }
    Ok(s)
}

/// The plot as a PNG image.
pub fn render_png(plot: &impl Plot) -> Result<Vec<u8>, PlotError> {
    register_font();
    let (w, h) = plot.size();
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let e = |message: String| PlotError { plot: plot.name(), message };
        root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
        plot.draw(&root).map_err(|x| e(x.0))?;
        root.present().map_err(|x| PlotError { plot: plot.name(), message: x.to_string() })?;
    }
    let image = RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| PlotError { plot: plot.name(), message: "bitmap buffer size".into() })?;
    super::encode_png(&image).map_err(|x| PlotError { plot: plot.name(), message: x.to_string() })
}

/// The plot as SVG and PNG.
pub fn render(plot: &impl Plot) -> Result<Figure, PlotError> {
    Ok(Figure { name: plot.name(), caption: plot.caption(), svg: render_svg(plot)?, png: render_png(plot)? })
}

/// `[lo, hi]` of `values` widened by `margin` of its span (a unit span around a constant).
pub(crate) fn padded_range(values: impl IntoIterator<Item = f64>, margin: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.into_iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(1.0) {
        return (lo - 0.5 * lo.abs().max(1.0), hi + 0.5 * hi.abs().max(1.0));
    }
    (lo - margin * span, hi + margin * span)
}
