//! The TOML config: every example in `configs/` parses and its sensors load their data; every
//! kind of mistake is an error naming the file, the line and the key.

use rigcal::calibrate::pipeline::Mode;
use rigcal::config::{load_config, parse_config, ConfigError};
use std::path::{Path, PathBuf};

fn configs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs")
}

#[test]
fn every_example_config_parses_and_loads_its_data() {
    let mut n = 0;
    for entry in std::fs::read_dir(configs_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        if path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("simulate_")) {
            // A simulation config (`rigcal simulate`): it must parse and build its rig.
            rigcal::simulate::load_simulation_config(&path).unwrap_or_else(|e| panic!("{e}"));
            continue;
        }
        if path.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("study")) {
            // A study grid (`rigcal study`): it must parse and pass its range checks.
            rigcal::study::grid::Grid::load(&path).unwrap_or_else(|e| panic!("{e}"));
            continue;
        }
        let loaded = load_config(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(!loaded.config.sensors.is_empty());
        if path.file_name().is_some_and(|n| n == "target_comparison.toml") {
            // Its recording is made by `rigcal simulate configs/simulate_target.toml`
            // (`tests/target_based_cli.rs` runs both and calibrates).
            n += 1;
            continue;
        }
        for sensor in &loaded.config.sensors {
            let data = sensor
                .load(&loaded.base_dir)
                .unwrap_or_else(|e| panic!("{}: sensor {}: {e}", path.display(), sensor.name()));
            let mut problem = rigcal::sensors::CalibrationProblem::new();
            sensor
                .contribute(&data, &mut problem)
                .unwrap_or_else(|e| panic!("{}: sensor {}: {e}", path.display(), sensor.name()));
        }
        n += 1;
    }
    assert!(n >= 4, "expected the example configs, found {n}");
}

#[test]
fn camera_contributes_pose_variables_vo_factors_and_a_scale() {
    let loaded = load_config(&configs_dir().join("tum_fr2_desk_monocular_joint.toml")).unwrap();
    assert_eq!(loaded.config.solve.mode, Mode::Joint);
    let camera = loaded.config.sensor("rgb").unwrap();
    let data = camera.load(&loaded.base_dir).unwrap();
    let n = data.trajectory.as_ref().unwrap().len();
    assert_eq!(n, 157);
    let mut problem = rigcal::sensors::CalibrationProblem::new();
    camera.contribute(&data, &mut problem).unwrap();
    assert_eq!(problem.graph.len(), n - 1, "one VO factor per consecutive pair");
    assert_eq!(problem.pose_variables("rgb").unwrap().keys.len(), n);
    let scale = problem.scale_key("rgb").expect("a monocular camera adds a scale variable");
    assert!(problem.values.contains(scale));
    // The VO factors hold at the initial values: the cost is zero.
    assert!(problem.graph.cost(&problem.values).unwrap() < 1e-12);
    // The reference sensor registers its trajectory instead of variables.
    let mocap = loaded.config.sensor("mocap").unwrap();
    let data = mocap.load(&loaded.base_dir).unwrap();
    mocap.contribute(&data, &mut problem).unwrap();
    let reference = problem.reference_trajectory("mocap").unwrap();
    assert!(reference.trajectory.covariances.is_some());
}

const GOOD: &str = r#"
[output]
folder = "out"

[solve]
mode = "two-stage"

[[sensors]]
type = "lidar"
name = "lidar"
trajectory = { file = "lidar.tum" }

[[sensors]]
type = "camera"
name = "cam"
trajectory = { file = "cam.tum" }
vo_noise = { rotation_deg = 0.1, translation_m = 0.01, lambda = 0.1, k = 1.0 }

[[calibrate]]
reference = "lidar"
target = "cam"
"#;

/// Parses `GOOD` with `from` replaced by `to` and returns the error's (line, key, message).
fn error_of(from: &str, to: &str) -> (Option<usize>, String, String) {
    assert!(GOOD.contains(from), "{from}");
    let text = GOOD.replacen(from, to, 1);
    match parse_config(&text, Path::new("test.toml")) {
        Ok(_) => panic!("accepted: {to}"),
        Err(ConfigError::Invalid { line, key, message, .. }) => (line, key, message),
        Err(e) => panic!("unexpected error {e}"),
    }
}

fn line_of(text: &str) -> usize {
    GOOD.lines().position(|l| l.contains(text)).unwrap() + 1
}

#[test]
fn the_good_config_parses() {
    let c = parse_config(GOOD, Path::new("test.toml")).unwrap();
    assert_eq!(c.sensors.len(), 2);
    assert_eq!(c.calibrate[0].target, "cam");
}

#[test]
fn solver_algorithm_keeps_its_config_names() {
    use rigcal::engine::SolverKind;
    for (name, kind) in [
        ("levenberg-marquardt", SolverKind::LevenbergMarquardt),
        ("gauss-newton", SolverKind::GaussNewton),
        ("dogleg", SolverKind::Dogleg),
    ] {
        let text = GOOD.replacen(
            "mode = \"two-stage\"",
            &format!("mode = \"two-stage\"\noptimizer = {{ algorithm = \"{name}\" }}"),
            1,
        );
        let c = parse_config(&text, Path::new("test.toml")).unwrap();
        assert_eq!(c.solve.optimizer.algorithm, kind);
        let written = toml::to_string(&c.solve).unwrap();
        assert!(written.contains(&format!("algorithm = \"{name}\"")), "{written}");
    }
    let (_, key, msg) = error_of("mode = \"two-stage\"", "mode = \"two-stage\"\noptimizer = { algorithm = \"lm\" }");
    assert_eq!(key, "solve.optimizer.algorithm");
    assert!(msg.contains("`levenberg-marquardt`, `gauss-newton`, `dogleg`"), "{msg}");
}

#[test]
fn unknown_top_level_key_names_key_and_line() {
    let (line, key, msg) = error_of("[output]\n", "colour = 3\n[output]\n");
    assert_eq!(line, Some(2));
    assert_eq!(key, "colour");
    assert!(msg.contains("unknown field `colour`"), "{msg}");
}

#[test]
fn unknown_key_inside_a_sensor_names_its_line() {
    let (line, key, msg) = error_of("name = \"cam\"\n", "name = \"cam\"\nexposure = 3\n");
    assert_eq!(key, "sensors[1].exposure");
    assert_eq!(line, Some(line_of("name = \"cam\"") + 1));
    assert!(msg.contains("unknown field `exposure`"), "{msg}");
}

#[test]
fn wrong_type_inside_a_sensor_is_narrowed_to_its_key() {
    let (line, key, msg) = error_of("name = \"cam\"", "name = 7");
    assert_eq!(key, "sensors[1].name");
    assert_eq!(line, Some(line_of("name = \"cam\"")));
    assert!(msg.contains("invalid type"), "{msg}");
}

#[test]
fn unknown_sensor_type_is_reported() {
    let (line, key, msg) = error_of("type = \"camera\"", "type = \"sonar\"");
    assert_eq!(key, "sensors[1].type");
    assert_eq!(line, Some(line_of("type = \"camera\"")));
    assert!(msg.contains("sonar") && msg.contains("camera"), "{msg}");
}

#[test]
fn impossible_values_name_the_key() {
    let (line, key, msg) = error_of("k = 1.0", "k = 0.0");
    assert_eq!(key, "sensors[1].vo_noise.k");
    assert_eq!(line, Some(line_of("vo_noise")));
    assert!(msg.contains("> 0"), "{msg}");

    let (_, key, msg) = error_of("mode = \"two-stage\"", "mode = \"two-stage\"\noptimizer = { max_iterations = 0 }");
    assert_eq!(key, "solve.optimizer.max_iterations");
    assert!(msg.contains("at least 1"), "{msg}");

    let (line, key, msg) = error_of(
        "mode = \"two-stage\"",
        "mode = \"sliding-window\"\nsliding_window = { window_s = 0.0, step_s = 1.0 }",
    );
    assert_eq!(key, "solve.sliding_window.window_s");
    assert_eq!(line, Some(line_of("mode = ") + 1));
    assert!(msg.contains("> 0, got 0"), "{msg}");

    let (_, key, msg) = error_of("mode = \"two-stage\"", "mode = \"sliding-window\"");
    assert_eq!(key, "solve.mode");
    assert!(msg.contains("[solve.sliding_window]"), "{msg}");

    let (_, key, msg) = error_of("mode = \"two-stage\"", "mode = \"batch\"");
    assert_eq!(key, "solve.mode");
    assert!(msg.contains("two-stage") && msg.contains("joint"), "{msg}");
}

#[test]
fn inconsistent_sensors_and_pairs_are_refused() {
    let (line, key, msg) = error_of("name = \"cam\"", "name = \"lidar\"");
    assert_eq!(key, "sensors[1].name");
    assert_eq!(line, Some(line_of("name = \"cam\"")));
    assert!(msg.contains("already used"), "{msg}");

    let (line, key, msg) = error_of("target = \"cam\"", "target = \"camera\"");
    assert_eq!(key, "calibrate[0].target");
    assert_eq!(line, Some(line_of("target = \"cam\"")));
    assert!(msg.contains("no sensor is named `camera`"), "{msg}");

    let (_, key, msg) = error_of("target = \"cam\"", "target = \"lidar\"");
    assert_eq!(key, "calibrate[0].target");
    assert!(msg.contains("different"), "{msg}");

    let (_, key, msg) = error_of(
        "target = \"cam\"",
        "target = \"cam\"\ninitial = { q_xyzw = [0.0, 0.0, 0.0, 2.0], t_xyz_m = [0.0, 0.0, 0.0] }",
    );
    assert_eq!(key, "calibrate[0].initial.q_xyzw");
    assert!(msg.contains("unit quaternion"), "{msg}");

    let (_, key, msg) = error_of("trajectory = { file = \"cam.tum\" }", "trajectory = { bag = \"x.mcap\" }");
    assert_eq!(key, "sensors[1].trajectory.topic");
    assert!(msg.contains("topic"), "{msg}");

    let (_, key, msg) =
        error_of("trajectory = { file = \"cam.tum\" }", "trajectory = { file = \"cam.tum\", format = \"ply\" }");
    assert_eq!(key, "sensors[1].trajectory.format");
    assert!(msg.contains("ply"), "{msg}");
}

#[test]
fn toml_syntax_errors_name_the_line() {
    let text = GOOD.replacen("folder = \"out\"", "folder = ", 1);
    let e = parse_config(&text, Path::new("test.toml")).unwrap_err();
    let s = e.to_string();
    assert!(s.starts_with(&format!("test.toml:{}", line_of("folder = \"out\""))), "{s}");
}

#[test]
fn missing_data_file_names_the_file() {
    let loaded = parse_config(GOOD, Path::new("test.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let e = loaded.sensors[0].load(dir.path()).unwrap_err().to_string();
    assert!(e.contains("lidar.tum"), "{e}");
}
