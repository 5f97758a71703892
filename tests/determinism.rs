//! Determinism: the same input and config give bit-identical result files across
//! runs, across rayon pool sizes (`RAYON_NUM_THREADS`) and across the solver's thread options.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn run(rayon_threads: &str, args: &[&str]) {
    let out =
        Command::new(env!("CARGO_BIN_EXE_rigcal")).env("RAYON_NUM_THREADS", rayon_threads).args(args).output().unwrap();
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The demo config with absolute paths, with `extra` appended to its `[solve]` table.
fn demo_config(dir: &Path, name: &str, solve_extra: &str) -> PathBuf {
    let data = repo().join("data/demo/garage");
    let text = std::fs::read_to_string(repo().join("configs/demo.toml"))
        .unwrap()
        .replace("../data/demo/garage", &data.display().to_string())
        .replace("mode = \"joint\"", &format!("mode = \"joint\"\n{solve_extra}"));
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn demo_calibration_is_bit_identical_across_runs_and_thread_counts() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let plain = demo_config(d, "demo.toml", "");
    let threaded = demo_config(d, "demo_threads.toml", "optimizer = { threads = 2 }");
    let single = demo_config(d, "demo_single.toml", "optimizer = { threads = 1 }");
    let runs: [(&str, &Path, &str); 5] =
        [("a", &plain, "1"), ("b", &plain, "1"), ("c", &plain, "2"), ("d", &threaded, "2"), ("e", &single, "2")];
    for (name, cfg, rayon) in runs {
        let out = d.join(name);
        run(rayon, &["calibrate", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    }
    for file in ["calibration.json", "calibration.yaml", "calibration.urdf.xml", "static_transform_publisher.txt"] {
        let reference = read(&d.join("a").join(file));
        assert!(!reference.is_empty());
        for other in ["b", "c", "d", "e"] {
            assert!(read(&d.join(other).join(file)) == reference, "{file} of run {other} differs from run a");
        }
    }
}

#[test]
fn pose_graph_solution_is_bit_identical_across_runs_and_thread_counts() {
    let graph = repo().join("../shared/data/posegraph/parking-garage.g2o");
    let graph = if graph.exists() { graph } else { repo().join("data/demo/sphere2500.g2o") };
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let runs = [("a", "1", "1"), ("b", "1", "1"), ("c", "2", "1"), ("d", "2", "2"), ("e", "1", "2"), ("f", "2", "0")];
    for (name, rayon, threads) in runs {
        let out = d.join(format!("{name}.g2o"));
        run(rayon, &["solve", graph.to_str().unwrap(), "--threads", threads, "--output", out.to_str().unwrap()]);
    }
    let reference = read(&d.join("a.g2o"));
    assert!(reference.len() > 1000);
    for (name, _, _) in &runs[1..] {
        assert!(read(&d.join(format!("{name}.g2o"))) == reference, "solution {name} differs from a");
    }
}
