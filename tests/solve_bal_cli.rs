//! End-to-end tests of `rigcal solve` on bundle-adjustment problems (BAL): the Ladybug problem
//! `problem-49-7776-pre.txt` from `../shared/data/bal/` against Ceres 2.1's optimum, the Schur
//! complement against the plain sparse Cholesky on the same real reprojection problem, the BAL
//! writer's round trip, determinism across thread counts, and malformed files.
//!
//! Reference: Ceres 2.1 LM with SPARSE_SCHUR reaches chi2 = 2 × cost = 2.6688636799e4 px²
//! (`../shared/bench/RESULTS.md`, re-measured by `bench/bal_vs_ceres.py`).

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_rigcal");
const LADYBUG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/bal/problem-49-7776-pre.txt");
const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures");
const CERES_CHI2: f64 = 2.6688636799e4;

fn run(file: &str, args: &[&str]) -> Output {
    Command::new(BIN).arg("solve").arg(file).args(args).output().expect("running the rigcal binary")
}

/// `rigcal solve FILE ARGS --json`: the parsed report and the raw stdout.
fn solve(file: &str, args: &[&str]) -> (Value, String) {
    assert!(Path::new(file).is_file(), "{file} is missing");
    let out = Command::new(BIN).arg("solve").arg(file).args(args).arg("--json").output().unwrap();
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(
        out.status.success(),
        "rigcal solve {file} {args:?}: {:?}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    (serde_json::from_str(stdout.trim()).unwrap(), stdout)
}

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("'{key}' missing in {v}"))
}

#[test]
fn ladybug_reaches_the_ceres_optimum_with_the_dense_schur_complement() {
    let (r, _) = solve(LADYBUG, &[]);
    let chi2 = 2.0 * f(&r, "final_cost");
    assert!(r["converged"].as_bool().unwrap(), "not converged: {}", r["termination"]);
    assert!((chi2 - CERES_CHI2).abs() / CERES_CHI2 < 1e-3, "chi2 {chi2} vs Ceres {CERES_CHI2}");
    let s = &r["summary"];
    assert_eq!(s["linear_solver"], "dense_schur");
    assert_eq!(s["eliminated_blocks"].as_u64(), Some(7776));
    assert_eq!(s["factorized_dimension"].as_u64(), Some(49 * 9));
    assert_eq!(r["variables"].as_u64(), Some(49 + 7776));
    assert_eq!(r["factors"].as_u64(), Some(31843));
    // Initial cost as Ceres computes it (1.7018249214e6 chi2).
    assert!((2.0 * f(&r, "initial_cost") - 1.7018249214e6).abs() / 1.7018249214e6 < 1e-9);
}

#[test]
fn schur_dense_sparse_and_plain_cholesky_take_the_same_steps_on_real_reprojections() {
    let args = |lin: &'static str| vec!["--linear-solver", lin, "--max-iterations", "4"];
    let (full, _) = solve(LADYBUG, &args("sparse_cholesky"));
    assert_eq!(full["summary"]["linear_solver"], "sparse_cholesky");
    assert_eq!(full["summary"]["eliminated_blocks"].as_u64(), Some(0));
    for lin in ["dense_schur", "sparse_schur"] {
        let (r, _) = solve(LADYBUG, &args(lin));
        assert_eq!(r["summary"]["linear_solver"], lin);
        assert_eq!(r["iterations"], full["iterations"], "{lin}");
        let (a, b) = (f(&r, "final_cost"), f(&full, "final_cost"));
        assert!((a - b).abs() / b < 1e-9, "{lin}: cost after 4 iterations {a} vs {b} without Schur");
    }
}

#[test]
fn the_written_problem_reads_back_at_the_optimum() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("opt.bal");
    let (first, _) = solve(LADYBUG, &["--output", out.to_str().unwrap(), "--threads", "2"]);
    let (second, _) = solve(out.to_str().unwrap(), &["--max-iterations", "2"]);
    let (a, b) = (f(&second, "file_cost"), f(&first, "final_cost"));
    // The writer prints 17 significant digits: the cost is reproduced to rounding.
    assert!((a - b).abs() / b < 1e-9, "cost of the written file {a} vs optimum {b}");
    assert!(f(&second, "final_cost") <= a);
}

#[test]
fn one_and_two_threads_give_bit_identical_results() {
    let (_, one) = solve(LADYBUG, &["--threads", "1", "--max-iterations", "6"]);
    let (_, two) = solve(LADYBUG, &["--threads", "2", "--max-iterations", "6"]);
    let cost = |s: &str| {
        let i = s.find("\"final_cost\":").unwrap() + 13;
        s[i..].chars().take_while(|c| !matches!(c, ',' | '}')).collect::<String>()
    };
    assert_eq!(cost(&one), cost(&two));
}

#[test]
fn malformed_bal_files_exit_2_naming_the_line_and_write_nothing() {
    for (name, needle) in [
        ("malformed_camera_index.bal", "malformed_camera_index.bal:3: observation 1: camera index 3 out of range"),
        ("malformed_truncated.bal", "malformed_truncated.bal:11: file ends early: expected camera 0 parameter 8"),
    ] {
        let file = format!("{FIXTURES}/{name}");
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out.bal");
        let o = run(&file, &["--output", out.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {stderr}");
        assert!(stderr.contains(needle), "{name}: {stderr}");
        assert!(!out.exists(), "{name}: output written");
    }
}
