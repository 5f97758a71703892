//! `rigcal handeye`: the trajectory calibration from two files, with progress and a summary.

use super::InputError;
use indicatif::{ProgressBar, ProgressStyle};
use rigcal::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineSettings, TimeOffsetMode};
use rigcal::calibration_output::{write_files_atomically, CalibrationOutput};
use rigcal_io::trajectory::{read_trajectory_counted, DuplicateStamps, ReadOptions, TrajectoryFormat};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The command's arguments.
#[derive(Clone, Debug, clap::Args)]
pub struct Args {
    /// LiDAR (LiDAR-inertial odometry) trajectory `T_world_lidar`, metric.
    #[arg(long)]
    pub lidar: PathBuf,
    /// Camera (visual SLAM / VO) trajectory `T_c0_camera`.
    #[arg(long)]
    pub camera: PathBuf,
    /// Format of both files (default: detected from the extension and content).
    #[arg(long)]
    pub format: Option<TrajectoryFormat>,
    /// The camera trajectory is metric (stereo, RGB-D, VIO): the scale is not estimated.
    #[arg(long)]
    pub camera_metric: bool,
    /// `auto` (cross-correlation, then estimated), `none` (synchronized: 0) or a known
    /// offset in seconds (`t_lidar = t_camera + offset`).
    #[arg(long, default_value = "auto", allow_hyphen_values = true)]
    pub time_offset: TimeOffset,
    /// Half-width of the automatic time-offset search, seconds.
    #[arg(long, default_value_t = 0.2)]
    pub time_offset_range: f64,
    /// two-stage (camera trajectory with the LiDAR prior, then AX=XB; Zhang et al. 2023), joint, or
    /// sliding-window (the joint problem online over a window, old poses marginalized).
    #[arg(long, default_value = "two-stage", hide_possible_values = true)]
    pub mode: Mode,
    /// Parent / child frame names written to the output.
    #[arg(long, default_value = "lidar")]
    pub lidar_frame: String,
    /// See `--lidar-frame`.
    #[arg(long, default_value = "camera")]
    pub camera_frame: String,
    /// Repeated stamps in either file: `drop-identical` drops a repeat whose pose is exactly the
    /// kept one (ORB-SLAM writes such lines) and refuses one with a different pose, `keep-first`
    /// keeps the first pose of every repeat, `error` refuses any repeat. The summary says how many
    /// were dropped.
    #[arg(long, default_value = "drop-identical", value_name = "error|keep-first|drop-identical")]
    pub duplicate_stamps: DuplicateStamps,
    /// The result file (written atomically: nothing is left on failure).
    #[arg(long, default_value = "calibration.json")]
    pub out: PathBuf,
}

/// `--time-offset`: `auto`, `none` or a number of seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimeOffset {
    /// Found by cross-correlation within `--time-offset-range`, then estimated.
    Auto,
    /// Synchronized sensors: 0, held.
    None,
    /// A known offset, seconds, held.
    Seconds(f64),
}

/// A `--time-offset` value that is neither `auto`, `none` nor a finite number.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("expected auto, none or a number of seconds, got `{0}`")]
pub struct BadTimeOffset(String);

impl std::str::FromStr for TimeOffset {
    type Err = BadTimeOffset;
    fn from_str(s: &str) -> Result<Self, BadTimeOffset> {
        match s {
            "auto" => Ok(TimeOffset::Auto),
            "none" => Ok(TimeOffset::None),
            s => match s.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(TimeOffset::Seconds(v)),
                _ => Err(BadTimeOffset(s.to_string())),
            },
        }
    }
}

/// An input error (exit code 2) with `message`.
pub(crate) fn input(message: String) -> anyhow::Error {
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

/// Runs the command.
pub fn run(a: Args) -> anyhow::Result<()> {
    let time_offset = match a.time_offset {
        TimeOffset::Auto => {
            if !(a.time_offset_range.is_finite() && a.time_offset_range > 0.0) {
                return Err(input(format!(
                    "--time-offset-range must be a positive number of seconds, got {}",
                    a.time_offset_range
                )));
            }
            TimeOffsetMode::Auto { center_s: 0.0, range_s: a.time_offset_range }
        }
        TimeOffset::None => TimeOffsetMode::Fixed(0.0),
        TimeOffset::Seconds(v) => TimeOffsetMode::Fixed(v),
    };
    let mode = a.mode;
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
    let options = ReadOptions { duplicate_stamps: a.duplicate_stamps, ..ReadOptions::default() };
    let (lidar, lidar_repeats) = read_trajectory_counted(&a.lidar, a.format, &options).map_err(InputError::from)?;
    let (camera, camera_repeats) = read_trajectory_counted(&a.camera, a.format, &options).map_err(InputError::from)?;
    let mut repeats = Vec::new();
    for (path, n) in [(&a.lidar, lidar_repeats), (&a.camera, camera_repeats)] {
        if n > 0 {
            let kept = if a.duplicate_stamps == DuplicateStamps::KeepFirst {
                "the first pose of each kept"
            } else {
                "identical poses"
            };
            let line = format!("{}: dropped {n} repeated stamp(s) ({kept}; --duplicate-stamps)", path.display());
            repeats.push(line);
        }
    }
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
    let result = result.map_err(|e| {
        if e.is_input_error() {
            input(format!("{} + {}: {e}", a.lidar.display(), a.camera.display()))
        } else {
            anyhow::Error::new(e).context("calibration failed")
        }
    })?;
    let mut result = result;
    result.warnings.extend(repeats);
    let output = CalibrationOutput::new(vec![result.to_output(&a.lidar_frame, &a.camera_frame)])?;
    write_files_atomically(&folder, &[(name, output.to_json()?.into_bytes())])
        .map_err(|e| input(format!("output folder {}: writing {}: {e}", folder.display(), a.out.display())))?;

    print!("{}", rigcal::calibrate::config_run::summary(&a.lidar_frame, &a.camera_frame, &result));
    println!("wrote {}", a.out.display());
    Ok(())
}
