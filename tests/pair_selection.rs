//! With the noise estimated from the data, the final refinement's motion pairs are chosen by
//! their χ² under that noise instead of the closed form's fixed RANSAC thresholds (5 cm + 2 %).
//! On a generator unlike the pipeline's own (the study's `handheld-high-noise` cell in
//! configs/study.toml: random-walk odometry on both sides, 0.2° and 10–20 mm per step plus 3 %
//! of each step), RANSAC's fixed
//! thresholds throw away good pairs of the drifting trajectories; the selection keeps them and
//! the estimate is more accurate than with the pairs RANSAC chose (the noise estimate off).

use rigcal::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineSettings, TimeOffsetMode};
use rigcal::evaluation::CalibrationError;
use rigcal::study::generator::generate;
use rigcal::study::grid::Grid;
use std::path::Path;

#[test]
fn pairs_chosen_by_the_estimated_noise_keep_what_ransac_drops_and_do_better() {
    let grid = Grid::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/study.toml")).unwrap();
    let cell = grid.cells(false).into_iter().find(|c| c.name == "handheld-high-noise").unwrap();
    let settings = PipelineSettings {
        mode: Mode::TwoStage,
        time_offset: TimeOffsetMode::Auto { center_s: 0.0, range_s: 0.2 },
        ..PipelineSettings::default()
    };
    let ransac_only = PipelineSettings { estimate_noise: false, ..settings.clone() };
    let (mut selected_sq, mut ransac_sq) = (0.0, 0.0);
    let runs = 8;
    for seed in 0..runs {
        let g = generate(cell, seed, true);
        let r = calibrate_trajectories(&g.lidar, &g.camera, &settings, &mut |_| {}).unwrap();
        assert!(r.noise.is_some(), "seed {seed}: {:?}", r.warnings);
        // The refinement's χ² inliers are among the pairs it was given: more of them than
        // RANSAC kept means pairs RANSAC dropped were chosen again.
        assert!(r.inliers > r.ransac_inliers, "seed {seed}: {} χ² inliers, RANSAC {}", r.inliers, r.ransac_inliers);
        let plain = calibrate_trajectories(&g.lidar, &g.camera, &ransac_only, &mut |_| {}).unwrap();
        assert!(plain.inliers <= plain.ransac_inliers, "seed {seed}");
        let e = CalibrationError::between(&g.truth.extrinsic, &r.extrinsic);
        let p = CalibrationError::between(&g.truth.extrinsic, &plain.extrinsic);
        selected_sq += e.rotation_deg.powi(2);
        ransac_sq += p.rotation_deg.powi(2);
    }
    let (selected, ransac) = ((selected_sq / runs as f64).sqrt(), (ransac_sq / runs as f64).sqrt());
    // Measured: RANSAC keeps 5–10 of ~143 pairs, the selection ~143; rotation RMS 1.3° against 5.2°.
    assert!(selected < 0.5 * ransac, "rotation RMS: selected {selected:.3}°, RANSAC's pairs {ransac:.3}°");
}
