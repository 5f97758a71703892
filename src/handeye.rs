//! `rigcal handeye`: the trajectory calibration from two files, with progress and a summary.

use super::InputError;
use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use rigcal::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineError, PipelineSettings, TimeOffsetMode};
use rigcal::calibration_output::{write_files_atomically, CalibrationOutput};
use rigcal_sensors::trajectory::{read_trajectory, TrajectoryFormat};
use std::path::PathBuf;
use std::time::Duration;

/// The command's arguments.
pub struct Args {
    pub lidar: PathBuf,
    pub camera: PathBuf,
    pub format: Option<TrajectoryFormat>,
    pub camera_metric: bool,
    pub time_offset: String,
    pub time_offset_range: f64,
    pub mode: String,
    pub lidar_frame: String,
    pub camera_frame: String,
    pub out: PathBuf,
}

fn input(message: String) -> anyhow::Error {
    anyhow::Error::new(InputError(message.into()))
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let time_offset = match a.time_offset.as_str() {
        "auto" => {
            if !(a.time_offset_range.is_finite() && a.time_offset_range > 0.0) {
                return Err(input(format!(
                    "--time-offset-range must be a positive number of seconds, got {}",
                    a.time_offset_range
                )));
            }
            TimeOffsetMode::Auto { center_s: 0.0, range_s: a.time_offset_range }
        }
        "none" => TimeOffsetMode::Fixed(0.0),
        s => match s.parse::<f64>() {
            Ok(v) if v.is_finite() => TimeOffsetMode::Fixed(v),
            _ => return Err(input(format!("--time-offset: expected auto, none or a number of seconds, got `{s}`"))),
        },
    };
    let mode = match a.mode.as_str() {
        "two-stage" => Mode::TwoStage,
        "joint" => Mode::Joint,
        m => return Err(input(format!("--mode: expected two-stage or joint, got `{m}`"))),
    };
    let lidar = read_trajectory(&a.lidar, a.format).map_err(InputError::from)?;
    let camera = read_trajectory(&a.camera, a.format).map_err(InputError::from)?;
    let settings =
        PipelineSettings { camera_metric: a.camera_metric, time_offset, mode, ..PipelineSettings::default() };

    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.enable_steady_tick(Duration::from_millis(120));
    let result = calibrate_trajectories(&lidar, &camera, &settings, &mut |stage| bar.set_message(stage.label()));
    bar.finish_and_clear();
    let result = result.map_err(|e| match e {
        PipelineError::Input(_)
        | PipelineError::Degenerate(_)
        | PipelineError::TimeOffset(_)
        | PipelineError::Association(_) => input(format!("{} + {}: {e}", a.lidar.display(), a.camera.display())),
        e => anyhow::Error::new(e).context("calibration failed"),
    })?;
    let output = CalibrationOutput::new(vec![result.to_output(&a.lidar_frame, &a.camera_frame)])?;
    let folder = match a.out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = a
        .out
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| input(format!("--out {}: expected a file name", a.out.display())))?
        .to_string();
    write_files_atomically(&folder, &[(name, output.to_json()?.into_bytes())])
        .with_context(|| format!("writing {}", a.out.display()))?;

    let x = &output.t_lidar_camera;
    let (sr, st) = result.three_sigma();
    println!(
        "T_{}_{} ({} mode, {} motion pairs, {} RANSAC inliers, {} final inliers):",
        a.lidar_frame, a.camera_frame, result.mode, result.pairs, result.ransac_inliers, result.inliers
    );
    println!("  q_xyzw  [{:.6}, {:.6}, {:.6}, {:.6}]", x.q_xyzw[0], x.q_xyzw[1], x.q_xyzw[2], x.q_xyzw[3]);
    println!("  t_xyz_m [{:.4}, {:.4}, {:.4}]", x.t_xyz_m[0], x.t_xyz_m[1], x.t_xyz_m[2]);
    println!(
        "  3σ rotation (deg, camera axes) [{:.3}, {:.3}, {:.3}], translation (m) [{:.4}, {:.4}, {:.4}]",
        sr[0], sr[1], sr[2], st[0], st[1], st[2]
    );
    if a.camera_metric {
        println!("  camera metric (scale 1)");
    } else {
        for (k, (s, sd)) in result.scales.iter().zip(&result.scale_std).enumerate() {
            println!("  camera scale (segment {k}): {s:.5} ± {:.5} camera units per metre (3σ)", 3.0 * sd);
        }
    }
    match (result.time_offset_estimated, result.time_offset_std) {
        (true, Some(sd)) => {
            println!("  time offset: {:.4} s ± {:.4} s (3σ), t_lidar = t_camera + offset", result.time_offset, 3.0 * sd)
        }
        _ => println!("  time offset: {:.4} s (given)", result.time_offset),
    }
    for w in &result.warnings {
        println!("warning: {w}");
    }
    println!("wrote {}", a.out.display());
    Ok(())
}
