//! End-to-end tests of `rigcal solve` on the reference pose graphs in `../shared/data` and on
//! small malformed g2o files in `tests/fixtures/`.
//!
//! Reference figures are GTSAM 4.3 Levenberg-Marquardt from the file's values, as chi2
//! (= 2 × cost = 2 × GTSAM `graph.error`); Ceres figures are Ceres's optimum evaluated in GTSAM's
//! cost.
//!
//! Run with `cargo test --profile release-test --test solve_cli`.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_rigcal");
const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data");
const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures");

fn data(rel: &str) -> String {
    let p = format!("{DATA}/{rel}");
    assert!(Path::new(&p).is_file(), "reference file {p} is missing");
    p
}

fn fixture(name: &str) -> String {
    let p = format!("{FIXTURES}/{name}");
    assert!(Path::new(&p).is_file(), "fixture {p} is missing");
    p
}

/// Runs `rigcal solve FILE ARGS...` and returns the raw process output.
fn run(file: &str, args: &[&str]) -> Output {
    Command::new(BIN).arg("solve").arg(file).args(args).output().expect("running the rigcal binary")
}

/// The `--json` report of one successful run, with the raw stdout kept for exact comparisons.
struct Report {
    json: Value,
    stdout: String,
    cmd: String,
}

impl Report {
    fn f(&self, key: &str) -> f64 {
        self.json[key].as_f64().unwrap_or_else(|| panic!("{}: '{key}' is not a number in {}", self.cmd, self.stdout))
    }
    fn u(&self, key: &str) -> u64 {
        self.json[key].as_u64().unwrap_or_else(|| panic!("{}: '{key}' is not an integer in {}", self.cmd, self.stdout))
    }
    fn b(&self, key: &str) -> bool {
        self.json[key].as_bool().unwrap_or_else(|| panic!("{}: '{key}' is not a bool in {}", self.cmd, self.stdout))
    }
    fn s(&self, key: &str) -> &str {
        self.json[key].as_str().unwrap_or_else(|| panic!("{}: '{key}' is not a string in {}", self.cmd, self.stdout))
    }
    fn chi2(&self) -> f64 {
        2.0 * self.f("final_cost")
    }
    /// The literal text of a top-level number in the JSON (for bit-exact comparisons that do
    /// not depend on the JSON parser's float rounding).
    fn raw_number(&self, key: &str) -> String {
        let pat = format!("\"{key}\":");
        let start =
            self.stdout.find(&pat).unwrap_or_else(|| panic!("{}: no '{key}' in {}", self.cmd, self.stdout)) + pat.len();
        self.stdout[start..].chars().take_while(|c| !matches!(c, ',' | '}')).collect::<String>().trim().to_string()
    }
    /// Per-iteration costs of the `--verbose` log.
    fn log_costs(&self) -> Vec<f64> {
        self.json["summary"]["log"]
            .as_array()
            .unwrap_or_else(|| panic!("{}: no summary.log (was --verbose given?)", self.cmd))
            .iter()
            .map(|r| r["cost"].as_f64().expect("log cost"))
            .collect()
    }
}

/// Runs `rigcal solve FILE ARGS... --json`, asserts success and parses the report.
fn solve(file: &str, args: &[&str]) -> Report {
    let out =
        Command::new(BIN).arg("solve").arg(file).args(args).arg("--json").output().expect("running the rigcal binary");
    let cmd = format!("rigcal solve {} {} --json", file, args.join(" "));
    let stdout = String::from_utf8(out.stdout).expect("utf-8 stdout");
    assert!(
        out.status.success(),
        "{cmd} failed with {:?}\nstderr: {}\nstdout: {stdout}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let json: Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("{cmd}: stdout is not one JSON object ({e}): {stdout}"));
    Report { json, stdout, cmd }
}

fn rel_diff(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
}

fn assert_converged(r: &Report) {
    assert!(r.b("converged"), "{}: not converged (termination {})", r.cmd, r.s("termination"));
}

/// Final chi2 at most `reference * (1 + 1e-3)`.
fn assert_reaches(r: &Report, reference: f64) {
    let chi2 = r.chi2();
    assert!(
        chi2 <= reference * (1.0 + 1e-3),
        "{}: final chi2 {chi2:.7e} is above the reference {reference:.7e} by more than 0.1% (rel {:.3e})",
        r.cmd,
        (chi2 - reference) / reference
    );
}

fn dir_entries(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir).expect("read_dir").map(|e| e.expect("dir entry").path()).collect();
    v.sort();
    v
}

/// GTSAM 4.3 LM from the file's values: (file, final chi2, initial chi2 if known).
const EASY: &[(&str, f64, Option<f64>)] = &[
    ("posegraph/sphere2500.g2o", 1351.40, Some(2.611315e6)),
    ("posegraph/parking-garage.g2o", 1.268385, Some(1.672720e4)),
    ("posegraph2d/input_M3500_g2o.g2o", 137.9149, Some(2.634713e6)),
    ("posegraph2d/intel.g2o", 45.00423, None),
    ("posegraph2d/city10000.g2o", 511.9875, None),
    ("posegraph/smallGrid3D.g2o", 1035.851, None),
    ("posegraph/tinyGrid3D.g2o", 18.62782, None),
    ("posegraph/gtsam_pose3example.txt", 37706.13, None),
];

#[test]
fn lm_reaches_gtsam_optimum_on_3d_and_2d_graphs_with_default_and_no_init() {
    for &(rel, gtsam, gtsam_initial) in EASY {
        let file = data(rel);
        let mut file_costs = Vec::new();
        for init in ["auto", "none"] {
            let r = solve(&file, &["--solver", "lm", "--init", init]);
            assert_converged(&r);
            assert_reaches(&r, gtsam);
            // These graphs have one optimum GTSAM finds: far below it means a different cost.
            assert!(
                r.chi2() >= gtsam * (1.0 - 1e-3),
                "{}: final chi2 {:.7e} is more than 0.1% below GTSAM's {gtsam:.7e}: cost definition differs?",
                r.cmd,
                r.chi2()
            );
            assert!(r.f("final_cost") <= r.f("initial_cost"), "{}: final cost above initial", r.cmd);
            assert!(r.u("variables") > 0 && r.u("factors") > 0, "{}: empty problem", r.cmd);
            if init == "none" {
                assert_eq!(
                    r.f("initial_cost").to_bits(),
                    r.f("file_cost").to_bits(),
                    "{}: with --init none the start must be the file's values",
                    r.cmd
                );
            } else {
                assert!(
                    r.f("initial_cost") <= r.f("file_cost"),
                    "{}: auto init started from a higher cost ({}) than the file's values ({})",
                    r.cmd,
                    r.f("initial_cost"),
                    r.f("file_cost")
                );
            }
            if let Some(initial) = gtsam_initial {
                let file_chi2 = 2.0 * r.f("file_cost");
                assert!(
                    rel_diff(file_chi2, initial) <= 1e-6,
                    "{}: 2*file_cost = {file_chi2:.9e} differs from GTSAM's initial chi2 {initial:.6e} (rel {:.3e})",
                    r.cmd,
                    rel_diff(file_chi2, initial)
                );
            }
            file_costs.push(r.f("file_cost"));
        }
        assert_eq!(file_costs[0].to_bits(), file_costs[1].to_bits(), "{rel}: file_cost depends on --init");
    }
}

#[test]
fn hard_graphs_reach_ceres_optimum_with_default_settings() {
    for (rel, ceres) in [("posegraph/torus3D.g2o", 4.51673e4), ("posegraph/sphere_bignoise_vertex3.g2o", 2.988533e6)] {
        let r = solve(&data(rel), &[]);
        assert_converged(&r);
        assert!(
            r.chi2() <= ceres,
            "{}: final chi2 {:.7e} above Ceres's optimum {ceres:.7e} (rel {:.3e})",
            r.cmd,
            r.chi2(),
            (r.chi2() - ceres) / ceres
        );
        assert!(r.f("final_cost") < r.f("file_cost"), "{}: no progress from the file's values", r.cmd);
    }
}

/// Costs of the `--verbose` log never rise above the previous accepted cost (or the initial
/// cost), and the last one is the reported final cost.
fn assert_monotone(r: &Report) {
    let initial = r.f("initial_cost");
    let costs = r.log_costs();
    let mut prev = initial;
    for (k, &c) in costs.iter().enumerate() {
        assert!(c <= prev, "{}: iteration {} raised the cost from {prev:.9e} to {c:.9e}", r.cmd, k + 1);
        prev = c;
    }
    assert_eq!(costs.len() as u64, r.u("iterations"), "{}: log length differs from iterations", r.cmd);
    if let Some(&last) = costs.last() {
        assert_eq!(last.to_bits(), r.f("final_cost").to_bits(), "{}: final_cost is not the last logged cost", r.cmd);
    }
}

#[test]
fn torus_gauss_newton_and_lm_from_file_values_never_increase_the_cost() {
    let file = data("posegraph/torus3D.g2o");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("gn.g2o");
    let gn = solve(&file, &["--solver", "gn", "--init", "none", "--verbose", "--output", out.to_str().unwrap()]);
    assert!(
        gn.f("final_cost") <= gn.f("initial_cost"),
        "{}: GN final cost {:.9e} above its initial cost {:.9e}",
        gn.cmd,
        gn.f("final_cost"),
        gn.f("initial_cost")
    );
    let term = gn.s("termination");
    assert!(
        term == "cost_increased" || gn.b("converged"),
        "{}: GN neither refused a cost-increasing step nor converged: termination {term}",
        gn.cmd
    );
    assert_monotone(&gn);
    // The written values are the reported ones, not a rejected step.
    let written = solve(out.to_str().unwrap(), &["--init", "none", "--max-iterations", "0"]);
    assert!(
        rel_diff(written.f("file_cost"), gn.f("final_cost")) <= 1e-9,
        "GN output file has cost {:.12e}, the report says {:.12e}",
        written.f("file_cost"),
        gn.f("final_cost")
    );

    // LM from the file's values (GTSAM's start): 20 iterations keep the runtime down.
    let lm = solve(&file, &["--solver", "lm", "--init", "none", "--max-iterations", "20", "--verbose"]);
    assert!(
        lm.f("final_cost") < lm.f("initial_cost"),
        "{}: LM final cost {:.9e} not below initial {:.9e}",
        lm.cmd,
        lm.f("final_cost"),
        lm.f("initial_cost")
    );
    assert!(
        lm.b("converged") || lm.s("termination") == "max_iterations",
        "{}: LM stopped with termination {}",
        lm.cmd,
        lm.s("termination")
    );
    assert!(lm.u("iterations") <= 20, "{}: more than 20 iterations", lm.cmd);
    assert_monotone(&lm);
    // GTSAM LM from the same start stops at chi2 5.99076e4 (after ~100 iterations).
    assert!(lm.chi2() < 1.1 * 5.99076e4, "{}: chi2 {:.6e} after 20 LM iterations", lm.cmd, lm.chi2());
}

#[test]
fn dogleg_reaches_gtsam_optimum_on_sphere2500_and_parking_garage() {
    for (rel, gtsam) in [("posegraph/sphere2500.g2o", 1351.40), ("posegraph/parking-garage.g2o", 1.268385)] {
        let r = solve(&data(rel), &["--solver", "dogleg"]);
        assert_eq!(r.json["summary"]["solver"], "dogleg", "{}: summary.solver", r.cmd);
        assert_converged(&r);
        assert_reaches(&r, gtsam);
        assert!(r.chi2() >= gtsam * (1.0 - 1e-3), "{}: chi2 {:.7e} far below GTSAM's {gtsam}", r.cmd, r.chi2());
    }
}

#[test]
fn cubicle_is_refused_by_default_and_solved_with_project_information() {
    let file = data("posegraph/cubicle.g2o");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cubicle_out.g2o");
    let refused = run(&file, &["--json", "--output", out.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "cubicle: exit status {:?}, stderr {stderr}", refused.status);
    assert!(stderr.contains("5021"), "cubicle: stderr does not give the count 5021: {stderr}");
    assert!(stderr.contains("cubicle.g2o"), "cubicle: stderr does not name the file: {stderr}");
    assert!(refused.stdout.is_empty(), "cubicle: refused run printed to stdout");
    assert!(!out.exists(), "cubicle: refused run created the output file");
    assert!(dir_entries(dir.path()).is_empty(), "cubicle: refused run left {:?}", dir_entries(dir.path()));

    let r = solve(&file, &["--project-information", "--output", out.to_str().unwrap()]);
    assert_eq!(r.u("projected_information_matrices"), 5021, "{}", r.cmd);
    assert_converged(&r);
    assert!(
        r.f("final_cost") < r.f("initial_cost"),
        "{}: final {} not below initial {}",
        r.cmd,
        r.f("final_cost"),
        r.f("initial_cost")
    );
    assert_eq!(r.u("variables"), 5750, "{}", r.cmd);
    assert_eq!(r.u("factors"), 16869, "{}", r.cmd);
    assert!(out.is_file(), "cubicle: --project-information run wrote no output");
    assert_eq!(dir_entries(dir.path()), vec![out.clone()], "cubicle: stray files in the output folder");
}

/// Runs a malformed input with `--output` into an empty folder and checks: exit code 2, the file
/// named on stderr (as `FILE:LINE:` when `line` is given), every `needles` string on stderr,
/// nothing on stdout, and no output or temporary file left.
fn assert_rejected(file: &str, line: Option<usize>, needles: &[&str]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.g2o");
    let o = run(file, &["--json", "--output", out.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "{file}: exit status {:?}, stderr: {stderr}", o.status);
    let located = match line {
        Some(l) => format!("{file}:{l}:"),
        None => file.to_string(),
    };
    assert!(stderr.contains(&located), "{file}: stderr does not contain '{located}': {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "{file}: stderr does not contain '{n}': {stderr}");
    }
    assert!(o.stdout.is_empty(), "{file}: printed to stdout: {}", String::from_utf8_lossy(&o.stdout));
    assert!(!out.exists(), "{file}: the output file was created");
    assert!(dir_entries(dir.path()).is_empty(), "{file}: left {:?} in the output folder", dir_entries(dir.path()));
    stderr
}

#[test]
fn valid_fixtures_solve_so_the_malformed_ones_fail_only_on_their_fault() {
    // Edge 0-1 measures 1.5 m where the poses are 1 m apart, unit information: cost 0.5 * 0.5².
    for name in ["valid_se2.g2o", "valid_se3.g2o"] {
        let r = solve(&fixture(name), &[]);
        assert!(rel_diff(r.f("file_cost"), 0.125) < 1e-12, "{}: file_cost {}", r.cmd, r.f("file_cost"));
        assert!(r.f("final_cost") < 1e-12, "{}: final cost {} (the chain fits exactly)", r.cmd, r.f("final_cost"));
        assert_converged(&r);
    }
}

#[test]
fn malformed_unknown_record_is_rejected_with_line() {
    assert_rejected(&fixture("malformed_unknown_record.g2o"), Some(4), &["VERTEX_XY", "expected"]);
}

#[test]
fn malformed_wrong_number_of_values_is_rejected_with_line() {
    assert_rejected(&fixture("malformed_wrong_count.g2o"), Some(5), &["EDGE_SE2", "expected 11", "found 10"]);
}

#[test]
fn malformed_non_numeric_value_is_rejected_with_line() {
    assert_rejected(&fixture("malformed_non_numeric.g2o"), Some(3), &["'O'", "not a number"]);
}

#[test]
fn malformed_nan_value_is_rejected_with_line() {
    assert_rejected(&fixture("malformed_nan.g2o"), Some(6), &["nan", "expected a finite number"]);
}

#[test]
fn malformed_zero_quaternion_is_rejected_with_line() {
    assert_rejected(&fixture("malformed_zero_quaternion.g2o"), Some(3), &["quaternion", "expected a unit quaternion"]);
}

#[test]
fn malformed_edge_to_undefined_vertex_is_rejected_with_line() {
    // Line 6 is `EDGE_SE2 1 7 ...`; vertex 7 is never defined. The README promises the line.
    assert_rejected(&fixture("malformed_undefined_vertex.g2o"), Some(6), &["7", "not defined"]);
}

#[test]
fn malformed_empty_file_is_rejected() {
    assert_rejected(&fixture("malformed_empty.g2o"), None, &["no vertices and no edges"]);
}

#[test]
fn nonexistent_file_is_rejected_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing").join("nonexistent.g2o");
    let stderr = assert_rejected(missing.to_str().unwrap(), None, &["No such file"]);
    assert_eq!(stderr.matches("No such file").count(), 1, "the I/O error is printed more than once: {stderr}");
}

#[test]
fn g2o_round_trip_keeps_the_optimum() {
    for rel in ["posegraph/sphere2500.g2o", "posegraph2d/intel.g2o"] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("opt.g2o");
        let first = solve(&data(rel), &["--output", out.to_str().unwrap()]);
        assert_converged(&first);
        assert_eq!(dir_entries(dir.path()), vec![out.clone()], "{rel}: stray files beside the output");
        let second = solve(out.to_str().unwrap(), &["--init", "none"]);
        assert!(
            rel_diff(second.f("file_cost"), first.f("final_cost")) <= 1e-9,
            "{rel}: cost of the written graph {:.15e} differs from the reported optimum {:.15e} (rel {:.3e})",
            second.f("file_cost"),
            first.f("final_cost"),
            rel_diff(second.f("file_cost"), first.f("final_cost"))
        );
        assert_converged(&second);
        assert!(second.u("iterations") <= 2, "{}: {} iterations from an optimum", second.cmd, second.u("iterations"));
        assert!(second.f("final_cost") <= second.f("file_cost"), "{}: cost rose", second.cmd);
        assert_eq!(second.u("variables"), first.u("variables"), "{rel}: variables lost in the round trip");
        assert_eq!(second.u("factors"), first.u("factors"), "{rel}: factors lost in the round trip");
    }
}

#[test]
fn threads_1_and_2_are_bit_identical_on_sphere2500() {
    let file = data("posegraph/sphere2500.g2o");
    let dir = tempfile::tempdir().unwrap();
    let runs: Vec<(Report, Vec<u8>)> = ["1", "2"]
        .iter()
        .map(|t| {
            let out = dir.path().join(format!("threads{t}.g2o"));
            let r = solve(&file, &["--threads", t, "--verbose", "--output", out.to_str().unwrap()]);
            assert_eq!(r.json["summary"]["threads"].as_u64(), Some(t.parse().unwrap()), "{}: summary.threads", r.cmd);
            (r, std::fs::read(&out).expect("output file"))
        })
        .collect();
    let (a, b) = (&runs[0].0, &runs[1].0);
    assert_eq!(
        a.raw_number("initial_cost"),
        b.raw_number("initial_cost"),
        "initial_cost differs between thread counts"
    );
    assert_eq!(a.u("iterations"), b.u("iterations"), "iterations differ between --threads 1 and 2");
    assert_eq!(
        a.raw_number("final_cost"),
        b.raw_number("final_cost"),
        "final_cost differs between --threads 1 and --threads 2"
    );
    let (la, lb) = (a.log_costs(), b.log_costs());
    assert_eq!(
        la.iter().map(|c| c.to_bits()).collect::<Vec<_>>(),
        lb.iter().map(|c| c.to_bits()).collect::<Vec<_>>(),
        "per-iteration costs differ: {la:?} vs {lb:?}"
    );
    assert!(runs[0].1 == runs[1].1, "the --output files of --threads 1 and --threads 2 differ");
}

/// Writes the EDGE lines of `src` (optionally preceded by the VERTEX lines of `vertices_from`)
/// to `dst`.
fn splice(dst: &Path, vertices_from: Option<&str>, src: &str) {
    let mut text = String::new();
    if let Some(v) = vertices_from {
        for l in std::fs::read_to_string(v).unwrap().lines().filter(|l| l.starts_with("VERTEX")) {
            text.push_str(l);
            text.push('\n');
        }
    }
    let mut edges = 0;
    for l in std::fs::read_to_string(src).unwrap().lines().filter(|l| l.starts_with("EDGE")) {
        text.push_str(l);
        text.push('\n');
        edges += 1;
    }
    assert!(edges > 0, "{src}: no edges");
    std::fs::write(dst, text).unwrap();
}

#[test]
fn edges_only_m3500_initialized_by_odometry_reaches_gtsam_optimum() {
    let dir = tempfile::tempdir().unwrap();
    let edges_only = dir.path().join("m3500_edges_only.g2o");
    splice(&edges_only, None, &data("posegraph2d/input_M3500_g2o.g2o"));
    let r = solve(edges_only.to_str().unwrap(), &[]);
    assert_eq!(r.u("variables"), 3500, "{}", r.cmd);
    assert_eq!(r.u("factors"), 5453, "{}", r.cmd);
    assert_converged(&r);
    assert_reaches(&r, 137.9149);
    assert!(r.chi2() >= 137.9149 * (1.0 - 1e-3), "{}: chi2 {} far below GTSAM's", r.cmd, r.chi2());
}

#[test]
fn manhattan_edges_only_reaches_the_optimum_it_reaches_from_m3500_vertices() {
    // manhattan.g2o holds M3500's measurements with SE-Sync's information matrices and no
    // vertices. Chaining the odometry must lead to the optimum reached from M3500's vertices.
    let manhattan = data("posegraph2d/manhattan.g2o");
    let dir = tempfile::tempdir().unwrap();
    let with_vertices = dir.path().join("manhattan_with_m3500_vertices.g2o");
    splice(&with_vertices, Some(&data("posegraph2d/input_M3500_g2o.g2o")), &manhattan);
    let chained = solve(&manhattan, &[]);
    let from_vertices = solve(with_vertices.to_str().unwrap(), &[]);
    for r in [&chained, &from_vertices] {
        assert_converged(r);
        assert_eq!(r.u("variables"), 3500, "{}", r.cmd);
        assert_eq!(r.u("factors"), 5453, "{}", r.cmd);
        assert_eq!(r.u("projected_information_matrices"), 0, "{}", r.cmd);
    }
    assert!(
        rel_diff(chained.chi2(), from_vertices.chi2()) <= 1e-6,
        "manhattan: chi2 {:.9e} from the odometry chain vs {:.9e} from M3500's vertices",
        chained.chi2(),
        from_vertices.chi2()
    );
}
