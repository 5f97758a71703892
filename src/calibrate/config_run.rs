//! `rigcal calibrate CONFIG.toml`: every `[[calibrate]]` pair of a config through the trajectory
//! pipeline ([`super::pipeline`]), then the result files and a human-readable report.
//!
//! Each sensor is checked and loaded by its plugin and contributes to a
//! [`CalibrationProblem`] (which registers reference trajectories with their covariances). For a
//! pair `T_reference_target`, the reference's trajectory (with the covariances its `noise` or
//! source gives) plays the LiDAR, the target's trajectory the camera; the target's plugin says
//! whether it is metric and gives its VO noise ([`rigcal_sensors::TrajectoryHints`]). The
//! config's solve settings (mode, robust kernel, observability threshold, optimizer) and the
//! pair's initial value, prior and time-offset settings are applied.

use super::pipeline::{calibrate_trajectories, PipelineError, PipelineResult, PipelineSettings, Stage, TimeOffsetMode};
use super::target_run::{run_target_pair, TargetPairResult, TargetRunError};
use super::truth_check::{compare_with_truth, load_truth, TruthComparison};
use crate::calibration_output::{write_files_atomically, CalibrationOutput, OutputError};
use crate::config::{KernelKind, LoadedConfig, Method};
use crate::visualize::plots::{self, Figure};
use crate::visualize::recording::{perturb, read_validation_frame, RecordingError};
use crate::visualize::report::{NoValidationFrame, Report, ReportSection, ValidationSummary};
use crate::visualize::target_report::{Comparison, TargetSection};
use rigcal_engine::{RobustKernel, SE3};
use rigcal_io::Trajectory;
use rigcal_sensors::{CalibrationProblem, LoadProgress, Sensor, SensorData, SensorError};
use rigcal_sim::rig::pose_se3;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::Arc;

/// One calibrated pair.
#[derive(Clone, Debug)]
pub struct PairResult {
    /// Reference (parent) sensor.
    pub reference: String,
    /// Target (child) sensor.
    pub target: String,
    /// The estimate.
    pub result: PipelineResult,
    /// Its error against the pair's `truth` file, when the config names one.
    pub truth: Option<TruthComparison>,
    /// The true `T_reference_target` of that file.
    pub truth_extrinsic: Option<SE3>,
    /// The reference trajectory used (`T_world_reference`), for the report's plots.
    pub reference_trajectory: Trajectory,
    /// The target trajectory used, for the report's plots.
    pub target_trajectory: Trajectory,
    /// The recording (bag) the pair's sensors read, where images and scans may be found for
    /// the validation frame.
    pub recordings: Vec<PathBuf>,
}

/// A whole config's calibration.
#[derive(Clone, Debug)]
pub struct ConfigRun {
    /// Per trajectory pair, in config order.
    pub pairs: Vec<PairResult>,
    /// Per `method = "target"` pair, in config order.
    pub targets: Vec<TargetPairResult>,
    /// The content of `calibration.json` / `.yaml` / URDF / static-tf.
    pub output: CalibrationOutput,
}

/// Why a config could not be calibrated.
#[derive(Debug, thiserror::Error)]
pub enum ConfigRunError {
    /// A sensor's settings or data are wrong.
    #[error("{config}: sensors[{index}] (`{sensor}`): {error}")]
    Sensor {
        /// The config file.
        config: PathBuf,
        /// Index in `[[sensors]]`.
        index: usize,
        /// The sensor.
        sensor: String,
        /// What went wrong.
        error: Box<SensorError>,
    },
    /// A pair cannot be calibrated from the sensors it names.
    #[error("{config}: calibrate[{index}] ({reference} → {target}): {message}")]
    Pair {
        /// The config file.
        config: PathBuf,
        /// Index in `[[calibrate]]`.
        index: usize,
        /// Reference sensor.
        reference: String,
        /// Target sensor.
        target: String,
        /// What is wrong.
        message: String,
    },
    /// The pipeline failed on a pair.
    #[error("{config}: calibrate[{index}] ({reference} → {target}): {error}")]
    Pipeline {
        /// The config file.
        config: PathBuf,
        /// Index in `[[calibrate]]`.
        index: usize,
        /// Reference sensor.
        reference: String,
        /// Target sensor.
        target: String,
        /// What went wrong.
        error: Box<PipelineError>,
    },
    /// A `method = "target"` pair failed.
    #[error("{config}: calibrate[{index}] ({reference} → {target}, method = \"target\"): {error}")]
    Target {
        /// The config file.
        config: PathBuf,
        /// Index in `[[calibrate]]`.
        index: usize,
        /// Reference sensor.
        reference: String,
        /// Target sensor.
        target: String,
        /// What went wrong.
        error: Box<TargetRunError>,
    },
    /// The results could not be rendered or written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// Ctrl-C stopped the run (exit code 130; nothing is written).
    #[error(transparent)]
    Interrupted(#[from] crate::interrupt::Interrupted),
}

impl ConfigRunError {
    /// Whether the error is in the user's input (config, data), not in rigcal.
    pub fn is_input_error(&self) -> bool {
        match self {
            ConfigRunError::Sensor { .. } | ConfigRunError::Pair { .. } => true,
            ConfigRunError::Pipeline { error, .. } => error.is_input_error(),
            ConfigRunError::Target { error, .. } => error.is_input_error(),
            ConfigRunError::Output(_) | ConfigRunError::Interrupted(_) => false,
        }
    }
}

/// Calibrates every pair of `loaded`; `progress(pair, stage)` is called at each stage.
pub fn run_config(loaded: &LoadedConfig, progress: &mut dyn FnMut(&str, Stage)) -> Result<ConfigRun, ConfigRunError> {
    run_config_with_loading(loaded, &mut |_, _| {}, progress)
}

/// [`run_config`], with `load_progress(sensor, progress)` called while a sensor loads (e.g. the
/// LiDAR-inertial odometry over a recording's scans). The sensors' load warnings (degenerate
/// odometry directions, a moving start) are added to the warnings of the pairs they are in.
pub fn run_config_with_loading(
    loaded: &LoadedConfig,
    load_progress: &mut dyn FnMut(&str, LoadProgress),
    progress: &mut dyn FnMut(&str, Stage),
) -> Result<ConfigRun, ConfigRunError> {
    let cfg = &loaded.config;
    let mut problem = CalibrationProblem::new();
    let mut data: HashMap<String, SensorData> = HashMap::new();
    for (index, sensor) in cfg.sensors.iter().enumerate() {
        let err = |error| ConfigRunError::Sensor {
            config: loaded.path.clone(),
            index,
            sensor: sensor.name().to_string(),
            error: Box::new(error),
        };
        sensor.check(&format!("sensors[{index}]")).map_err(err)?;
        crate::interrupt::check()?;
        let d = sensor.load_with_progress(&loaded.base_dir, &mut |p| load_progress(sensor.name(), p)).map_err(err)?;
        sensor.contribute(&d, &mut problem).map_err(err)?;
        data.insert(sensor.name().to_string(), d);
    }
    let solve = &cfg.solve;
    let mode = solve.mode;
    let mut pairs = Vec::new();
    let mut targets = Vec::new();
    let mut extrinsics = Vec::new();
    for (index, pair) in cfg.calibrate.iter().enumerate() {
        crate::interrupt::check()?;
        let pair_err = |message: String| ConfigRunError::Pair {
            config: loaded.path.clone(),
            index,
            reference: pair.reference.clone(),
            target: pair.target.clone(),
            message,
        };
        if pair.method == Method::Target {
            let board =
                pair.board.as_ref().ok_or_else(|| pair_err("method = \"target\" needs a board table".into()))?;
            let recording = match &board.recording {
                Some(f) => loaded.resolve(f),
                None => [&pair.target, &pair.reference]
                    .into_iter()
                    .find_map(|n| cfg.sensor(n).and_then(|s| s.bag()))
                    .map(|b| loaded.resolve(b))
                    .ok_or_else(|| {
                        pair_err(
                            "board.recording: no recording given and neither sensor reads a bag; name the MCAP with the board session"
                                .into(),
                        )
                    })?,
            };
            let truth = match &pair.truth {
                Some(file) => {
                    let path = loaded.resolve(file);
                    let t = load_truth(&path).map_err(|e| pair_err(format!("truth: {e}")))?;
                    let x = pose_se3(&t.lidar_camera, "T_lidar_camera").map_err(|e| pair_err(format!("truth: {e}")))?;
                    Some((path, x))
                }
                None => None,
            };
            let r = run_target_pair(
                index,
                (&pair.reference, &pair.target),
                &recording,
                board,
                pair.time_offset.initial_s.0,
                truth,
            )
            .map_err(|error| ConfigRunError::Target {
                config: loaded.path.clone(),
                index,
                reference: pair.reference.clone(),
                target: pair.target.clone(),
                error: Box::new(error),
            })?;
            extrinsics.push(r.to_output());
            targets.push(r);
            continue;
        }
        let reference = problem
            .reference_trajectory(&pair.reference)
            .map(|r| r.trajectory.clone())
            .or_else(|| data.get(&pair.reference).and_then(|d| d.trajectory.clone()))
            .ok_or_else(|| pair_err(format!("sensor `{}` has no trajectory to serve as reference", pair.reference)))?;
        let target = data
            .get(&pair.target)
            .and_then(|d| d.trajectory.clone())
            .ok_or_else(|| pair_err(format!("sensor `{}` has no trajectory", pair.target)))?;
        let target_sensor = cfg.sensor(&pair.target).ok_or_else(|| pair_err(format!("no sensor `{}`", pair.target)))?;
        let hints = target_sensor.trajectory_hints().map_err(|error| ConfigRunError::Sensor {
            config: loaded.path.clone(),
            index: cfg.sensors.iter().position(|s| s.name() == pair.target).unwrap_or(0),
            sensor: pair.target.clone(),
            error: Box::new(error),
        })?;
        let mut settings = PipelineSettings { camera_metric: hints.metric, mode, ..PipelineSettings::default() };
        if let Some(n) = hints.vo_noise {
            settings.vo_noise = n;
        }
        settings.time_offset = if pair.time_offset.estimate {
            TimeOffsetMode::Auto { center_s: pair.time_offset.initial_s.0, range_s: pair.time_offset.range_s.0 }
        } else {
            TimeOffsetMode::Fixed(pair.time_offset.initial_s.0)
        };
        settings.refine.robust = match solve.robust_kernel.kind {
            KernelKind::None => None,
            KernelKind::Huber => Some(RobustKernel::Huber(solve.robust_kernel.threshold.0)),
            KernelKind::Cauchy => Some(RobustKernel::Cauchy(solve.robust_kernel.threshold.0)),
        };
        settings.refine.observability_threshold = solve.observability_threshold.0;
        settings.refine.solver.max_iterations = solve.optimizer.max_iterations as usize;
        settings.refine.solver.function_tolerance = solve.optimizer.function_tolerance.0;
        settings.refine.solver.threads = solve.optimizer.threads;
        settings.refine.solver.solver = solve.optimizer.algorithm;
        if let Some(sw) = &solve.sliding_window {
            settings.sliding_window = super::pipeline::WindowTiming { window_s: sw.window_s.0, step_s: sw.step_s.0 };
        }
        if let Some(initial) = &pair.initial {
            let x = initial.to_unit_se3().map_err(|m| pair_err(format!("initial: {m}")))?;
            settings.initial = Some(x);
            if let Some(noise) = &pair.prior {
                let r = noise.rotation_deg.to_radians();
                let t = noise.translation_m;
                let cov =
                    nalgebra::Matrix6::from_diagonal(&nalgebra::Vector6::new(r * r, r * r, r * r, t * t, t * t, t * t));
                settings.prior = Some((x, cov));
            }
        } else if pair.prior.is_some() {
            return Err(pair_err("prior: a prior needs `initial` (its mean)".into()));
        }
        let label = format!("{} → {}", pair.reference, pair.target);
        let mut result = calibrate_trajectories(&reference, &target, &settings, &mut |stage| progress(&label, stage))
            .map_err(|source| ConfigRunError::Pipeline {
            config: loaded.path.clone(),
            index,
            reference: pair.reference.clone(),
            target: pair.target.clone(),
            error: Box::new(source),
        })?;
        for name in [&pair.reference, &pair.target] {
            if let Some(d) = data.get(name) {
                result.warnings.extend(d.warnings.iter().map(|w| format!("sensor `{name}`: {w}")));
            }
        }
        let (truth, truth_extrinsic) = match &pair.truth {
            Some(file) => {
                let path = loaded.resolve(file);
                let t = load_truth(&path).map_err(|e| pair_err(format!("truth: {e}")))?;
                let x = pose_se3(&t.lidar_camera, "T_lidar_camera").ok();
                (Some(compare_with_truth(&result, &t, &path).map_err(|e| pair_err(format!("truth: {e}")))?), x)
            }
            None => (None, None),
        };
        let mut recordings = Vec::new();
        for name in [&pair.target, &pair.reference] {
            if let Some(bag) = cfg.sensor(name).and_then(|s| s.bag()) {
                let bag = loaded.resolve(bag);
                if !recordings.contains(&bag) {
                    recordings.push(bag);
                }
            }
        }
        extrinsics.push(result.to_output(&pair.reference, &pair.target));
        pairs.push(PairResult {
            reference: pair.reference.clone(),
            target: pair.target.clone(),
            result,
            truth,
            truth_extrinsic,
            reference_trajectory: reference,
            target_trajectory: target,
            recordings,
        });
    }
    let output = CalibrationOutput::new(extrinsics)?;
    Ok(ConfigRun { pairs, targets, output })
}

impl ConfigRun {
    /// The human-readable report (`report.txt`): per pair the extrinsic, 3σ per axis, scale,
    /// time offset, evidence and warnings.
    pub fn report(&self, loaded: &LoadedConfig) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "rigcal {} calibration report", env!("CARGO_PKG_VERSION"));
        let _ = writeln!(s, "config: {}", loaded.path.display());
        if let Some(d) = &loaded.config.description {
            let _ = writeln!(s, "description: {d}");
        }
        for p in &self.pairs {
            s.push('\n');
            s.push_str(&summary(&p.reference, &p.target, &p.result));
            if let Some(t) = &p.truth {
                s.push_str(&t.summary());
            }
        }
        for t in &self.targets {
            s.push('\n');
            s.push_str(&t.summary());
        }
        for c in self.comparisons() {
            s.push('\n');
            s.push_str(&c.text());
        }
        s
    }

    /// The side-by-side comparisons: every target pair with a trajectory pair of the same
    /// sensors.
    pub fn comparisons(&self) -> Vec<Comparison> {
        let mut out = Vec::new();
        for t in &self.targets {
            for p in self.pairs.iter().filter(|p| p.reference == t.reference && p.target == t.target) {
                out.push(Comparison::new(p, t));
            }
        }
        out
    }

    /// Writes the config's output formats, `report.txt`, `report.html` (self-contained),
    /// `report.md`, the plots (`plot_*.svg` / `.png`) and, where the recording has images and
    /// scans, the validation frame (`overlay.png`, `colored_cloud.ply`) and, for a reference
    /// whose trajectory rigcal's LiDAR-inertial odometry made, that trajectory
    /// (`<sensor>_lio.tum`) into `folder`, all or nothing. With several pairs, the files of pair `k > 0` are prefixed `pair{k}_`.
    pub fn write(&self, loaded: &LoadedConfig, folder: &std::path::Path) -> Result<Vec<PathBuf>, OutputError> {
        let mut files = Vec::new();
        for f in &loaded.config.output.formats {
            let (name, content) = self.output.render(*f)?;
            files.push((name.to_string(), content.into_bytes()));
        }
        files.push(("report.txt".to_string(), self.report(loaded).into_bytes()));
        let mut sections = Vec::new();
        let mut odometry_written: Vec<&str> = Vec::new();
        for (k, p) in self.pairs.iter().enumerate() {
            let prefix = if k == 0 { String::new() } else { format!("pair{k}_") };
            // A reference trajectory made by rigcal's LiDAR-inertial odometry is an output too.
            if !odometry_written.contains(&p.reference.as_str())
                && loaded.config.sensor(&p.reference).is_some_and(runs_odometry)
            {
                odometry_written.push(&p.reference);
                let tum = rigcal_io::trajectory::write_tum(&p.reference_trajectory);
                files.push((format!("{}_lio.tum", p.reference), tum.into_bytes()));
            }
            let (figures, plot_errors) = pair_figures(p);
            for (stem, f) in &figures {
                files.push((format!("{prefix}{stem}.svg"), f.svg.clone().into_bytes()));
                files.push((format!("{prefix}{stem}.png"), f.png.clone()));
            }
            let validation = validation_frame(p, &prefix).map(|(summary, ply)| {
                files.push((summary.overlay_file.clone(), summary.overlay_png.clone()));
                files.push((summary.cloud_file.clone(), ply));
                summary
            });
            let figures = figures.into_iter().map(|(stem, f)| (format!("{prefix}{stem}"), f)).collect();
            sections.push(ReportSection {
                reference: &p.reference,
                target: &p.target,
                result: &p.result,
                truth: p.truth.as_ref(),
                figures,
                validation,
                notes: plot_errors,
            });
        }
        let mut targets = Vec::new();
        for t in &self.targets {
            let overlay_file = format!("target{}_overlay.png", t.index);
            if let Ok((_, png, _)) = &t.overlay {
                files.push((overlay_file.clone(), png.clone()));
            }
            targets.push(TargetSection { pair: t, overlay_file });
        }
        let written = std::fs::read_to_string(&loaded.path).unwrap_or_default();
        let resolved = toml::to_string(&loaded.config).unwrap_or_default();
        let settings = if resolved.is_empty() {
            written
        } else {
            format!(
                "# {} as written:\n{written}\n# the settings as rigcal read them (defaults filled in):\n{resolved}",
                loaded.path.display()
            )
        };
        let report = Report {
            config_path: loaded.path.display().to_string(),
            description: loaded.config.description.clone(),
            settings,
            sections,
            targets,
            comparisons: self.comparisons(),
        };
        files.push(("report.html".to_string(), report.html().into_bytes()));
        files.push(("report.md".to_string(), report.markdown().into_bytes()));
        write_files_atomically(folder, &files)
    }
}

/// Whether a sensor's trajectory is made by rigcal's LiDAR-inertial odometry (an `odometry`
/// source in its settings).
fn runs_odometry(sensor: &dyn Sensor) -> bool {
    serde_json::to_value(sensor).ok().is_some_and(|v| v.get("odometry").is_some_and(|o| !o.is_null()))
}

/// The plots of one pair (file stem, figure) and the messages of those that failed.
fn pair_figures(p: &PairResult) -> (Vec<(String, Figure)>, Vec<String>) {
    let r = &p.result;
    let (sr, st) = r.three_sigma();
    let truth_error = p.truth_extrinsic.map(|x| {
        let e = r.extrinsic.between(&x);
        let w = e.rotation.log();
        let v = e.translation;
        (
            [w.x.abs().to_degrees(), w.y.abs().to_degrees(), w.z.abs().to_degrees()],
            [v.x.abs() * 1e3, v.y.abs() * 1e3, v.z.abs() * 1e3],
        )
    });
    let mut out = Vec::new();
    let mut errors = Vec::new();
    let mut push = |f: Result<Figure, plots::PlotError>| match f {
        Ok(f) => out.push((format!("plot_{}", f.name), f)),
        Err(e) => errors.push(e.to_string()),
    };
    push(plots::render(&plots::TrajectoryPlot::new(&p.reference_trajectory, &p.target_trajectory, r)));
    if !r.pair_residuals.is_empty() {
        push(plots::render(&plots::ResidualTimePlot::new(&r.pair_residuals)));
        push(plots::render(&plots::HistogramPlot::new(&r.pair_residuals)));
    }
    push(plots::render(&plots::SigmaPlot { rotation_deg: sr, translation_mm: st.map(|v| v * 1e3), truth_error }));
    if !r.time_offset_curve.is_empty() {
        push(plots::render(&plots::TimeOffsetPlot {
            curve: r.time_offset_curve.clone(),
            estimate_s: r.time_offset,
            std_s: r.time_offset_std,
        }));
    }
    push(plots::render(&plots::InformationPlot {
        rotation: r.information_eigenvalues.0,
        translation: r.information_eigenvalues.1,
        threshold: r.observability_threshold,
        weak: (r.weak.iter().filter(|w| w.rotation).count(), r.weak.iter().filter(|w| !w.rotation).count()),
    }));
    (out, errors)
}

/// The validation frame of one pair (the image with a scan nearest in time in its recording)
/// and the coloured cloud's PLY, or why there is none.
fn validation_frame(p: &PairResult, prefix: &str) -> Result<(ValidationSummary, Vec<u8>), NoValidationFrame> {
    if p.recordings.is_empty() {
        return Err(NoValidationFrame::NoRecording);
    }
    let frame_error = |e: RecordingError| NoValidationFrame::Frame(Arc::new(e));
    let mut why = Vec::new();
    for bag in &p.recordings {
        let frame = match read_validation_frame(bag, &p.reference_trajectory, p.result.time_offset, None) {
            Ok(f) => f,
            Err(e) => {
                why.push(Arc::new(e));
                continue;
            }
        };
        let x = p.result.extrinsic;
        let v = frame.validate(&x).map_err(frame_error)?;
        let truth = match p.truth_extrinsic {
            Some(t) => Some(frame.edge_score(&t).map_err(frame_error)?.score),
            None => None,
        };
        let perturbed = frame.edge_score(&perturb(&x, 2.0, 0.0)).map_err(frame_error)?.score;
        return Ok((
            ValidationSummary {
                frame: (frame.index, frame.images),
                stamps: (frame.image_stamp, frame.scan_stamp),
                overlay_points: v.overlay_points,
                cloud_points: v.cloud_points,
                edge_score: v.edge.score,
                edge_score_truth: truth,
                edge_score_perturbed: perturbed,
                overlay_file: format!("{prefix}overlay.png"),
                cloud_file: format!("{prefix}colored_cloud.ply"),
                overlay_png: v.overlay_png,
            },
            v.cloud_ply,
        ));
    }
    Err(NoValidationFrame::Unusable(why))
}

/// The summary of one pair, as printed by the CLI and written to the report.
pub fn summary(parent: &str, child: &str, r: &PipelineResult) -> String {
    let mut s = String::new();
    let q = r.extrinsic.rotation.quaternion();
    let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
    let t = r.extrinsic.translation;
    let (sr, st) = r.three_sigma();
    let _ = writeln!(
        s,
        "T_{parent}_{child} ({} mode; {} motion pairs, {} kept by RANSAC, {} inliers at the solution):",
        r.mode, r.pairs, r.ransac_inliers, r.inliers
    );
    let _ = writeln!(s, "  q_xyzw  [{:.6}, {:.6}, {:.6}, {:.6}]", sign * q.i, sign * q.j, sign * q.k, sign * q.w);
    let _ = writeln!(s, "  t_xyz_m [{:.4}, {:.4}, {:.4}]", t.x, t.y, t.z);
    let _ = writeln!(
        s,
        "  3σ rotation (deg, camera axes) [{:.3}, {:.3}, {:.3}], translation (m) [{:.4}, {:.4}, {:.4}]",
        sr[0], sr[1], sr[2], st[0], st[1], st[2]
    );
    if r.scale_std.is_empty() {
        let _ = writeln!(s, "  camera metric (scale 1)");
    } else {
        for (k, (v, sd)) in r.scales.iter().zip(&r.scale_std).enumerate() {
            let _ = writeln!(s, "  camera scale (segment {k}): {v:.5} ± {:.5} camera units per metre (3σ)", 3.0 * sd);
        }
    }
    match (r.time_offset_estimated, r.time_offset_std) {
        (true, Some(sd)) => {
            let _ = writeln!(
                s,
                "  time offset: {:.4} s ± {:.4} s (3σ), t_{parent} = t_{child} + offset",
                r.time_offset,
                3.0 * sd
            );
        }
        _ => {
            let _ = writeln!(s, "  time offset: {:.4} s (given)", r.time_offset);
        }
    }
    if let (Some(first), Some(last)) = (r.window_updates.first(), r.window_updates.last()) {
        let worst = |u: &super::sliding_window::WindowUpdate| {
            (0..3).map(|i| u.covariance[(i, i)].max(0.0).sqrt().to_degrees()).fold(0.0, f64::max)
        };
        let _ = writeln!(
            s,
            "  sliding window: {} updates from t = {:.1} to {:.1} s; largest rotation σ {:.3}° → {:.3}°",
            r.window_updates.len(),
            first.t_end,
            last.t_end,
            worst(first),
            worst(last)
        );
    }
    if r.vo_factors > 0 {
        let _ = writeln!(s, "  VO steps: {} ({} inconsistent with the reference)", r.vo_factors, r.vo_outliers);
    }
    if let Some(n) = &r.noise {
        for (name, t) in [("reference", &n.lidar), ("target", &n.camera)] {
            let v = t.component_variances();
            let _ = writeln!(
                s,
                "  noise of the {name} (from the data): jitter {:.4}° / {:.2} mm per pose, walk {:.4}°/√s / {:.2} mm/√s, \
                 drift {:.4}°/m / {:.2} %",
                v[0].max(0.0).sqrt().to_degrees(),
                1e3 * v[1].max(0.0).sqrt(),
                t.random_walk.rotation.to_degrees(),
                1e3 * t.random_walk.translation,
                t.drift_per_metre.rotation.to_degrees(),
                100.0 * t.drift_per_metre.translation,
            );
        }
        let undetermined = n.undetermined();
        if !undetermined.is_empty() {
            let _ = writeln!(s, "  noise not told apart by the data (their sums are): {}", undetermined.join(", "));
        }
    }
    if r.weak.is_empty() {
        let _ = writeln!(s, "  observability: every direction determined");
    }
    for w in &r.warnings {
        let _ = writeln!(s, "warning: {w}");
    }
    s
}
