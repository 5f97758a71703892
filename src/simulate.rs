//! `rigcal simulate CONFIG.toml --out DIR`: a simulated rig recording with its ground truth.
//!
//! The simulation config ([`SimulationConfig`]) is read with the same `file:line: key: message`
//! errors as a calibration config; the rig is built and run by
//! [`rigcal_sim::recording`], and the folder receives, all-or-nothing
//! ([`StagedFiles`]):
//!
//! | file | what |
//! |---|---|
//! | `recording.mcap` | the ROS 2 recording (PointCloud2, Imu, images, CameraInfo, VO and LiDAR-odometry poses, TF) |
//! | `lidar_odometry.tum` | `T_odom_lidar`, the LiDAR trajectory (metres, LiDAR clock) |
//! | `camera_vo.tum` | `T_vomap_camera`, the camera's VO trajectory (camera units, camera clock) |
//! | `truth_lidar.tum`, `truth_camera.tum` | the true `T_world_lidar` and `T_world_camera` (LiDAR clock) |
//! | `truth.json` | extrinsics, time offset, scale per VO map, IMU biases, topics and files |
//! | `simulation.toml` | the config that made it (with the seed), to rerun it |

use crate::config::location::{format_path, line_of, parse_path, KeyLocator};
use crate::config::ConfigError;
use crate::output::StagedFiles;
use rigcal_io::bag::mcap_write::{default_options, BagWriter};
use rigcal_io::trajectory::tum::write_tum;
use rigcal_sim::recording::{simulate_recording, Progress, SimulatedRecording};
use rigcal_sim::rig::{SimulationConfig, TopicTruth};
use rigcal_sim::SimulationError;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Why a simulation could not be run or written.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    /// The config is wrong (file, line, key).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The output could not be written.
    #[error("{}: {message}", path.display())]
    Output {
        /// The file or folder.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Ctrl-C stopped the simulation (exit code 130; nothing is written).
    #[error(transparent)]
    Interrupted(#[from] crate::interrupt::Interrupted),
}

/// Reads and checks a simulation config.
pub fn load_simulation_config(path: &Path) -> Result<SimulationConfig, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: path.to_path_buf(), source })?;
    parse_simulation_config(&text, path)
}

/// Parses simulation config text (`path` names it in errors) and checks that the rig builds.
pub fn parse_simulation_config(text: &str, path: &Path) -> Result<SimulationConfig, ConfigError> {
    let locator = KeyLocator::new(text);
    let config: SimulationConfig = toml::from_str(text).map_err(|e| {
        let message = e.message().trim().to_string();
        match e.span() {
            Some(span) => {
                let segments = locator.path_at(span.start);
                ConfigError::Invalid {
                    path: path.to_path_buf(),
                    line: Some(line_of(text, span.start)),
                    key: format_path(&segments),
                    message,
                }
            }
            None => ConfigError::Invalid { path: path.to_path_buf(), line: None, key: String::new(), message },
        }
    })?;
    config.build().map_err(|e| simulation_config_error(&e, path, &locator))?;
    Ok(config)
}

fn simulation_config_error(e: &SimulationError, path: &Path, locator: &KeyLocator) -> ConfigError {
    match e {
        SimulationError::Config { field, expected, got } => {
            let segments = parse_path(field);
            // The key itself when it is written, else the nearest table that is.
            let line = (0..=segments.len()).rev().find_map(|n| locator.line(&segments[..n]));
            ConfigError::Invalid {
                path: path.to_path_buf(),
                line,
                key: field.clone(),
                message: format!("expected {expected}, got {got}"),
            }
        }
        other => ConfigError::Invalid {
            path: path.to_path_buf(),
            line: None,
            key: String::new(),
            message: other.to_string(),
        },
    }
}

/// What a finished simulation wrote.
#[derive(Debug)]
pub struct SimulationRun {
    /// The recording's products and truth.
    pub recording: SimulatedRecording,
    /// The files written.
    pub files: Vec<PathBuf>,
}

/// Runs `config` and writes the recording, the trajectories and the truth into `out`
/// all-or-nothing. `progress` is called after each LiDAR frame.
pub fn run_simulation(
    config: &SimulationConfig,
    out: &Path,
    progress: &mut dyn FnMut(Progress),
) -> Result<SimulationRun, SimulateError> {
    let output_err = |path: &Path, e: &dyn std::fmt::Display| SimulateError::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let rig = config.build().map_err(|e| {
        SimulateError::Config(ConfigError::Invalid {
            path: PathBuf::from("simulation config"),
            line: None,
            key: String::new(),
            message: e.to_string(),
        })
    })?;
    let mut set = StagedFiles::new(out).map_err(|e| output_err(out, &e))?;
    let (file, mcap_tmp) = set.create("recording.mcap").map_err(|e| output_err(&out.join("recording.mcap"), &e))?;
    let mut bag = BagWriter::with_options(
        BufWriter::new(file),
        default_options().compression_level(config.record.zstd_level),
        &mcap_tmp,
    )
    .map_err(|e| output_err(&out.join("recording.mcap"), &e))?;
    let mut recording =
        simulate_recording(&rig, &mut bag, &out.join("recording.mcap"), progress, &crate::interrupt::requested)
            .map_err(|e| match e {
                SimulationError::Interrupted => SimulateError::Interrupted(crate::interrupt::Interrupted),
                e => output_err(&out.join("recording.mcap"), &e),
            })?;
    let writer = bag.finish().map_err(|e| output_err(&out.join("recording.mcap"), &e))?;
    writer.into_inner().map_err(|e| output_err(&out.join("recording.mcap"), &e.error().to_string()))?;

    let mut files: Vec<(&str, String, TopicTruth)> = Vec::new();
    let mut add = |name: &'static str, text: String, count: usize, what: &str| {
        files.push((name, text, TopicTruth { name: name.into(), kind: "tum".into(), count, what: what.into() }));
    };
    add(
        "lidar_odometry.tum",
        write_tum(&recording.lidar_odometry),
        recording.lidar_odometry.len(),
        "LiDAR odometry T_odom_lidar (metres, LiDAR clock)",
    );
    add(
        "camera_vo.tum",
        write_tum(&recording.camera_vo),
        recording.camera_vo.len(),
        "camera VO T_vomap_camera (camera units, camera clock)",
    );
    add(
        "truth_lidar.tum",
        write_tum(&recording.truth_lidar),
        recording.truth_lidar.len(),
        "true T_world_lidar (LiDAR clock)",
    );
    add(
        "truth_camera.tum",
        write_tum(&recording.truth_camera),
        recording.truth_camera.len(),
        "true T_world_camera at the VO stamps (LiDAR clock)",
    );
    recording.truth.files = files.iter().map(|f| f.2.clone()).collect();
    recording.truth.files.push(TopicTruth {
        name: "recording.mcap".into(),
        kind: "mcap".into(),
        count: recording.truth.topics.len(),
        what: "ROS 2 recording (topics listed in `topics`)".into(),
    });
    for (name, text, _) in &files {
        set.write(name, text.as_bytes()).map_err(|e| output_err(&out.join(name), &e))?;
    }
    let truth = serde_json::to_string_pretty(&recording.truth).map_err(|e| output_err(&out.join("truth.json"), &e))?;
    set.write("truth.json", format!("{truth}\n").as_bytes()).map_err(|e| output_err(&out.join("truth.json"), &e))?;
    let used = toml::to_string(config).map_err(|e| output_err(&out.join("simulation.toml"), &e))?;
    set.write(
        "simulation.toml",
        format!("# The config that made this recording (`rigcal simulate simulation.toml`).\n{used}").as_bytes(),
    )
    .map_err(|e| output_err(&out.join("simulation.toml"), &e))?;
    let written = set.commit().map_err(|(path, e)| output_err(&path, &e))?;
    Ok(SimulationRun { recording, files: written })
}
