//! Times the trajectory calibration on a long recording: a 10-minute handheld walk, LiDAR at
//! 10 Hz (6000 poses) and the camera at 10 Hz or 30 Hz, in each mode; prints the stage-by-stage
//! wall time and the error.
//!
//! `cargo run --release --example time_handeye [-- MINUTES]`

use rigcal::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineSettings, Stage};
use rigcal::evaluation::synthetic::Scenario;
use rigcal::evaluation::CalibrationError;
use std::time::Instant;

fn main() {
    let minutes: f64 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(10.0);
    for camera_rate in [10.0, 30.0] {
        let s = Scenario {
            duration_s: 60.0 * minutes,
            camera_rate_hz: camera_rate,
            scale: 2.3,
            time_offset_s: 0.03,
            ..Scenario::handheld(3)
        };
        let (lidar, camera) = s.generate();
        for mode in [Mode::TwoStage, Mode::Joint, Mode::SlidingWindow] {
            let settings = PipelineSettings { mode, ..PipelineSettings::default() };
            let t0 = Instant::now();
            let mut last = t0;
            let mut stages: Vec<(Stage, f64)> = Vec::new();
            let mut current: Option<Stage> = None;
            let r = calibrate_trajectories(&lidar, &camera, &settings, &mut |stage| {
                let now = Instant::now();
                if let Some(c) = current {
                    stages.push((c, (now - last).as_secs_f64()));
                }
                current = Some(stage);
                last = now;
            });
            let total = t0.elapsed().as_secs_f64();
            if let Some(c) = current {
                stages.push((c, (Instant::now() - last).as_secs_f64()));
            }
            let detail: Vec<String> = stages.iter().map(|(st, t)| format!("{st:?} {t:.3}")).collect();
            match r {
                Ok(r) => {
                    for w in &r.warnings {
                        eprintln!("  {mode}, {camera_rate} Hz: warning: {w}");
                    }
                    let e = CalibrationError::between(&s.extrinsic, &r.extrinsic);
                    println!(
                        "| {} LiDAR poses, {} camera poses ({camera_rate} Hz) | {mode} | {total:.3} s | {:.4}° / {:.2} mm | {} |",
                        lidar.poses.len(),
                        camera.poses.len(),
                        e.rotation_deg,
                        1000.0 * e.translation_m,
                        detail.join(", ")
                    );
                }
                Err(e) => println!("| {} | {mode} | {total:.3} s | error: {e} | |", lidar.poses.len()),
            }
        }
    }
}
