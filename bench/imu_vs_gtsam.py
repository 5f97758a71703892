#!/usr/bin/env python3
"""IMU preintegration + GPS (GTSAM's ImuFactorsExample): rigcal vs GTSAM, side by side in one run.

Both sides run the same set-up on ../shared/data/imu/imuAndGPSdata.csv, the one of GTSAM's
examples/ImuFactorsExample.cpp in its default (batch) mode:

* the IMU samples (dt = 0.005 s) between two GPS fixes are preintegrated (gravity 0, as
  ``MakeSharedD(0.0)``; accelerometer / gyroscope white-noise sigmas 0.0003924 / 0.000205689024915,
  integration covariance 1e-8 I) at the latest estimated bias;
* at every fix: an IMU factor, a zero bias between factor (isotropic sigma 1e-3) and a GPS
  position factor (isotropic sigma 1 m) are added, the new state is initialized by predicting from
  the previous estimate, and Levenberg-Marquardt is run on the whole graph from the accumulated
  initial guesses (GTSAM's default LevenbergMarquardtParams; rigcal with relative and absolute
  tolerances 1e-5, GTSAM's defaults); the preintegration is reset with the new bias estimate;
* priors on the first pose (sigmas 0.01 rad, 0.5 m), velocity (0.1 m/s) and bias (1e-3).

Reported for both: the newest position's error against its GPS fix after each solve (RMS and max
over the fixes), the wall time of the whole loop and the time in the LM solves, and the ratios.
GTSAM runs in this Python process (its loop, 20 000 integrateMeasurement calls included, is
Python calling C++); rigcal runs as ``cargo run --release --example imu_factors_example``
(the loop is Rust). The solve-time ratio is the comparable figure; the loop-time ratio includes
the Python overhead on GTSAM's side.

Usage (from the repository root): ``python3 bench/imu_vs_gtsam.py [--reps N] [--csv PATH]``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import gtsam
from gtsam.symbol_shorthand import B, V, X

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CSV = REPO_ROOT.parent / "shared" / "data" / "imu" / "imuAndGPSdata.csv"


def read_csv(path: Path):
    rows = []
    with open(path) as f:
        first = f.readline().strip().split(",")
        if first[0] != "i":
            raise ValueError("first row must be the initial state")
        initial = [float(x) for x in first[1:]]
        for line in f:
            line = line.strip()
            if not line:
                continue
            parts = line.split(",")
            vals = [float(x) for x in parts[1:]]
            rows.append((int(parts[0]), vals))
    return initial, rows


def imu_params():
    p = gtsam.PreintegrationParams.MakeSharedD(0.0)
    p.setAccelerometerCovariance(np.eye(3) * 0.0003924**2)
    p.setGyroscopeCovariance(np.eye(3) * 0.000205689024915**2)
    p.setIntegrationCovariance(np.eye(3) * 1e-8)
    return p


def run_gtsam(initial, rows):
    """GTSAM's ImuFactorsExample (batch LM after every GPS fix)."""
    t_start = time.perf_counter()
    qx, qy, qz, qw = initial[3:7]
    # The file's quaternion is (0, 0, 0, 0); GTSAM's C++ Rot3::Quaternion makes it the identity.
    if qx * qx + qy * qy + qz * qz + qw * qw == 0.0:
        rot = gtsam.Rot3()
    else:
        rot = gtsam.Rot3.Quaternion(qw, qx, qy, qz)
    prior_pose = gtsam.Pose3(rot, gtsam.Point3(*initial[0:3]))
    prior_vel = np.array(initial[7:10])
    prior_bias = gtsam.imuBias.ConstantBias()
    values = gtsam.Values()
    values.insert(X(0), prior_pose)
    values.insert(V(0), prior_vel)
    values.insert(B(0), prior_bias)
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorPose3(X(0), prior_pose,
                                     gtsam.noiseModel.Diagonal.Sigmas(np.array([0.01] * 3 + [0.5] * 3))))
    graph.add(gtsam.PriorFactorVector(V(0), prior_vel, gtsam.noiseModel.Isotropic.Sigma(3, 0.1)))
    bias_noise = gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)
    graph.add(gtsam.PriorFactorConstantBias(B(0), prior_bias, bias_noise))
    gps_noise = gtsam.noiseModel.Isotropic.Sigma(3, 1.0)
    pim = gtsam.PreintegratedImuMeasurements(imu_params(), prior_bias)
    prev_state = gtsam.NavState(prior_pose, prior_vel)
    prev_bias = prior_bias
    k = 0
    dt = 0.005
    errors = []
    solve_seconds = 0.0
    iterations = 0
    for kind, vals in rows:
        if kind == 0:
            pim.integrateMeasurement(np.array(vals[0:3]), np.array(vals[3:6]), dt)
        elif kind == 1:
            k += 1
            graph.add(gtsam.ImuFactor(X(k - 1), V(k - 1), X(k), V(k), B(k - 1), pim))
            graph.add(gtsam.BetweenFactorConstantBias(B(k - 1), B(k), gtsam.imuBias.ConstantBias(), bias_noise))
            z = np.array(vals[0:3])
            graph.add(gtsam.GPSFactor(X(k), gtsam.Point3(*z), gps_noise))
            prop = pim.predict(prev_state, prev_bias)
            values.insert(X(k), prop.pose())
            values.insert(V(k), prop.velocity())
            values.insert(B(k), prev_bias)
            t0 = time.perf_counter()
            opt = gtsam.LevenbergMarquardtOptimizer(graph, values)
            result = opt.optimize()
            solve_seconds += time.perf_counter() - t0
            iterations += opt.iterations()
            pose = result.atPose3(X(k))
            prev_state = gtsam.NavState(pose, result.atVector(V(k)))
            prev_bias = result.atConstantBias(B(k))
            pim.resetIntegrationAndSetBias(prev_bias)
            errors.append(float(np.linalg.norm(pose.translation() - z)))
        else:
            raise ValueError(f"unknown row type {kind}")
    total = time.perf_counter() - t_start
    return {
        "corrections": len(errors),
        "position_error_rms_m": math.sqrt(sum(e * e for e in errors) / len(errors)),
        "position_error_max_m": max(errors),
        "total_seconds": total,
        "solve_seconds": solve_seconds,
        "lm_iterations": iterations,
        "final_bias": list(prev_bias.vector()),
    }


def run_rigcal(csv: Path):
    env = dict(os.environ)
    env.setdefault("CARGO_TARGET_DIR", str(REPO_ROOT / "target"))
    cmd = ["cargo", "run", "--release", "--quiet", "--example", "imu_factors_example", "--", str(csv), "--quiet"]
    out = subprocess.run(cmd, cwd=REPO_ROOT, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"rigcal example failed: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--csv", type=Path, default=DEFAULT_CSV)
    ap.add_argument("--reps", type=int, default=3, help="runs of each side; times are medians")
    args = ap.parse_args()
    initial, rows = read_csv(args.csv)
    # Build the example once before timing anything.
    run_rigcal(args.csv)
    g_runs, r_runs = [], []
    for _ in range(args.reps):
        g_runs.append(run_gtsam(initial, rows))
        r_runs.append(run_rigcal(args.csv))
    med = lambda runs, key: statistics.median(r[key] for r in runs)
    g, r = g_runs[0], r_runs[0]
    print(f"data: {args.csv} ({g['corrections']} GPS fixes), {args.reps} reps, medians of times")
    print("| | position error RMS (m) | max (m) | LM iterations | solve time (s) | loop time (s) |")
    print("|---|---|---|---|---|---|")
    for name, runs in (("GTSAM 4.3 (Python)", g_runs), ("rigcal", r_runs)):
        x = runs[0]
        print(f"| {name} | {x['position_error_rms_m']:.6f} | {x['position_error_max_m']:.6f} | "
              f"{x['lm_iterations']} | {med(runs, 'solve_seconds'):.4f} | {med(runs, 'total_seconds'):.4f} |")
    print(f"ratio rigcal/GTSAM: position RMS {r['position_error_rms_m'] / g['position_error_rms_m']:.4f}, "
          f"max {r['position_error_max_m'] / g['position_error_max_m']:.4f}, "
          f"solve time {med(r_runs, 'solve_seconds') / med(g_runs, 'solve_seconds'):.3f}, "
          f"loop time {med(r_runs, 'total_seconds') / med(g_runs, 'total_seconds'):.3f}")
    print("final bias [acc; gyro]: GTSAM", np.round(g["final_bias"], 7).tolist())
    print("                        rigcal", np.round(r["final_bias"], 7).tolist())


if __name__ == "__main__":
    sys.exit(main())
