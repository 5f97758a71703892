//! Sliding-window calibration (`rigcal::calibrate::sliding_window`) on the synthetic handheld
//! recordings: exact on noise-free data, converging as data arrives with realistic noise
//! (error and σ shrink, the error stays within the reported σ), consistent with the batch
//! solution when the window covers everything, and clear errors for bad settings.

use nalgebra::{Matrix6, Vector3, Vector6};
use rigcal::calibrate::sliding_window::{
    sliding_window_calibration, SlidingWindowError, SlidingWindowOptions, WindowUpdate,
};
use rigcal::evaluation::synthetic::Scenario;
use rigcal_engine::SE3;
use rigcal_factors::vo_between::SpeedDependentNoise;
use rigcal_io::Trajectory;

/// Options matched to the simulator's noise (per-pose white VO noise 1 mrad / 3 mm, so a
/// key-frame step has √2 of it; `(v + λ)/k = 1` at the walking speed of 1.2 m/s; LiDAR
/// 0.5 mrad / 2 mm per pose).
fn options() -> SlidingWindowOptions {
    let s2 = std::f64::consts::SQRT_2;
    let vo = SpeedDependentNoise::from_std_devs(
        [1e-3 * s2, 1e-3 * s2, 1e-3 * s2, 3e-3 * s2, 3e-3 * s2, 3e-3 * s2],
        1.0,
        2.2,
    )
    .unwrap();
    let (r, t) = (0.5e-3f64, 2e-3f64);
    let lidar = Matrix6::from_diagonal(&Vector6::new(r * r, r * r, r * r, t * t, t * t, t * t));
    let mut o = SlidingWindowOptions::new(vo, lidar);
    o.window_s = 10.0;
    o.step_s = 5.0;
    o
}

/// `X · Exp([ω; v])` with a rotation of `deg` degrees and a translation of `m` metres.
fn perturbed(x: &SE3, deg: f64, m: f64) -> SE3 {
    let w = Vector3::new(1.0, -2.0, 0.5).normalize() * deg.to_radians();
    let v = Vector3::new(-0.3, 0.4, 1.0).normalize() * m;
    x.compose(&SE3::exp(&Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)))
}

/// Rotation (degrees) and translation (m) error of `est` against `truth`.
fn errors(est: &SE3, truth: &SE3) -> (f64, f64) {
    let e = truth.between(est);
    (e.rotation.log().norm().to_degrees(), (est.translation - truth.translation).norm())
}

fn run(scenario: &Scenario, o: &SlidingWindowOptions) -> (Vec<WindowUpdate>, Trajectory, Trajectory) {
    let (lidar, camera) = scenario.generate();
    let segments = vec![0; camera.poses.len()];
    let x0 = perturbed(&scenario.extrinsic, 2.0, 0.05);
    let updates = sliding_window_calibration(
        &lidar,
        &camera,
        &segments,
        x0,
        &[scenario.scale * 0.96],
        scenario.time_offset_s - 0.01,
        o,
    )
    .unwrap();
    (updates, lidar, camera)
}

fn mono(seed: u64) -> Scenario {
    let mut s = Scenario::handheld(seed);
    s.scale = 2.3;
    s.time_offset_s = 0.03;
    s
}

#[test]
fn noise_free_recording_gives_the_truth() {
    let mut s = mono(3);
    s.duration_s = 40.0;
    s.lidar_noise = (0.0, 0.0);
    s.camera_noise = (0.0, 0.0);
    // LiDAR at 300 Hz: the camera's LiDAR times τ + δ (δ = 9/300 s) fall on LiDAR stamps, so
    // the SE(3) interpolation of the LiDAR trajectory is exact at the truth.
    s.lidar_rate_hz = 300.0;
    let (updates, _, _) = run(&s, &options());
    assert!(updates.len() >= 6, "{} updates", updates.len());
    let last = updates.last().unwrap();
    let (dr, dt) = errors(&last.extrinsic, &s.extrinsic);
    eprintln!("noise-free: {:.2e} deg, {:.2e} m, scale {:.9}, δ {:.9}", dr, dt, last.scales[0], last.time_offset);
    assert!(dr < 1e-6, "rotation error {dr:e} deg");
    assert!(dt < 1e-6, "translation error {dt:e} m");
    assert!((last.scales[0] - s.scale).abs() < 1e-6 * s.scale, "scale {}", last.scales[0]);
    assert!((last.time_offset - s.time_offset_s).abs() < 1e-6, "δ {}", last.time_offset);
    assert!(last.poses_marginalized > 0 && last.prior_rank > 0);
    // Every window (not only the last) is exact once the data determine it.
    for u in &updates {
        let (dr, dt) = errors(&u.extrinsic, &s.extrinsic);
        assert!(dr < 1e-5 && dt < 1e-5, "window ending {:.1} s: {dr:e} deg, {dt:e} m", u.t_end);
    }
}

#[test]
fn realistic_noise_converges_as_data_arrives() {
    let s = mono(7);
    // A short window (5 s of data in the first update), moved by its length.
    let mut o = options();
    o.window_s = 5.0;
    o.step_s = 5.0;
    let (updates, _, _) = run(&s, &o);
    let sigma = |u: &WindowUpdate| (0..6).map(|i| u.covariance[(i, i)].sqrt()).collect::<Vec<f64>>();
    for u in &updates {
        let (dr, dt) = errors(&u.extrinsic, &s.extrinsic);
        let sg = sigma(u);
        eprintln!(
            "t_end {:5.1} s: {:.4} deg {:6.2} mm | σ rot {:.4} deg σ trans {:.2} mm | s {:.5} δ {:.5} | poses {} marg {} rank {}",
            u.t_end,
            dr,
            dt * 1e3,
            sg[..3].iter().cloned().fold(0.0, f64::max).to_degrees(),
            sg[3..].iter().cloned().fold(0.0, f64::max) * 1e3,
            u.scales[0],
            u.time_offset,
            u.poses_in_window,
            u.poses_marginalized,
            u.prior_rank
        );
    }
    let (first, last) = (&updates[0], updates.last().unwrap());
    let (r0, t0) = errors(&first.extrinsic, &s.extrinsic);
    let (r1, t1) = errors(&last.extrinsic, &s.extrinsic);
    assert!(r1 <= 0.2, "final rotation error {r1} deg");
    assert!(t1 <= 0.02, "final translation error {t1} m");
    assert!(r1 < 0.5 * r0 || t1 < 0.5 * t0, "no convergence: first {r0} deg {t0} m, final {r1} deg {t1} m");
    // σ shrinks: final < first on every axis, and mostly monotonically.
    let (s0, s1) = (sigma(first), sigma(last));
    for i in 0..6 {
        assert!(s1[i] < 0.6 * s0[i], "axis {i}: σ first {} final {}", s0[i], s1[i]);
    }
    let mut rises = 0;
    for w in updates.windows(2) {
        let (a, b) = (sigma(&w[0]), sigma(&w[1]));
        rises += (0..6).filter(|&i| b[i] > a[i] * 1.05).count();
    }
    assert!(rises <= updates.len(), "σ rose by > 5 % {rises} times");
    // The final error is within 3.5 σ on each axis (tangent of X, camera frame).
    let e = s.extrinsic.between(&last.extrinsic).log();
    eprintln!("final error / σ per axis: {:?}", (0..6).map(|i| format!("{:.2}", e[i] / s1[i])).collect::<Vec<_>>());
    for i in 0..6 {
        assert!(e[i].abs() < 3.5 * s1[i], "axis {i}: error {:.3e} vs σ {:.3e}", e[i], s1[i]);
    }
    // Scale and offset.
    let s_err = (last.scales[0] - s.scale).abs() / s.scale;
    let d_err = (last.time_offset - s.time_offset_s).abs();
    assert!(s_err < 0.01, "scale {} vs {}", last.scales[0], s.scale);
    assert!(d_err < 0.005, "δ {} vs {}", last.time_offset, s.time_offset_s);
    let d_std = last.time_offset_std.unwrap();
    eprintln!("final: scale error {:.3} %, δ error {:.2} ms (σ {:.2} ms)", s_err * 100.0, d_err * 1e3, d_std * 1e3);
    assert!(d_err < 3.5 * d_std + 2e-3, "δ error {d_err} vs σ {d_std}");
}

#[test]
fn marginalization_matches_the_batch_window() {
    let mut s = mono(11);
    s.duration_s = 24.0;
    let mut sliding = options();
    sliding.window_s = 5.0;
    sliding.step_s = 1.0;
    let mut batch = options();
    batch.window_s = 100.0;
    batch.step_s = 100.0;
    let (ws, _, _) = run(&s, &sliding);
    let (wb, _, _) = run(&s, &batch);
    assert_eq!(wb.len(), 1);
    assert!(ws.len() > 15);
    let (a, b) = (ws.last().unwrap(), wb.last().unwrap());
    let (dr, dt) = errors(&a.extrinsic, &b.extrinsic);
    let ds = (a.scales[0] - b.scales[0]).abs();
    let dd = (a.time_offset - b.time_offset).abs();
    let sig = |u: &WindowUpdate, i: usize| u.covariance[(i, i)].sqrt();
    let dsig = (0..6).map(|i| (sig(a, i) / sig(b, i) - 1.0).abs()).fold(0.0, f64::max);
    let (er, et) = errors(&b.extrinsic, &s.extrinsic);
    eprintln!(
        "sliding vs batch: {dr:.2e} deg, {dt:.2e} m, scale {ds:.2e}, δ {dd:.2e} s, σ ratio {dsig:.2e} (batch error {er:.3} deg {:.2} mm)",
        et * 1e3
    );
    // Measured: 3.0e-4 deg, 6.3e-5 m, scale 1.4e-5, δ 2.9e-5 s, σ within 1.1 % — the
    // linearization error of priors fixed at intermediate estimates (which differ from the
    // final one by ~0.05 deg / 5 mm), two orders below the estimate's σ (0.1 deg / 10 mm).
    // Bounds: about 4x the measured values.
    assert!(dr < 1.5e-3, "rotation differs by {dr} deg");
    assert!(dt < 3e-4, "translation differs by {dt} m");
    assert!(ds < 6e-5, "scale differs by {ds}");
    assert!(dd < 1.5e-4, "δ differs by {dd} s");
    assert!(dsig < 0.04, "σ differs by {:.1} %", dsig * 100.0);
}

#[test]
fn bad_settings_are_errors_naming_the_field() {
    let s = {
        let mut s = mono(1);
        s.duration_s = 12.0;
        s
    };
    let (lidar, camera) = s.generate();
    let seg = vec![0; camera.poses.len()];
    let call = |o: &SlidingWindowOptions, seg: &[usize], scales: &[f64]| {
        sliding_window_calibration(&lidar, &camera, seg, s.extrinsic, scales, s.time_offset_s, o)
    };
    let field_of = |r: Result<Vec<WindowUpdate>, SlidingWindowError>| match r {
        Err(SlidingWindowError::BadSetting { field, .. }) => field,
        other => panic!("expected a bad-setting error, got {other:?}"),
    };
    let mut o = options();
    o.step_s = 20.0;
    assert_eq!(field_of(call(&o, &seg, &[2.3])), "step_s");
    let msg = call(&o, &seg, &[2.3]).unwrap_err().to_string();
    assert!(msg.contains("step_s") && msg.contains("window_s"), "{msg}");
    let mut o = options();
    o.window_s = 0.0;
    assert_eq!(field_of(call(&o, &seg, &[2.3])), "window_s");
    let mut o = options();
    o.step_s = -1.0;
    assert_eq!(field_of(call(&o, &seg, &[2.3])), "step_s");
    let mut o = options();
    o.keyframe_interval_s = f64::NAN;
    assert_eq!(field_of(call(&o, &seg, &[2.3])), "keyframe_interval_s");
    let mut o = options();
    o.max_gap_s = 0.0;
    assert_eq!(field_of(call(&o, &seg, &[2.3])), "max_gap_s");
    assert_eq!(field_of(call(&options(), &seg, &[-2.3])), "initial_scales");
    assert_eq!(field_of(call(&options(), &[vec![0; 10], vec![1; seg.len() - 10]].concat(), &[2.3])), "initial_scales");
    // A window with fewer than 3 key frames names window_s.
    let mut o = options();
    o.window_s = 0.3;
    o.step_s = 0.3;
    let e = call(&o, &seg, &[2.3]).unwrap_err();
    assert!(matches!(e, SlidingWindowError::TooFewPoses { poses: 2, .. }), "{e:?}");
    assert!(e.to_string().contains("window_s"), "{e}");
    // Segment ids of the wrong length.
    assert!(matches!(call(&options(), &seg[1..], &[2.3]), Err(SlidingWindowError::Input(_))));
    // And the good settings run.
    assert!(call(&options(), &seg, &[2.3]).is_ok());
}
