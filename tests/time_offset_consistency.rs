//! Whether the data determine the time offset (`rigcal::calibrate::time_offset_consistency`):
//! the split-half test passes on a normal recording, fails (and widens δ's σ so that it covers
//! the truth) when the camera clock jumps halfway through, and the joint problem's δ is held at
//! the refinement's when the two disagree (planar motion).

use rigcal::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineSettings, TimeOffsetMode};
use rigcal::evaluation::synthetic::Scenario;

fn settings(mode: Mode) -> PipelineSettings {
    PipelineSettings {
        camera_metric: true,
        mode,
        time_offset: TimeOffsetMode::Auto { center_s: 0.0, range_s: 0.15 },
        ..PipelineSettings::default()
    }
}

#[test]
fn a_normal_recording_passes_the_split_half_test() {
    for seed in [1, 2] {
        let s = Scenario { time_offset_s: 0.03, ..Scenario::handheld(seed) };
        let (lidar, camera) = s.generate();
        let r = calibrate_trajectories(&lidar, &camera, &settings(Mode::TwoStage), &mut |_| {}).unwrap();
        let c = r.time_offset_consistency.expect("a 90 s recording has enough pairs for the test");
        assert!(c.consistent(), "seed {seed}: {c:?}");
        let std = r.time_offset_std.unwrap();
        assert!((r.time_offset - 0.03).abs() < 3.0 * std, "seed {seed}: δ {} ± {std}", r.time_offset);
        assert!(std < 0.003, "seed {seed}: σ {std} widened without cause");
        assert!(!r.warnings.iter().any(|w| w.contains("time offset")), "seed {seed}: {:?}", r.warnings);
        let out = r.to_output("lidar", "camera");
        assert!(out.observability.time_offset.as_ref().is_some_and(|t| t.consistent));
    }
}

#[test]
fn a_camera_clock_jump_fails_the_test_and_widens_the_sigma() {
    // The camera clock jumps 40 ms forward at 45 s: δ is 0 before, −40 ms after. No single δ
    // is right; the one reported must say so.
    let s = Scenario::handheld(3);
    let (lidar, mut camera) = s.generate();
    for t in camera.stamps.iter_mut().filter(|t| **t > 45.0) {
        *t += 0.04;
    }
    for mode in [Mode::TwoStage, Mode::Joint] {
        let r = calibrate_trajectories(&lidar, &camera, &settings(mode), &mut |_| {}).unwrap();
        let c = r.time_offset_consistency.expect("test made");
        assert!(!c.halves_agree(), "{mode}: {c:?}");
        assert!(c.first_s.abs() < 0.01 && (c.second_s + 0.04).abs() < 0.01, "{mode}: halves {c:?}");
        let std = r.time_offset_std.unwrap();
        // Both true offsets within 1.5 σ of the reported one.
        for truth in [0.0, -0.04] {
            assert!((r.time_offset - truth).abs() < 1.5 * std, "{mode}: δ {} ± {std} vs {truth}", r.time_offset);
        }
        assert!(
            r.warnings.iter().any(|w| w.contains("time offset is not consistently determined")),
            "{:?}",
            r.warnings
        );
        let out = r.to_output("lidar", "camera");
        let t = out.observability.time_offset.expect("in the output");
        assert!(!t.consistent && t.disagreement_sigma > t.threshold_sigma, "{t:?}");
        assert_eq!(out.time_offset_std_s, Some(std));
    }
}

#[test]
fn a_joint_time_offset_that_disagrees_with_the_refinement_is_held_at_it() {
    // Ground robot: δ trades against the lever arm along the direction of travel, and the joint
    // problem's δ leaves the refinement's (which the split halves confirm) by tens of ms.
    let s = Scenario { planar: true, ..Scenario::handheld(1) };
    let (lidar, camera) = s.generate();
    let two_stage = calibrate_trajectories(&lidar, &camera, &settings(Mode::TwoStage), &mut |_| {}).unwrap();
    for mode in [Mode::Joint, Mode::SlidingWindow] {
        let r = calibrate_trajectories(&lidar, &camera, &settings(mode), &mut |_| {}).unwrap();
        let c = r.time_offset_consistency.expect("test made");
        assert!(c.halves_agree(), "{mode}: {c:?}");
        let (d_r, s_r, d_free) = c.stages.expect("the joint δ disagrees on this recording");
        assert!((d_free - d_r).abs() > 3.0 * s_r, "{mode}: {c:?}");
        assert_eq!(r.time_offset, two_stage.time_offset, "{mode}: δ held at the refinement's");
        assert!(r.time_offset.abs() < 0.005, "{mode}: δ {}", r.time_offset);
        assert!(r.time_offset_std.unwrap() >= (d_free - d_r).abs(), "{mode}: σ not widened");
        assert!(r.warnings.iter().any(|w| w.contains("not determined by the")), "{mode}: {:?}", r.warnings);
        // With δ held, the observable (horizontal) lever arm is back within a few mm.
        let e = r.extrinsic.translation - s.extrinsic.translation;
        assert!(e.xy().norm() < 0.005, "{mode}: horizontal error {:.1} mm", 1e3 * e.xy().norm());
    }
}
