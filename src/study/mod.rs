//! A Monte-Carlo study of the trajectory calibration
//! ([`crate::calibrate::pipeline::calibrate_trajectories`]) on trajectory generators unlike its
//! own simulator: `rigcal study GRID.toml --runs N`.
//!
//! For every cell of the grid ([`grid`]: motion, noise family and magnitudes, rates, scale,
//! offset, failures, duration) and every run `r` it generates a LiDAR / camera trajectory pair
//! with a known truth ([`generator`], seeded from the study seed, the cell and `r`), calibrates
//! it in each mode asked for (`two-stage`, `joint`, `sliding-window`: the pipeline with
//! `TimeOffsetMode::Auto` over ±0.2 s and otherwise its defaults; `baseline`: the plain
//! least-squares hand-eye of [`baseline`]) and aggregates per cell and mode ([`metrics`]):
//!
//! * the error `e = Log(X_true⁻¹ X_est) = [ω; v]` (rad, m; the right perturbation in the camera
//!   frame, the tangent of the pipeline's covariance);
//! * RMS rotation (°) and translation (mm) error `√(Σ‖ω_i‖²/N)`, `√(Σ‖v_i‖²/N)`, and the bias
//!   `‖Σ ω_i / N‖`, `‖Σ v_i / N‖`;
//! * the mean NEES `Σ e_iᵀ Σ_i⁺ e_i / N` with the pipeline's covariance, directions it reports as
//!   weak excluded (dof `6 − #weak`), and its 95 % interval `[χ²_{0.025}(D), χ²_{0.975}(D)] / N`
//!   (`D` the summed dof; χ² by Wilson–Hilferty): the covariance is consistent when the mean
//!   falls inside;
//! * failures (runs that returned an error): their count and the first message;
//! * the Cramér–Rao bound of the generating model at the truth (the Fisher information of the
//!   independent noise terms with the LiDAR trajectory, the exposure times, the scale, the time
//!   offset and the maps as nuisance; [`generator::cramer_rao_bound`]) and the efficiency
//!   `RMS / √tr(CRB)` for rotation and translation (1: efficient);
//! * the RMS time-offset error (ms) and the RMS relative error of the first map's scale (%).
//!
//! Cells are tuning cells or held-out ones (`held_out = true`, never used for tuning); a study
//! runs one set.

pub mod baseline;
pub mod generator;
pub mod grid;
pub mod metrics;

use crate::calibrate::pipeline::{calibrate_trajectories, Mode, PipelineError, PipelineSettings, TimeOffsetMode};
use generator::{cramer_rao_bound, generate, Truth};
use grid::Cell;
use metrics::{efficiency, error_stats, nees, nees_interval, CramerRao, ErrorStats};
use nalgebra::Vector6;
use serde::Serialize;

/// An estimator of the study.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum StudyMode {
    /// The pipeline in two-stage mode.
    TwoStage,
    /// The pipeline in joint mode.
    Joint,
    /// The pipeline in sliding-window mode.
    SlidingWindow,
    /// The plain least-squares hand-eye ([`baseline`]).
    Baseline,
}

impl std::fmt::Display for StudyMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StudyMode::TwoStage => "two-stage",
            StudyMode::Joint => "joint",
            StudyMode::SlidingWindow => "sliding-window",
            StudyMode::Baseline => "baseline",
        })
    }
}

/// What a study runs.
#[derive(Clone, Debug, PartialEq)]
pub struct StudySettings {
    /// Runs per cell.
    pub runs: usize,
    /// Estimators.
    pub modes: Vec<StudyMode>,
    /// Study seed.
    pub seed: u64,
    /// Run the held-out cells (else the tuning cells).
    pub held_out: bool,
}

/// Why a study stopped.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// Ctrl-C.
    #[error("{}", crate::interrupt::Interrupted)]
    Interrupted,
    /// The grid has no cell of the set asked for.
    #[error("the grid has no {0} cells")]
    EmptySet(&'static str),
}

/// One run of one estimator.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunRecord {
    /// The generator seed of the run.
    pub seed: u64,
    /// `Log(X_true⁻¹ X_est)` (`[ω; v]`, rad, m), when the run succeeded.
    pub error: Option<[f64; 6]>,
    /// The NEES and its dof (pipeline modes).
    pub nees: Option<(f64, usize)>,
    /// Weak directions reported.
    pub weak: usize,
    /// Estimated minus true time offset, seconds.
    pub time_offset_error_s: Option<f64>,
    /// Relative error of the first map's scale (monocular).
    pub scale_error: Option<f64>,
    /// The error message of a failed run.
    pub failure: Option<String>,
}

/// The NEES summary of one cell and estimator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct NeesSummary {
    /// Mean NEES over the runs that have one.
    pub mean: f64,
    /// Mean dof (6 − weak directions).
    pub mean_dof: f64,
    /// The 95 % interval of the mean for a consistent covariance.
    pub interval: (f64, f64),
    /// The mean lies inside the interval.
    pub consistent: bool,
    /// Runs with a NEES.
    pub runs: usize,
}

/// The aggregate of one cell and estimator.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ModeReport {
    /// The estimator.
    pub mode: StudyMode,
    /// Runs.
    pub runs: usize,
    /// Runs that returned an error.
    pub failures: usize,
    /// The first failure's message.
    pub first_failure: Option<String>,
    /// RMS and bias over the successful runs (unobservable directions of the bound projected out).
    pub stats: Option<ErrorStats>,
    /// NEES (pipeline modes).
    pub nees: Option<NeesSummary>,
    /// RMS rotation error over the bound's.
    pub efficiency_rotation: Option<f64>,
    /// RMS translation error over the bound's.
    pub efficiency_translation: Option<f64>,
    /// RMS time-offset error, milliseconds.
    pub rms_time_offset_ms: Option<f64>,
    /// RMS relative scale error, percent.
    pub rms_scale_percent: Option<f64>,
    /// Mean number of weak directions reported.
    pub mean_weak: f64,
    /// Every run.
    pub run_records: Vec<RunRecord>,
}

/// The result of one cell.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CellReport {
    /// The cell as configured.
    pub cell: Cell,
    /// The truth (run 0; the same in every run but for nothing).
    pub truth: Truth,
    /// The Cramér–Rao bound on `X`.
    pub bound: Option<CramerRao>,
    /// Why the bound could not be computed.
    pub bound_error: Option<String>,
    /// Per estimator.
    pub modes: Vec<ModeReport>,
}

/// A whole study of one set.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StudyReport {
    /// `tuning` or `held-out`.
    pub set: &'static str,
    /// Runs per cell.
    pub runs: usize,
    /// Study seed.
    pub seed: u64,
    /// Estimators.
    pub modes: Vec<StudyMode>,
    /// Per cell.
    pub cells: Vec<CellReport>,
}

/// The generator seed of run `r` of the cell with seed `cell_seed`.
pub fn run_seed(study_seed: u64, cell_seed: u64, r: usize) -> u64 {
    let mut z =
        study_seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ cell_seed.wrapping_mul(0xbf58_476d_1ce4_e5b9) ^ r as u64;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn pipeline_mode(m: StudyMode) -> Option<Mode> {
    match m {
        StudyMode::TwoStage => Some(Mode::TwoStage),
        StudyMode::Joint => Some(Mode::Joint),
        StudyMode::SlidingWindow => Some(Mode::SlidingWindow),
        StudyMode::Baseline => None,
    }
}

/// One run of estimator `mode` on `g`.
fn run_one(cell: &Cell, g: &generator::Generated, seed: u64, mode: StudyMode) -> Result<RunRecord, StudyError> {
    let truth = &g.truth;
    let (estimate, covariance, weak, delta, scale) = match pipeline_mode(mode) {
        Some(m) => {
            let settings = PipelineSettings {
                mode: m,
                camera_metric: cell.camera_metric,
                time_offset: TimeOffsetMode::Auto { center_s: 0.0, range_s: 0.2 },
                ..PipelineSettings::default()
            };
            match calibrate_trajectories(&g.lidar, &g.camera, &settings, &mut |_| {}) {
                Ok(r) => {
                    let rt = r.extrinsic.rotation.inverse();
                    let weak: Vec<Vector6<f64>> = r
                        .weak
                        .iter()
                        .map(|w| {
                            let a = rt.act(&nalgebra::Vector3::from(w.axis_lidar));
                            if w.rotation {
                                Vector6::new(a.x, a.y, a.z, 0.0, 0.0, 0.0)
                            } else {
                                Vector6::new(0.0, 0.0, 0.0, a.x, a.y, a.z)
                            }
                        })
                        .collect();
                    (r.extrinsic, Some(r.covariance), weak, r.time_offset, r.scales.first().copied())
                }
                Err(PipelineError::Interrupted) => return Err(StudyError::Interrupted),
                Err(e) => return Ok(failed(seed, e.to_string())),
            }
        }
        None => match baseline::calibrate(&g.lidar, &g.camera, cell.camera_metric) {
            Ok(r) => (r.extrinsic, None, Vec::new(), r.time_offset_s, Some(r.scale)),
            Err(e) => return Ok(failed(seed, format!("baseline: {e}"))),
        },
    };
    let e = truth.extrinsic.between(&estimate).log();
    Ok(RunRecord {
        seed,
        error: Some([e[0], e[1], e[2], e[3], e[4], e[5]]),
        nees: covariance.and_then(|c| nees(&e, &c, &weak)),
        weak: weak.len(),
        time_offset_error_s: Some(delta - truth.time_offset_s),
        scale_error: if cell.camera_metric { None } else { scale.map(|s| s / truth.scales[0] - 1.0) },
        failure: None,
    })
}

fn failed(seed: u64, message: String) -> RunRecord {
    RunRecord {
        seed,
        error: None,
        nees: None,
        weak: 0,
        time_offset_error_s: None,
        scale_error: None,
        failure: Some(message),
    }
}

fn rms(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
    (n > 0).then(|| (s / n as f64).sqrt())
}

/// The aggregate of `records`, with the bound's unobservable directions projected out.
fn aggregate(mode: StudyMode, records: Vec<RunRecord>, bound: Option<&CramerRao>) -> ModeReport {
    let errors: Vec<Vector6<f64>> =
        records.iter().filter_map(|r| r.error.map(|e| Vector6::from_column_slice(&e))).collect();
    let unobservable = bound.map(|b| b.unobservable.clone()).unwrap_or_default();
    let stats = (!errors.is_empty()).then(|| error_stats(&errors, &unobservable));
    let (er, et) = match (stats.as_ref(), bound) {
        (Some(s), Some(b)) => efficiency(s, b),
        _ => (None, None),
    };
    let values: Vec<(f64, usize)> = records.iter().filter_map(|r| r.nees).collect();
    let nees = (!values.is_empty()).then(|| {
        let n = values.len();
        let dof: usize = values.iter().map(|v| v.1).sum();
        let mean = values.iter().map(|v| v.0).sum::<f64>() / n as f64;
        let interval = nees_interval(dof as f64, n);
        NeesSummary {
            mean,
            mean_dof: dof as f64 / n as f64,
            interval,
            consistent: mean >= interval.0 && mean <= interval.1,
            runs: n,
        }
    });
    let failures: Vec<&RunRecord> = records.iter().filter(|r| r.failure.is_some()).collect();
    let ok = records.len() - failures.len();
    ModeReport {
        mode,
        runs: records.len(),
        failures: failures.len(),
        first_failure: failures.first().and_then(|r| r.failure.clone()),
        stats,
        nees,
        efficiency_rotation: er,
        efficiency_translation: et,
        rms_time_offset_ms: rms(records.iter().filter_map(|r| r.time_offset_error_s)).map(|v| 1e3 * v),
        rms_scale_percent: rms(records.iter().filter_map(|r| r.scale_error)).map(|v| 1e2 * v),
        mean_weak: if ok > 0 {
            records.iter().filter(|r| r.error.is_some()).map(|r| r.weak as f64).sum::<f64>() / ok as f64
        } else {
            0.0
        },
        run_records: records,
    }
}

/// Runs every estimator of `settings` on `settings.runs` generated pairs of `cell`.
pub fn run_cell(cell: &Cell, settings: &StudySettings) -> Result<CellReport, StudyError> {
    let seeds: Vec<u64> = (0..settings.runs).map(|r| run_seed(settings.seed, cell.seed, r)).collect();
    let (bound, bound_error) = match cramer_rao_bound(cell, seeds.first().copied().unwrap_or(0)) {
        Ok(b) => (Some(b), None),
        Err(e) => (None, Some(e.to_string())),
    };
    let mut records: Vec<Vec<RunRecord>> = vec![Vec::new(); settings.modes.len()];
    let mut truth = None;
    for &seed in &seeds {
        crate::interrupt::check().map_err(|_| StudyError::Interrupted)?;
        let g = generate(cell, seed, true);
        for (m, &mode) in settings.modes.iter().enumerate() {
            records[m].push(run_one(cell, &g, seed, mode)?);
        }
        truth.get_or_insert(g.truth);
    }
    let truth = truth.unwrap_or_else(|| generate(cell, 0, false).truth);
    let modes = settings.modes.iter().zip(records).map(|(&m, r)| aggregate(m, r, bound.as_ref())).collect();
    Ok(CellReport { cell: cell.clone(), truth, bound, bound_error, modes })
}

/// Runs the set of `grid` that `settings` asks for; `progress` is told each cell's name
/// before it runs.
pub fn run_study(
    grid: &grid::Grid,
    settings: &StudySettings,
    progress: &mut dyn FnMut(usize, usize, &Cell),
) -> Result<StudyReport, StudyError> {
    let set = if settings.held_out { "held-out" } else { "tuning" };
    let cells = grid.cells(settings.held_out);
    if cells.is_empty() {
        return Err(StudyError::EmptySet(set));
    }
    let mut reports = Vec::with_capacity(cells.len());
    for (i, cell) in cells.iter().enumerate() {
        progress(i, cells.len(), cell);
        reports.push(run_cell(cell, settings)?);
    }
    Ok(StudyReport { set, runs: settings.runs, seed: settings.seed, modes: settings.modes.clone(), cells: reports })
}
