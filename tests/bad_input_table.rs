//! The bad-input table: the real `rigcal` binary on broken trajectories, bags and
//! configs and on an output folder it cannot write. Every case must exit with code 2, print a
//! specific message that names the file (and line / key / topic where there is one), and leave
//! no output file behind (neither under its final name nor as a staged temporary).

use rigcal::evaluation::synthetic::Scenario;
use rigcal_io::trajectory::write_tum;
use rigcal_io::Trajectory;
use std::path::{Path, PathBuf};
use std::process::Command;

fn rigcal(dir: &Path, args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rigcal")).current_dir(dir).args(args).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned())
}

/// Every file under `dir` (recursively), hidden ones included.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(files_under(&p));
            } else {
                out.push(p);
            }
        }
    }
    out
}

/// Runs one case: exit code 2, every `expected` fragment in the message, nothing in `out`.
fn expect_input_error(dir: &Path, case: &str, args: &[&str], expected: &[&str], out: &Path) {
    let (code, stderr) = rigcal(dir, args);
    assert_eq!(code, 2, "{case}: expected exit code 2, got {code}: {stderr}");
    assert!(!stderr.contains("panicked"), "{case}: panic: {stderr}");
    for e in expected {
        assert!(stderr.contains(e), "{case}: expected `{e}` in: {stderr}");
    }
    let left = files_under(out);
    assert!(left.is_empty(), "{case}: output files left behind: {left:?}");
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn demo_bag() -> PathBuf {
    repo().join("data/demo/garage/recording.mcap")
}

/// The demo config with its paths made absolute, `bag` as the recording, edited by `edit`.
fn demo_config(dir: &Path, name: &str, bag: &Path, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("configs/demo.toml"))
        .unwrap()
        .replace("../data/demo/garage/recording.mcap", &bag.display().to_string())
        .replace("../data/demo/garage/truth.json", &repo().join("data/demo/garage/truth.json").display().to_string());
    let path = dir.join(name);
    std::fs::write(&path, edit(text)).unwrap();
    path
}

#[test]
fn bad_trajectory_files() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (lidar, camera) = Scenario::handheld(11).generate();
    std::fs::write(d.join("lidar.tum"), write_tum(&lidar)).unwrap();
    let good = write_tum(&camera);
    // Data line k (1-based over the data lines) of the camera file is file line k + 1 (header).
    let edit_line = |data_line: usize, f: &dyn Fn(&str) -> String| -> String {
        let mut lines: Vec<String> = good.lines().map(String::from).collect();
        lines[data_line] = f(&lines[data_line]);
        lines.join("\n") + "\n"
    };
    let set_field = |data_line: usize, field: usize, value: &str| {
        edit_line(data_line, &|l: &str| {
            let mut t: Vec<String> = l.split(' ').map(String::from).collect();
            t[field] = value.to_string();
            t.join(" ")
        })
    };
    let mut late = camera.clone();
    late.stamps.iter_mut().for_each(|t| *t += 1000.0);
    let second_line = good.lines().nth(2).unwrap().to_string();
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        ("empty.tum", String::new(), vec!["empty.tum", "no poses"]),
        ("comments_only.tum", "# t tx ty tz qx qy qz qw\n".into(), vec!["comments_only.tum", "no poses"]),
        (
            "one.tum",
            write_tum(&Trajectory { stamps: vec![1.0], poses: vec![camera.poses[0]], ..Trajectory::default() }),
            vec!["one.tum", "camera trajectory has 1 pose(s)"],
        ),
        (
            "columns7.tum",
            edit_line(3, &|l: &str| l.rsplit_once(' ').unwrap().0.to_string()),
            vec!["columns7.tum:4", "expected 8 columns", "found 7"],
        ),
        (
            "columns9.tum",
            edit_line(5, &|l: &str| format!("{l} 1")),
            vec!["columns9.tum:6", "expected 8 columns", "found 9"],
        ),
        ("nan.tum", set_field(7, 2, "nan"), vec!["nan.tum:8", "column 3 (ty)", "expected a finite number", "\"nan\""]),
        ("inf.tum", set_field(2, 0, "inf"), vec!["inf.tum:3", "column 1 (t)", "expected a finite number", "\"inf\""]),
        (
            "neg_inf.tum",
            set_field(4, 7, "-inf"),
            vec!["neg_inf.tum:5", "column 8 (qw)", "expected a finite number", "\"-inf\""],
        ),
        (
            "non_unit_q.tum",
            edit_line(6, &|l: &str| {
                let t: Vec<&str> = l.split(' ').collect();
                let s = |v: &str| (2.0 * v.parse::<f64>().unwrap()).to_string();
                format!("{} {} {} {} {} {} {} {}", t[0], t[1], t[2], t[3], s(t[4]), s(t[5]), s(t[6]), s(t[7]))
            }),
            vec!["non_unit_q.tum:7", "quaternion (qx qy qz qw) has norm 2", "expected a unit quaternion"],
        ),
        (
            "zero_q.tum",
            edit_line(9, &|l: &str| {
                let t: Vec<&str> = l.split(' ').collect();
                format!("{} {} {} {} 0 0 0 0", t[0], t[1], t[2], t[3])
            }),
            vec!["zero_q.tum:10", "quaternion (qx qy qz qw) is zero"],
        ),
        (
            // The stamp of line 3 with a different pose (an identical repeat is dropped).
            "duplicate.tum",
            edit_line(3, &|l: &str| {
                let stamp = second_line.split_once(' ').unwrap().0;
                format!("{stamp} {}", l.split_once(' ').unwrap().1)
            }),
            vec!["duplicate.tum:4", "repeats the stamp of line 3 with a different pose", "strictly increasing"],
        ),
        (
            "backwards.tum",
            edit_line(4, &|l: &str| {
                let (_, rest) = l.split_once(' ').unwrap();
                format!("{} {rest}", camera.stamps[0] - 1.0)
            }),
            vec!["backwards.tum:5", "is before stamp", "of line 4", "strictly increasing"],
        ),
        ("late.tum", write_tum(&late), vec!["late.tum", "do not overlap in time"]),
    ];
    for (name, text, expected) in &cases {
        std::fs::write(d.join(name), text).unwrap();
        let out = d.join(format!("out_{name}"));
        let out_file = out.join("calibration.json");
        let args = ["handeye", "--lidar", "lidar.tum", "--camera", name, "--out", out_file.to_str().unwrap()];
        expect_input_error(d, name, &args, expected, &out);
    }
    // The same checks on the LiDAR side name the LiDAR file.
    let out = d.join("out_lidar_nan");
    let out_file = out.join("calibration.json");
    let args = ["handeye", "--lidar", "nan.tum", "--camera", "lidar.tum", "--out", out_file.to_str().unwrap()];
    expect_input_error(d, "lidar nan", &args, &["nan.tum:8", "column 3 (ty)"], &out);
    // `rigcal inspect` reports the same errors for a trajectory file.
    let (code, stderr) = rigcal(d, &["inspect", "zero_q.tum"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("zero_q.tum:10") && stderr.contains("is zero"), "{stderr}");
}

#[test]
fn bad_bags() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("out");
    let out_s = out.to_str().unwrap().to_string();
    let bag = demo_bag();

    let no_topic = demo_config(d, "no_topic.toml", &bag, |t| t.replace("/camera/vo/pose", "/camera/no_such_pose"));
    expect_input_error(
        d,
        "bag without the topic",
        &["calibrate", no_topic.to_str().unwrap(), "--out", &out_s],
        &["recording.mcap", "/camera/no_such_pose", "/camera/vo/pose"],
        &out,
    );

    let wrong_type = demo_config(d, "wrong_type.toml", &bag, |t| t.replace("/camera/vo/pose", "/imu/data"));
    expect_input_error(
        d,
        "wrong message type",
        &["calibrate", wrong_type.to_str().unwrap(), "--out", &out_s],
        &["recording.mcap", "topic /imu/data has type sensor_msgs/msg/Imu", "expected one of", "nav_msgs/msg/Odometry"],
        &out,
    );

    // Truncated MCAP: the demo recording cut short (its summary and footer lost) and cut to
    // just past its magic and header.
    let bytes = std::fs::read(&bag).unwrap();
    for (name, len) in [("truncated.mcap", bytes.len() * 3 / 5), ("stub.mcap", 40)] {
        let cut = d.join(name);
        std::fs::write(&cut, &bytes[..len]).unwrap();
        let (code, stderr) = rigcal(d, &["inspect", cut.to_str().unwrap()]);
        assert_eq!(code, 2, "inspect {name}: {stderr}");
        assert!(stderr.contains(name) && stderr.contains("byte "), "inspect {name}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        let cfg = demo_config(d, &format!("{name}.toml"), &cut, |t| t);
        expect_input_error(
            d,
            &format!("calibrate on {name}"),
            &["calibrate", cfg.to_str().unwrap(), "--out", &out_s],
            &[name, "byte "],
            &out,
        );
    }
}

#[test]
fn bad_configs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("out");
    let out_s = out.to_str().unwrap().to_string();
    let bag = demo_bag();
    type Edit = Box<dyn Fn(String) -> String>;
    let cases: Vec<(&str, Edit, Vec<&str>)> = vec![
        (
            "unknown_top.toml",
            Box::new(|t: String| t.replace("[solve]\n", "[solve]\ncolour = \"red\"\n")),
            vec!["unknown_top.toml:15", "unknown field `colour`"],
        ),
        (
            "unknown_sensor.toml",
            Box::new(|t: String| t.replace("metric = false", "metric = false\nmetrik = true")),
            vec!["unknown_sensor.toml:27", "sensors[1]", "metrik"],
        ),
        (
            "negative_noise.toml",
            Box::new(|t: String| {
                t.replace(
                    "name = \"lidar\"\n",
                    "name = \"lidar\"\nnoise = { rotation_deg = -0.05, translation_m = 0.002 }\n",
                )
            }),
            vec!["negative_noise.toml:20", "sensors[0].noise.rotation_deg", "-0.05"],
        ),
        (
            "window_0.toml",
            Box::new(|t: String| {
                t.replace(
                    "mode = \"joint\"",
                    "mode = \"sliding-window\"\nsliding_window = { window_s = 0.0, step_s = 1.0 }",
                )
            }),
            vec!["window_0.toml:16", "solve.sliding_window.window_s", "expected a finite value > 0, got 0"],
        ),
        (
            "bad_mode.toml",
            Box::new(|t: String| t.replace("mode = \"joint\"", "mode = \"sideways\"")),
            vec!["bad_mode.toml:15", "solve.mode", "sideways"],
        ),
        (
            "range_0.toml",
            Box::new(|t: String| t.replace("range_s = 0.2", "range_s = 0.0")),
            vec!["range_0.toml:31", "range_s", "> 0"],
        ),
    ];
    for (name, edit, expected) in cases {
        let cfg = demo_config(d, name, &bag, edit);
        expect_input_error(d, name, &["calibrate", cfg.to_str().unwrap(), "--out", &out_s], &expected, &out);
    }
}

#[test]
fn output_folder_not_writable() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = demo_config(d, "demo.toml", &demo_bag(), |t| t);
    // A folder under a regular file cannot be created, even by root (who ignores permissions).
    std::fs::write(d.join("a_file"), "x").unwrap();
    let blocked = d.join("a_file/out");
    let (code, stderr) = rigcal(d, &["calibrate", cfg.to_str().unwrap(), "--out", blocked.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("a_file/out") && stderr.contains("output folder"), "{stderr}");
    assert_eq!(std::fs::read_to_string(d.join("a_file")).unwrap(), "x");

    // A read-only folder (effective for a non-root user; root can write anyway, and then the
    // run must succeed or fail cleanly: either way no temporary is left).
    let ro = d.join("read_only");
    std::fs::create_dir(&ro).unwrap();
    let mut perms = std::fs::metadata(&ro).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perms, 0o555);
    std::fs::set_permissions(&ro, perms).unwrap();
    let probe = ro.join("probe");
    let root = std::fs::write(&probe, "x").is_ok();
    let _ = std::fs::remove_file(&probe);
    if !root {
        expect_input_error(
            d,
            "read-only output folder",
            &["calibrate", cfg.to_str().unwrap(), "--out", ro.to_str().unwrap()],
            &["read_only", "output folder"],
            &ro,
        );
    }

    // `rigcal handeye --out` into a folder under a file.
    let (lidar, camera) = Scenario::handheld(12).generate();
    std::fs::write(d.join("lidar.tum"), write_tum(&lidar)).unwrap();
    std::fs::write(d.join("camera.tum"), write_tum(&camera)).unwrap();
    let (code, stderr) = rigcal(
        d,
        &["handeye", "--lidar", "lidar.tum", "--camera", "camera.tum", "--out", "a_file/calib/calibration.json"],
    );
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("a_file/calib") && stderr.contains("output folder"), "{stderr}");
}
