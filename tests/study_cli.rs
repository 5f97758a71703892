//! `rigcal study` on the quick grid: the table printed, `study.json` and `study.md` written;
//! a bad grid file exits 2 naming the file and the field and writes nothing; a bad `--modes`
//! value is clap's error.

use std::path::{Path, PathBuf};
use std::process::Command;

fn quick_grid() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/study_quick.toml")
}

fn study(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rigcal")).arg("study").args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn quick_study_writes_json_and_markdown_and_prints_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("study");
    let grid = quick_grid();
    let (code, stdout, stderr) =
        study(&[grid.to_str().unwrap(), "--runs", "2", "--modes", "joint,baseline", "--out", out.to_str().unwrap()]);
    assert_eq!(code, 0, "stdout:\n{stdout}\nstderr:\n{stderr}");
    assert!(stdout.contains("tuning set"), "{stdout}");
    assert!(stdout.contains("| handheld-quick | joint | 2 |"), "{stdout}");
    assert!(stdout.contains("| handheld-quick | baseline | 2 |"), "{stdout}");
    assert!(!stdout.contains("drone-quick"), "the held-out cell ran in the tuning set:\n{stdout}");
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(md.contains("| cell | mode | runs |"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("study.json")).unwrap()).unwrap();
    assert_eq!(json["set"], "tuning");
    assert_eq!(json["runs"], 2);
    let cells = json["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 1);
    let modes = cells[0]["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 2);
    assert_eq!(modes[0]["mode"], "joint");
    assert_eq!(modes[0]["run_records"].as_array().unwrap().len(), 2);
    // The joint mode has a NEES; the baseline none.
    assert!(modes[1]["nees"].is_null());
    assert!(cells[0]["bound"]["rotation_deg"].as_f64().unwrap() > 0.0);
    // Only the two files, no staged temporaries.
    let mut names: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names, ["study.json", "study.md"]);
}

#[test]
fn held_out_flag_runs_only_the_held_out_cells() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("held");
    let grid = quick_grid();
    let (code, stdout, stderr) = study(&[
        grid.to_str().unwrap(),
        "--runs",
        "1",
        "--modes",
        "baseline",
        "--held-out",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("held-out set") && stdout.contains("drone-quick (held out)"), "{stdout}");
    assert!(!stdout.contains("handheld-quick"), "{stdout}");
}

#[test]
fn bad_grid_files_exit_2_naming_the_file_and_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(quick_grid()).unwrap();
    let cases = [
        ("unknown.toml", good.replacen("seed = 1\n", "seed = 1\nspeed_mps = 3.0\n", 1), "speed_mps"),
        (
            "value.toml",
            good.replacen("camera_rate_hz = 10.0", "camera_rate_hz = 100.0", 1),
            "cell[0] (handheld-quick).camera_rate_hz",
        ),
        ("family.toml", good.replacen("family = \"white\"", "family = \"pink\"", 1), "pink"),
    ];
    for (name, text, field) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let out = dir.path().join(format!("out-{name}"));
        let (code, _, stderr) = study(&[path.to_str().unwrap(), "--runs", "1", "--out", out.to_str().unwrap()]);
        assert_eq!(code, 2, "{name}: {stderr}");
        assert!(stderr.contains(name) && stderr.contains(field), "{name}: {stderr}");
        assert!(!out.exists(), "{name}: an output folder was created");
    }
}

#[test]
fn bad_modes_value_is_a_clap_error() {
    let grid = quick_grid();
    let (code, _, stderr) = study(&[grid.to_str().unwrap(), "--modes", "joint,magic"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("invalid value 'magic'") && stderr.contains("--modes"), "{stderr}");
}
