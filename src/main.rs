//! The `rigcal` command line.

use anyhow::Context;
use clap::{Parser, Subcommand};
use rigcal::solve::{solve_file, Initialization, SolveError, SolveReport};
use rigcal_engine::{LinearSolverKind, SolverKind, SolverOptions};
use rigcal_factors::g2o::NonPositiveDefinite;
use std::path::PathBuf;
use std::process::ExitCode;

mod handeye;
mod overlay_command;
mod simulate_command;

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
    Solve {
        /// The g2o or BAL file (by extension .g2o / .bal, else by content).
        file: PathBuf,
        /// Minimizer: lm (Levenberg-Marquardt), gn (Gauss-Newton) or dogleg.
        #[arg(long, default_value = "lm")]
        solver: SolverKind,
        /// Linear solver: auto (Schur complement of the landmarks for bundle adjustment,
        /// sparse Cholesky otherwise), sparse_cholesky, sparse_schur or dense_schur.
        #[arg(long, default_value = "auto")]
        linear_solver: LinearSolverKind,
        /// Maximum number of iterations.
        #[arg(long, default_value_t = 100)]
        max_iterations: usize,
        /// Threads for linearization and factorization (0 = all cores).
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// LM's initial damping relative to diag(H) (default: 1e-8 for pose graphs, whose
        /// first Gauss-Newton steps are good; 1e-4 for bundle adjustment, Ceres's default
        /// initial trust region of 1e4).
        #[arg(long)]
        initial_damping: Option<f64>,
        /// Relative cost decrease below which the solve stops.
        #[arg(long, default_value_t = 1e-6)]
        function_tolerance: f64,
        /// Start from the file's values (none), from the chordal initialization of a 3D graph
        /// (chordal), or from whichever of the two has the lower cost (auto).
        #[arg(long, default_value = "auto")]
        init: Initialization,
        /// Print one JSON object instead of the human summary.
        #[arg(long)]
        json: bool,
        /// Print the per-iteration log (cost, damping, step norm).
        #[arg(long)]
        verbose: bool,
        /// Write the optimized problem to this file, in the input's format (atomically).
        #[arg(long)]
        output: Option<PathBuf>,
        /// Replace information matrices that are not positive definite by the nearest
        /// positive-definite matrix (default: reject the file).
        #[arg(long)]
        project_information: bool,
    },
    /// Calibrate `T_lidar_camera` from a LiDAR trajectory and a camera trajectory (no target,
    /// no field-of-view overlap): time offset, scale, RANSAC closed form, refinement with
    /// observability, then the two-stage (paper) or joint estimate. Writes calibration.json.
    Handeye {
        /// LiDAR (LiDAR-inertial odometry) trajectory `T_world_lidar`, metric.
        #[arg(long)]
        lidar: PathBuf,
        /// Camera (visual SLAM / VO) trajectory `T_c0_camera`.
        #[arg(long)]
        camera: PathBuf,
        /// Format of both files (default: detected from the extension and content).
        #[arg(long)]
        format: Option<rigcal_io::trajectory::TrajectoryFormat>,
        /// The camera trajectory is metric (stereo, RGB-D, VIO): the scale is not estimated.
        #[arg(long)]
        camera_metric: bool,
        /// `auto` (cross-correlation, then estimated), `none` (synchronized: 0) or a known
        /// offset in seconds (`t_lidar = t_camera + offset`).
        #[arg(long, default_value = "auto", allow_hyphen_values = true)]
        time_offset: String,
        /// Half-width of the automatic time-offset search, seconds.
        #[arg(long, default_value_t = 0.2)]
        time_offset_range: f64,
        /// two-stage (camera trajectory with the LiDAR prior, then AX=XB; the paper), joint, or
        /// sliding-window (the joint problem online over a window, old poses marginalized).
        #[arg(long, default_value = "two-stage")]
        mode: String,
        /// Parent / child frame names written to the output.
        #[arg(long, default_value = "lidar")]
        lidar_frame: String,
        /// See `--lidar-frame`.
        #[arg(long, default_value = "camera")]
        camera_frame: String,
        /// The result file (written atomically: nothing is left on failure).
        #[arg(long, default_value = "calibration.json")]
        out: PathBuf,
    },
    /// Run the calibration a TOML config defines (sensors, sources, pairs, mode): writes the
    /// config's result files (calibration.json / .yaml, URDF, static-tf) and report.txt.
    Calibrate {
        /// The config (see configs/ for annotated examples).
        config: PathBuf,
        /// Output folder (default: the config's `output.folder`, relative to the config).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Simulate a rig recording with ground truth: a garage or corridor scene, handheld or
    /// ground-robot motion, a Livox-like or spinning LiDAR, an IMU, camera images and the
    /// camera's visual odometry (see configs/simulate_*.toml). Writes recording.mcap, the
    /// trajectories (TUM) and truth.json into DIR, all-or-nothing.
    Simulate {
        /// The simulation config.
        config: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Override the config's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Override the config's duration (seconds).
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Check a calibration by eye and by number on a KITTI object frame (--kitti DIR) or on an
    /// image of a rigcal recording (--config C.toml: the first pair's bag, with the scan nearest
    /// in time, deskewed through the LiDAR trajectory): writes overlay.png (LiDAR points coloured
    /// by depth over the greyed image) and colored_cloud.ply (the visible points with the
    /// image's colours) into DIR, all-or-nothing, and prints the edge-alignment score (larger is
    /// better). --perturb-deg / --perturb-m rotate / shift the extrinsic about / along the
    /// camera axis (1,1,1)/√3 to show what a miscalibration does.
    Overlay {
        /// KITTI object folder (velodyne/, calib/, image_2/).
        #[arg(long, conflicts_with = "config", required_unless_present = "config")]
        kitti: Option<PathBuf>,
        /// A rigcal calibration config (its first pair; the sensors' bag has the images and
        /// scans).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Frame number: KITTI NNNNNN, or the image index in the recording.
        #[arg(long)]
        frame: usize,
        /// With --config: `calibrated` (calibration.json from --calibration or the config's
        /// output folder) or `truth` (the pair's truth file).
        #[arg(long, default_value = "calibrated")]
        extrinsic: String,
        /// With --config --extrinsic calibrated: the calibration.json to use.
        #[arg(long)]
        calibration: Option<PathBuf>,
        /// Rotation perturbation, degrees.
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        perturb_deg: f64,
        /// Translation perturbation, metres.
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        perturb_m: f64,
        /// Output folder (required with --kitti; with --config the default is the config's
        /// output folder + /overlay).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Show what a recording or data file holds: a bag's topics, types, counts, rates and time
    /// range (like `ros2 bag info`), a point cloud's fields and size, or a trajectory's poses,
    /// rate and extent.
    Inspect {
        /// An .mcap / .db3 file or rosbag2 folder, a .pcd / .ply cloud, or a trajectory file.
        file: PathBuf,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
    },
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
        Command::Calibrate { config, out } => handeye::run_config_command(&config, out),
        Command::Simulate { config, out, seed, duration } => {
            simulate_command::run_simulate_command(&config, &out, seed, duration)
        }
        Command::Handeye {
            lidar,
            camera,
            format,
            camera_metric,
            time_offset,
            time_offset_range,
            mode,
            lidar_frame,
            camera_frame,
            out,
        } => handeye::run(handeye::Args {
            lidar,
            camera,
            format,
            camera_metric,
            time_offset,
            time_offset_range,
            mode,
            lidar_frame,
            camera_frame,
            out,
        }),
        Command::Overlay { kitti, config, frame, extrinsic, calibration, perturb_deg, perturb_m, out } => {
            overlay_command::run(overlay_command::Args {
                kitti,
                config,
                frame,
                extrinsic,
                calibration,
                perturb_deg,
                perturb_m,
                out,
            })
        }
        Command::Inspect { file, json } => {
            let report = rigcal::inspect::inspect_path(&file).map_err(InputError::from)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{report}");
            }
            Ok(())
        }
        Command::Solve {
            file,
            solver,
            linear_solver,
            max_iterations,
            initial_damping,
            threads,
            function_tolerance,
            init,
            json,
            verbose,
            output,
            project_information,
        } => {
            let options = SolverOptions {
                solver,
                linear_solver,
                max_iterations,
                threads,
                function_tolerance,
                record_iterations: verbose,
                ..SolverOptions::default()
            };
            let policy = if project_information { NonPositiveDefinite::Project } else { NonPositiveDefinite::Error };
            if let Some(d) = initial_damping {
                anyhow::ensure!(d.is_finite() && d > 0.0, "--initial-damping must be a positive number, got {d}");
            }
            let outcome = solve_file(&file, policy, init, options, initial_damping)?;
            let (init_seconds, file_cost) = (outcome.init_seconds, outcome.file_cost);
            let s = &outcome.summary;
            if let Some(out) = &output {
                let text =
                    outcome.problem.to_file_string(&outcome.values, &outcome.fixed).map_err(anyhow::Error::msg)?;
                rigcal::output::write_atomic(out, text.as_bytes())
                    .with_context(|| format!("writing {}", out.display()))?;
            }
            if json {
                let report = SolveReport {
                    file: file.display().to_string(),
                    initial_cost: s.initial_cost,
                    final_cost: s.final_cost,
                    iterations: s.iterations,
                    converged: s.converged,
                    termination: s.termination,
                    solve_seconds: s.total_seconds + init_seconds,
                    init_seconds,
                    file_cost,
                    variables: s.variables,
                    factors: s.factors,
                    projected_information_matrices: outcome.problem.projected_edges(),
                    summary: s,
                };
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!(
                    "{}: {} variables ({} fixed), {} factors",
                    file.display(),
                    s.variables,
                    s.fixed_variables,
                    s.factors
                );
                for r in &s.log {
                    println!(
                        "  iter {:3}  cost {:.9e}  damping {:.2e}  |step| {:.3e}  tries {}",
                        r.iteration, r.cost, r.damping, r.step_norm, r.tries
                    );
                }
                if outcome.problem.projected_edges() > 0 {
                    println!(
                        "warning: {} information matrices were not positive definite and were projected",
                        outcome.problem.projected_edges()
                    );
                }
                println!(
                    "solver {:?}: cost {:.6e} -> {:.6e} (chi2 {:.6e}) in {} iterations, {} linear solves",
                    s.solver,
                    s.initial_cost,
                    s.final_cost,
                    2.0 * s.final_cost,
                    s.iterations,
                    s.linear_solves
                );
                if init != Initialization::None && outcome.problem.is_3d_pose_graph() {
                    println!(
                        "initialization {init:?}: {init_seconds:.3} s (cost at the file's values {file_cost:.6e})"
                    );
                }
                println!(
                    "termination: {:?} ({}: {})",
                    s.termination,
                    if s.converged { "converged" } else { "NOT converged" },
                    s.termination.description()
                );
                if s.non_finite_steps > 0 {
                    println!(
                        "note: {} trial steps were rejected because a residual or Jacobian was not finite there",
                        s.non_finite_steps
                    );
                }
                if !s.singular_variables.is_empty() {
                    let keys: Vec<String> = s.singular_variables.iter().map(|k| k.to_string()).collect();
                    println!("warning: the normal equations were singular at variable(s) {}", keys.join(", "));
                }
                println!(
                    "linear solver {}: {} of {} unknowns factorized ({} landmark blocks eliminated)",
                    s.linear_solver, s.factorized_dimension, s.dimension, s.eliminated_blocks
                );
                println!(
                    "time: {:.3} s total = setup {:.3} + linearize {:.3} + evaluate {:.3} + factorize {:.3} + solve {:.3} (threads {}, {} factorization, nnz(L) = {})",
                    s.total_seconds,
                    s.setup_seconds,
                    s.linearize_seconds,
                    s.evaluate_seconds,
                    s.factorize_seconds,
                    s.solve_seconds,
                    s.threads,
                    if s.supernodal { "supernodal" } else { "simplicial" },
                    s.factor_nnz
                );
                if let Some(out) = &output {
                    println!("wrote {}", out.display());
                }
            }
            Ok(())
        }
    }
}
