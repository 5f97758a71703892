//! `rigcal calibrate CONFIG` on the example configs (real reference data): every output file
//! and the report are written; a bad config or unusable data exits 2 and writes nothing.

use rigcal::calibration_output::CalibrationOutput;
use std::path::{Path, PathBuf};
use std::process::Command;

fn configs() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("configs")
}

fn calibrate(config: &Path, out: &Path) -> (i32, String, String) {
    let o =
        Command::new(env!("CARGO_BIN_EXE_rigcal")).arg("calibrate").arg(config).arg("--out").arg(out).output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

#[test]
fn tum_monocular_config_writes_every_output_and_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let (code, stdout, stderr) = calibrate(&configs().join("tum_fr2_desk_monocular_joint.toml"), dir.path());
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("T_mocap_rgb (joint mode"), "{stdout}");
    for f in
        ["calibration.json", "calibration.yaml", "calibration.urdf.xml", "static_transform_publisher.txt", "report.txt"]
    {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
    let out: CalibrationOutput =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("calibration.json")).unwrap()).unwrap();
    assert_eq!((out.parent_frame.as_str(), out.child_frame.as_str()), ("mocap", "rgb"));
    // The ORB-SLAM2 keyframes are in the camera frame of the ground truth: X is near identity.
    let x = out.t_lidar_camera.to_se3().unwrap();
    assert!(x.rotation.log().norm().to_degrees() < 3.0 && x.translation.norm() < 0.1, "{x:?}");
    assert!(out.camera_scale > 0.0 && out.camera_scale_std.is_some());
    assert_eq!(out.time_offset_s, Some(0.0), "the config holds the offset at 0");
    let report = std::fs::read_to_string(dir.path().join("report.txt")).unwrap();
    assert!(
        report.contains("config: ") && report.contains("T_mocap_rgb") && report.contains("camera scale (segment 0)")
    );
}

#[test]
fn bad_config_exits_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("bad.toml");
    let text = std::fs::read_to_string(configs().join("tum_fr2_desk_monocular_joint.toml"))
        .unwrap()
        .replace("../../shared/data", &format!("{}/../shared/data", env!("CARGO_MANIFEST_DIR")))
        .replace("fr2_desk_ORB_kf_mono.txt", "no_such_file.txt");
    std::fs::write(&cfg, text).unwrap();
    let out = dir.path().join("out");
    let (code, _, stderr) = calibrate(&cfg, &out);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("no_such_file.txt"), "{stderr}");
    assert!(!out.exists() || std::fs::read_dir(&out).unwrap().count() == 0);
    std::fs::write(&cfg, "[solve]\nmode = \"sideways\"\n").unwrap();
    let (code, _, stderr) = calibrate(&cfg, &out);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("bad.toml"), "{stderr}");
}
