//! `rigcal handeye` (the trajectory calibration from two files) and `rigcal calibrate` (from a
//! TOML config), with progress and a summary.

use super::InputError;
use indicatif::{ProgressBar, ProgressStyle};
use rigcal::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineError, PipelineSettings, TimeOffsetMode};
use rigcal::calibration_output::{write_files_atomically, CalibrationOutput};
use rigcal_io::trajectory::{read_trajectory, TrajectoryFormat};
use std::path::{Path, PathBuf};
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

/// Fails early, before a long run, when the output folder `folder` cannot be created or
/// written to (a path component is a file, a read-only folder): an input error naming it.
/// Nothing is created; a probe file in the nearest existing folder is removed at once.
pub(crate) fn check_output_folder(folder: &Path) -> anyhow::Result<()> {
    let mut existing = folder;
    loop {
        match std::fs::metadata(existing) {
            Ok(m) if m.is_dir() => break,
            Ok(_) => {
                return Err(input(format!(
                    "output folder {}: cannot be created, {} is not a folder",
                    folder.display(),
                    existing.display()
                )))
            }
            Err(_) => match existing.parent() {
                Some(p) if !p.as_os_str().is_empty() => existing = p,
                _ => {
                    existing = Path::new(".");
                    break;
                }
            },
        }
    }
    let probe = existing.join(format!(".rigcal-write-probe-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => {
            Err(input(format!("output folder {}: cannot write into {}: {e}", folder.display(), existing.display())))
        }
    }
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
        "sliding-window" => Mode::SlidingWindow,
        m => return Err(input(format!("--mode: expected two-stage, joint or sliding-window, got `{m}`"))),
    };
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
    check_output_folder(&folder)?;
    let lidar = read_trajectory(&a.lidar, a.format).map_err(InputError::from)?;
    let camera = read_trajectory(&a.camera, a.format).map_err(InputError::from)?;
    rigcal::interrupt::check()?;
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
    write_files_atomically(&folder, &[(name, output.to_json()?.into_bytes())])
        .map_err(|e| input(format!("output folder {}: writing {}: {e}", folder.display(), a.out.display())))?;

    print!("{}", rigcal::calibrate::config_run::summary(&a.lidar_frame, &a.camera_frame, &result));
    println!("wrote {}", a.out.display());
    Ok(())
}

/// `rigcal calibrate CONFIG [--out DIR]`.
pub fn run_config_command(config: &std::path::Path, out: Option<PathBuf>) -> anyhow::Result<()> {
    let loaded = rigcal::config::load_config(config).map_err(|e| anyhow::Error::new(InputError(Box::new(e))))?;
    let folder = out.unwrap_or_else(|| loaded.output_folder());
    check_output_folder(&folder)?;
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    bar.enable_steady_tick(Duration::from_millis(120));
    let run = rigcal::calibrate::config_run::run_config_with_loading(
        &loaded,
        &mut |sensor, p| {
            let total = p.total.map(|t| format!("/{t}")).unwrap_or_default();
            bar.set_message(format!("{sensor}: {} {}{total} frames", p.what, p.done));
        },
        &mut |pair, stage| bar.set_message(format!("{pair}: {}", stage.label())),
    );
    bar.finish_and_clear();
    let run = run.map_err(|e| {
        if e.is_input_error() {
            anyhow::Error::new(InputError(Box::new(e)))
        } else {
            anyhow::Error::new(e).context("calibration failed")
        }
    })?;
    let written = run
        .write(&loaded, &folder)
        .map_err(|e| input(format!("output folder {}: writing the results: {e}", folder.display())))?;
    for p in &run.pairs {
        print!("{}", rigcal::calibrate::config_run::summary(&p.reference, &p.target, &p.result));
        if let Some(t) = &p.truth {
            print!("{}", t.summary());
        }
    }
    for t in &run.targets {
        print!("{}", t.summary());
    }
    for c in run.comparisons() {
        print!("{}", c.text());
    }
    for w in &written {
        println!("wrote {}", w.display());
    }
    Ok(())
}
