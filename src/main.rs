//! The `rigcal` command line.

use clap::{Parser, Subcommand};
use rigcal::solve::SolveError;
use std::process::ExitCode;

mod calibrate_command;
mod handeye;
mod inspect_command;
mod overlay_command;
mod simulate_command;
mod study_command;

#[derive(Parser)]
#[command(name = "rigcal", version, about = "Calibrate LiDAR / camera / IMU rigs on one factor-graph engine")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Optimize a pose graph (g2o: VERTEX_SE3:QUAT / EDGE_SE3:QUAT / VERTEX_SE2 / EDGE_SE2 / FIX)
    /// or a bundle-adjustment problem (BAL). A pose graph's FIX vertices, or else its first
    /// vertex, are held fixed; a BAL problem's gauge is left free (as Ceres does).
    Solve(rigcal::solve::Args),
    /// Calibrate `T_lidar_camera` from a LiDAR trajectory and a camera trajectory (no target,
    /// no field-of-view overlap): time offset, scale, RANSAC closed form, refinement with
    /// observability, then the two-stage (paper) or joint estimate. Writes calibration.json.
    Handeye(handeye::Args),
    /// Run the calibration a TOML config defines (sensors, sources, pairs, mode): writes the
    /// config's result files (calibration.json / .yaml, URDF, static-tf) and report.txt.
    Calibrate(calibrate_command::Args),
    /// Simulate a rig recording with ground truth: a garage or corridor scene, handheld or
    /// ground-robot motion, a Livox-like or spinning LiDAR, an IMU, camera images and the
    /// camera's visual odometry (see configs/simulate_*.toml). Writes recording.mcap, the
    /// trajectories (TUM) and truth.json into DIR, all-or-nothing.
    Simulate(simulate_command::Args),
    /// Check a calibration by eye and by number on a KITTI object frame (--kitti DIR) or on an
    /// image of a rigcal recording (--config C.toml: the first pair's bag, with the scan nearest
    /// in time, deskewed through the LiDAR trajectory): writes overlay.png (LiDAR points coloured
    /// by depth over the greyed image) and colored_cloud.ply (the visible points with the
    /// image's colours) into DIR, all-or-nothing, and prints the edge-alignment score (larger is
    /// better). --perturb-deg / --perturb-m rotate / shift the extrinsic about / along the
    /// camera axis (1,1,1)/√3 to show what a miscalibration does.
    Overlay(overlay_command::Args),
    /// Show what a recording or data file holds: a bag's topics, types, counts, rates and time
    /// range (like `ros2 bag info`), a point cloud's fields and size, or a trajectory's poses,
    /// rate and extent.
    Inspect(inspect_command::Args),
    /// A Monte-Carlo study of the trajectory calibration over a grid of trajectory generators
    /// (motion, noise family, rates, scale, offset, failures): per cell and mode the RMS error,
    /// bias, NEES with its 95 % interval, failures and the efficiency against the Cramér–Rao
    /// bound. Prints the table and writes study.json and study.md into the output folder.
    Study(study_command::Args),
}

/// An error in the user's input (file, config): exit code 2.
#[derive(Debug, thiserror::Error)]
#[error(transparent)]
struct InputError(Box<dyn std::error::Error + Send + Sync + 'static>);

impl From<rigcal_io::ReadError> for InputError {
    fn from(e: rigcal_io::ReadError) -> Self {
        InputError(Box::new(e))
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = rigcal::interrupt::install() {
        eprintln!("warning: Ctrl-C will kill the run instead of stopping it cleanly: {e}");
    }
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            // After Ctrl-C a failing run failed because of it (an output refused, the solver
            // stopped): exit as shells report a SIGINT.
            let interrupted = rigcal::interrupt::requested();
            if interrupted {
                return ExitCode::from(130);
            }
            let input_error = e.chain().any(|c| {
                c.downcast_ref::<SolveError>().is_some_and(|s| s.is_input_error())
                    || c.downcast_ref::<InputError>().is_some()
            });
            ExitCode::from(if input_error { 2 } else { 1 })
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Solve(args) => rigcal::solve::run(&args),
        Command::Handeye(args) => handeye::run(args),
        Command::Calibrate(args) => calibrate_command::run(args),
        Command::Simulate(args) => simulate_command::run(args),
        Command::Overlay(args) => overlay_command::run(args),
        Command::Inspect(args) => inspect_command::run(args),
        Command::Study(args) => study_command::run(args),
    }
}
