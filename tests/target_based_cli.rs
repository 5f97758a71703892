//! The two methods on one recording: `rigcal simulate configs/simulate_target.toml`
//! (a garage walk, then a checkerboard held still at 8 poses in front of the stopped rig) →
//! `rigcal calibrate` with a trajectory pair and a `method = "target"` pair of the same sensors
//! (`configs/target_comparison.toml` with its paths pointed at the simulated folder). The
//! target-based extrinsic is checked against the truth, the report against its sections, and
//! bad board settings against their errors (exit code 2, nothing written).

use rigcal::calibration_output::CalibrationOutput;
use rigcal::evaluation::CalibrationError;
use rigcal_sim::rig::{pose_se3, SimulationTruth};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// Bounds on the target-based estimate against the truth (6 of 8 views used, 0.16 px corners,
/// 2 cm range noise: measured 0.14° / 2.6 mm on 2026-12-17, BENCHMARKS.md "Target-based vs
/// trajectory on one recording").
const MAX_ROTATION_ERROR_DEG: f64 = 0.3;
const MAX_TRANSLATION_ERROR_M: f64 = 0.02;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rigcal(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rigcal")).args(args).output().unwrap()
}

/// The simulated recording, made once for every test of this file.
fn recording() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let out = dir.join("rec");
        let o = rigcal(&[
            "simulate".as_ref(),
            root().join("configs/simulate_target.toml").as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ]);
        assert!(o.status.success(), "simulate: {}", String::from_utf8_lossy(&o.stderr));
        out
    })
}

/// `configs/target_comparison.toml` pointed at the simulated recording, with `edit` applied to
/// its text, written into a fresh folder; returns (config, output folder).
fn config(edit: impl Fn(String) -> String) -> (tempfile::TempDir, PathBuf, PathBuf) {
    let rec = recording();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let text = std::fs::read_to_string(root().join("configs/target_comparison.toml"))
        .unwrap()
        .replace("../out/target/", &format!("{}/", rec.display()))
        .replace("\"../out/target_comparison\"", &format!("\"{}\"", out.display()));
    let path = dir.path().join("target.toml");
    std::fs::write(&path, edit(text)).unwrap();
    (dir, path, out)
}

fn calibrate(path: &Path) -> Output {
    rigcal(&["calibrate".as_ref(), path.as_os_str()])
}

#[test]
fn both_methods_on_one_recording_agree_with_the_truth_and_are_compared_in_the_report() {
    let truth: SimulationTruth =
        serde_json::from_str(&std::fs::read_to_string(recording().join("truth.json")).unwrap()).unwrap();
    let board = truth.board.as_ref().expect("truth.json records the board session");
    assert_eq!(board.poses.len(), 8);
    for t in ["/board/image_raw", "/board/camera_info", "/board/lidar"] {
        assert!(truth.topics.iter().any(|x| x.name == t && x.count > 0), "{t} missing from {:?}", truth.topics);
    }
    let x_true = pose_se3(&truth.lidar_camera, "T_lidar_camera").unwrap();

    let (_dir, path, out) = config(|t| t);
    let o = calibrate(&path);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("of 8 board views used"), "{stdout}");

    let json: CalibrationOutput =
        serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json")).unwrap()).unwrap();
    assert_eq!(json.extrinsics.len(), 2);
    assert!(json.extrinsics[0].estimation.is_some() && json.extrinsics[0].target.is_none());
    let target = &json.extrinsics[1];
    let est = target.target.as_ref().expect("the second entry is the target-based one");
    // Two of the 8 views lose their board in the LiDAR segmentation (a cluster with the plate
    // and a neighbouring patch, RMS 6 cm): at least 6 must be used.
    assert!(est.views == 8 && est.used_views >= 6, "{} of {} views used", est.used_views, est.views);
    assert!(target.covariance.std_rotation_deg.iter().all(|s| *s > 0.0 && *s < 0.2), "{:?}", target.covariance);
    let x = target.transform.to_se3().unwrap();
    let e = CalibrationError::between(&x_true, &x);
    assert!(
        e.rotation_deg < MAX_ROTATION_ERROR_DEG && e.translation_m < MAX_TRANSLATION_ERROR_M,
        "target-based error {:.4}° {:.2} mm",
        e.rotation_deg,
        e.translation_m * 1e3
    );

    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("<h2>T_lidar_camera (target method)</h2>"));
    assert!(html.contains("<table id=\"board-views\">"));
    assert_eq!(html.matches("<td>used</td>").count(), est.used_views, "every used view is listed as used");
    assert!(html.contains("<h2>Comparison: T_lidar_camera by trajectory and by target</h2>"));
    assert!(html.contains("<table id=\"method-comparison\">"));
    assert!(html.contains("<figure id=\"target-overlay\"><img"));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## Comparison: T_lidar_camera by trajectory and by target"));
    assert!(md.contains("](target1_overlay.png)"));
    assert!(out.join("target1_overlay.png").is_file());
    // The comparison's numbers are the two estimates'.
    let traj = json.extrinsics[0].transform.to_se3().unwrap();
    let d = CalibrationError::between(&traj, &x);
    let row = md.lines().find(|l| l.starts_with("| difference target vs trajectory |")).expect("difference row");
    let number = |after: &str| -> f64 {
        row.split(after).nth(1).unwrap().trim_start().split(['°', ' ']).next().unwrap().parse().unwrap()
    };
    assert!((number("rotation") - d.rotation_deg).abs() < 1e-3, "{row} vs {d:?}");
    assert!((number("translation") - d.translation_m * 1e3).abs() < 0.01, "{row} vs {d:?}");
    let report = std::fs::read_to_string(out.join("report.txt")).unwrap();
    assert!(report.contains("trajectory vs target method"));
}

fn assert_input_error(edit: impl Fn(String) -> String, expected: &[&str]) {
    let (_dir, path, out) = config(edit);
    let o = calibrate(&path);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    for e in expected {
        assert!(stderr.contains(e), "`{e}` not in: {stderr}");
    }
    assert!(!out.exists() || std::fs::read_dir(&out).unwrap().next().is_none(), "partial output in {}", out.display());
}

#[test]
fn a_zero_square_size_is_refused_naming_the_field() {
    assert_input_error(
        |t| t.replace("square_size_m = 0.05", "square_size_m = 0.0"),
        &["target.toml:40: calibrate[1].board.square_size_m", "expected a finite value > 0, got 0"],
    );
}

#[test]
fn a_board_table_without_the_target_method_and_unknown_keys_are_refused() {
    assert_input_error(|t| t.replace("method = \"target\"\n", ""), &["calibrate[1].board", "method = \"target\""]);
    assert_input_error(|t| t.replace("window_s = 0.4", "window = 0.4"), &["unknown field `window`"]);
}

#[test]
fn no_board_views_found_is_an_input_error() {
    // A board of the wrong size: the detector finds no 19 x 9 grid in any image.
    assert_input_error(
        |t| t.replace("squares_x = 13", "squares_x = 20"),
        &["calibrate[1]", "0 of 8 board views usable, at least 3 needed"],
    );
    // A topic without images.
    assert_input_error(|t| t.replace("image_topic = \"/board/image_raw\"", "image_topic = \"/nothing\""), &["board"]);
    // Time ranges holding no image.
    assert_input_error(
        |t| t.replace("# time_ranges_s = [[a, b], ...]", "time_ranges_s = [[10.0, 11.0]]"),
        &["time_ranges_s[0] = [10, 11] holds no image"],
    );
}
