//! The whole overlap-free LiDAR-camera calibration from two trajectories (Zhang et al.'s method,
//! made robust): input checks → time offset → association → RANSAC closed form with scale →
//! nonlinear hand-eye refinement (observability, weak directions held) → the trajectories'
//! noise estimated from its residuals ([`super::noise_estimation`]), the motion pairs chosen
//! again by their χ² under that noise (in place of the closed form's fixed RANSAC thresholds)
//! and the refinement solved again at it → the chosen mode:
//!
//! * **two-stage** (Zhang et al. 2023): the camera trajectory is optimized with the LiDAR trajectory as
//!   prior ([`trajectory_fusion`] with `X` and `δ` held at the refinement's values; the scales
//!   come out of it), then `A X = X B` is solved on the fused, metric camera trajectory; the
//!   directions the refinement found weak stay held there and reported (the fused trajectory
//!   contains the LiDAR poses moved by the first `X`, so its own information would hide them);
//! * **joint**: one problem with every camera pose, `X`, the scales and `δ`
//!   ([`trajectory_fusion`] with everything free; weak directions held as found by the
//!   refinement), whose marginal covariance is the reported uncertainty.
//!
//! Conventions (docs/conventions.md): `X = T_lidar_camera`, `A X = X B` with `A` the LiDAR motion and `B`
//! the camera motion, scale in camera units per metre, `t_lidar = t_camera + δ`, covariances of
//! right perturbations `[ω; v]` in the camera frame (rad², m²), weak axes in the LiDAR frame.
//!
//! Bad input (too few poses, no overlap in time, non-increasing or non-finite stamps, too few
//! motion pairs, too little rotation) is an error naming the trajectory and what was expected.

use super::association::{
    associate, motion_pairs, number_segments, Associated, AssociationSettings, Gap, SegmentNumbering, Side,
};
use super::input_checks::check_trajectory;
use super::noise_estimation::{
    estimate_trajectory_noise, EstimatedNoise, NoiseEstimationInput, NoisePair, PAIR_INTERVALS_S,
};
use super::refine::{pair_chi2_at, refine, PairStamps, RefineInput, RefineSettings, Refined, WeakDirection};
use super::sliding_window::{sliding_window_calibration, SlidingWindowOptions, WindowUpdate};
use super::time_offset::{estimate_time_offset, TimeOffsetSearch};
use super::time_offset_consistency::{check_time_offset_consistency, TimeOffsetConsistency};
use super::trajectory_fusion::{fuse, FusionInput, FusionSettings};
use super::trajectory_noise::TrajectoryNoise;
use crate::calibration_output::{
    CertificateOutput as Certificate, CovarianceOutput, EstimationOutput, ExtrinsicOutput, NoiseOutput,
    ObservabilityOutput, TimeOffsetObservability, TrajectoryNoiseOutput, WeakDirection as WeakOutput,
};
use nalgebra::{Matrix6, Vector6};
use rigcal_engine::SE3;
use rigcal_factors::vo_between::SpeedDependentNoise;
use rigcal_factors::PoseSnippet;
use rigcal_io::pose::QuaternionPose;
use rigcal_io::Trajectory;
use rigcal_solvers::hand_eye_closed_form::{solve_hand_eye_ransac, RansacOptions};
use serde::{Deserialize, Serialize};

/// How the time offset is obtained.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimeOffsetMode {
    /// Cross-correlation of angular speeds within `±range_s` of `center_s`, then estimated in
    /// the graph.
    Auto {
        /// Prior guess, seconds.
        center_s: f64,
        /// Half-width of the search, seconds.
        range_s: f64,
    },
    /// Known and held (0 for hardware-synchronized sensors).
    Fixed(f64),
}

/// The estimation mode: `mode` of a config's `[solve]` table and `rigcal handeye --mode`, by the
/// same names (`two-stage`, `joint`, `sliding-window`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Zhang et al.'s method: the camera trajectory optimized with the LiDAR trajectory as prior,
    /// then hand-eye `AX = XB`.
    TwoStage,
    /// One problem with camera poses, extrinsic, scales and time offset.
    Joint,
    /// The joint problem over a moving time window, old camera poses marginalized: the
    /// extrinsic estimated online, converging as data arrives.
    SlidingWindow,
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Mode::TwoStage => "two-stage",
            Mode::Joint => "joint",
            Mode::SlidingWindow => "sliding-window",
        })
    }
}

/// The sliding-window mode's window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowTiming {
    /// Window length, seconds.
    pub window_s: f64,
    /// Time between two window updates, seconds.
    pub step_s: f64,
}

/// Smallest spacing of the camera key frames per problem, seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeyframeIntervals {
    /// In the two-stage fusion (stage one).
    pub fusion_s: f64,
    /// In the joint and sliding-window problems.
    pub joint_s: f64,
}

/// Settings of [`calibrate_trajectories`].
#[derive(Clone, Debug)]
pub struct PipelineSettings {
    /// The camera trajectory is metric (stereo / RGB-D / VIO): scale 1, not estimated.
    pub camera_metric: bool,
    /// Time offset.
    pub time_offset: TimeOffsetMode,
    /// Estimation mode.
    pub mode: Mode,
    /// Association and motion pairs.
    pub association: AssociationSettings,
    /// RANSAC closed form.
    pub ransac: RansacOptions,
    /// Nonlinear refinement, noise and observability thresholds.
    pub refine: RefineSettings,
    /// VO noise of eq. 13 for the trajectory fusion (`Σ_r0` metric).
    pub vo_noise: SpeedDependentNoise,
    /// Prior on the extrinsic (mean, covariance), also where weak directions are held.
    pub prior: Option<(SE3, Matrix6<f64>)>,
    /// Initial extrinsic for the refinement (else the closed-form solution).
    pub initial: Option<SE3>,
    /// Fewest motion pairs accepted.
    pub min_pairs: usize,
    /// Window length and step of the sliding-window mode.
    pub sliding_window: WindowTiming,
    /// Smallest spacing of the camera key frames (0: every camera pose). Key frames bound the
    /// problem's size at high camera rates, and, where the VO noise is white per pose, give
    /// each VO step a baseline that keeps the scale from being biased low
    /// (`trajectory_fusion`).
    pub keyframe_interval: KeyframeIntervals,
    /// Threshold of the time offset's consistency tests (split halves, and the joint /
    /// sliding-window δ against the refinement's), in combined σ
    /// ([`super::time_offset_consistency`]); infinite disables both.
    pub time_offset_consistency_sigma: f64,
    /// Estimate the noise of both trajectories from the data ([`super::noise_estimation`]) and
    /// use it for the covariance; `false` keeps the configured noise (then only ever inflated by
    /// the residuals' variance factor).
    pub estimate_noise: bool,
    /// Polled at every stage boundary: once it answers `true` the run ends with
    /// [`PipelineError::Interrupted`] (default: Ctrl-C, [`crate::interrupt::requested`]).
    pub should_stop: fn() -> bool,
}

impl Default for PipelineSettings {
    fn default() -> Self {
        let refine = RefineSettings::default();
        let c = refine.camera_noise.jitter;
        let sd = |i: usize| c[(i, i)].sqrt();
        Self {
            camera_metric: false,
            time_offset: TimeOffsetMode::Auto { center_s: 0.0, range_s: 0.2 },
            mode: Mode::TwoStage,
            association: AssociationSettings::default(),
            ransac: RansacOptions::default(),
            vo_noise: SpeedDependentNoise::from_std_devs([sd(0), sd(1), sd(2), sd(3), sd(4), sd(5)], 0.5, 1.0)
                .expect("positive default VO noise"),
            refine,
            prior: None,
            initial: None,
            min_pairs: 10,
            sliding_window: WindowTiming { window_s: 10.0, step_s: 2.0 },
            keyframe_interval: KeyframeIntervals { fusion_s: 0.1, joint_s: 0.2 },
            time_offset_consistency_sigma: 3.0,
            estimate_noise: true,
            should_stop: crate::interrupt::requested,
        }
    }
}

/// The stages, as reported to a progress callback.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Cross-correlation of angular speeds.
    TimeOffset,
    /// Association and motion pairs.
    Association,
    /// RANSAC closed form with scale.
    ClosedForm,
    /// Nonlinear hand-eye refinement.
    Refinement,
    /// The noise of both trajectories estimated from the refinement's residuals.
    NoiseEstimation,
    /// Camera trajectory with the LiDAR prior (two-stage stage one).
    Fusion,
    /// Hand-eye on the fused trajectory (two-stage stage two).
    FusedHandEye,
    /// The sliding-window estimate.
    SlidingWindow,
    /// The joint problem.
    Joint,
}

impl Stage {
    /// A short description for progress output.
    pub fn label(self) -> &'static str {
        match self {
            Stage::TimeOffset => "time offset (angular-speed cross-correlation)",
            Stage::Association => "association and motion pairs",
            Stage::ClosedForm => "closed form with scale (RANSAC over motion pairs)",
            Stage::Refinement => "hand-eye refinement and observability",
            Stage::NoiseEstimation => "noise of both trajectories from the residuals (jitter, walk, drift)",
            Stage::Fusion => "camera trajectory with the LiDAR prior (stage 1)",
            Stage::FusedHandEye => "hand-eye on the fused trajectory (stage 2)",
            Stage::Joint => "joint problem (camera poses, extrinsic, scales, time offset)",
            Stage::SlidingWindow => "sliding window (joint problem, old poses marginalized)",
        }
    }
}

/// The calibration of one LiDAR-camera pair.
#[derive(Clone, Debug)]
pub struct PipelineResult {
    /// The mode used.
    pub mode: Mode,
    /// `X = T_lidar_camera`.
    pub extrinsic: SE3,
    /// Marginal covariance of `X` (`[ω; v]`, camera frame).
    pub covariance: Matrix6<f64>,
    /// Scale per VO segment (camera units per metre); `[1]` for a metric camera.
    pub scales: Vec<f64>,
    /// σ per scale (empty for a metric camera).
    pub scale_std: Vec<f64>,
    /// `δ` (`t_lidar = t_camera + δ`).
    pub time_offset: f64,
    /// σ of `δ`, when estimated.
    pub time_offset_std: Option<f64>,
    /// Whether `δ` was estimated.
    pub time_offset_estimated: bool,
    /// The closed-form (RANSAC) initial extrinsic.
    pub initial_extrinsic: SE3,
    /// Motion pairs formed.
    pub pairs: usize,
    /// Pairs kept by RANSAC.
    pub ransac_inliers: usize,
    /// Inliers of the final hand-eye problem (χ² at the solution), of the RANSAC inliers.
    pub inliers: usize,
    /// VO factors and outliers among them (trajectory fusion).
    pub vo_factors: usize,
    /// See `vo_factors`.
    pub vo_outliers: usize,
    /// Weak directions (held).
    pub weak: Vec<WeakDirection>,
    /// The relative threshold of the observability test.
    pub observability_threshold: f64,
    /// Information eigenvalues (rotation, translation) of `X`.
    pub information_eigenvalues: ([f64; 3], [f64; 3]),
    /// VO segments (1 + relocalization jumps).
    pub segments: usize,
    /// Gaps found.
    pub gaps: Vec<Gap>,
    /// The SDP certificate of the closed form (feature `certify`, one VO segment).
    pub certificate: Option<Certificate>,
    /// The sliding-window updates (empty in the other modes).
    pub window_updates: Vec<WindowUpdate>,
    /// Warnings for the user.
    pub warnings: Vec<String>,
    /// The angular-speed cross-correlation curve `(δ, correlation)` of the first time offset
    /// (empty when the offset was given), for the report.
    pub time_offset_curve: Vec<(f64, f64)>,
    /// Every motion pair's hand-eye residual at the final estimate, with its RANSAC and χ²
    /// verdicts, in time order, for the report.
    pub pair_residuals: Vec<PairResidual>,
    /// The factor the covariance was multiplied by because the residuals show more noise than
    /// configured (variance factor) and errors correlated in time (correlation factor), ≥ 1
    /// ([`super::refine`]); joint and sliding-window modes take the raw hand-eye problem's.
    pub covariance_inflation: f64,
    /// The trajectories' noise estimated from the data (`None` when not asked for or not
    /// possible: the configured noise was used).
    pub noise: Option<EstimatedNoise>,
    /// The time offset's consistency tests (`None` when `δ` was given or the recording too
    /// short for the split halves); when inconsistent, `time_offset_std` is widened to the
    /// disagreement.
    pub time_offset_consistency: Option<TimeOffsetConsistency>,
}

/// One motion pair's hand-eye residual `A X` against `X B` at the final `X` and scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairResidual {
    /// Start of the pair, LiDAR clock, seconds.
    pub t_start: f64,
    /// End of the pair, LiDAR clock, seconds.
    pub t_end: f64,
    /// The rotation angle of `(R_A R_X)ᵀ R_X R_B`, degrees.
    pub rotation_deg: f64,
    /// `‖R_A t_X + t_A − R_X t_B / s − t_X‖`, metres (LiDAR frame).
    pub translation_m: f64,
    /// Kept by RANSAC.
    pub ransac_inlier: bool,
    /// Kept by RANSAC and by the χ² test of the hand-eye refinement.
    pub inlier: bool,
}

/// The residuals of `pairs` (with their camera-clock stamps `tau`) at `x` and `scales`.
fn pair_residuals(
    pairs: &[rigcal_solvers::MotionPair],
    tau: &[(f64, f64)],
    ransac: &[bool],
    refined: &[bool],
    x: &SE3,
    scales: &[f64],
    delta: f64,
) -> Vec<PairResidual> {
    let mut kept = refined.iter();
    let rx = x.rotation.matrix();
    pairs
        .iter()
        .zip(tau)
        .zip(ransac)
        .map(|((p, &(ta, tb)), &r)| {
            let inlier = r && kept.next().copied().unwrap_or(false);
            let s = scales.get(p.segment).or(scales.first()).copied().unwrap_or(1.0);
            let s = if s.is_finite() && s > 0.0 { s } else { 1.0 };
            let ra = p.lidar.rotation.matrix();
            let rot = (ra * rx).transpose() * rx * p.camera.rotation.matrix();
            let angle = ((rot.trace() - 1.0) * 0.5).clamp(-1.0, 1.0).acos();
            let e = ra * x.translation + p.lidar.translation - rx * p.camera.translation / s - x.translation;
            PairResidual {
                t_start: ta + delta,
                t_end: tb + delta,
                rotation_deg: angle.to_degrees(),
                translation_m: e.norm(),
                ransac_inlier: r,
                inlier,
            }
        })
        .collect()
}

/// Why the calibration failed.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The input trajectories cannot be used.
    #[error("{0}")]
    Input(String),
    /// The time offset could not be estimated.
    #[error("time offset: {0}")]
    TimeOffset(#[from] super::time_offset::TimeOffsetError),
    /// The trajectories could not be associated.
    #[error("association: {0}")]
    Association(#[from] super::association::AssociationError),
    /// The data do not determine the calibration (too few pairs, too little rotation).
    #[error("degenerate data: {0}")]
    Degenerate(String),
    /// The refinement failed.
    #[error("hand-eye refinement: {0}")]
    Refine(#[from] super::refine::RefineError),
    /// The trajectory fusion failed.
    #[error("{0}")]
    Fusion(#[from] super::trajectory_fusion::FusionError),
    /// The sliding-window estimation failed.
    #[error("sliding window: {0}")]
    SlidingWindow(#[from] super::sliding_window::SlidingWindowError),
    /// `should_stop` (Ctrl-C) ended the run between two stages.
    #[error("{}", crate::interrupt::Interrupted)]
    Interrupted,
    /// rigcal broke one of its own invariants (a bug, not the data's fault).
    #[error("internal error (please report it with the input files): {0}")]
    Internal(String),
}

/// The closed form's failure in the user's terms: too few pairs or too little rotation are the
/// data's; a bad segment number is rigcal's own bookkeeping and never reported as "degenerate
/// data".
fn closed_form_error(e: rigcal_solvers::hand_eye_closed_form::ClosedFormError) -> PipelineError {
    use rigcal_solvers::hand_eye_closed_form::ClosedFormError as E;
    match e {
        E::TooFewPairs { .. } | E::TooLittleRotation { .. } | E::Singular(_) => {
            PipelineError::Degenerate(e.to_string())
        }
        E::NonFinite(_) => PipelineError::Input(e.to_string()),
        E::BadSegment { .. } => PipelineError::Internal(e.to_string()),
    }
}

impl PipelineError {
    /// Whether the input is at fault (trajectories that cannot be used, do not overlap, cannot
    /// be associated or do not determine the calibration), not rigcal: exit code 2.
    pub fn is_input_error(&self) -> bool {
        match self {
            PipelineError::Input(_)
            | PipelineError::TimeOffset(_)
            | PipelineError::Association(_)
            | PipelineError::Degenerate(_) => true,
            PipelineError::Refine(_)
            | PipelineError::Fusion(_)
            | PipelineError::SlidingWindow(_)
            | PipelineError::Interrupted
            | PipelineError::Internal(_) => false,
        }
    }
}

/// Overlap in time of the two trajectories for offsets in `[lo, hi]`; an error when even the
/// best offset leaves less than `min_s`.
fn check_overlap(lidar: &Trajectory, camera: &Trajectory, lo: f64, hi: f64, min_s: f64) -> Result<(), PipelineError> {
    let (l0, l1) = (lidar.stamps[0], *lidar.stamps.last().unwrap_or(&lidar.stamps[0]));
    let (c0, c1) = (camera.stamps[0], *camera.stamps.last().unwrap_or(&camera.stamps[0]));
    let overlap = |d: f64| (l1.min(c1 + d) - l0.max(c0 + d)).max(0.0);
    let best = overlap(lo).max(overlap(hi)).max(overlap((lo + hi) * 0.5));
    if best < min_s {
        return Err(PipelineError::Input(format!(
            "the trajectories do not overlap in time: LiDAR {l0:.3} … {l1:.3} s, camera {c0:.3} … {c1:.3} s \
             (camera clock; offsets {lo:.3} … {hi:.3} s tried): at least {min_s:.1} s of common time is needed"
        )));
    }
    Ok(())
}

/// `χ²₆(0.999)`: with the noise estimated, a motion pair whose χ² at the first refinement's
/// solution exceeds it is left out of the final refinement (in place of the closed form's
/// RANSAC thresholds, which are fixed).
const PAIR_SELECTION_CHI2: f64 = 22.458;

/// At most this many motion pairs of each length go into the noise estimate: 500 pairs give
/// 3000 residual rows, so each variance is known to a few per cent (`√(2 / 3000)` ≈ 2.6 % for
/// one component), and the estimate's time grows with the pairs.
const MAX_NOISE_PAIRS_PER_LENGTH: usize = 500;

/// Motion pairs of every length of [`PAIR_INTERVALS_S`] (one chain each, evenly thinned to
/// [`MAX_NOISE_PAIRS_PER_LENGTH`]) for the noise estimate, with the segments numbered as `numbering` numbers them; pairs of segments without
/// hand-eye pairs are left out (their scale is not known yet).
fn noise_pairs(assoc: &Associated, association: &AssociationSettings, numbering: &SegmentNumbering) -> Vec<NoisePair> {
    let mut out = Vec::new();
    for interval in PAIR_INTERVALS_S {
        let chain = AssociationSettings { pair_interval_s: interval, pairs_per_interval: 1, ..association.clone() };
        let (pairs, index) = motion_pairs(assoc, &chain);
        // Every `stride`-th pair of a long chain: more would cost time and not help the estimate.
        let stride = pairs.len().div_ceil(MAX_NOISE_PAIRS_PER_LENGTH).max(1);
        for (p, (i, j)) in pairs.iter().zip(&index).step_by(stride) {
            let segment = numbering.renumbered.get(p.segment).copied().unwrap_or(usize::MAX);
            if segment < numbering.paired {
                out.push(NoisePair { tau_a: assoc.target_stamps[*i], tau_b: assoc.target_stamps[*j], segment });
            }
        }
    }
    out
}

/// `χ²₆(0.999)`: a mode's extrinsic farther than this from the refinement's, in the
/// refinement's covariance, disagrees with it.
const DISAGREEMENT_CHI2: f64 = 22.458;

/// A mode's `X` that disagrees with the hand-eye refinement's beyond [`DISAGREEMENT_CHI2`] (in
/// the refinement's covariance at the estimated noise; weak directions left out) is not
/// covered by that covariance: the disagreement `d = Log(X_refined⁻¹ X)` is added to it,
/// `Σ ← Σ + d dᵀ`, and a warning says so. Both estimate the same `X` from the same data; a
/// disagreement this large is a bias of one of them (noisy VO steps bias the joint problem's
/// scale), which no noise model covers.
fn widen_to_disagreement(result: &mut PipelineResult, refined: &Refined, mode: Mode) {
    let d = refined.extrinsic.between(&result.extrinsic).log();
    let Some(inv) = refined.covariance.try_inverse() else { return };
    let chi2 = (d.transpose() * inv * d)[0];
    if chi2.is_finite() && chi2 > DISAGREEMENT_CHI2 {
        result.covariance += d * d.transpose();
        result.warnings.push(format!(
            "the {mode} estimate differs from the hand-eye refinement's by {:.3}° / {:.1} mm (χ² {chi2:.0} in its \
             covariance): one of them is biased; the covariance is widened to cover the difference",
            d.fixed_rows::<3>(0).norm().to_degrees(),
            1e3 * d.fixed_rows::<3>(3).norm()
        ));
    }
}

/// One initial scale per segment of `numbering`: the estimated scale of each paired segment;
/// for a segment without motion pairs, that of the paired segment before it in time (else the
/// first).
fn scales_for_all_segments(paired_scales: &[f64], numbering: &SegmentNumbering) -> Vec<f64> {
    let first = paired_scales.first().copied().unwrap_or(1.0);
    let mut scales: Vec<f64> = (0..numbering.total).map(|m| paired_scales.get(m).copied().unwrap_or(first)).collect();
    let mut last_paired = None;
    for &m in &numbering.pose_segments {
        if m < numbering.paired {
            last_paired = Some(m);
        } else if let Some(p) = last_paired {
            scales[m] = paired_scales.get(p).copied().unwrap_or(first);
        }
    }
    scales
}

/// Calibrates `T_lidar_camera` from a LiDAR trajectory (`T_world_lidar`, metric) and a camera
/// trajectory (`T_c0_camera`, camera units); `progress` is called at the start of each stage.
/// `settings.should_stop` is polled at every stage boundary and by every solver iteration;
/// once it answers `true` the run ends with [`PipelineError::Interrupted`].
pub fn calibrate_trajectories(
    lidar: &Trajectory,
    camera: &Trajectory,
    settings: &PipelineSettings,
    progress: &mut dyn FnMut(Stage),
) -> Result<PipelineResult, PipelineError> {
    match run_stages(lidar, camera, settings, progress) {
        // A stage stopped by the interrupt fails in its own words; say what happened instead.
        Err(_) if (settings.should_stop)() => Err(PipelineError::Interrupted),
        result => result,
    }
}

fn run_stages(
    lidar: &Trajectory,
    camera: &Trajectory,
    settings: &PipelineSettings,
    progress: &mut dyn FnMut(Stage),
) -> Result<PipelineResult, PipelineError> {
    // Each stage starts by polling the interrupt hook (Ctrl-C), then reports itself.
    let mut enter = |stage: Stage| -> Result<(), PipelineError> {
        if (settings.should_stop)() {
            return Err(PipelineError::Interrupted);
        }
        progress(stage);
        Ok(())
    };
    check_trajectory("LiDAR", lidar).map_err(|e| PipelineError::Input(e.to_string()))?;
    check_trajectory("camera", camera).map_err(|e| PipelineError::Input(e.to_string()))?;
    let mut warnings = Vec::new();
    let min_overlap = (5.0 * settings.association.pair_interval_s).max(5.0);
    let (lo, hi) = match settings.time_offset {
        TimeOffsetMode::Auto { center_s, range_s } => (center_s - range_s, center_s + range_s),
        TimeOffsetMode::Fixed(d) => (d, d),
    };
    check_overlap(lidar, camera, lo, hi, min_overlap)?;

    // Time offset.
    let mut time_offset_curve = Vec::new();
    let (delta0, estimate_delta) = match settings.time_offset {
        TimeOffsetMode::Auto { center_s, range_s } => {
            enter(Stage::TimeOffset)?;
            let est = estimate_time_offset(
                (&lidar.stamps, &lidar.poses),
                (&camera.stamps, &camera.poses),
                &TimeOffsetSearch { center_s, range_s, ..TimeOffsetSearch::default() },
            )?;
            time_offset_curve = est.curve.clone();
            if est.peak_correlation < 0.5 || est.secondary_peak_ratio > 0.9 {
                warnings.push(format!(
                    "the angular-speed correlation is weak (peak {:.2}, secondary peak {:.0} % of it): the first time \
                     offset {:.4} s may be wrong; give --time-offset if it is known",
                    est.peak_correlation,
                    100.0 * est.secondary_peak_ratio,
                    est.offset_s
                ));
            }
            if (est.offset_s - lo).abs() < 2.0 * TimeOffsetSearch::default().step_s
                || (hi - est.offset_s).abs() < 2.0 * TimeOffsetSearch::default().step_s
            {
                warnings.push(format!(
                    "the time offset {:.4} s is at the edge of the search range [{lo:.3}, {hi:.3}] s: widen the range",
                    est.offset_s
                ));
            }
            (est.offset_s, true)
        }
        TimeOffsetMode::Fixed(d) => (d, false),
    };

    // Association and motion pairs.
    enter(Stage::Association)?;
    let assoc = associate(lidar, camera, delta0, &settings.association)?;
    let (mut pairs, index) = motion_pairs(&assoc, &settings.association);
    let numbering = number_segments(&assoc, &mut pairs);
    if pairs.len() < settings.min_pairs {
        return Err(PipelineError::Degenerate(format!(
            "only {} motion pair(s) of {:.1} s could be formed ({} associated samples, {} gaps): at least {} are needed; \
             record longer or with fewer tracking losses",
            pairs.len(),
            settings.association.pair_interval_s,
            assoc.stamps.len(),
            assoc.gaps.len(),
            settings.min_pairs
        )));
    }
    for (side, name) in [(Side::Reference, "LiDAR"), (Side::Target, "camera")] {
        let gaps: Vec<&Gap> = assoc.gaps.iter().filter(|g| g.side == side).collect();
        if let Some(longest) = gaps.iter().max_by(|a, b| (a.end - a.start).total_cmp(&(b.end - b.start))) {
            let total: f64 = gaps.iter().map(|g| g.end - g.start).sum();
            warnings.push(format!(
                "{} gap(s) in the {name} trajectory ({total:.1} s in all, the longest {:.1} s from {:.3} s): no motion \
                 pair spans them",
                gaps.len(),
                longest.end - longest.start,
                longest.start
            ));
        }
    }
    let segments_n = numbering.total;
    if !assoc.jumps.is_empty() {
        let unpaired = numbering.total - numbering.paired;
        warnings.push(format!(
            "{} relocalization jump(s) in the camera trajectory: {segments_n} VO segments, each with its own scale{}",
            assoc.jumps.len(),
            if unpaired > 0 {
                format!(" ({unpaired} too short for a motion pair: scaled by the LiDAR prior only)")
            } else {
                String::new()
            }
        ));
    }

    // Closed form inside RANSAC.
    enter(Stage::ClosedForm)?;
    let mut ransac = settings.ransac.clone();
    ransac.closed_form.estimate_scale = !settings.camera_metric;
    let cf = solve_hand_eye_ransac(&pairs, &ransac).map_err(closed_form_error)?;
    let ransac_inliers = cf.inlier_count();
    if ransac_inliers * 5 < pairs.len() * 4 {
        warnings.push(format!(
            "RANSAC kept {ransac_inliers} of {} motion pairs: the camera trajectory has many failures",
            pairs.len()
        ));
    }
    for m in &cf.solution.undetermined_scales {
        warnings.push(format!("VO segment {m} has no translation: its scale is undetermined (held at 1)"));
    }
    let all_stamps: Vec<PairStamps> = index
        .iter()
        .zip(&pairs)
        .map(|((i, j), p)| PairStamps {
            tau_a: assoc.target_stamps[*i],
            tau_b: assoc.target_stamps[*j],
            segment: p.segment,
        })
        .collect();
    let mut stamps: Vec<PairStamps> =
        all_stamps.iter().zip(&cf.inliers).filter(|(_, &inl)| inl).map(|(p, _)| *p).collect();

    // Nonlinear hand-eye refinement.
    enter(Stage::Refinement)?;
    let lidar_snippet = PoseSnippet::new(lidar.stamps.clone(), lidar.poses.clone())
        .map_err(|e| PipelineError::Input(format!("the LiDAR trajectory: {e}")))?
        .with_interpolation(settings.association.interpolation);
    let camera_snippet = PoseSnippet::new(camera.stamps.clone(), camera.poses.clone())
        .map_err(|e| PipelineError::Input(format!("the camera trajectory: {e}")))?;
    let mut rs = settings.refine.clone();
    rs.should_stop = settings.should_stop;
    rs.observability_information_share /= settings.association.pairs_per_interval.max(1) as f64;
    rs.estimate_scale = !settings.camera_metric;
    rs.estimate_time_offset = estimate_delta;
    let scale0 = cf.solution.scales.iter().copied().find(|s| s.is_finite() && *s > 0.0).unwrap_or(1.0);
    if !settings.camera_metric {
        // The camera noise is given metric; the VO poses are in camera units.
        rs.camera_scale_hint = scale0;
    }
    let lidar_cov = lidar.covariances.as_deref();
    let first: Refined = refine(
        &RefineInput {
            lidar: &lidar_snippet,
            lidar_covariances: lidar_cov,
            camera: &camera_snippet,
            pairs: &stamps,
            extrinsic: settings.initial.unwrap_or(cf.solution.extrinsic),
            scales: &cf.solution.scales,
            time_offset: delta0,
            prior: settings.prior,
            inherited_holds: &[],
        },
        &rs,
    )?;

    // The noise of both trajectories from the data, then the refinement again at it.
    let mut noise = None;
    let configured_covariance = first.covariance / (first.variance_factor * first.correlation_factor);
    let refined = if settings.estimate_noise {
        enter(Stage::NoiseEstimation)?;
        let pairs = noise_pairs(&assoc, &settings.association, &numbering);
        let scales: Vec<f64> = if settings.camera_metric { vec![1.0; numbering.paired] } else { first.scales.clone() };
        let input = NoiseEstimationInput {
            lidar: &lidar_snippet,
            camera: &camera_snippet,
            pairs: &pairs,
            extrinsic: first.extrinsic,
            scales: &scales,
            time_offset: first.time_offset,
        };
        match estimate_trajectory_noise(&input, &rs.lidar_noise, &rs.camera_noise) {
            Ok(estimate) => {
                rs.lidar_noise = estimate.lidar;
                rs.camera_noise = estimate.camera;
                rs.noise_estimated = true;
                rs.camera_scale_hint =
                    first.scales.first().copied().filter(|s| s.is_finite() && *s > 0.0).unwrap_or(1.0);
                noise = Some(estimate);
                // The pairs chosen again, by their χ² under the estimated noise at the first
                // refinement's solution, instead of the closed form's fixed thresholds.
                let all = RefineInput {
                    lidar: &lidar_snippet,
                    lidar_covariances: lidar_cov,
                    camera: &camera_snippet,
                    pairs: &all_stamps,
                    extrinsic: first.extrinsic,
                    scales: &first.scales,
                    time_offset: first.time_offset,
                    prior: settings.prior,
                    inherited_holds: &[],
                };
                let chi2 = pair_chi2_at(&all, &rs, first.extrinsic, &first.scales, first.time_offset);
                let chosen: Vec<PairStamps> = all_stamps
                    .iter()
                    .zip(&chi2)
                    .filter(|(_, c)| c.is_some_and(|c| c < PAIR_SELECTION_CHI2))
                    .map(|(p, _)| *p)
                    .collect();
                let segments_kept = |s: &[PairStamps]| {
                    let mut seen: Vec<usize> = s.iter().map(|p| p.segment).collect();
                    seen.sort_unstable();
                    seen.dedup();
                    seen.len()
                };
                if chosen.len() >= settings.min_pairs.max(3) && segments_kept(&chosen) == segments_kept(&stamps) {
                    stamps = chosen;
                }
                refine(
                    &RefineInput {
                        lidar: &lidar_snippet,
                        lidar_covariances: lidar_cov,
                        camera: &camera_snippet,
                        pairs: &stamps,
                        extrinsic: first.extrinsic,
                        scales: &first.scales,
                        time_offset: first.time_offset,
                        prior: settings.prior,
                        inherited_holds: &[],
                    },
                    &rs,
                )?
            }
            Err(e) => {
                warnings.push(format!(
                    "the trajectories' noise could not be estimated ({e}): the configured noise is used"
                ));
                first
            }
        }
    } else {
        first
    };
    let inliers = refined.inliers.iter().filter(|&&b| b).count();
    // The joint and sliding-window problems weight their factors with the configured noise; their
    // own σ of δ (in the consistency test below) and, without a noise estimate, their covariance
    // are scaled to the data's noise level: the ratio of the hand-eye covariances at the estimated
    // and at the configured noise (geometric mean over the six axes), or without an estimate the
    // variance factor (≥ 1), times the residuals' correlation factor.
    let noise_level = if noise.is_some() {
        let at_estimate = refined.covariance / refined.correlation_factor;
        let ratio = at_estimate.determinant() / configured_covariance.determinant();
        if ratio.is_finite() && ratio > 0.0 {
            ratio.powf(1.0 / 6.0)
        } else {
            1.0
        }
    } else {
        refined.variance_factor
    };
    let joint_scale = noise_level * refined.correlation_factor;
    let time_offset_consistency = if estimate_delta && settings.time_offset_consistency_sigma.is_finite() {
        check_time_offset_consistency(
            &RefineInput {
                lidar: &lidar_snippet,
                lidar_covariances: lidar_cov,
                camera: &camera_snippet,
                pairs: &stamps,
                extrinsic: refined.extrinsic,
                scales: &refined.scales,
                time_offset: refined.time_offset,
                prior: settings.prior,
                inherited_holds: &[],
            },
            &refined,
            &refined.inliers,
            &rs,
            settings.time_offset_consistency_sigma,
        )?
    } else {
        None
    };
    if refined.variance_factor > 4.0 {
        warnings.push(format!(
            "the hand-eye residuals are {:.1}× the configured trajectory noise (variance factor {:.1}): \
             the covariance and the observability test use the noise the data show; set the LiDAR / VO \
             noise to match",
            refined.variance_factor.sqrt(),
            refined.variance_factor
        ));
    }
    let segments = numbering.pose_segments.clone();
    let scales_init: Vec<f64> = if settings.camera_metric {
        vec![1.0; segments_n]
    } else {
        scales_for_all_segments(&refined.scales, &numbering)
    };

    let mut fusion = FusionSettings::new(settings.vo_noise.clone(), settings.refine.lidar_noise.jitter);
    fusion.max_gap_s = settings.association.max_gap_s;
    fusion.should_stop = settings.should_stop;
    fusion.estimate_scale = !settings.camera_metric;
    fusion.keyframe_interval_s = settings.keyframe_interval.fusion_s;
    // The refinement's result; each mode replaces what it estimates.
    let metric_or = |v: &[f64]| if settings.camera_metric { vec![1.0] } else { v.to_vec() };
    let base = PipelineResult {
        mode: settings.mode,
        extrinsic: refined.extrinsic,
        covariance: refined.covariance,
        scales: metric_or(&refined.scales),
        scale_std: if settings.camera_metric { Vec::new() } else { refined.scale_std.clone() },
        time_offset: refined.time_offset,
        time_offset_std: refined.time_offset_std,
        time_offset_estimated: estimate_delta,
        initial_extrinsic: cf.solution.extrinsic,
        pairs: pairs.len(),
        ransac_inliers,
        inliers,
        vo_factors: 0,
        vo_outliers: 0,
        weak: refined.weak.clone(),
        observability_threshold: rs.observability_threshold,
        information_eigenvalues: refined.information_eigenvalues,
        segments: segments_n,
        gaps: assoc.gaps.clone(),
        certificate: None,
        window_updates: Vec::new(),
        warnings,
        time_offset_curve,
        pair_residuals: Vec::new(),
        covariance_inflation: refined.variance_factor * refined.correlation_factor,
        noise: noise.clone(),
        time_offset_consistency,
    };
    let fusion_input = |holds| FusionInput {
        lidar: &lidar_snippet,
        lidar_covariances: lidar_cov,
        camera_stamps: &camera.stamps,
        camera_poses: &camera.poses,
        segments: &segments,
        extrinsic: refined.extrinsic,
        scales: &scales_init,
        time_offset: refined.time_offset,
        holds,
    };
    // The joint and sliding-window modes estimate δ again; one that disagrees with the
    // refinement's beyond the consistency threshold is held at the refinement's value
    // (`time_offset_consistency`), and the disagreeing estimate kept here.
    // Tested against the combined σ, the mode's own σ with the inflation applied below.
    let disagrees_with_refinement = |d: f64, std: Option<f64>| match refined.time_offset_std {
        Some(s_r) if estimate_delta && settings.time_offset_consistency_sigma.is_finite() => {
            let s_f = std.unwrap_or(0.0) * joint_scale.sqrt();
            (d - refined.time_offset).abs() > settings.time_offset_consistency_sigma * s_r.hypot(s_f)
        }
        _ => false,
    };
    let mut stage_hold: Option<f64> = None;
    let mut result = match settings.mode {
        Mode::TwoStage => {
            enter(Stage::Fusion)?;
            let fused = fuse(&fusion_input(&[]), &fusion)?;
            enter(Stage::FusedHandEye)?;
            let fused_snippet = PoseSnippet::new(fused.stamps.clone(), fused.poses.clone())
                .map_err(|e| PipelineError::Input(format!("the fused camera trajectory: {e}")))?;
            let delta = refined.time_offset;
            let inside: Vec<PairStamps> = stamps
                .iter()
                .copied()
                .filter(|p| {
                    [p.tau_a, p.tau_b].iter().all(|&tau| fused_snippet.covers(tau) && lidar_snippet.covers(tau + delta))
                })
                .collect();
            let mut rs2 = rs.clone();
            // The fused camera trajectory is metric.
            rs2.camera_scale_hint = 1.0;
            rs2.should_stop = settings.should_stop;
            rs2.observability_information_share = rs.observability_information_share;
            rs2.estimate_scale = false;
            rs2.estimate_time_offset = false;
            let stage2 = refine(
                &RefineInput {
                    lidar: &lidar_snippet,
                    lidar_covariances: lidar_cov,
                    camera: &fused_snippet,
                    pairs: &inside,
                    extrinsic: refined.extrinsic,
                    scales: &[1.0],
                    time_offset: delta,
                    prior: settings.prior,
                    inherited_holds: &refined.holds,
                },
                &rs2,
            )?;
            // What the raw motion leaves undetermined stays reported (and held, above): the
            // fused trajectory contains the LiDAR poses moved by the first estimate of X, so its
            // own information would hide it.
            let mut weak = refined.weak.clone();
            weak.extend(stage2.weak.iter().cloned());
            // The scales stay the hand-eye ones: the fusion's are biased low by noisy VO steps
            // (errors in variables; see NOTES.md).
            // The fused trajectory contains the LiDAR prior, so its residuals understate the
            // raw data's noise and correlation: the larger of the two inflations is kept.
            let k1 = base.covariance_inflation;
            let k2 = stage2.variance_factor * stage2.correlation_factor;
            PipelineResult {
                extrinsic: stage2.extrinsic,
                covariance: stage2.covariance * (k1 / k2).max(1.0),
                inliers: stage2.inliers.iter().filter(|&&b| b).count(),
                vo_factors: fused.vo_factors,
                vo_outliers: fused.vo_outliers,
                weak,
                observability_threshold: rs2.observability_threshold,
                information_eigenvalues: stage2.information_eigenvalues,
                covariance_inflation: k1.max(k2),
                ..base
            }
        }
        Mode::Joint => {
            enter(Stage::Joint)?;
            let mut joint = fusion.clone();
            joint.extrinsic_free = true;
            joint.time_offset_free = estimate_delta;
            joint.keyframe_interval_s = settings.keyframe_interval.joint_s;
            let mut fused = fuse(&fusion_input(&refined.holds), &joint)?;
            if disagrees_with_refinement(fused.time_offset, fused.time_offset_std) {
                // δ is not determined by the joint problem: held at the refinement's value.
                stage_hold = Some(fused.time_offset);
                joint.time_offset_free = false;
                fused = fuse(&fusion_input(&refined.holds), &joint)?;
            }
            PipelineResult {
                extrinsic: fused.extrinsic,
                covariance: fused.covariance.unwrap_or(refined.covariance),
                scales: metric_or(&fused.scales),
                scale_std: if settings.camera_metric { Vec::new() } else { fused.scale_std.clone() },
                time_offset: fused.time_offset,
                time_offset_std: fused.time_offset_std,
                vo_factors: fused.vo_factors,
                vo_outliers: fused.vo_outliers,
                ..base
            }
        }
        Mode::SlidingWindow => {
            enter(Stage::SlidingWindow)?;
            let mut options = SlidingWindowOptions::new(settings.vo_noise.clone(), settings.refine.lidar_noise.jitter);
            options.window_s = settings.sliding_window.window_s;
            options.step_s = settings.sliding_window.step_s;
            options.estimate_scale = !settings.camera_metric;
            options.estimate_time_offset = estimate_delta;
            options.max_gap_s = settings.association.max_gap_s;
            options.holds = refined.holds.clone();
            options.interpolation = settings.association.interpolation;
            options.keyframe_interval_s = settings.keyframe_interval.joint_s;
            options.should_stop = settings.should_stop;
            let run = |options: &SlidingWindowOptions| {
                sliding_window_calibration(
                    lidar,
                    camera,
                    &segments,
                    refined.extrinsic,
                    &scales_init,
                    refined.time_offset,
                    options,
                )
            };
            let mut updates = run(&options)?;
            if let Some(last) = updates.last().filter(|u| disagrees_with_refinement(u.time_offset, u.time_offset_std)) {
                // δ is not determined by the windows' problems: held at the refinement's value.
                stage_hold = Some(last.time_offset);
                options.estimate_time_offset = false;
                updates = run(&options)?;
            }
            let last = updates
                .last()
                .cloned()
                .ok_or_else(|| PipelineError::Degenerate("the recording is shorter than one sliding window".into()))?;
            PipelineResult {
                extrinsic: last.extrinsic,
                covariance: last.covariance,
                scales: metric_or(&last.scales),
                scale_std: if settings.camera_metric { Vec::new() } else { last.scale_std.clone() },
                time_offset: last.time_offset,
                time_offset_std: last.time_offset_std,
                window_updates: updates,
                ..base
            }
        }
    };
    if matches!(settings.mode, Mode::Joint | Mode::SlidingWindow) {
        if noise.is_some() {
            // Their own marginal rests on the configured noise and on white VO steps, which
            // mis-state white per-pose jitter (consecutive steps share a pose); at the estimated
            // noise the hand-eye problem's covariance is the one that follows the data, and it
            // is kept (conservative where the joint estimate is the better one).
            result.covariance = refined.covariance;
            result.covariance_inflation = refined.correlation_factor;
            if !settings.camera_metric {
                result.scale_std = refined.scale_std.clone();
                result.scale_std.resize(result.scales.len(), f64::INFINITY);
            }
            if result.time_offset_std.is_some() {
                result.time_offset_std = refined.time_offset_std;
            }
        } else {
            // Their covariance comes from the configured noise alone: scale it by what the raw
            // hand-eye residuals show (variance and correlation factors).
            let k = joint_scale;
            result.covariance_inflation = k;
            result.covariance *= k;
            result.scale_std.iter_mut().for_each(|s| *s *= k.sqrt());
            if let Some(s) = result.time_offset_std.as_mut() {
                *s *= k.sqrt();
            }
        }
    }
    if let (Some(d_free), Some(s_r)) = (stage_hold, refined.time_offset_std) {
        result.warnings.push(format!(
            "the time offset is not determined by the {} problem: it gives {:.1} ms, the hand-eye refinement \
             {:.1} ± {:.1} ms; δ is held at the refinement's value",
            settings.mode,
            1e3 * d_free,
            1e3 * refined.time_offset,
            1e3 * s_r,
        ));
        result.time_offset_std = Some(s_r);
        match result.time_offset_consistency.as_mut() {
            Some(c) => c.stages = Some((refined.time_offset, s_r, d_free)),
            None => result.time_offset_std = Some(s_r.max((d_free - refined.time_offset).abs())),
        }
    }
    if let (Some(c), Some(std)) = (result.time_offset_consistency, result.time_offset_std.as_mut()) {
        let widened = c.widened_std(*std);
        if !c.halves_agree() {
            result.warnings.push(format!(
                "the time offset is not consistently determined: the first half of the recording gives {:.1} ± {:.1} ms, \
                 the second {:.1} ± {:.1} ms ({:.1} σ apart)",
                1e3 * c.first_s,
                1e3 * c.first_std_s,
                1e3 * c.second_s,
                1e3 * c.second_std_s,
                c.z,
            ));
        }
        if !c.consistent() {
            result.warnings.push(format!(
                "the time offset's σ is widened from {:.1} to {:.1} ms; give --time-offset if it is known",
                1e3 * *std,
                1e3 * widened
            ));
            *std = widened;
        }
    }
    if result.covariance_inflation > 4.0 {
        let why = if noise.is_some() {
            "the hand-eye residuals of neighbouring motion pairs are correlated in time (overlapping pairs share \
             the odometry's drift)"
        } else {
            "the hand-eye residuals are larger than the configured noise or correlated in time (drifting odometry)"
        };
        result.warnings.push(format!(
            "the covariance is inflated {:.1}× (σ {:.1}×) because {why}",
            result.covariance_inflation,
            result.covariance_inflation.sqrt()
        ));
    }
    let tau: Vec<(f64, f64)> = index.iter().map(|(i, j)| (assoc.target_stamps[*i], assoc.target_stamps[*j])).collect();
    result.pair_residuals = pair_residuals(
        &pairs,
        &tau,
        &cf.inliers,
        &refined.inliers,
        &result.extrinsic,
        &result.scales,
        result.time_offset,
    );
    if noise.is_some() && settings.mode != Mode::TwoStage {
        widen_to_disagreement(&mut result, &refined, settings.mode);
    }
    let inlier_pairs: Vec<_> = pairs.iter().zip(&cf.inliers).filter(|(_, &i)| i).map(|(p, _)| *p).collect();
    certify(&inlier_pairs, settings.camera_metric, &mut result);
    if result.vo_factors > 0 && result.vo_outliers * 10 > result.vo_factors {
        result.warnings.push(format!(
            "{} of {} VO steps disagree with the LiDAR trajectory beyond χ² {:.1}: check the camera trajectory",
            result.vo_outliers, result.vo_factors, fusion.outlier_chi2
        ));
    }
    for w in &result.weak {
        result.warnings.push(format!(
            "{} along the LiDAR axis [{:.3}, {:.3}, {:.3}] is not determined by the motion (relative information {:.1e}): \
             held at the {} value",
            if w.rotation { "rotation" } else { "translation" },
            w.axis_lidar[0],
            w.axis_lidar[1],
            w.axis_lidar[2],
            w.relative_information,
            if settings.prior.is_some() { "prior" } else { "initial" }
        ));
    }
    if (settings.should_stop)() {
        return Err(PipelineError::Interrupted);
    }
    Ok(result)
}

/// One trajectory's noise as written to `calibration.json`.
fn trajectory_noise_output(n: &TrajectoryNoise) -> TrajectoryNoiseOutput {
    let v = n.component_variances();
    TrajectoryNoiseOutput {
        jitter_rotation_deg: v[0].max(0.0).sqrt().to_degrees(),
        jitter_translation_m: v[1].max(0.0).sqrt(),
        random_walk_rotation_deg_per_sqrt_s: n.random_walk.rotation.to_degrees(),
        random_walk_translation_m_per_sqrt_s: n.random_walk.translation,
        drift_rotation_deg_per_m: n.drift_per_metre.rotation.to_degrees(),
        drift_translation_per_m: n.drift_per_metre.translation,
    }
}

/// The estimated noise as written to `calibration.json`.
fn noise_output(e: &EstimatedNoise) -> NoiseOutput {
    NoiseOutput {
        lidar: trajectory_noise_output(&e.lidar),
        camera: trajectory_noise_output(&e.camera),
        pairs_used: e.pairs_used,
        pairs_rejected: e.pairs_rejected,
        undetermined: e.undetermined(),
    }
}

impl PipelineResult {
    /// The extrinsic as written to `calibration.json`.
    pub fn to_output(&self, parent_frame: &str, child_frame: &str) -> ExtrinsicOutput {
        let weak_directions: Vec<WeakOutput> = self
            .weak
            .iter()
            .map(|w| WeakOutput {
                kind: if w.rotation { "rotation" } else { "translation" }.to_string(),
                axis_parent: w.axis_lidar,
                relative_information: w.relative_information,
                held_at_prior: true,
            })
            .collect();
        ExtrinsicOutput {
            parent_frame: parent_frame.to_string(),
            child_frame: child_frame.to_string(),
            transform: QuaternionPose::from_se3_with_matrix(&self.extrinsic),
            time_offset_s: Some(self.time_offset),
            time_offset_std_s: self.time_offset_std,
            camera_scale: self.scales.first().copied().unwrap_or(1.0),
            camera_scale_std: self.scale_std.first().copied(),
            covariance: CovarianceOutput::from_matrix(&self.covariance),
            observability: ObservabilityOutput {
                translation_weakly_observable: self.weak.iter().any(|w| !w.rotation),
                rotation_weakly_observable: self.weak.iter().any(|w| w.rotation),
                threshold: self.observability_threshold,
                weak_directions,
                time_offset: self.time_offset_consistency.map(|c| TimeOffsetObservability {
                    consistent: c.consistent(),
                    halves_s: [c.first_s, c.second_s],
                    halves_std_s: [c.first_std_s, c.second_std_s],
                    disagreement_sigma: c.z,
                    threshold_sigma: c.threshold,
                }),
            },
            estimation: Some(EstimationOutput {
                mode: self.mode.to_string(),
                time_offset_estimated: self.time_offset_estimated,
                segment_scales: self.scales.clone(),
                segment_scale_std: self.scale_std.clone(),
                motion_pairs: self.pairs,
                ransac_inliers: self.ransac_inliers,
                inliers: self.inliers,
                outliers: self.pairs - self.inliers.min(self.pairs),
                vo_steps: self.vo_factors,
                vo_outliers: self.vo_outliers,
                initial_transform: QuaternionPose::from_se3_with_matrix(&self.initial_extrinsic),
                certificate: self.certificate.clone(),
                noise: self.noise.as_ref().map(noise_output),
                warnings: self.warnings.clone(),
            }),
            target: None,
        }
    }

    /// 3σ per axis: rotation (degrees) and translation (metres).
    pub fn three_sigma(&self) -> ([f64; 3], [f64; 3]) {
        let d: Vector6<f64> = self.covariance.diagonal().map(|v| 3.0 * v.max(0.0).sqrt());
        ([d[0].to_degrees(), d[1].to_degrees(), d[2].to_degrees()], [d[3], d[4], d[5]])
    }
}

/// Runs the SDP certificate on `pairs` (feature `certify`) and records it in `result`.
#[cfg(feature = "certify")]
fn certify(pairs: &[rigcal_solvers::MotionPair], metric: bool, result: &mut PipelineResult) {
    use rigcal_solvers::hand_eye_certify::{certify_hand_eye, CertifyError, CertifyOptions};
    let options = CertifyOptions { estimate_scale: !metric, ..CertifyOptions::default() };
    match certify_hand_eye(pairs, &options) {
        Ok(c) => {
            let e = c.extrinsic.between(&result.extrinsic);
            if !c.certified {
                result.warnings.push(format!(
                    "the SDP relaxation of the closed form is not tight (relative gap {:.1e}, λ₂/λ₁ {:.1e}): no global \
                     optimality certificate (expected for planar motion with unknown scale)",
                    c.relative_gap, c.eigenvalue_ratio
                ));
            }
            result.certificate = Some(Certificate {
                certified: c.certified,
                relative_gap: c.relative_gap,
                eigenvalue_ratio: c.eigenvalue_ratio,
                rotation_to_final_deg: e.rotation.log().norm().to_degrees(),
                translation_to_final_m: e.translation.norm(),
                scale: c.scale,
            });
        }
        Err(CertifyError::MultipleSegments { .. }) => result
            .warnings
            .push("no SDP certificate: it covers one VO segment (one scale), the camera trajectory has several".into()),
        Err(e) => result.warnings.push(format!("no SDP certificate: {e}")),
    }
}

/// Without the feature `certify` there is no certificate.
#[cfg(not(feature = "certify"))]
fn certify(_pairs: &[rigcal_solvers::MotionPair], _metric: bool, _result: &mut PipelineResult) {}
