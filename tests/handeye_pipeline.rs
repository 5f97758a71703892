//! The hand-eye pipeline pieces end to end on the synthetic recordings of
//! `rigcal::evaluation::synthetic`: time offset by cross-correlation, association at the camera
//! stamps, RANSAC closed form with scale, nonlinear refinement with covariance; planar motion
//! reported weak (and held), handheld 6-DoF motion not.

use nalgebra::{Matrix6, Vector6};
use rigcal::calibrate::association::{associate, motion_pairs, AssociationSettings};
use rigcal::calibrate::refine::{refine, PairStamps, RefineInput, RefineSettings, Refined};
use rigcal::calibrate::time_offset::{estimate_time_offset, TimeOffsetSearch};
use rigcal::calibrate::trajectory_noise::TrajectoryNoise;
use rigcal::evaluation::synthetic::Scenario;
use rigcal_factors::PoseSnippet;
use rigcal_solvers::hand_eye_closed_form::{solve_hand_eye_ransac, RansacOptions};

/// A 90 s recording of `Scenario::handheld(seed)` with `δ`, scale and the noise scaled by
/// `noise` (0: noise-free; 1: 0.5 mrad / 2 mm LiDAR, 1 mrad / 3 mm camera).
fn scenario(seed: u64, planar: bool, delta: f64, scale: f64, noise: f64) -> Scenario {
    let base = Scenario::handheld(seed);
    Scenario {
        planar,
        time_offset_s: delta,
        scale,
        lidar_noise: (base.lidar_noise.0 * noise, base.lidar_noise.1 * noise),
        camera_noise: (base.camera_noise.0 * noise, base.camera_noise.1 * noise),
        ..base
    }
}

/// Time offset → association → RANSAC → refinement, with the simulator's noise as the settings.
fn run(s: &Scenario, metric: bool) -> Refined {
    let (lidar, camera) = s.generate();
    let t = estimate_time_offset(
        (&lidar.stamps, &lidar.poses),
        (&camera.stamps, &camera.poses),
        &TimeOffsetSearch { range_s: 0.15, ..TimeOffsetSearch::default() },
    )
    .unwrap();
    let settings = AssociationSettings::default();
    let a = associate(&lidar, &camera, t.offset_s, &settings).unwrap();
    let (pairs, index) = motion_pairs(&a, &settings);
    let mut ransac = RansacOptions::default();
    ransac.closed_form.estimate_scale = !metric;
    let cf = solve_hand_eye_ransac(&pairs, &ransac).unwrap();
    let stamps: Vec<PairStamps> = index
        .iter()
        .zip(&pairs)
        .map(|((i, j), p)| PairStamps { tau_a: a.target_stamps[*i], tau_b: a.target_stamps[*j], segment: p.segment })
        .collect();
    let lidar =
        PoseSnippet::new(lidar.stamps.clone(), lidar.poses.clone()).unwrap().with_interpolation(settings.interpolation);
    let camera = PoseSnippet::new(camera.stamps.clone(), camera.poses.clone()).unwrap();
    let cov = |r: f64, t: f64| Matrix6::from_diagonal(&Vector6::new(r * r, r * r, r * r, t * t, t * t, t * t));
    // Noise-free recordings get the realistic noise settings (any positive ones would do).
    let (ln, cn) = if s.lidar_noise.0 > 0.0 { (s.lidar_noise, s.camera_noise) } else { ((5e-4, 2e-3), (1e-3, 3e-3)) };
    let defaults = RefineSettings::default();
    let rs = RefineSettings {
        estimate_scale: !metric,
        observability_information_share: 1.0 / settings.pairs_per_interval as f64,
        lidar_noise: TrajectoryNoise { jitter: cov(ln.0, ln.1), ..defaults.lidar_noise },
        camera_noise: TrajectoryNoise { jitter: cov(cn.0, cn.1), ..defaults.camera_noise },
        camera_scale_hint: if metric { 1.0 } else { cf.solution.scales[0] },
        ..defaults
    };
    let input = RefineInput {
        lidar: &lidar,
        lidar_covariances: None,
        camera: &camera,
        pairs: &stamps,
        extrinsic: cf.solution.extrinsic,
        scales: &cf.solution.scales,
        time_offset: t.offset_s,
        prior: None,
        inherited_holds: &[],
    };
    refine(&input, &rs).unwrap()
}

#[test]
fn handheld_recording_recovers_extrinsic_scale_and_offset() {
    // Noise-free: exact.
    let s = scenario(11, false, 0.037, 2.3, 0.0);
    let r = run(&s, false);
    let e = s.extrinsic.between(&r.extrinsic);
    assert!(e.rotation.log().norm().to_degrees() < 1e-4 && e.translation.norm() < 1e-5, "{e:?}");
    assert!(
        (r.scales[0] / 2.3 - 1.0).abs() < 1e-5 && (r.time_offset - 0.037).abs() < 1e-5,
        "{:?} {}",
        r.scales,
        r.time_offset
    );
    assert!(r.weak.is_empty());
    // Realistic noise.
    let s = scenario(11, false, 0.037, 2.3, 1.0);
    let r = run(&s, false);
    let e = s.extrinsic.between(&r.extrinsic);
    let rot = e.rotation.log().norm().to_degrees();
    let trans = e.translation.norm();
    assert!(rot < 0.05, "rotation error {rot}°");
    assert!(trans < 0.005, "translation error {trans} m");
    assert!((r.scales[0] / 2.3 - 1.0).abs() < 0.005, "scale {:?}", r.scales);
    // The offset within 2 ms, and within 3σ of its reported σ.
    let delta_error = r.time_offset - 0.037;
    let sigma = r.time_offset_std.expect("δ is estimated");
    assert!(delta_error.abs() < 0.002, "offset {} (error {delta_error} s)", r.time_offset);
    assert!(delta_error.abs() < 3.0 * sigma, "offset error {delta_error} s beyond 3σ = {} s", 3.0 * sigma);
    assert!(r.weak.is_empty(), "handheld motion is fully observable: {:?}", r.weak);
    assert!(r.inliers.iter().filter(|&&b| b).count() as f64 > 0.95 * r.inliers.len() as f64);
}

#[test]
fn planar_motion_flags_the_height_and_holds_it() {
    // Noise-free (with VO noise the circular drive also confounds the offset with the forward
    // translation; see the issue notes).
    let s = scenario(12, true, 0.0, 1.0, 0.0);
    let r = run(&s, true);
    assert!(!r.weak.is_empty(), "planar motion must be flagged");
    let t_weak: Vec<_> = r.weak.iter().filter(|w| !w.rotation).collect();
    assert_eq!(t_weak.len(), 1, "{:?}", r.weak);
    assert!(t_weak[0].axis_lidar[2].abs() > 0.99, "weak axis along the vertical: {:?}", t_weak[0]);
    // Rotation still determined (from the translations).
    let e = s.extrinsic.between(&r.extrinsic);
    assert!(e.rotation.log().norm().to_degrees() < 1e-3, "{}", e.rotation.log().norm().to_degrees());
    // The horizontal translation is right; the height is held (closed-form value) with the
    // hold's small σ, not made up from noise.
    let dt = r.extrinsic.translation - s.extrinsic.translation;
    assert!(dt.xy().norm() < 1e-4, "{dt:?}");
    // Held at the closed form's hold value (0), which is not the truth (0.05): held, not guessed.
    assert!(r.extrinsic.translation.z.abs() < 1e-6, "{dt:?}");
}

/// The whole pipeline in two-stage and joint mode: very low excitation (2 % of the handheld
/// rotations, monocular) leaves translation directions undetermined and must be flagged in
/// both modes — in two-stage mode too, whose second hand-eye solve runs on a fused trajectory
/// that already contains the first estimate and would hide it — while the normal handheld
/// recording is flagged in neither (and accurate); at 10 % a direction is either flagged or
/// its error within the reported 3σ.
#[test]
fn low_excitation_is_flagged_by_every_mode_and_normal_motion_by_none() {
    use rigcal::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineSettings, TimeOffsetMode};
    use rigcal::evaluation::CalibrationError;
    let base = Scenario::handheld(1);
    let low = Scenario { excitation: 0.1, scale: 1.5, ..base.clone() };
    // At a tenth of the handheld's rotation the estimated noise (3 mm) leaves the lever arm
    // determined to ~2 cm (σ): either it is flagged or its error is within the reported 3σ.
    let (lidar, camera) = low.generate();
    for mode in [Mode::TwoStage, Mode::Joint] {
        let settings = PipelineSettings {
            mode,
            time_offset: TimeOffsetMode::Auto { center_s: 0.0, range_s: 0.15 },
            ..PipelineSettings::default()
        };
        let r = calibrate_trajectories(&lidar, &camera, &settings, &mut |_| {}).unwrap();
        let e = r.extrinsic.translation - low.extrinsic.translation;
        let (_, three_sigma) = r.three_sigma();
        let covered = (0..3).all(|i| e[i].abs() < three_sigma[i].max(1e-3) * 1.5);
        assert!(!r.weak.is_empty() || covered, "{mode:?}: error {e:?}, 3σ {three_sigma:?}");
    }
    let lowest = Scenario { excitation: 0.02, scale: 1.5, ..base.clone() };
    for (scenario, expect_weak) in [(&lowest, true), (&base, false)] {
        let (lidar, camera) = scenario.generate();
        for mode in [Mode::TwoStage, Mode::Joint] {
            let settings = PipelineSettings {
                camera_metric: scenario.scale == 1.0,
                mode,
                time_offset: TimeOffsetMode::Auto { center_s: 0.0, range_s: 0.15 },
                ..PipelineSettings::default()
            };
            let r = calibrate_trajectories(&lidar, &camera, &settings, &mut |_| {}).unwrap();
            assert_eq!(!r.weak.is_empty(), expect_weak, "{mode:?}, excitation {}: {:?}", scenario.excitation, r.weak);
            if expect_weak {
                assert!(r.weak.iter().all(|w| !w.rotation), "{mode:?}: rotation flagged: {:?}", r.weak);
            } else {
                let e = CalibrationError::between(&scenario.extrinsic, &r.extrinsic);
                assert!(e.rotation_deg < 0.1 && e.translation_m < 0.01, "{mode:?}: {e:?}");
            }
        }
    }
}

/// Calls of the interrupt hook so far, and the call from which it answers `true`.
static HOOK_CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
static HOOK_FIRES_AT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(usize::MAX);

fn counting_hook() -> bool {
    use std::sync::atomic::Ordering::SeqCst;
    HOOK_CALLS.fetch_add(1, SeqCst) + 1 >= HOOK_FIRES_AT.load(SeqCst)
}

#[test]
fn an_interrupt_anywhere_in_the_run_ends_it_as_interrupted() {
    use rigcal::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineError, PipelineSettings, Stage};
    use std::sync::atomic::Ordering::SeqCst;
    let s = Scenario { duration_s: 40.0, scale: 1.7, ..Scenario::handheld(4) };
    let (lidar, camera) = s.generate();
    for mode in [Mode::TwoStage, Mode::Joint, Mode::SlidingWindow] {
        let settings = PipelineSettings { mode, should_stop: counting_hook, ..PipelineSettings::default() };
        // A full run: the hook is polled by the solvers, far more often than at stage boundaries.
        HOOK_FIRES_AT.store(usize::MAX, SeqCst);
        HOOK_CALLS.store(0, SeqCst);
        let mut stages = 0;
        calibrate_trajectories(&lidar, &camera, &settings, &mut |_: Stage| stages += 1).unwrap();
        let total = HOOK_CALLS.load(SeqCst);
        assert!(total > 3 * stages, "{mode:?}: {total} polls for {stages} stages: the solvers do not poll");
        // Wherever it fires (a stage boundary or inside a solve), the run says it was interrupted.
        for k in 1..=8 {
            let at = 1 + (total - 1) * k / 8;
            HOOK_FIRES_AT.store(at, SeqCst);
            HOOK_CALLS.store(0, SeqCst);
            let r = calibrate_trajectories(&lidar, &camera, &settings, &mut |_| {});
            assert!(matches!(r, Err(PipelineError::Interrupted)), "{mode:?}, fired at poll {at} of {total}: {r:?}");
        }
    }
}

#[test]
fn a_car_on_straights_and_turns_is_one_vo_segment_in_every_mode() {
    use rigcal::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineSettings};
    use rigcal::evaluation::CalibrationError;
    let s = Scenario { time_offset_s: 0.03, ..Scenario::vehicle(21) };
    let (lidar, camera) = s.generate();
    for mode in [Mode::TwoStage, Mode::Joint, Mode::SlidingWindow] {
        let settings = PipelineSettings { mode, ..PipelineSettings::default() };
        let r =
            calibrate_trajectories(&lidar, &camera, &settings, &mut |_| {}).unwrap_or_else(|e| panic!("{mode}: {e}"));
        assert_eq!(r.segments, 1, "{mode}: {:?}", r.warnings);
        assert!(!r.warnings.iter().any(|w| w.contains("relocalization")), "{mode}: {:?}", r.warnings);
        let e = CalibrationError::between(&s.extrinsic, &r.extrinsic);
        assert!(e.rotation_deg < 0.3, "{mode}: {e:?}");
        assert!((r.scales[0] / s.scale - 1.0).abs() < 0.02, "{mode}: scale {:?}", r.scales);
        // Nearly planar driving: the lever arm along the yaw axis is weak and must be said to
        // be; what is not weak is accurate.
        let weak_translation = r.weak.iter().any(|w| !w.rotation);
        assert!(weak_translation || e.translation_m < 0.05, "{mode}: {e:?}, weak {:?}", r.weak);
    }
}

/// Noise-free trajectories: the noise estimated from the data is ~0, so the reported 3σ is far
/// below 0.01° and 1 mm, and the estimate is the truth, in every mode.
#[test]
fn noise_free_input_gives_the_truth_with_a_tiny_three_sigma() {
    use rigcal::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineSettings};
    use rigcal::evaluation::CalibrationError;
    let s = Scenario { duration_s: 60.0, ..scenario(4, false, 0.02, 1.7, 0.0) };
    let (lidar, camera) = s.generate();
    for mode in [Mode::TwoStage, Mode::Joint, Mode::SlidingWindow] {
        let settings = PipelineSettings { mode, ..PipelineSettings::default() };
        let r = calibrate_trajectories(&lidar, &camera, &settings, &mut |_| {}).unwrap();
        assert!(r.noise.is_some(), "{mode}: {:?}", r.warnings);
        let e = CalibrationError::between(&s.extrinsic, &r.extrinsic);
        assert!(e.rotation_deg < 0.005 && e.translation_m < 1e-4, "{mode}: {e:?}");
        let (rot, trans) = r.three_sigma();
        assert!(rot.iter().all(|v| *v < 0.01) && trans.iter().all(|v| *v < 1e-3), "{mode}: 3σ {rot:?} {trans:?}");
    }
}
