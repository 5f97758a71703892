//! The report's plots on synthetic data: each series has its expected markers (counted in the
//! SVG by colour), the histograms hold every pair once, and the PNGs decode at the plot's size.

use rigcal::calibrate::pipeline::PairResidual;
use rigcal::visualize::plots::{
    colors, render, render_svg, HistogramPlot, InformationPlot, Plot, ResidualTimePlot, TimeOffsetPlot,
};

fn count_filled(svg: &str, tag: &str, colour: plotters::style::RGBColor) -> usize {
    let fill = format!("fill=\"{}\"", colors::svg(colour));
    svg.split(&format!("<{tag} ")).skip(1).filter(|e| e.split('>').next().unwrap_or("").contains(&fill)).count()
}

/// 20 pairs: 3 rejected by RANSAC (5, 11, 17), 2 by the χ² test (2, 8); larger residuals for
/// the rejected.
fn pairs() -> Vec<PairResidual> {
    (0..20)
        .map(|i| {
            let ransac_inlier = !matches!(i, 5 | 11 | 17);
            let inlier = ransac_inlier && !matches!(i, 2 | 8);
            let bad = if inlier { 1.0 } else { 6.0 };
            PairResidual {
                t_start: 100.0 + i as f64,
                t_end: 101.0 + i as f64,
                rotation_deg: bad * (0.05 + 0.01 * (i % 7) as f64),
                translation_m: bad * (0.005 + 0.001 * (i % 5) as f64),
                ransac_inlier,
                inlier,
            }
        })
        .collect()
}

#[test]
fn the_residual_plot_marks_every_pair_by_its_verdict() {
    let plot = ResidualTimePlot::new(&pairs());
    let svg = render_svg(&plot).unwrap();
    // Two panels, one marker per pair each, plus one legend marker per series and panel.
    assert_eq!(count_filled(&svg, "circle", colors::BLUE), 2 * 15 + 2);
    assert_eq!(count_filled(&svg, "circle", colors::RED), 2 * 3 + 2);
    assert_eq!(count_filled(&svg, "circle", colors::PURPLE), 2 * 2 + 2);
    assert!(svg.contains("rejected by RANSAC (3)") && svg.contains("kept (15)"));
    let fig = render(&plot).unwrap();
    let png = image::load_from_memory(&fig.png).unwrap();
    assert_eq!((png.width(), png.height()), plot.size());
}

#[test]
fn the_histograms_hold_every_pair_once() {
    let plot = HistogramPlot::new(&pairs());
    for h in [&plot.rotation, &plot.translation] {
        assert_eq!(h.kept.iter().sum::<usize>(), 15);
        assert_eq!(h.rejected.iter().sum::<usize>(), 5);
        assert!(h.width > 0.0);
    }
    // The rejected pairs' residuals are beyond every kept one: in the last bins.
    let first_rejected = plot.rotation.rejected.iter().position(|&n| n > 0).unwrap();
    let last_kept = plot.rotation.kept.iter().rposition(|&n| n > 0).unwrap();
    assert!(first_rejected >= last_kept, "{plot:?}");
    let svg = render_svg(&plot).unwrap();
    let bars = |c| count_filled(&svg, "rect", c);
    let nonzero = |v: &[usize]| v.iter().filter(|&&n| n > 0).count();
    // One bar per non-empty bin (+ one legend swatch per series and panel).
    assert_eq!(bars(colors::BLUE), nonzero(&plot.rotation.kept) + nonzero(&plot.translation.kept) + 2);
    assert_eq!(bars(colors::RED), nonzero(&plot.rotation.rejected) + nonzero(&plot.translation.rejected) + 2);
}

#[test]
fn weak_eigenvalues_are_red_and_the_peak_is_marked() {
    let plot =
        InformationPlot { rotation: [1e6, 2e6, 3e6], translation: [0.5, 4e4, 5e4], threshold: 1e-3, weak: (0, 1) };
    let svg = render_svg(&plot).unwrap();
    // Rotation: three blue bars; translation: one red (weak), two orange; plus the legends.
    assert_eq!(count_filled(&svg, "rect", colors::BLUE), 3 + 1);
    assert_eq!(count_filled(&svg, "rect", colors::RED), 1);
    assert_eq!(count_filled(&svg, "rect", colors::ORANGE), 2 + 1);

    let curve: Vec<(f64, f64)> =
        (-20..=20).map(|j| (j as f64 * 0.01, 1.0 - (j as f64 * 0.01 - 0.03).powi(2))).collect();
    let plot = TimeOffsetPlot { curve, estimate_s: 0.031, std_s: Some(0.001) };
    assert!((plot.peak().unwrap().0 - 0.03).abs() < 1e-9);
    let svg = render_svg(&plot).unwrap();
    assert_eq!(count_filled(&svg, "circle", colors::RED), 1 + 1, "the peak and its legend marker");
    assert!(plot.caption().contains("30.00 ms") && plot.caption().contains("31.00 ms"));
}
