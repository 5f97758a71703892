//! `rigcal overlay --config configs/demo.toml` on the simulated garage recording: the truth
//! extrinsic aligns LiDAR depth edges with image edges better than perturbed ones, the files
//! are written, and bad input exits 2 with nothing written.

use std::path::{Path, PathBuf};
use std::process::Command;

fn demo_config() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("configs/demo.toml")
}

fn overlay(args: &[&str], out: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rigcal"))
        .args(["overlay", "--config"])
        .arg(demo_config())
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn score(o: &std::process::Output) -> f64 {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let prefix = "edge alignment: ";
    let line = stdout.lines().find(|l| l.starts_with(prefix)).unwrap_or_else(|| panic!("{stdout}"));
    line[prefix.len()..].split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn the_truth_scores_better_than_perturbed_extrinsics() {
    let dir = tempfile::tempdir().unwrap();
    // Frame 0: the image and the scan 35 ms apart at the start of the walk. (On frames taken in
    // full motion, e.g. 5, this score does not separate ±2° on the simulated garage.)
    let frame = "0";
    let truth = score(&overlay(&["--frame", frame, "--extrinsic", "truth"], &dir.path().join("truth")));
    for (deg, m) in [("2", "0"), ("-2", "0"), ("0", "0.1"), ("0", "-0.1")] {
        let bad = score(&overlay(
            &["--frame", frame, "--extrinsic", "truth", "--perturb-deg", deg, "--perturb-m", m],
            &dir.path().join("bad"),
        ));
        assert!(truth > bad, "frame {frame}: truth {truth} vs perturbed ({deg}°, {m} m) {bad}");
    }
    let out = dir.path().join("truth");
    let png = image::open(out.join("overlay.png")).unwrap();
    assert_eq!((png.width(), png.height()), (640, 480));
    let cloud = rigcal_sensors::pointcloud::read_ply(&out.join("colored_cloud.ply")).unwrap();
    assert!(cloud.len() > 1000 && cloud.channel("green").is_some());
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 2, "no temporary file left");
}

#[test]
fn bad_input_exits_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("none");
    let o = overlay(&["--frame", "99", "--extrinsic", "truth"], &out);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("frame 99"), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!out.exists());
    let o = overlay(&["--frame", "5", "--calibration", "/nonexistent/calibration.json"], &out);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/calibration.json"));
    assert!(!out.exists());
}
