//! Ctrl-C (SIGINT) during a long run (`rigcal solve`, `simulate`, `calibrate`): the run stops
//! with exit code 130 and leaves no output file, neither under its final name nor as a staged
//! temporary.

use rigcal::simulate::{load_simulation_config, run_simulation};
use rigcal_sim::rig::ImageRecording;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Starts `rigcal ARGS`, sends SIGINT after `delay` (the run must still be going then), waits
/// for the process to end (the generous bound only guards against a hang) and checks exit code
/// 130, the message, and that `out_dir` is still empty.
fn interrupt_run(args: &[&str], delay: Duration, out_dir: &Path) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rigcal"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(delay);
    assert!(child.try_wait().unwrap().is_none(), "`rigcal {}` ended before it could be interrupted", args[0]);
    let status = Command::new("sh").arg("-c").arg(format!("kill -INT {}", child.id())).status().unwrap();
    assert!(status.success());
    let sent = Instant::now();
    let code = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s.code();
        }
        assert!(sent.elapsed() < Duration::from_secs(120), "`rigcal {}` did not stop after SIGINT", args[0]);
        std::thread::sleep(Duration::from_millis(50));
    };
    eprintln!("rigcal {}: stopped {:.1} s after SIGINT", args[0], sent.elapsed().as_secs_f64());
    let stderr = std::io::read_to_string(child.stderr.take().unwrap()).unwrap();
    assert_eq!(code, Some(130), "stderr: {stderr}");
    assert!(stderr.contains("interrupted"), "stderr: {stderr}");
    let left: Vec<_> = std::fs::read_dir(out_dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(left.is_empty(), "files left behind: {left:?}");
}

/// A 3D pose graph big enough that reading, initializing and solving it takes seconds: a helix
/// of `n` poses with odometry and loop closures to the pose one turn below, vertices perturbed.
fn write_big_pose_graph(path: &Path, n: usize) {
    let per_turn = 100;
    let pose = |i: usize| {
        let a = i as f64 * std::f64::consts::TAU / per_turn as f64;
        let (x, y, z) = (10.0 * a.cos(), 10.0 * a.sin(), 0.02 * i as f64);
        let h = 0.5 * (a + std::f64::consts::FRAC_PI_2);
        (x, y, z, h.sin(), h.cos()) // yaw quaternion (z, w)
    };
    let info = "100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400";
    let mut s = String::with_capacity(n * 200);
    for i in 0..n {
        let (x, y, z, qz, qw) = pose(i);
        let d = ((i * 7919) % 1000) as f64 * 1e-4; // deterministic perturbation
        writeln!(s, "VERTEX_SE3:QUAT {i} {} {} {z} 0 0 {qz} {qw}", x + d, y - d).unwrap();
    }
    let relative = |i: usize, j: usize| {
        // Between two poses of the helix, expressed in i's frame.
        let (xi, yi, zi, qzi, qwi) = pose(i);
        let (xj, yj, zj, qzj, qwj) = pose(j);
        let yaw_i = 2.0 * qzi.atan2(qwi);
        let yaw_j = 2.0 * qzj.atan2(qwj);
        let (dx, dy) = (xj - xi, yj - yi);
        let (c, sn) = (yaw_i.cos(), yaw_i.sin());
        let dyaw = 0.5 * (yaw_j - yaw_i);
        (c * dx + sn * dy, -sn * dx + c * dy, zj - zi, dyaw.sin(), dyaw.cos())
    };
    for i in 0..n {
        for j in [i + 1, i + per_turn] {
            if j < n {
                let (x, y, z, qz, qw) = relative(i, j);
                writeln!(s, "EDGE_SE3:QUAT {i} {j} {x} {y} {z} 0 0 {qz} {qw} {info}").unwrap();
            }
        }
    }
    std::fs::write(path, s).unwrap();
}

#[test]
fn ctrl_c_stops_a_long_solve_with_exit_code_130_and_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("helix.g2o");
    write_big_pose_graph(&input, 150_000);
    let out_dir = dir.path().join("out");
    std::fs::create_dir(&out_dir).unwrap();
    let output = out_dir.join("solved.g2o");
    let args = [
        "solve",
        input.to_str().unwrap(),
        "--max-iterations",
        "100000",
        "--function-tolerance",
        "0",
        "--output",
        output.to_str().unwrap(),
    ];
    // Long enough for the handler to be installed; the run itself takes far longer.
    interrupt_run(&args, Duration::from_millis(1500), &out_dir);
}

#[test]
fn ctrl_c_stops_a_long_simulation_in_its_frame_loop() {
    // Ten minutes of the demo walk with every LiDAR frame recorded: minutes of ray casting.
    let text = std::fs::read_to_string(root().join("configs/simulate_demo.toml")).unwrap();
    let text = text
        .replace("duration_s = 30.0", "duration_s = 600.0")
        .replace("points_per_frame = 2000", "points_per_frame = 24000")
        .replace("images = \"jpeg\"", "images = \"none\"");
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("long.toml");
    std::fs::write(&config, text).unwrap();
    let out_dir = dir.path().join("out");
    std::fs::create_dir(&out_dir).unwrap();
    interrupt_run(
        &["simulate", config.to_str().unwrap(), "--out", out_dir.to_str().unwrap()],
        Duration::from_millis(1500),
        &out_dir,
    );
}

#[test]
fn ctrl_c_stops_a_long_calibration_between_its_stages() {
    // A 30-minute recording of trajectories only (no point clouds, no images): reading and
    // calibrating it takes several seconds.
    let mut cfg = load_simulation_config(&root().join("configs/simulate_demo.toml")).unwrap();
    cfg.duration_s = 1800.0;
    cfg.record.point_clouds_every = 0;
    cfg.record.images = ImageRecording::None;
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("recording");
    run_simulation(&cfg, &recording, &mut |_| {}).unwrap();
    let demo = std::fs::read_to_string(root().join("configs/demo.toml")).unwrap();
    let config = dir.path().join("calibrate.toml");
    // The recording has no scans: the LiDAR side reads the simulated odometry's poses.
    let demo: String = demo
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
    std::fs::write(&config, demo.replace("../data/demo/garage", recording.to_str().unwrap())).unwrap();
    let out_dir = dir.path().join("out");
    std::fs::create_dir(&out_dir).unwrap();
    interrupt_run(
        &["calibrate", config.to_str().unwrap(), "--out", out_dir.to_str().unwrap()],
        Duration::from_millis(1500),
        &out_dir,
    );
}
