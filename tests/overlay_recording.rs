//! `rigcal overlay --config` on the simulated garage walk: the truth extrinsic aligns LiDAR
//! depth edges with image edges better than perturbed ones on a dense scan (a two-second
//! recording of the demo walk with 24,000-point frames, made here: the committed demo's
//! 2000-point frames give ~40 edge points, too few to separate ±2°), the files are written, and
//! bad input on `configs/demo.toml` exits 2 with nothing written.

use rigcal::simulate::{load_simulation_config, run_simulation};
use rigcal_sim::lidar::LidarConfig;
use rigcal_sim::rig::PointFields;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn demo_config() -> PathBuf {
    root().join("configs/demo.toml")
}

/// Two seconds of the demo walk with dense full-field scans (frames 0 and 10) and two images,
/// and the demo config pointed at it
/// with the simulated odometry's poses as the LiDAR trajectory.
fn dense_config(dir: &Path) -> PathBuf {
    let mut sim = load_simulation_config(&root().join("configs/simulate_demo.toml")).unwrap();
    sim.duration_s = 2.0;
    sim.camera.rate_hz = 1.0;
    sim.record.point_clouds_every = 10;
    sim.record.point_fields = PointFields::Full;
    sim.record.point_resolution_m = 0.0;
    if let LidarConfig::LivoxHorizon(l) = &mut sim.lidar {
        l.points_per_frame = 24000;
    }
    let rec = dir.join("rec");
    run_simulation(&sim, &rec, &mut |_| {}).unwrap();
    let text: String = std::fs::read_to_string(demo_config())
        .unwrap()
        .lines()
        .map(|l| {
            if l.starts_with("odometry = ") {
                r#"trajectory = { bag = "../data/demo/garage/recording.mcap", topic = "/lidar/odometry" }"#
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let config = dir.join("dense.toml");
    std::fs::write(&config, text.replace("../data/demo/garage", rec.to_str().unwrap())).unwrap();
    config
}

fn overlay(args: &[&str], out: &Path) -> std::process::Output {
    overlay_with(&demo_config(), args, out)
}

fn overlay_with(config: &Path, args: &[&str], out: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rigcal"))
        .args(["overlay", "--config"])
        .arg(config)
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
    let config = dense_config(dir.path());
    // Frame 0: the image and the scan 35 ms apart at the start of the walk. (On frames taken in
    // full motion this score does not separate ±2° on the simulated garage.)
    let frame = "0";
    let truth = score(&overlay_with(&config, &["--frame", frame, "--extrinsic", "truth"], &dir.path().join("truth")));
    for (deg, m) in [("2", "0"), ("-2", "0"), ("0", "0.1"), ("0", "-0.1")] {
        let bad = score(&overlay_with(
            &config,
            &["--frame", frame, "--extrinsic", "truth", "--perturb-deg", deg, "--perturb-m", m],
            &dir.path().join("bad"),
        ));
        assert!(truth > bad, "frame {frame}: truth {truth} vs perturbed ({deg}°, {m} m) {bad}");
    }
    let out = dir.path().join("truth");
    let png = image::open(out.join("overlay.png")).unwrap();
    assert_eq!((png.width(), png.height()), (640, 480));
    let cloud = rigcal_io::pointcloud::read_ply(&out.join("colored_cloud.ply")).unwrap();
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
