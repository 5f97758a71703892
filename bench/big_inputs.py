#!/usr/bin/env python3
"""Big inputs: time and peak memory of rigcal on a 1,000,000-pose pose graph and on a
multi-GB MCAP recording, every stage its own subprocess of the release binary.

1. **Pose graph** (``--poses``, default 1,000,000): a long helix of SE(3) poses (``--per-turn``
   poses per turn, radius 20 m, 2.5 m climb per turn, roll / pitch wobble) -- a robot circling a
   building floor after floor -- with noisy odometry between consecutive poses and a loop
   closure from every ``--closure-every``-th pose to the pose one turn below (place
   recognition at a few spots per lap). Odometry noise: 0.005 rad, 0.02 m per axis; loop
   closures: 0.01 rad, 0.05 m; the information matrices say so. The vertices hold the dead
   reckoning of the noisy odometry (as in the g2o benchmark files), so the start has drifted.
   Written as g2o (``VERTEX_SE3:QUAT`` / ``EDGE_SE3:QUAT``), then
   ``rigcal solve FILE --output OUT`` (default chordal initialization when it lowers the cost,
   Levenberg-Marquardt) runs on it.
2. **Recording** (``--bag-gb``, default 3): ``rigcal simulate`` on the handheld garage walk of
   ``configs/simulate_demo.toml`` with every LiDAR frame recorded as PointCloud2
   (``--points`` points per frame, 21 bytes each), no images, 200 Hz IMU, LiDAR odometry and
   VO poses, for as long as it takes to reach the size (duration from a short probe run's bytes
   per second). The bag is written by the project's streaming ``BagWriter`` (zstd chunks,
   indexes). Then ``rigcal inspect BAG`` and ``rigcal calibrate CONFIG`` with the two
   trajectories read from the bag (two-stage, time offset estimated, truth compared).

Peak RSS is ``ru_maxrss`` of each child from ``os.wait4`` (KiB on Linux), which counts the
file pages a memory map has made resident. Times are wall clock. Everything is generated into
one temporary folder (``--tmp``, default the system's), deleted at the end whatever happens.

Usage (from the repository root, after ``cargo build --release --bin rigcal``)::

    python3 bench/big_inputs.py                          # 1M poses + 3 GB bag, prints Markdown
    python3 bench/big_inputs.py --poses 100000 --bag-gb 0.3 --rigcal PATH

Only the Python standard library is used.
"""
from __future__ import annotations

import argparse
import math
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent


def default_rigcal() -> Path:
    target = os.environ.get("CARGO_TARGET_DIR", str(REPO_ROOT / "target"))
    return Path(target) / "release" / "rigcal"


def run_measured(cmd: list[str], log: Path) -> tuple[int, float, float]:
    """Runs `cmd` with stdout/stderr into `log`; returns (exit code, wall seconds, peak RSS MiB)."""
    with open(log, "wb") as out:
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.monotonic() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, wall, usage.ru_maxrss / 1024.0


# --- quaternions (w, x, y, z) -------------------------------------------------------------------


def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def qconj(q):
    return (q[0], -q[1], -q[2], -q[3])


def qrot(q, v):
    w, x, y, z = qmul(qmul(q, (0.0, v[0], v[1], v[2])), qconj(q))
    return (x, y, z)


def qexp(wx, wy, wz):
    a = math.sqrt(wx * wx + wy * wy + wz * wz)
    if a < 1e-12:
        return (1.0, 0.5 * wx, 0.5 * wy, 0.5 * wz)
    s = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), s * wx, s * wy, s * wz)


def qnormalize(q):
    n = math.sqrt(sum(c * c for c in q))
    return tuple(c / n for c in q)


def helix_pose(i: int, per_turn: int):
    """True pose i: position on the helix, heading along it, small roll / pitch wobble."""
    a = 2.0 * math.pi * i / per_turn
    p = (20.0 * math.cos(a), 20.0 * math.sin(a), 2.5 * i / per_turn)
    yaw = a + 0.5 * math.pi
    roll = 0.05 * math.sin(0.37 * i)
    pitch = 0.04 * math.sin(0.23 * i)
    q = qmul(qexp(0.0, 0.0, yaw), qmul(qexp(0.0, pitch, 0.0), qexp(roll, 0.0, 0.0)))
    return p, q


def relative(pi, qi, pj, qj):
    """T_i^-1 T_j."""
    qi_inv = qconj(qi)
    d = (pj[0] - pi[0], pj[1] - pi[1], pj[2] - pi[2])
    return qrot(qi_inv, d), qmul(qi_inv, qj)


def noisy(t, q, rng, sigma_r, sigma_t):
    dq = qexp(rng.gauss(0, sigma_r), rng.gauss(0, sigma_r), rng.gauss(0, sigma_r))
    return (t[0] + rng.gauss(0, sigma_t), t[1] + rng.gauss(0, sigma_t), t[2] + rng.gauss(0, sigma_t)), qnormalize(
        qmul(q, dq)
    )


def info_line(sigma_r: float, sigma_t: float) -> str:
    """Upper triangle of the 6x6 information, g2o order (translation first, then rotation)."""
    it, ir = 1.0 / sigma_t**2, 1.0 / sigma_r**2
    diag = [it, it, it, ir, ir, ir]
    vals = []
    for r in range(6):
        for c in range(r, 6):
            vals.append(f"{diag[r]:g}" if r == c else "0")
    return " ".join(vals)


def edge_line(i, j, t, q) -> str:
    w, x, y, z = q
    return f"EDGE_SE3:QUAT {i} {j} {t[0]:.6f} {t[1]:.6f} {t[2]:.6f} {x:.9f} {y:.9f} {z:.9f} {w:.9f}"


def write_pose_graph(path: Path, n: int, per_turn: int, closure_every: int, seed: int) -> tuple[int, int]:
    """Writes the helix pose graph; returns (vertices, edges)."""
    rng = random.Random(seed)
    odo_r, odo_t, lc_r, lc_t = 0.005, 0.02, 0.01, 0.05
    odo_info, lc_info = info_line(odo_r, odo_t), info_line(lc_r, lc_t)
    truth = [helix_pose(i, per_turn) for i in range(n)]
    edges = []
    # Dead reckoning of the noisy odometry: the initial values.
    p, q = truth[0]
    vertices = [(p, q)]
    for i in range(n - 1):
        t, dq = relative(*truth[i], *truth[i + 1])
        t, dq = noisy(t, dq, rng, odo_r, odo_t)
        edges.append(edge_line(i, i + 1, t, dq) + " " + odo_info)
        step = qrot(q, t)
        p = (p[0] + step[0], p[1] + step[1], p[2] + step[2])
        q = qnormalize(qmul(q, dq))
        vertices.append((p, q))
    for j in range(per_turn, n, closure_every):
        i = j - per_turn
        t, dq = relative(*truth[i], *truth[j])
        t, dq = noisy(t, dq, rng, lc_r, lc_t)
        edges.append(edge_line(i, j, t, dq) + " " + lc_info)
    with open(path, "w", buffering=1 << 20) as f:
        for k, (p, q) in enumerate(vertices):
            w, x, y, z = q
            f.write(f"VERTEX_SE3:QUAT {k} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} {x:.9f} {y:.9f} {z:.9f} {w:.9f}\n")
        f.write("FIX 0\n")
        for e in edges:
            f.write(e + "\n")
    return len(vertices), len(edges)


# --- recording ----------------------------------------------------------------------------------


def simulation_config(duration_s: float, points: int, out_toml: Path) -> None:
    """The demo's simulation config with every LiDAR frame recorded, no images."""
    text = (REPO_ROOT / "configs" / "simulate_demo.toml").read_text()
    replaced = []
    for line in text.splitlines():
        key = line.split("=")[0].strip()
        if key == "duration_s":
            line = f"duration_s = {duration_s:.1f}"
        elif key == "points_per_frame":
            line = f"points_per_frame = {points}"
        elif key == "point_clouds_every":
            line = "point_clouds_every = 1"
        elif key == "images":
            line = 'images = "none"'
        replaced.append(line)
    out_toml.write_text("\n".join(replaced) + "\n")


def calibrate_config(rec: Path, out: Path, path: Path) -> None:
    path.write_text(
        f"""description = "big-input benchmark: LiDAR odometry vs monocular VO from a multi-GB recording"
[output]
folder = "{out}"
[solve]
mode = "two-stage"
[[sensors]]
type = "lidar"
name = "lidar"
trajectory = {{ bag = "{rec / 'recording.mcap'}", topic = "/lidar/odometry" }}
[[sensors]]
type = "camera"
name = "camera"
trajectory = {{ bag = "{rec / 'recording.mcap'}", topic = "/camera/vo/pose" }}
metric = false
[[calibrate]]
reference = "lidar"
target = "camera"
time_offset = {{ estimate = true, range_s = 0.2 }}
truth = "{rec / 'truth.json'}"
"""
    )


def tail(log: Path, lines: int = 15) -> str:
    return "\n".join(log.read_text(errors="replace").splitlines()[-lines:])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rigcal", type=Path, default=default_rigcal())
    ap.add_argument("--poses", type=int, default=1_000_000)
    ap.add_argument("--per-turn", type=int, default=200)
    ap.add_argument("--closure-every", type=int, default=50)
    ap.add_argument("--bag-gb", type=float, default=3.0, help="target recording size (GB = 1e9 bytes); 0 skips it")
    ap.add_argument("--points", type=int, default=100_000, help="LiDAR points per frame")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--tmp", type=Path, default=None, help="folder for the temporary data (deleted afterwards)")
    args = ap.parse_args()
    if not args.rigcal.exists():
        print(f"error: no rigcal binary at {args.rigcal} (cargo build --release --bin rigcal)", file=sys.stderr)
        return 2
    rigcal = str(args.rigcal)
    work = Path(tempfile.mkdtemp(prefix="rigcal-big-", dir=args.tmp))
    rows = []
    failed = False

    def stage(name: str, size: str, cmd: list[str]) -> bool:
        log = work / (name.replace(" ", "_") + ".log")
        code, wall, rss = run_measured(cmd, log)
        rows.append((name, size, code, wall, rss))
        print(f"{name}: exit {code}, {wall:.1f} s, peak RSS {rss:.0f} MiB", file=sys.stderr)
        if code != 0:
            print(tail(log), file=sys.stderr)
        return code == 0

    try:
        if args.poses > 0:
            g2o = work / "helix.g2o"
            t0 = time.monotonic()
            nv, ne = write_pose_graph(g2o, args.poses, args.per_turn, args.closure_every, args.seed)
            gen = time.monotonic() - t0
            mb = g2o.stat().st_size / 1e6
            print(f"pose graph: {nv} poses, {ne} edges, {mb:.0f} MB g2o (generated in {gen:.0f} s)", file=sys.stderr)
            size = f"{nv:,} poses, {ne:,} edges, {mb:.0f} MB g2o"
            ok = stage("solve", size, [rigcal, "solve", str(g2o), "--output", str(work / "solved.g2o")])
            failed |= not ok
            if ok:
                print(tail(work / "solve.log", 8), file=sys.stderr)
            for f in (g2o, work / "solved.g2o"):
                f.unlink(missing_ok=True)
        if args.bag_gb > 0:
            # Probe: bytes per simulated second.
            probe_cfg, probe_out = work / "probe.toml", work / "probe"
            simulation_config(10.0, args.points, probe_cfg)
            code, _, _ = run_measured([rigcal, "simulate", str(probe_cfg), "--out", str(probe_out)], work / "probe.log")
            if code != 0:
                print(tail(work / "probe.log"), file=sys.stderr)
                return 1
            rate = (probe_out / "recording.mcap").stat().st_size / 10.0
            shutil.rmtree(probe_out)
            duration = math.ceil(args.bag_gb * 1e9 / rate / 10.0) * 10.0
            cfg, rec = work / "simulate.toml", work / "recording"
            simulation_config(duration, args.points, cfg)
            ok = stage(
                "simulate",
                f"{duration:.0f} s, {args.points:,} points per LiDAR frame",
                [rigcal, "simulate", str(cfg), "--out", str(rec)],
            )
            failed |= not ok
            if ok:
                bag = rec / "recording.mcap"
                gb = bag.stat().st_size / 1e9
                size = f"{gb:.2f} GB MCAP, {duration:.0f} s"
                failed |= not stage("inspect", size, [rigcal, "inspect", str(bag)])
                cal = work / "calibrate.toml"
                calibrate_config(rec, work / "calibration", cal)
                ok = stage("calibrate", size, [rigcal, "calibrate", str(cal)])
                failed |= not ok
                if ok:
                    print(tail(work / "calibrate.log", 12), file=sys.stderr)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print("| stage | input | exit | wall time | peak RSS |")
    print("|---|---|---|---|---|")
    for name, size, code, wall, rss in rows:
        print(f"| `rigcal {name}` | {size} | {code} | {wall:.1f} s | {rss:.0f} MiB |")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
