//! Reading a TUM file (or any file rigcal-io reads) needs neither SQLite, the chessboard
//! detector, the simulator's random generators nor the simulator: `cargo tree` of rigcal-io's
//! normal dependencies (default features, this platform) must not list SQLite, the detector or
//! the simulator, and rigcal-io must add no random generator to what rigcal-engine already
//! brings (its linear algebra, faer, depends on `rand_chacha` / `rand_distr` through its default
//! `rand` feature). With the `db3` feature, rusqlite is there (which shows that the check sees
//! what it looks for).
//!
//! Runs `cargo tree --offline` (the lockfile and the registry cache of the build, no network).

use std::collections::BTreeSet;
use std::process::Command;

/// The package names in the normal dependency closure of `package`, with `features`.
fn normal_closure(package: &str, features: &[&str]) -> BTreeSet<String> {
    tree(package, features, None)
}

/// `package` and its direct normal dependencies.
fn direct_dependencies(package: &str) -> BTreeSet<String> {
    tree(package, &[], Some(1))
}

fn tree(package: &str, features: &[&str], depth: Option<u32>) -> BTreeSet<String> {
    let mut cmd = Command::new(env!("CARGO"));
    cmd.current_dir(env!("CARGO_MANIFEST_DIR")).args([
        "tree",
        "--offline",
        "-p",
        package,
        "-e",
        "normal",
        "--prefix",
        "none",
        "--no-dedupe",
        "--format",
        "{p}",
        "--no-default-features",
    ]);
    if !features.is_empty() {
        cmd.args(["--features", &features.join(",")]);
    }
    if let Some(d) = depth {
        cmd.args(["--depth", &d.to_string()]);
    }
    let out = cmd.output().expect("cargo runs");
    assert!(out.status.success(), "cargo tree failed: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).expect("UTF-8");
    text.lines().filter_map(|l| l.split_whitespace().next()).map(str::to_string).collect()
}

/// Never in rigcal-io's closure.
const FORBIDDEN: [&str; 4] = ["rusqlite", "libsqlite3-sys", "calib-targets-chessboard", "rigcal-sim"];

/// Neither direct dependencies of rigcal-io nor added by it to rigcal-engine's closure (the
/// simulator's random generators).
const NOT_ADDED: [&str; 2] = ["rand_chacha", "rand_distr"];

#[test]
fn reading_files_needs_no_sqlite_chessboard_detector_or_simulator() {
    let deps = normal_closure("rigcal-io", &[]);
    assert!(deps.contains("rigcal-io") && deps.contains("mcap"), "unexpected cargo tree output: {deps:?}");
    let found: Vec<&str> = FORBIDDEN.iter().copied().filter(|name| deps.contains(*name)).collect();
    assert!(found.is_empty(), "rigcal-io's normal dependencies include {found:?}");

    let direct = direct_dependencies("rigcal-io");
    assert!(direct.contains("mcap") && !direct.contains("faer"), "unexpected cargo tree output: {direct:?}");
    let found: Vec<&str> = NOT_ADDED.iter().copied().filter(|name| direct.contains(*name)).collect();
    assert!(found.is_empty(), "rigcal-io depends on {found:?}");

    let engine = normal_closure("rigcal-engine", &[]);
    assert!(engine.contains("rigcal-engine"), "unexpected cargo tree output: {engine:?}");
    let added: Vec<&str> =
        NOT_ADDED.iter().copied().filter(|name| deps.contains(*name) && !engine.contains(*name)).collect();
    assert!(added.is_empty(), "rigcal-io adds {added:?} to rigcal-engine's dependencies");
}

#[test]
fn the_db3_feature_brings_sqlite() {
    let deps = normal_closure("rigcal-io", &["db3"]);
    assert!(deps.contains("rusqlite"), "rusqlite missing with the db3 feature: {deps:?}");
    assert!(!deps.contains("rigcal-sim") && !deps.contains("calib-targets-chessboard"), "{deps:?}");
}

#[test]
fn layers_point_downwards() {
    // rigcal → rigcal-sensors → rigcal-lio → rigcal-io, and rigcal-sim → rigcal-io: the simulator
    // is a dev-dependency of the odometry's and the plugins' tests only.
    for (package, not_below) in [
        ("rigcal-lio", &["rigcal-sim", "rigcal-sensors", "rusqlite", "calib-targets-chessboard"][..]),
        ("rigcal-sim", &["rigcal-lio", "rigcal-sensors", "rusqlite", "calib-targets-chessboard"][..]),
        ("rigcal-sensors", &["rigcal-sim"][..]),
    ] {
        let deps = normal_closure(package, &[]);
        assert!(deps.contains(package) && deps.contains("rigcal-io"), "unexpected cargo tree output: {deps:?}");
        let found: Vec<&str> = not_below.iter().copied().filter(|name| deps.contains(*name)).collect();
        assert!(found.is_empty(), "{package}'s normal dependencies include {found:?}");
    }
}
