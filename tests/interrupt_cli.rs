//! Ctrl-C (SIGINT) during a long run: the run stops with exit code 130 and leaves no output
//! file, neither under its final name nor as a staged temporary.

use std::fmt::Write as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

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
    let mut child = Command::new(env!("CARGO_BIN_EXE_rigcal"))
        .args(["solve", input.to_str().unwrap(), "--max-iterations", "100000", "--function-tolerance", "0"])
        .arg("--output")
        .arg(&output)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Long enough for the handler to be installed; the run itself takes far longer.
    std::thread::sleep(Duration::from_millis(1500));
    assert!(child.try_wait().unwrap().is_none(), "the solve ended before it could be interrupted");
    let status = Command::new("sh").arg("-c").arg(format!("kill -INT {}", child.id())).status().unwrap();
    assert!(status.success());
    // It stops promptly: within the time of one iteration, not the rest of the run (the bound
    // only guards against a hang).
    let deadline = Instant::now() + Duration::from_secs(120);
    let code = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s.code();
        }
        assert!(Instant::now() < deadline, "the solve did not stop after SIGINT");
        std::thread::sleep(Duration::from_millis(50));
    };
    eprintln!("stopped {:.1} s after SIGINT", (Instant::now() - (deadline - Duration::from_secs(120))).as_secs_f64());
    let stderr = std::io::read_to_string(child.stderr.take().unwrap()).unwrap();
    assert_eq!(code, Some(130), "stderr: {stderr}");
    assert!(stderr.contains("interrupted"), "stderr: {stderr}");
    let left: Vec<_> = std::fs::read_dir(&out_dir).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(left.is_empty(), "files left behind: {left:?}");
}
