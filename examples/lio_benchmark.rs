//! LiDAR-inertial odometry benchmark on simulated recordings: simulates a handheld walk (garage
//! with the Livox-Horizon-like model, 24,000 points per frame at 10 Hz, 200 Hz IMU; optionally the
//! corridor and the 32-line spinning model), runs `rigcal_lio::LioOdometry` on one
//! thread, and prints per recording: distance travelled, ATE RMSE after SE(3) alignment (m and %
//! of distance), RPE over 1 s (translation m, rotation deg), mean points per frame and the
//! processing speed as a multiple of real time (recording duration / odometry time; the
//! simulation itself is not timed). Ends with one JSON line per recording and mode.
//!
//! With `--smoother N` every recording is run twice: the filter alone and the filter followed by
//! the sliding-window smoother with a window of `N` frames (`LioOptions::smoother`), on the same
//! simulated input; `--smoother-only N` runs just the latter.
//!
//! `cargo run --release --example lio_benchmark [-- --duration 30] [--all] [--smoother N]`

// The odometry options and known start of a simulated input, shared with the LIO tests.
#[path = "../sensors/lio/tests/common/mod.rs"]
mod common;

use anyhow::{bail, Context, Result};
use rigcal_lio::{evaluate, LioOdometry, SmootherOptions};
use rigcal_sim::lidar::{LidarConfig, SpinningConfig};
use rigcal_sim::lio_input::default_config;
use rigcal_sim::lio_input::simulate_lio_input;
use rigcal_sim::scene::{CorridorConfig, SceneConfig};
use std::time::Instant;

fn main() -> Result<()> {
    let mut duration = 30.0;
    let mut all = false;
    let mut modes: Vec<Option<usize>> = vec![None];
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--duration" => duration = args.next().context("--duration needs seconds")?.parse()?,
            "--all" => all = true,
            "--smoother" => modes = vec![None, Some(args.next().context("--smoother needs a window")?.parse()?)],
            "--smoother-only" => modes = vec![Some(args.next().context("--smoother-only needs a window")?.parse()?)],
            other => bail!("unknown argument {other} (use --duration S, --all, --smoother N, --smoother-only N)"),
        }
    }
    let mut cases = vec![("garage_livox", SceneConfig::default(), LidarConfig::default())];
    if all {
        cases.push(("corridor_livox", SceneConfig::Corridor(CorridorConfig::default()), LidarConfig::default()));
        cases.push(("garage_spinning", SceneConfig::default(), LidarConfig::Spinning(SpinningConfig::default())));
    }
    // One thread for the odometry (it uses none of rayon's, but be explicit about the claim).
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let mut json = Vec::new();
    for (name, scene, lidar) in cases {
        let t = Instant::now();
        let input = simulate_lio_input(&default_config(scene, lidar, duration, 7))?;
        let sim_s = t.elapsed().as_secs_f64();
        for &mode in &modes {
            let (state, cov, t0) = common::initial_state(&input);
            let mut options = common::options(&input);
            options.smoother = mode.map(|window| SmootherOptions { window, ..Default::default() });
            let label = match mode {
                Some(w) => format!("{name} filter+smoother(N={w})"),
                None => format!("{name} filter"),
            };
            let mut lio = LioOdometry::new(options, state, cov, t0)?;
            let start = Instant::now();
            pool.install(|| -> Result<()> {
                let mut next = 0;
                for frame in &input.frames {
                    let t_e = frame.stamp_s + lio.options().scan_period_s;
                    while next < input.imu.len() && input.imu[next].stamp <= t_e + 0.01 {
                        lio.push_imu(&input.imu[next])?;
                        next += 1;
                    }
                    lio.process(frame)?;
                }
                lio.finish()?;
                Ok(())
            })?;
            let run_s = start.elapsed().as_secs_f64();
            let traj = lio.trajectory();
            let e = evaluate(&traj.poses, &input.truth, 10);
            let n = input.frames.len();
            let points = input.frames.iter().map(|f| f.len()).sum::<usize>() as f64 / n as f64;
            let recorded = n as f64 * lio.options().scan_period_s;
            let speed = recorded / run_s;
            let corr = lio.estimates().iter().map(|f| f.correspondences as f64).sum::<f64>() / n as f64;
            println!(
                "{label}: {n} frames ({points:.0} points/frame, {corr:.0} correspondences), distance {:.2} m, \
             ATE {:.4} m ({:.3} % of distance, max {:.4} m), RPE(1 s) {:.4} m / {:.4} deg, \
             {:.1} ms/frame = {speed:.1}x real time (simulation {sim_s:.1} s)",
                e.distance_m,
                e.ate_rmse_m,
                e.ate_percent(),
                e.ate_max_m,
                e.rpe_translation_rmse_m,
                e.rpe_rotation_rmse_rad.to_degrees(),
                1e3 * run_s / n as f64,
            );
            json.push(serde_json::json!({
            "recording": name, "smoother_window": mode, "frames": n, "points_per_frame": points, "distance_m": e.distance_m,
            "ate_rmse_m": e.ate_rmse_m, "ate_percent": e.ate_percent(), "ate_max_m": e.ate_max_m,
            "rpe_translation_rmse_m": e.rpe_translation_rmse_m,
            "rpe_rotation_rmse_deg": e.rpe_rotation_rmse_rad.to_degrees(),
            "ms_per_frame": 1e3 * run_s / n as f64, "real_time_factor": speed,
        }));
        }
    }
    for j in json {
        println!("{j}");
    }
    Ok(())
}
