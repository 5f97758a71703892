//! GTSAM's `ImuFactorsExample` (examples/ImuFactorsExample.cpp, default batch mode) on rigcal's
//! engine: IMU preintegration between GPS fixes, one IMU factor and one bias between factor per
//! fix, a GPS position factor at each fix, and after every fix a Levenberg-Marquardt solve of the
//! whole graph so far, started (as GTSAM's example does) from the accumulated initial guesses,
//! the newest state predicted from the previous solution.
//!
//! Data: `imuAndGPSdata.csv` (`i,N,E,D,qx,qy,qz,qw,vN,vE,vD` initial state; `0,ax,ay,az,gx,gy,gz`
//! IMU samples, dt = 0.005 s; `1,N,E,D,qx,qy,qz,qw` GPS fixes, position used). Same noise
//! values as GTSAM's example: gravity 0 (`MakeSharedD(0.0)`), accelerometer σ 0.0003924 m/s²/√Hz,
//! gyroscope σ 0.000205689024915 rad/s/√Hz, integration covariance 1e-8 I; priors: pose
//! σ = (0.01 rad ×3, 0.5 m ×3), velocity 0.1 m/s, bias 1e-3; bias between σ 1e-3 (isotropic);
//! GPS σ 1 m. The file's initial quaternion is (0, 0, 0, 0), which GTSAM's `Rot3::Quaternion`
//! turns into the identity; so does this example.
//!
//! Prints, per GPS fix, the newest position's error against that fix, then one JSON line with
//! the RMS and maximum of those errors, the wall time of the whole loop and the time spent in
//! the LM solves.
//!
//! `cargo run --release --example imu_factors_example [-- PATH_TO_CSV] [--quiet]`

use anyhow::{bail, Context, Result};
use nalgebra::{Vector3, Vector6};
use rigcal_engine::{
    FactorGraph, Key, NoiseModel, Optimizer, SolverOptions, Values, VariablePrior, VectorVariable, SE3, SO3,
};
use rigcal_factors::{ImuBiasRandomWalk, ImuFactor, ImuParams, NavState, PositionPriorSE3, PreintegratedImu, PriorSE3};
use std::time::Instant;

enum Row {
    Imu(Vector3<f64>, Vector3<f64>),
    Gps(Vector3<f64>),
}

fn parse(path: &str) -> Result<(NavState, Vec<Row>)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {path}"))?;
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let numbers = |n: usize, l: &str| -> Result<Vec<f64>> {
        let v: Vec<f64> =
            l.split(',').skip(1).map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().context("a number")?;
        if v.len() != n {
            bail!("expected {n} numbers, found {}", v.len());
        }
        Ok(v)
    };
    let (_, first) = lines.next().context("empty file")?;
    if !first.starts_with('i') {
        bail!("line 1: expected the initial state row 'i,...'");
    }
    let s = numbers(10, first).context("line 1")?;
    let (qx, qy, qz, qw) = (s[3], s[4], s[5], s[6]);
    let rotation = if qx * qx + qy * qy + qz * qz + qw * qw == 0.0 {
        SO3::identity()
    } else {
        SO3::from_quaternion_coeffs(qw, qx, qy, qz).context("line 1: bad quaternion")?
    };
    let initial = NavState::new(SE3::new(rotation, Vector3::new(s[0], s[1], s[2])), Vector3::new(s[7], s[8], s[9]));
    let mut rows = Vec::new();
    for (i, l) in lines {
        let row = match l.split(',').next() {
            Some("0") => {
                let v = numbers(6, l).with_context(|| format!("line {}", i + 1))?;
                Row::Imu(Vector3::new(v[0], v[1], v[2]), Vector3::new(v[3], v[4], v[5]))
            }
            Some("1") => {
                let v = numbers(7, l).with_context(|| format!("line {}", i + 1))?;
                Row::Gps(Vector3::new(v[0], v[1], v[2]))
            }
            _ => bail!("line {}: unknown row type", i + 1),
        };
        rows.push(row);
    }
    Ok((initial, rows))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quiet = args.iter().any(|a| a == "--quiet");
    let path =
        args.iter().find(|a| !a.starts_with("--")).cloned().unwrap_or_else(|| {
            concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/imu/imuAndGPSdata.csv").to_string()
        });
    let (initial, rows) = parse(&path)?;

    let params = ImuParams {
        gravity: Vector3::zeros(),
        accel_noise_density: 0.0003924,
        gyro_noise_density: 0.000205689024915,
        integration_sigma: 1e-8f64.sqrt(),
    };
    let dt = 0.005;
    let (x, v, b) = (|i: u64| Key::symbol('x', i), |i: u64| Key::symbol('v', i), |i: u64| Key::symbol('b', i));
    let bias_noise = NoiseModel::isotropic(6, 1e-3)?;
    let gps_noise = NoiseModel::isotropic(3, 1.0)?;
    let options = SolverOptions { function_tolerance: 1e-5, absolute_cost_tolerance: 1e-5, ..SolverOptions::default() };

    let started = Instant::now();
    let mut graph = FactorGraph::new();
    let mut values = Values::new();
    let zero_bias = Vector6::zeros();
    values.insert(x(0), initial.pose)?;
    values.insert(v(0), VectorVariable::from_slice(initial.velocity.as_slice()))?;
    values.insert(b(0), VectorVariable::from_slice(zero_bias.as_slice()))?;
    graph.add(PriorSE3::new(x(0), initial.pose, NoiseModel::diagonal(&[0.01, 0.01, 0.01, 0.5, 0.5, 0.5])?));
    graph.add_boxed(Box::new(
        VariablePrior::new(
            v(0),
            Box::new(VectorVariable::from_slice(initial.velocity.as_slice())),
            NoiseModel::isotropic(3, 0.1)?,
        )
        .map_err(anyhow::Error::msg)?,
    ));
    graph.add_boxed(Box::new(
        VariablePrior::new(b(0), Box::new(VectorVariable::from_slice(zero_bias.as_slice())), bias_noise.clone())
            .map_err(anyhow::Error::msg)?,
    ));

    let mut pim = PreintegratedImu::new(params.clone(), zero_bias)?;
    let mut prev_state = initial;
    let mut prev_bias = zero_bias;
    let mut k: u64 = 0;
    let mut errors = Vec::new();
    let mut solve_seconds = 0.0;
    let mut iterations = 0;
    for row in &rows {
        match row {
            Row::Imu(acc, gyro) => pim.integrate(acc, gyro, dt)?,
            Row::Gps(z) => {
                k += 1;
                graph.add(ImuFactor::new(x(k - 1), v(k - 1), x(k), v(k), b(k - 1), pim.clone())?);
                graph.add(ImuBiasRandomWalk::with_noise(b(k - 1), b(k), bias_noise.clone())?);
                graph.add(PositionPriorSE3::new(x(k), *z, gps_noise.clone())?);
                let predicted = pim.predict(&prev_state, &prev_bias);
                values.insert(x(k), predicted.pose)?;
                values.insert(v(k), VectorVariable::from_slice(predicted.velocity.as_slice()))?;
                values.insert(b(k), VectorVariable::from_slice(prev_bias.as_slice()))?;

                let solve_start = Instant::now();
                let mut opt = Optimizer::new(&graph, &values, &[], options.clone())?;
                let summary = opt.run()?.clone();
                let result = opt.values();
                solve_seconds += solve_start.elapsed().as_secs_f64();
                iterations += summary.iterations;

                let pose = *result.get::<SE3>(x(k)).context("pose in the result")?;
                let vel = result.get::<VectorVariable>(v(k)).context("velocity in the result")?;
                let bias = result.get::<VectorVariable>(b(k)).context("bias in the result")?;
                prev_state = NavState::new(pose, Vector3::new(vel.0[0], vel.0[1], vel.0[2]));
                prev_bias = Vector6::from_column_slice(bias.0.as_slice());
                pim.reset(prev_bias)?;
                let err = (pose.translation - z).norm();
                errors.push(err);
                if !quiet {
                    println!(
                        "fix {k:3}: position error {err:.6} m ({:?}, {} iterations)",
                        summary.termination, summary.iterations
                    );
                }
            }
        }
    }
    let total_seconds = started.elapsed().as_secs_f64();
    if errors.is_empty() {
        bail!("no GPS fix in {path}");
    }
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let max = errors.iter().cloned().fold(0.0f64, f64::max);
    println!(
        "{}",
        serde_json::json!({
            "mode": "batch LM over the whole graph after every GPS fix (GTSAM example default)",
            "corrections": errors.len(),
            "position_error_rms_m": rms,
            "position_error_max_m": max,
            "total_seconds": total_seconds,
            "solve_seconds": solve_seconds,
            "lm_iterations": iterations,
            "final_bias": prev_bias.as_slice(),
        })
    );
    Ok(())
}
