//! `rigcal handeye` on synthetic recordings written as TUM files: the result file and summary
//! in both modes; bad input (empty file, one pose, no overlap in time, NaN, degenerate motion)
//! exits 2 with a message naming the problem and leaves no output file.

use rigcal::calibration_output::CalibrationOutput;
use rigcal::evaluation::synthetic::Scenario;
use rigcal::evaluation::CalibrationError;
use rigcal_io::trajectory::write_tum;
use rigcal_io::Trajectory;
use std::path::Path;
use std::process::Command;

fn handeye(dir: &Path, lidar: &str, camera: &str, extra: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rigcal"))
        .current_dir(dir)
        .args(["handeye", "--lidar", lidar, "--camera", camera, "--out", "calib/calibration.json"])
        .args(extra)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn write(dir: &Path, name: &str, t: &Trajectory) {
    std::fs::write(dir.join(name), write_tum(t)).unwrap();
}

#[test]
fn monocular_handheld_recording_in_both_modes() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("calib")).unwrap();
    let s = Scenario { scale: 2.3, time_offset_s: 0.04, ..Scenario::handheld(5) };
    let (lidar, camera) = s.generate();
    write(dir.path(), "lidar.tum", &lidar);
    write(dir.path(), "camera.tum", &camera);
    for mode in ["two-stage", "joint", "sliding-window"] {
        let (code, stdout, stderr) = handeye(dir.path(), "lidar.tum", "camera.tum", &["--mode", mode]);
        assert_eq!(code, 0, "{stderr}");
        assert!(stdout.contains("3σ rotation") && stdout.contains("camera scale (segment 0)"), "{stdout}");
        let text = std::fs::read_to_string(dir.path().join("calib/calibration.json")).unwrap();
        let out: CalibrationOutput = serde_json::from_str(&text).unwrap();
        let x = out.t_lidar_camera.to_se3().unwrap();
        let e = CalibrationError::between(&s.extrinsic, &x);
        // Loose bounds: the accuracy figures are in BENCHMARKS.md (evaluate_handeye).
        assert!(e.rotation_deg < 0.5 && e.translation_m < 0.15, "{mode}: {e:?}");
        assert!((out.camera_scale / 2.3 - 1.0).abs() < 0.05, "{mode}: scale {}", out.camera_scale);
        assert!((out.time_offset_s.unwrap() - 0.04).abs() < 0.03, "{mode}: {:?}", out.time_offset_s);
        let est = out.extrinsics[0].estimation.as_ref().unwrap();
        assert_eq!(est.mode, mode);
        assert!(est.inliers > 40 && est.motion_pairs >= est.inliers, "{est:?}");
        assert!(!out.observability.translation_weakly_observable && !out.observability.rotation_weakly_observable);
        if mode == "sliding-window" {
            assert!(stdout.contains("sliding window: ") && stdout.contains(" updates from t = "), "{stdout}");
        }
    }
}

#[test]
fn planar_motion_is_flagged_in_the_output() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("calib")).unwrap();
    let s = Scenario { planar: true, ..Scenario::handheld(6) };
    let (lidar, camera) = s.generate();
    write(dir.path(), "lidar.tum", &lidar);
    write(dir.path(), "camera.tum", &camera);
    let (code, stdout, stderr) =
        handeye(dir.path(), "lidar.tum", "camera.tum", &["--camera-metric", "--time-offset", "none"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("warning: translation along the LiDAR axis"), "{stdout}");
    let out: CalibrationOutput =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("calib/calibration.json")).unwrap()).unwrap();
    assert!(out.observability.translation_weakly_observable);
    let w = &out.observability.weak_directions[0];
    assert_eq!(w.kind, "translation");
    assert!(w.axis_parent[2].abs() > 0.99, "{w:?}");
    assert_eq!(out.time_offset_s, Some(0.0));
}

#[test]
fn bad_input_exits_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("calib")).unwrap();
    let (lidar, camera) = Scenario::handheld(7).generate();
    write(d, "lidar.tum", &lidar);
    write(d, "camera.tum", &camera);
    std::fs::write(d.join("empty.tum"), "").unwrap();
    let one = Trajectory { stamps: vec![1.0], poses: vec![camera.poses[0]], ..Trajectory::default() };
    write(d, "one.tum", &one);
    let mut late = camera.clone();
    for t in &mut late.stamps {
        *t += 1000.0;
    }
    write(d, "late.tum", &late);
    let text = std::fs::read_to_string(d.join("camera.tum")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[5] = lines[5].replacen(' ', " nan ", 1).split(' ').take(8).collect::<Vec<_>>().join(" ");
    std::fs::write(d.join("nan.tum"), lines.join("\n")).unwrap();
    let cases: [(&str, &[&str], &str); 6] = [
        ("empty.tum", &[], "empty.tum"),
        ("one.tum", &[], "1 pose"),
        ("late.tum", &[], "do not overlap in time"),
        ("nan.tum", &[], "nan.tum:6"),
        ("camera.tum", &["--mode", "both"], "--mode"),
        ("camera.tum", &["--time-offset", "soon"], "--time-offset"),
    ];
    for (camera, extra, expected) in cases {
        let (code, _, stderr) = handeye(d, "lidar.tum", camera, extra);
        assert_eq!(code, 2, "{camera} {extra:?}: {stderr}");
        assert!(stderr.contains(expected), "{camera} {extra:?}: expected `{expected}` in: {stderr}");
        assert!(!d.join("calib/calibration.json").exists(), "{camera}: output written");
        assert_eq!(std::fs::read_dir(d.join("calib")).unwrap().count(), 0, "{camera}: leftovers");
    }
    // Too little motion: a still rig.
    let still = Trajectory {
        stamps: lidar.stamps.clone(),
        poses: vec![lidar.poses[0]; lidar.poses.len()],
        ..Trajectory::default()
    };
    write(d, "still.tum", &still);
    let (code, _, stderr) = handeye(d, "still.tum", "camera.tum", &["--time-offset", "none"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("degenerate") || stderr.contains("rotat"), "{stderr}");
    assert!(!d.join("calib/calibration.json").exists());
}

/// With the feature `certify`, the closed form's SDP relaxation certifies its global optimum on
/// a handheld recording, and the certified optimum agrees with the final estimate.
#[cfg(feature = "certify")]
#[test]
fn certificate_is_reported_with_the_feature() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("calib")).unwrap();
    let s = Scenario { scale: 1.8, ..Scenario::handheld(8) };
    let (lidar, camera) = s.generate();
    write(dir.path(), "lidar.tum", &lidar);
    write(dir.path(), "camera.tum", &camera);
    let (code, _, stderr) = handeye(dir.path(), "lidar.tum", "camera.tum", &[]);
    assert_eq!(code, 0, "{stderr}");
    let out: CalibrationOutput =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("calib/calibration.json")).unwrap()).unwrap();
    let c = out.extrinsics[0].estimation.as_ref().unwrap().certificate.clone().expect("certificate");
    assert!(c.certified, "{c:?}");
    assert!(c.relative_gap < 1e-6 && c.eigenvalue_ratio < 1e-3, "{c:?}");
    assert!(c.rotation_to_final_deg < 0.5 && c.translation_to_final_m < 0.1, "{c:?}");
    assert!((c.scale / 1.8 - 1.0).abs() < 0.05, "{c:?}");
}

/// Repeats `line` of a TUM text (1-based data line), optionally with its position changed.
fn with_repeat(text: &str, line: usize, shift_x: f64) -> String {
    let mut out = String::new();
    for (k, l) in text.lines().enumerate() {
        out.push_str(l);
        out.push('\n');
        if k + 1 == line {
            let mut fields: Vec<String> = l.split_whitespace().map(String::from).collect();
            let x: f64 = fields[1].parse().unwrap();
            fields[1] = format!("{}", x + shift_x);
            out.push_str(&fields.join(" "));
            out.push('\n');
        }
    }
    out
}

#[test]
fn repeated_stamps_are_dropped_when_identical_and_refused_otherwise() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("calib")).unwrap();
    let s = Scenario { scale: 1.7, ..Scenario::handheld(8) };
    let (lidar, camera) = s.generate();
    write(dir.path(), "lidar.tum", &lidar);
    let camera_text = write_tum(&camera);
    let lines = camera_text.lines().filter(|l| !l.starts_with('#')).count();
    // ORB-SLAM style: three exact repeats in the camera file.
    let header = camera_text.lines().take_while(|l| l.starts_with('#')).count();
    let mut repeated = camera_text.clone();
    for at in [100, 400, 700] {
        repeated = with_repeat(&repeated, header + at, 0.0);
    }
    std::fs::write(dir.path().join("camera_repeats.tum"), &repeated).unwrap();
    let (code, stdout, stderr) = handeye(dir.path(), "lidar.tum", "camera_repeats.tum", &[]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("camera_repeats.tum: dropped 3 repeated stamp(s) (identical poses"), "{stdout}");
    let out: CalibrationOutput =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("calib/calibration.json")).unwrap()).unwrap();
    let warnings = &out.extrinsics[0].estimation.as_ref().unwrap().warnings;
    assert!(warnings.iter().any(|w| w.contains("dropped 3 repeated stamp(s)")), "{warnings:?}");
    assert!(lines > 700);
    // `--duplicate-stamps error` refuses them, naming the file and line; nothing is written.
    std::fs::remove_file(dir.path().join("calib/calibration.json")).unwrap();
    let (code, _, stderr) = handeye(dir.path(), "lidar.tum", "camera_repeats.tum", &["--duplicate-stamps", "error"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("camera_repeats.tum") && stderr.contains("repeats the stamp of line"), "{stderr}");
    assert!(stderr.contains("with the same pose") && stderr.contains("--duplicate-stamps keep-first"), "{stderr}");
    assert!(!dir.path().join("calib/calibration.json").exists());
    // A repeat with a different pose is refused by default and kept-first on request.
    let conflicting = with_repeat(&camera_text, header + 300, 0.01);
    std::fs::write(dir.path().join("camera_conflict.tum"), conflicting).unwrap();
    let (code, _, stderr) = handeye(dir.path(), "lidar.tum", "camera_conflict.tum", &[]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("with a different pose"), "{stderr}");
    let (code, stdout, stderr) =
        handeye(dir.path(), "lidar.tum", "camera_conflict.tum", &["--duplicate-stamps", "keep-first"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("dropped 1 repeated stamp(s) (the first pose of each kept"), "{stdout}");
    // A value that is not a policy is clap's usage error.
    let (code, _, stderr) = handeye(dir.path(), "lidar.tum", "camera_repeats.tum", &["--duplicate-stamps", "first"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("expected error, keep-first or drop-identical"), "{stderr}");
}
