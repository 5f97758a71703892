//! The result files: JSON / YAML round trips, the URDF joint and the static-TF arguments encode
//! the same transform, and writing is all-or-nothing.

use approx::assert_relative_eq;
use nalgebra::{Matrix6, Rotation3, Vector3, Vector6};
use rigcal::calibration_output::{
    write_outputs, CalibrationOutput, CovarianceOutput, ExtrinsicOutput, ObservabilityOutput, TimeOffsetObservability,
    WeakDirection,
};
use rigcal::config::OutputFormat;
use rigcal_engine::SE3;
use rigcal_io::pose::QuaternionPose;

fn pose() -> SE3 {
    SE3::exp(&Vector6::new(0.3, -1.2, 2.0, 0.12, -0.05, 0.31))
}

fn output() -> CalibrationOutput {
    let cov = Matrix6::from_diagonal(&Vector6::new(1e-6, 4e-6, 9e-6, 1e-4, 4e-4, 9e-4));
    let first = ExtrinsicOutput {
        parent_frame: "lidar".into(),
        child_frame: "cam0".into(),
        transform: QuaternionPose::from_se3_with_matrix(&pose()),
        time_offset_s: Some(0.0123),
        time_offset_std_s: Some(0.0004),
        camera_scale: 2.5,
        camera_scale_std: Some(0.01),
        covariance: CovarianceOutput::from_matrix(&cov),
        observability: ObservabilityOutput {
            translation_weakly_observable: true,
            rotation_weakly_observable: false,
            threshold: 1e-3,
            weak_directions: vec![WeakDirection {
                kind: "translation".into(),
                axis_parent: [0.0, 0.0, 1.0],
                relative_information: 1e-6,
                held_at_prior: true,
            }],
            time_offset: Some(TimeOffsetObservability {
                consistent: false,
                halves_s: [-0.07, 0.02],
                halves_std_s: [0.004, 0.005],
                disagreement_sigma: 14.05,
                threshold_sigma: 3.0,
            }),
        },
        estimation: None,
        target: None,
    };
    let mut second = first.clone();
    second.child_frame = "cam 1".into();
    second.transform = QuaternionPose::from_se3_with_matrix(&SE3::exp(&Vector6::new(-0.1, 0.2, 0.3, 1.0, 2.0, 3.0)));
    CalibrationOutput::new(vec![first, second]).unwrap()
}

#[test]
fn transform_forms_agree() {
    let t = QuaternionPose::from_se3_with_matrix(&pose());
    let m = pose().matrix();
    for r in 0..4 {
        for c in 0..4 {
            assert_relative_eq!(t.matrix.unwrap()[r][c], m[(r, c)], epsilon = 1e-15);
        }
    }
    assert!(t.q_xyzw[3] >= 0.0);
    let back = t.to_se3().unwrap();
    assert_relative_eq!(back.between(&pose()).log().norm(), 0.0, epsilon = 1e-12);
}

#[test]
fn covariance_std_devs_are_in_degrees_and_metres() {
    let c = output().covariance;
    assert_relative_eq!(c.std_rotation_deg[1], 2e-3f64.to_degrees(), epsilon = 1e-12);
    assert_relative_eq!(c.std_translation_m[2], 0.03, epsilon = 1e-12);
}

#[test]
fn json_and_yaml_round_trip() {
    let out = output();
    let json = out.to_json().unwrap();
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert!(v["T_lidar_camera"]["q_xyzw"].is_array());
    assert_eq!(v["T_lidar_camera"]["matrix"].as_array().unwrap().len(), 4);
    assert_eq!(v["observability"]["translation_weakly_observable"], true);
    assert_eq!(v["extrinsics"].as_array().unwrap().len(), 2);
    let back: CalibrationOutput = serde_json::from_str(&json).unwrap();
    assert_eq!(back, out);
    let yaml = out.to_yaml().unwrap();
    let back: CalibrationOutput = serde_yaml_ng::from_str(&yaml).unwrap();
    assert_eq!(back, out);
}

#[test]
fn urdf_rpy_reproduces_the_rotation() {
    let out = output();
    let urdf = out.to_urdf().unwrap();
    assert!(urdf.contains("<parent link=\"lidar\"/>") && urdf.contains("<child link=\"cam0\"/>"));
    let origin = urdf.lines().find(|l| l.contains("<origin")).unwrap();
    let attr = |name: &str| -> Vec<f64> {
        let start = origin.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
        let end = start + origin[start..].find('"').unwrap();
        origin[start..end].split_whitespace().map(|v| v.parse().unwrap()).collect()
    };
    let (xyz, rpy) = (attr("xyz"), attr("rpy"));
    // URDF: R = Rz(yaw) Ry(pitch) Rx(roll).
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), rpy[2])
        * Rotation3::from_axis_angle(&Vector3::y_axis(), rpy[1])
        * Rotation3::from_axis_angle(&Vector3::x_axis(), rpy[0]);
    assert_relative_eq!(r.matrix(), &pose().rotation.matrix(), epsilon = 1e-12);
    assert_relative_eq!(Vector3::new(xyz[0], xyz[1], xyz[2]), pose().translation, epsilon = 1e-15);
}

#[test]
fn static_transform_publisher_arguments() {
    let s = output().to_static_transform_publisher();
    let lines: Vec<&str> = s.lines().collect();
    assert_eq!(lines.len(), 2);
    assert!(lines[0].starts_with("ros2 run tf2_ros static_transform_publisher --x "));
    assert!(lines[0].ends_with("--frame-id lidar --child-frame-id cam0"));
    assert!(lines[1].ends_with("--child-frame-id 'cam 1'"), "{}", lines[1]);
    let words: Vec<&str> = lines[0].split_whitespace().collect();
    let arg = |k: &str| -> f64 { words[words.iter().position(|w| *w == k).unwrap() + 1].parse().unwrap() };
    let q = output().t_lidar_camera.q_xyzw;
    assert_eq!([arg("--qx"), arg("--qy"), arg("--qz"), arg("--qw")], q);
}

#[test]
fn writes_every_format_and_nothing_on_failure() {
    let dir = tempfile::tempdir().unwrap();
    let out = output();
    let written = write_outputs(&dir.path().join("run"), &out, &OutputFormat::ALL).unwrap();
    assert_eq!(written.len(), 4);
    for p in &written {
        assert!(p.exists());
    }
    let names: Vec<_> = std::fs::read_dir(dir.path().join("run")).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 4, "no temporary file is left: {names:?}");

    // A target that is a folder makes the set fail: no file of the run is left.
    let blocked = dir.path().join("blocked");
    std::fs::create_dir_all(blocked.join("calibration.yaml")).unwrap();
    let e = write_outputs(&blocked, &out, &OutputFormat::ALL).unwrap_err();
    assert!(e.to_string().contains("calibration.yaml"), "{e}");
    let left: Vec<_> = std::fs::read_dir(&blocked).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left, vec![std::ffi::OsString::from("calibration.yaml")], "{left:?}");

    // An output folder that cannot be created.
    let file = dir.path().join("a_file");
    std::fs::write(&file, b"x").unwrap();
    assert!(write_outputs(&file.join("sub"), &out, &OutputFormat::ALL).is_err());
}
