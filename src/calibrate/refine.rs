//! Nonlinear hand-eye refinement with uncertainty and observability: the extrinsic
//! `X = T_lidar_camera`, one camera scale per VO segment and the time offset, from motion pairs,
//! with a robust kernel; then the information of `X`, its weak directions (held at the prior /
//! initial value rather than filled with noise), and the marginal covariance.
//!
//! # Problem
//!
//! One [`HandEyeFactor`] per motion pair `(τ_a, τ_b)` of camera stamps (camera clock): the
//! camera motion `B = T_C(τ_a)⁻¹ T_C(τ_b)` between the camera poses as measured, and the LiDAR
//! motion `A = T_L(τ_a + δ)⁻¹ T_L(τ_b + δ)` interpolated from the LiDAR trajectory (with the
//! snippet's interpolation; the pipeline uses the C¹ cubic). With the time offset estimated the
//! factor holds the LiDAR poses around the pair and differentiates through the interpolation
//! ([`HandEyeFactor::with_lidar_time_offset`]); otherwise `A` is fixed at `δ₀`. Motion
//! covariances come from each trajectory's noise model ([`super::trajectory_noise`]): for
//! `A = T_a⁻¹ T_b` the two poses' jitter, `Ad(A⁻¹) Σ_a Ad(A⁻¹)ᵀ + Σ_b`, plus the random walk over
//! the pair's duration and the drift over the metres it travels. The factors' noise is
//! re-propagated at the estimate and the problem solved again (two rounds; the second only if
//! the calibration moved enough to change the noise, `noise_rounds`).
//!
//! # Why the LiDAR side moves with `δ`
//!
//! Interpolating the camera at `t − δ` instead would bias `δ`: the
//! interpolated pose between two noisy camera poses has the variance `((1 − α)² + α²) σ²`, half
//! as large mid-interval as at a pose, so with fixed weights the expected cost falls as `δ`
//! moves the queries away from the camera poses, and the minimum moves with it (errors in
//! variables). Keeping the camera poses at their stamps leaves only the LiDAR's interpolated
//! noise to depend on `δ` (smaller noise, 10 Hz instead of 30 Hz: a much weaker pull), and the
//! cubic interpolation keeps the 10 Hz interpolation error (also `δ`-dependent) small.
//!
//! `examples/time_offset_study.rs` measures both choices (`BENCHMARKS.md`, "Time offset: which
//! side is interpolated").
//!
//! # Observability
//!
//! At the solution, `H = Σ JᵀWJ` over the factors (whitened), and the information of `X` is the
//! Schur complement `H_XX − H_Xo H_oo⁺ H_oX` (scale and offset eliminated). Its rotation and
//! translation blocks (conditioned on each other) are eigen-decomposed separately (units
//! differ): a direction is **weak** when its eigenvalue is below `observability_threshold`
//! times the block's largest, or its standard deviation `1/√λ` exceeds the absolute limit
//! (`max_rotation_std`, `max_translation_std`). The absolute test counts the share
//! `observability_information_share` of the information: with `n` interleaved chains of pairs
//! over the same motion (`AssociationSettings::pairs_per_interval`) the pipeline sets it to
//! `1/n`, so that the test asks what one chain of pairs determines and resampling the same
//! motion into more pairs does not change which directions are weak (the reported covariance
//! uses all of it). Weak directions are reported as LiDAR-frame axes
//! (`R_X d`) and held at the prior mean (or the initial value) by a
//! [`DirectionalPriorSE3`] with the hold's standard deviation; the reported covariance is the
//! one of that held problem, so the held directions show the hold's σ, not a made-up
//! certainty.
//!
//! # Honest uncertainty: the noise the data show
//!
//! The covariance above is right only if the noise is. The pipeline estimates it from the data
//! ([`super::noise_estimation`]: white jitter, random walk and drift per metre of both
//! trajectories, fitted to the residuals of motion pairs of several lengths) and solves again
//! with it (`RefineSettings::noise_estimated`): the covariance then shrinks on clean data as it
//! grows on noisy data, and only the correlation factor below is applied on top. Without an
//! estimate (too few pairs, or `PipelineSettings::estimate_noise` off) the configured noise is
//! used with the variance factor:
//!
//! The covariance from the configured noise is right only if that noise is. Real visual odometry at car
//! speed drifts far more than a handheld rig's per-pose noise, and a covariance from the
//! configured noise would then be several times too small (a confident wrong number). So the
//! pairs' whitened residuals give the a-posteriori variance factor, robustly, from the median:
//! `σ₀² = median(χ²ᵢ) / median(χ²₆) · n / (n − p/6)` (`n` pairs, `p` estimated parameters; the
//! median ignores the outliers the robust kernel down-weights; the residuals of interleaved
//! chains are correlated, but each one's distribution is not). When `σ₀² > 1` the information
//! is divided by it before the observability test, the covariance multiplied by it, and the
//! inlier test's threshold scaled by it. It is never used to shrink the covariance (`σ₀² < 1` means the configured
//! noise is pessimistic, which is kept).
//!
//! # Honest uncertainty: drift and correlated errors
//!
//! Odometry errors grow with the distance travelled (KITTI's relative-error metric), so a
//! camera motion's covariance is the two poses' noise plus a drift term over the distance `d`
//! (metres) it travels: `σ_ω = k_ω d`, `σ_v = k_v d` (the camera noise's `drift_per_metre`,
//! configured 0.005°/m and 1 %). And drift makes the residuals of neighbouring pairs correlated: `n`
//! correlated pairs carry the information of `n / τ` independent ones, `τ` the integrated
//! autocorrelation time of the whitened residuals in time order (Geyer's initial positive
//! sequence; largest over the six components). The covariance is multiplied by
//! `σ₀² · τ` (`Refined::correlation_factor`; `τ ≥ 1`). Measured on KITTI 00 (ORB-SLAM2 and
//! S-PTAM against the ground truth): `τ` = 8.5 and 15, the two-stage translation error went from
//! 7× its 3σ to 1.6×, the joint one to ≤ 1.1×; on the synthetic handheld cases `τ` ≈ 1.1–1.5.

use super::lidar_pose_noise::lidar_pose_covariance_at;
use super::noise_rounds::calibration_moved;
use super::trajectory_noise::{RotationTranslation, TrajectoryNoise};
use nalgebra::{DMatrix, Matrix3, Matrix6, Vector6};
use rigcal_engine::{
    EngineError, Factor, FactorGraph, Key, Optimizer, RobustKernel, SolverOptions, Termination, Values, Variable,
    VectorVariable, SE3,
};
use rigcal_factors::directional_prior_se3::DirectionalPriorSE3;
use rigcal_factors::{HandEyeFactor, HandEyeReference, MeasuredMotion, PoseSnippet, PriorSE3};

// The keys of the trajectory calibration's problems (refinement, fusion, joint, sliding
// window), all `Key::symbol`s so that engine messages name them (`x0`, `d0`, `s2`, `c17`):
// `x` the extrinsic, `d` the time offset `δ`, `s` the scale of a VO segment and `c` a camera
// pose ([`super::trajectory_fusion::camera_pose_key`]). Distinct symbols: no two collide.

/// Key of the extrinsic (`x0`).
pub const EXTRINSIC_KEY: Key = Key::symbol('x', 0);
/// Key of the time offset (`d0`).
pub const TIME_OFFSET_KEY: Key = Key::symbol('d', 0);

/// Key of the scale of VO segment `k` (`s<k>`).
pub fn scale_key(k: usize) -> Key {
    Key::symbol('s', k as u64)
}

/// Settings of [`refine`].
#[derive(Clone, Debug)]
pub struct RefineSettings {
    /// Estimate one scale per segment (else the camera is metric).
    pub estimate_scale: bool,
    /// Estimate the time offset.
    pub estimate_time_offset: bool,
    /// Robust kernel on the hand-eye factors.
    pub robust: Option<RobustKernel>,
    /// The LiDAR trajectory's noise; its jitter is used where the trajectory has no per-pose
    /// covariances (or always, with `noise_estimated`).
    pub lidar_noise: TrajectoryNoise,
    /// The camera trajectory's noise, translations metric (converted to camera units with
    /// `camera_scale_hint`).
    pub camera_noise: TrajectoryNoise,
    /// The noise above was estimated from these data ([`super::noise_estimation`]): the
    /// covariance then follows it as it is (no variance factor, which the default noise needs
    /// to be trusted at all), and the LiDAR trajectory's own covariances are not used.
    pub noise_estimated: bool,
    /// The camera scale (camera units per metre) the camera noise's metres are converted with.
    pub camera_scale_hint: f64,
    /// Relative information threshold for weak directions.
    pub observability_threshold: f64,
    /// Share of the information the absolute σ test of weak directions counts (module
    /// documentation), in `(0, 1]`.
    pub observability_information_share: f64,
    /// Absolute limits: a direction whose σ exceeds them is weak (rad, m).
    pub max_rotation_std: f64,
    /// See `max_rotation_std`.
    pub max_translation_std: f64,
    /// σ of the hold on weak rotation / translation directions (rad, m).
    pub hold_rotation_std: f64,
    /// See `hold_rotation_std`.
    pub hold_translation_std: f64,
    /// χ² (6 dof) above which a pair counts as an outlier at the solution.
    pub outlier_chi2: f64,
    /// Extra LiDAR time kept around each pair for the time offset to move in, seconds.
    pub time_margin_s: f64,
    /// Solver options.
    pub solver: SolverOptions,
    /// Polled once per solver iteration: `true` stops the solve at its last accepted point
    /// (Ctrl-C; the pipeline passes its own hook and ends the run after the stage).
    pub should_stop: fn() -> bool,
}

impl Default for RefineSettings {
    fn default() -> Self {
        Self {
            estimate_scale: true,
            estimate_time_offset: true,
            robust: Some(RobustKernel::Huber(1.345)),
            lidar_noise: TrajectoryNoise::jitter_only(0.05f64.to_radians(), 0.005),
            camera_noise: TrajectoryNoise {
                drift_per_metre: RotationTranslation { rotation: 0.005f64.to_radians(), translation: 0.01 },
                ..TrajectoryNoise::jitter_only(0.1f64.to_radians(), 0.01)
            },
            noise_estimated: false,
            camera_scale_hint: 1.0,
            observability_threshold: 1e-3,
            observability_information_share: 1.0,
            max_rotation_std: 2.0f64.to_radians(),
            max_translation_std: 0.1,
            hold_rotation_std: 1e-3f64.to_radians(),
            hold_translation_std: 1e-4,
            outlier_chi2: 16.81,
            time_margin_s: 0.3,
            solver: SolverOptions { function_tolerance: 1e-12, max_iterations: 100, ..SolverOptions::default() },
            should_stop: || false,
        }
    }
}

/// One motion pair for the refinement: camera stamps (camera clock) and VO segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairStamps {
    /// Start, camera clock (the stamp of a camera pose).
    pub tau_a: f64,
    /// End, camera clock.
    pub tau_b: f64,
    /// VO segment.
    pub segment: usize,
}

/// A weak direction of the extrinsic.
#[derive(Clone, Debug, PartialEq)]
pub struct WeakDirection {
    /// `true` for rotation, `false` for translation.
    pub rotation: bool,
    /// Unit axis in the LiDAR (parent) frame.
    pub axis_lidar: [f64; 3],
    /// Eigenvalue relative to the block's largest.
    pub relative_information: f64,
    /// σ along it before the hold (rad or m; infinite when the information is zero).
    pub std_before_hold: f64,
}

/// The refined calibration.
#[derive(Clone, Debug)]
pub struct Refined {
    /// `X = T_lidar_camera`.
    pub extrinsic: SE3,
    /// Scale per segment.
    pub scales: Vec<f64>,
    /// Time offset `δ` (`t_lidar = t_camera + δ`).
    pub time_offset: f64,
    /// Marginal covariance of `X` (`[ω; v]`, camera frame, rad² / m²).
    pub covariance: Matrix6<f64>,
    /// σ of each scale.
    pub scale_std: Vec<f64>,
    /// σ of the offset, when estimated.
    pub time_offset_std: Option<f64>,
    /// Inlier flag per pair (χ² below the threshold at the solution).
    pub inliers: Vec<bool>,
    /// Weak directions (held).
    pub weak: Vec<WeakDirection>,
    /// The holds on the weak directions (priors at the prior mean / initial value), for use in
    /// a larger problem (the joint calibration).
    pub holds: Vec<DirectionalPriorSE3>,
    /// Eigenvalues of the rotation and translation information blocks (before any hold),
    /// divided by the variance factor.
    pub information_eigenvalues: ([f64; 3], [f64; 3]),
    /// A-posteriori variance factor `σ₀² ≥ 1` from the pairs' whitened residuals (module
    /// documentation); the covariance and the observability test are scaled by it.
    pub variance_factor: f64,
    /// Correlation factor `τ ≥ 1` of the pairs' residuals in time (module documentation): the
    /// covariance is multiplied by it (with the variance factor), the observability test not.
    pub correlation_factor: f64,
    /// Final cost.
    pub final_cost: f64,
    /// Iterations of the last round.
    pub iterations: usize,
}

/// The refinement failed.
#[derive(Debug, thiserror::Error)]
pub enum RefineError {
    /// A factor could not be built (non-finite input, bad covariance, interpolation outside).
    #[error("motion pair {pair}: {message}")]
    Pair {
        /// The pair.
        pair: usize,
        /// Why.
        message: String,
    },
    /// The engine failed.
    #[error(transparent)]
    Engine(#[from] rigcal_engine::EngineError),
    /// Too few pairs.
    #[error("the refinement needs at least 3 motion pairs, got {0}")]
    TooFewPairs(usize),
}

fn motion_covariance(motion: &SE3, cov_a: &Matrix6<f64>, cov_b: &Matrix6<f64>) -> Matrix6<f64> {
    let ad = motion.inverse().adjoint();
    let c = ad * cov_a * ad.transpose() + cov_b;
    (c + c.transpose()) * 0.5
}

/// Covariance of the LiDAR motion `A` over `[t_a, t_b]`: the trajectory's own per-pose
/// covariances where it has them (plus the configured walk and drift), else the configured
/// noise ([`TrajectoryNoise::motion_covariance`]).
fn lidar_motion_covariance(input: &RefineInput, settings: &RefineSettings, a: &SE3, ta: f64, tb: f64) -> Matrix6<f64> {
    let (duration, distance) = (tb - ta, a.translation.norm());
    match input.lidar_covariances {
        Some(c) if !c.is_empty() && !settings.noise_estimated => {
            let drift = TrajectoryNoise { jitter: Matrix6::zeros(), ..settings.lidar_noise };
            motion_covariance(a, &lidar_cov_at(input, settings, ta), &lidar_cov_at(input, settings, tb))
                + drift.motion_covariance(a, duration, distance, 1.0)
        }
        _ => settings.lidar_noise.motion_covariance(a, duration, distance, 1.0),
    }
}

/// Covariance of a camera motion `B` over `duration` seconds: the camera noise with the
/// distance `‖t_B‖ / s` it travels and its translations in camera units (`s` the camera scale
/// hint).
fn camera_motion_covariance(b: &SE3, duration: f64, settings: &RefineSettings) -> Matrix6<f64> {
    let s = settings.camera_scale_hint.abs().max(f64::MIN_POSITIVE);
    settings.camera_noise.motion_covariance(b, duration, b.translation.norm() / s, s)
}

/// The inputs of [`refine`].
pub struct RefineInput<'a> {
    /// The LiDAR trajectory (reference clock), interpolated as the snippet says (the cubic
    /// Hermite is recommended at 10 Hz).
    pub lidar: &'a PoseSnippet,
    /// Per-pose LiDAR covariances (same length as `lidar`), if known.
    pub lidar_covariances: Option<&'a [Matrix6<f64>]>,
    /// The camera trajectory (camera clock); the pairs' stamps should be its stamps.
    pub camera: &'a PoseSnippet,
    /// The motion pairs.
    pub pairs: &'a [PairStamps],
    /// Initial extrinsic.
    pub extrinsic: SE3,
    /// Initial scales per segment.
    pub scales: &'a [f64],
    /// Initial time offset.
    pub time_offset: f64,
    /// Prior on the extrinsic (mean and covariance), also the value weak directions are held at.
    pub prior: Option<(SE3, Matrix6<f64>)>,
    /// Holds found weak by an earlier stage on the same motion (the two-stage mode's first
    /// hand-eye solve), applied in every solve and counted in the observability test, so that a
    /// direction the raw motion does not determine stays held (and reported) when a later stage
    /// works on a trajectory that already contains the extrinsic's first estimate.
    pub inherited_holds: &'a [DirectionalPriorSE3],
}

fn lidar_cov_at(input: &RefineInput, settings: &RefineSettings, t: f64) -> Matrix6<f64> {
    lidar_pose_covariance_at(input.lidar.stamps(), input.lidar_covariances, &settings.lidar_noise.jitter, t)
}

fn build_factors(
    input: &RefineInput,
    settings: &RefineSettings,
    values: &Values,
) -> Result<Vec<HandEyeFactor>, RefineError> {
    let x = *values.get::<SE3>(EXTRINSIC_KEY).unwrap_or(&input.extrinsic);
    let delta = values.get::<VectorVariable>(TIME_OFFSET_KEY).map(|v| v.0[0]).unwrap_or(input.time_offset);
    let mut out = Vec::with_capacity(input.pairs.len());
    for (i, p) in input.pairs.iter().enumerate() {
        let err = |m: String| RefineError::Pair { pair: i, message: m };
        let (ta, tb) = (p.tau_a + delta, p.tau_b + delta);
        let la = input.lidar.pose_at(ta).map_err(|e| err(e.to_string()))?;
        let lb = input.lidar.pose_at(tb).map_err(|e| err(e.to_string()))?;
        let a = la.between(&lb);
        let cov_a = lidar_motion_covariance(input, settings, &a, ta, tb);
        let ca = input.camera.pose_at(p.tau_a).map_err(|e| err(e.to_string()))?;
        let cb = input.camera.pose_at(p.tau_b).map_err(|e| err(e.to_string()))?;
        let b = ca.between(&cb);
        let camera = MeasuredMotion::new(b, camera_motion_covariance(&b, p.tau_b - p.tau_a, settings));
        let scale = if settings.estimate_scale {
            values.get::<VectorVariable>(scale_key(p.segment)).map(|v| v.0[0]).unwrap_or(1.0)
        } else {
            1.0
        };
        let reference = HandEyeReference::new(x, scale, delta);
        let scale_k = settings.estimate_scale.then(|| scale_key(p.segment));
        let f = if settings.estimate_time_offset {
            let window = input
                .lidar
                .window(
                    (ta - settings.time_margin_s).max(input.lidar.start()),
                    (tb + settings.time_margin_s).min(input.lidar.end()),
                )
                .map_err(|e| err(e.to_string()))?;
            HandEyeFactor::with_lidar_time_offset(
                EXTRINSIC_KEY,
                scale_k,
                TIME_OFFSET_KEY,
                window,
                [p.tau_a, p.tau_b],
                cov_a,
                camera,
                reference,
            )
        } else {
            match scale_k {
                Some(s) => {
                    HandEyeFactor::with_scale(EXTRINSIC_KEY, s, MeasuredMotion::new(a, cov_a), camera, reference)
                }
                None => HandEyeFactor::new(EXTRINSIC_KEY, MeasuredMotion::new(a, cov_a), camera, reference),
            }
        }
        .map_err(|e| err(e.to_string()))?;
        out.push(match settings.robust {
            Some(k) => f.with_robust(k),
            None => f,
        });
    }
    Ok(out)
}

/// `H = Σ JᵀWJ` of `factors` over `keys` (dims from `values`), robust kernels ignored.
fn information(factors: &[&dyn Factor], values: &Values, keys: &[Key]) -> DMatrix<f64> {
    let dims: Vec<usize> = keys.iter().map(|k| values.get_dyn(*k).map(|v| v.dim()).unwrap_or(0)).collect();
    let offsets: Vec<usize> = dims
        .iter()
        .scan(0, |o, d| {
            let r = *o;
            *o += d;
            Some(r)
        })
        .collect();
    let n: usize = dims.iter().sum();
    let mut h = DMatrix::zeros(n, n);
    for f in factors {
        let vars: Option<Vec<&dyn Variable>> = f.keys().iter().map(|k| values.get_dyn(*k)).collect();
        let Some(vars) = vars else { continue };
        let cols: usize = vars.iter().map(|v| v.dim()).sum();
        let m = f.residual_dim();
        let mut r = vec![0.0; m];
        let mut j = DMatrix::zeros(m, cols);
        if f.evaluate(&vars, &mut r, Some(j.as_view_mut())).is_err() {
            continue;
        }
        f.noise_model().whiten_jacobian(j.as_view_mut());
        // Scatter into H.
        let mut map = Vec::with_capacity(cols);
        for (key, v) in f.keys().iter().zip(&vars) {
            let pos = keys.iter().position(|k| k == key);
            for d in 0..v.dim() {
                map.push(pos.map(|p| offsets[p] + d));
            }
        }
        let jtj = j.transpose() * &j;
        for (a, ia) in map.iter().enumerate() {
            let Some(ia) = ia else { continue };
            for (b, ib) in map.iter().enumerate() {
                let Some(ib) = ib else { continue };
                h[(*ia, *ib)] += jtj[(a, b)];
            }
        }
    }
    h
}

/// Schur complement of the first 6 rows/columns of `h` (pseudo-inverse of the rest).
fn extrinsic_information(h: &DMatrix<f64>) -> Matrix6<f64> {
    let n = h.nrows();
    let hxx = h.view((0, 0), (6, 6)).into_owned();
    if n == 6 {
        return Matrix6::from_iterator(hxx.iter().cloned());
    }
    let hxo = h.view((0, 6), (6, n - 6)).into_owned();
    let hoo = h.view((6, 6), (n - 6, n - 6)).into_owned();
    let pinv =
        hoo.clone().pseudo_inverse(1e-12 * hoo.norm().max(1e-300)).unwrap_or_else(|_| DMatrix::zeros(n - 6, n - 6));
    let s = hxx - &hxo * pinv * hxo.transpose();
    let s = (&s + s.transpose()) * 0.5;
    Matrix6::from_iterator(s.iter().cloned())
}

/// A tangent direction of one block with its relative eigenvalue and σ.
type BlockDirection = (nalgebra::Vector3<f64>, f64, f64);

/// Weak directions of one 3x3 information block (rotation or translation, conditioned on the
/// other), as tangent directions with their relative eigenvalues and σ; the σ test counts the
/// share `share` of the information. Directions in the span of `held` (already held by an
/// earlier stage) are projected out and not tested.
fn weak_in_block(
    block: &Matrix3<f64>,
    held: &[nalgebra::Vector3<f64>],
    threshold: f64,
    max_std: f64,
    share: f64,
) -> (Vec<BlockDirection>, [f64; 3]) {
    // Orthonormal basis of the held span, and the projector onto its complement.
    let mut basis: Vec<nalgebra::Vector3<f64>> = Vec::new();
    for d in held {
        let mut v = *d;
        for b in &basis {
            v -= b * b.dot(&v);
        }
        if v.norm() > 1e-6 {
            basis.push(v.normalize());
        }
    }
    let p = basis.iter().fold(Matrix3::identity(), |p, b| p - b * b.transpose());
    let eig = (p * block * p).symmetric_eigen();
    let is_held = |i: usize| (p * eig.eigenvectors.column(i)).norm() < 0.5;
    let max = (0..3).filter(|&i| !is_held(i)).map(|i| eig.eigenvalues[i]).fold(0.0, f64::max);
    let mut ev = [eig.eigenvalues[0], eig.eigenvalues[1], eig.eigenvalues[2]];
    ev.sort_by(|a, b| b.total_cmp(a));
    let mut weak = Vec::new();
    for i in (0..3).filter(|&i| !is_held(i)) {
        let l = eig.eigenvalues[i].max(0.0);
        let rel = if max > 0.0 { l / max } else { 0.0 };
        let std = if l > 0.0 { 1.0 / l.sqrt() } else { f64::INFINITY };
        if rel < threshold || std > max_std * share.sqrt() {
            weak.push((eig.eigenvectors.column(i).into_owned(), rel, std));
        }
    }
    (weak, ev)
}

/// Whitened residual of one hand-eye factor at `values` (`None` if it cannot be evaluated).
fn whitened_residual(f: &HandEyeFactor, values: &Values) -> Option<Vector6<f64>> {
    let vars: Vec<&dyn Variable> = f.keys().iter().filter_map(|k| values.get_dyn(*k)).collect();
    let mut r = vec![0.0; 6];
    f.evaluate(&vars, &mut r, None).ok()?;
    f.noise_model().whiten(&mut r);
    Some(Vector6::from_column_slice(&r))
}

/// Whitened χ² of one hand-eye factor at `values` (`None` if it cannot be evaluated).
fn pair_chi2(f: &HandEyeFactor, values: &Values) -> Option<f64> {
    whitened_residual(f, values).map(|r| r.norm_squared())
}

/// The correlation factor `τ ≥ 1` of the pairs' whitened residuals in time order (module
/// documentation): the largest integrated autocorrelation time of the six components, over the
/// pairs whose χ² is below `outlier_chi2`; 1 when fewer than 20 such pairs.
fn correlation_factor(factors: &[HandEyeFactor], pairs: &[PairStamps], values: &Values, outlier_chi2: f64) -> f64 {
    let mut series: Vec<(f64, Vector6<f64>)> = factors
        .iter()
        .zip(pairs)
        .filter_map(|(f, p)| whitened_residual(f, values).map(|r| (p.tau_a, r)))
        .filter(|(_, r)| r.norm_squared() < outlier_chi2)
        .collect();
    if series.len() < 20 {
        return 1.0;
    }
    series.sort_by(|a, b| a.0.total_cmp(&b.0));
    (0..6)
        .map(|c| integrated_autocorrelation_time(&series.iter().map(|(_, r)| r[c]).collect::<Vec<_>>()))
        .fold(1.0, f64::max)
}

/// Integrated autocorrelation time `τ = 1 + 2 Σ_k ρ_k` of a series, by Geyer's initial positive
/// sequence: `τ = 2 Σ_m Γ_m − 1` with `Γ_m = ρ_2m + ρ_2m+1` (`ρ_0 = 1`) summed while positive,
/// lags up to `n / 4`; at least 1 (negative correlation is not used to shrink a covariance).
/// `n / τ` is the series' effective number of independent samples.
fn integrated_autocorrelation_time(x: &[f64]) -> f64 {
    let n = x.len();
    if n < 4 {
        return 1.0;
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let x: Vec<f64> = x.iter().map(|v| v - mean).collect();
    let c0: f64 = x.iter().map(|v| v * v).sum();
    if c0 <= 0.0 || !c0.is_finite() {
        return 1.0;
    }
    let rho = |k: usize| -> f64 { x.iter().zip(&x[k..]).map(|(a, b)| a * b).sum::<f64>() / c0 };
    let max_lag = n / 4;
    let mut sum = 0.0;
    let mut m = 0;
    while 2 * m < max_lag {
        let gamma = if m == 0 { 1.0 + rho(1) } else { rho(2 * m) + rho(2 * m + 1) };
        if gamma <= 0.0 {
            break;
        }
        sum += gamma;
        m += 1;
    }
    (2.0 * sum - 1.0).max(1.0)
}

/// Median of the χ² distribution with 6 degrees of freedom.
const CHI2_6_MEDIAN: f64 = 5.348_120_627;

/// The variance factor `max(1, median χ² / median χ²₆ · n / (n − p/6))` over the pairs (module
/// documentation); 1 when there are too few pairs to tell.
fn variance_factor(factors: &[HandEyeFactor], values: &Values, parameters: usize) -> f64 {
    let mut chi2: Vec<f64> = factors.iter().filter_map(|f| pair_chi2(f, values)).collect();
    let n = chi2.len() as f64;
    if chi2.len() * 6 < parameters + 12 {
        return 1.0;
    }
    chi2.sort_by(f64::total_cmp);
    let median = chi2[chi2.len() / 2];
    (median / CHI2_6_MEDIAN * n / (n - parameters as f64 / 6.0)).max(1.0)
}

fn solve_rounds(
    input: &RefineInput,
    settings: &RefineSettings,
    mut values: Values,
    holds: &[DirectionalPriorSE3],
) -> Result<(Values, Vec<HandEyeFactor>, f64, usize), RefineError> {
    let mut factors = build_factors(input, settings, &values)?;
    let segments = input.pairs.iter().map(|p| p.segment + 1).max().unwrap_or(1);
    let mut cost = 0.0;
    let mut iterations = 0;
    for _round in 0..2 {
        let mut graph = FactorGraph::new();
        for f in &factors {
            graph.add(f.clone());
        }
        if let Some((mean, cov)) = &input.prior {
            let noise = rigcal_engine::NoiseModel::from_covariance(&DMatrix::from_column_slice(6, 6, cov.as_slice()))
                .map_err(|e| RefineError::Pair { pair: 0, message: format!("prior covariance: {e}") })?;
            graph.add(PriorSE3::new(EXTRINSIC_KEY, *mean, noise));
        }
        for h in holds {
            graph.add(h.clone());
        }
        let mut opt = Optimizer::new(&graph, &values, &[], settings.solver.clone())?;
        opt.set_interrupt(&settings.should_stop);
        let summary = opt.run()?.clone();
        if summary.termination == Termination::Interrupted {
            return Err(EngineError::Interrupted.into());
        }
        cost = summary.final_cost;
        iterations = summary.iterations;
        let built_at = std::mem::replace(&mut values, opt.values());
        factors = build_factors(input, settings, &values)?;
        // Solved again at the re-propagated noise only if the calibration moved enough to
        // change it (`noise_rounds`).
        if !calibration_moved(&built_at, &values, segments) {
            break;
        }
    }
    Ok((values, factors, cost, iterations))
}

/// The calibration variables the settings estimate, at `extrinsic`, `scales` (one per segment
/// of `segments`; a missing or unusable one starts at 1) and `time_offset`, with their keys in
/// the order of the refinement's covariance.
fn calibration_values(
    settings: &RefineSettings,
    extrinsic: SE3,
    scales: &[f64],
    segments: usize,
    time_offset: f64,
) -> Result<(Values, Vec<Key>), rigcal_engine::EngineError> {
    let mut values = Values::new();
    values.insert(EXTRINSIC_KEY, extrinsic)?;
    let mut keys = vec![EXTRINSIC_KEY];
    if settings.estimate_scale {
        for k in 0..segments {
            let s = scales.get(k).copied().filter(|s| s.is_finite() && *s > 0.0).unwrap_or(1.0);
            values.insert(scale_key(k), VectorVariable::scalar(s))?;
            keys.push(scale_key(k));
        }
    }
    if settings.estimate_time_offset {
        values.insert(TIME_OFFSET_KEY, VectorVariable::scalar(time_offset))?;
        keys.push(TIME_OFFSET_KEY);
    }
    Ok((values, keys))
}

/// The χ² (6 dof) of each motion pair of `input` under `settings`' noise at the calibration
/// `(extrinsic, scales, time_offset)`, or `None` for a pair that cannot be evaluated there (its
/// LiDAR time outside the trajectory). Used to choose the pairs by the estimated noise instead
/// of the closed form's fixed RANSAC thresholds.
pub fn pair_chi2_at(
    input: &RefineInput,
    settings: &RefineSettings,
    extrinsic: SE3,
    scales: &[f64],
    time_offset: f64,
) -> Vec<Option<f64>> {
    let Ok((values, _)) = calibration_values(settings, extrinsic, scales, scales.len(), time_offset) else {
        return vec![None; input.pairs.len()];
    };
    let plain = RefineSettings { robust: None, ..settings.clone() };
    input
        .pairs
        .iter()
        .map(|p| {
            let one = RefineInput { pairs: std::slice::from_ref(p), extrinsic, time_offset, ..*input };
            let f = build_factors(&one, &plain, &values).ok()?;
            f.first().and_then(|f| pair_chi2(f, &values))
        })
        .collect()
}

/// Refines the extrinsic, scales and time offset; see the module documentation.
pub fn refine(input: &RefineInput, settings: &RefineSettings) -> Result<Refined, RefineError> {
    if input.pairs.len() < 3 {
        return Err(RefineError::TooFewPairs(input.pairs.len()));
    }
    let segments = input.pairs.iter().map(|p| p.segment + 1).max().unwrap_or(1);
    let (values, keys) = calibration_values(settings, input.extrinsic, input.scales, segments, input.time_offset)?;
    let (values, factors, cost0, iterations0) = solve_rounds(input, settings, values, input.inherited_holds)?;

    // Observability at the solution, before any hold (the prior, if any, counts as data); the
    // inherited holds' directions are left out of the test (they are weak already).
    let mut dyn_factors: Vec<&dyn Factor> = factors.iter().map(|f| f as &dyn Factor).collect();
    let prior_factor;
    if let Some((mean, cov)) = &input.prior {
        let noise = rigcal_engine::NoiseModel::from_covariance(&DMatrix::from_column_slice(6, 6, cov.as_slice()))
            .map_err(|e| RefineError::Pair { pair: 0, message: format!("prior covariance: {e}") })?;
        prior_factor = PriorSE3::new(EXTRINSIC_KEY, *mean, noise);
        dyn_factors.push(&prior_factor);
    }
    let variance_factor =
        if settings.noise_estimated { 1.0 } else { variance_factor(&factors, &values, keys.len() + 5) };
    let correlation_factor =
        correlation_factor(&factors, input.pairs, &values, settings.outlier_chi2 * variance_factor);
    let h = information(&dyn_factors, &values, &keys) / variance_factor;
    let info_x = extrinsic_information(&h);
    // Conditional blocks: rotation given translation and vice versa.
    let cond = |a: usize, b: usize| -> Matrix3<f64> {
        let haa = info_x.fixed_view::<3, 3>(a, a).into_owned();
        let hab = info_x.fixed_view::<3, 3>(a, b).into_owned();
        let hbb = info_x.fixed_view::<3, 3>(b, b).into_owned();
        match hbb.try_inverse() {
            Some(inv) if hbb.determinant().abs() > 1e-12 * hbb.norm().powi(3).max(1e-300) => {
                haa - hab * inv * hab.transpose()
            }
            _ => haa,
        }
    };
    let share = settings.observability_information_share.clamp(f64::MIN_POSITIVE, 1.0);
    let held = |offset: usize| -> Vec<nalgebra::Vector3<f64>> {
        input
            .inherited_holds
            .iter()
            .flat_map(|h| h.directions.iter())
            .map(|d| nalgebra::Vector3::new(d[offset], d[offset + 1], d[offset + 2]))
            .filter(|v| v.norm() > 0.5)
            .collect()
    };
    let test = |a: usize, b: usize, max_std: f64| {
        weak_in_block(&cond(a, b), &held(a), settings.observability_threshold, max_std, share)
    };
    let (weak_r, ev_r) = test(0, 3, settings.max_rotation_std);
    let (weak_t, ev_t) = test(3, 0, settings.max_translation_std);
    let x = *values.get::<SE3>(EXTRINSIC_KEY).unwrap_or(&input.extrinsic);
    let mut weak = Vec::new();
    let mut hold_dirs_r = Vec::new();
    let mut hold_dirs_t = Vec::new();
    for (d, rel, std) in &weak_r {
        let axis = x.rotation.act(d).normalize();
        weak.push(WeakDirection {
            rotation: true,
            axis_lidar: [axis.x, axis.y, axis.z],
            relative_information: *rel,
            std_before_hold: *std,
        });
        hold_dirs_r.push(Vector6::new(d.x, d.y, d.z, 0.0, 0.0, 0.0));
    }
    for (d, rel, std) in &weak_t {
        let axis = x.rotation.act(d).normalize();
        weak.push(WeakDirection {
            rotation: false,
            axis_lidar: [axis.x, axis.y, axis.z],
            relative_information: *rel,
            std_before_hold: *std,
        });
        hold_dirs_t.push(Vector6::new(0.0, 0.0, 0.0, d.x, d.y, d.z));
    }
    let hold_at = input.prior.map(|(m, _)| m).unwrap_or(input.extrinsic);
    let mut holds: Vec<DirectionalPriorSE3> = input.inherited_holds.to_vec();
    let hold_error = |m: rigcal_factors::directional_prior_se3::DirectionalPriorError| RefineError::Pair {
        pair: 0,
        message: format!("hold of weak directions: {m}"),
    };
    if !hold_dirs_r.is_empty() {
        holds.push(
            DirectionalPriorSE3::new(EXTRINSIC_KEY, hold_at, &hold_dirs_r, settings.hold_rotation_std)
                .map_err(hold_error)?,
        );
    }
    if !hold_dirs_t.is_empty() {
        holds.push(
            DirectionalPriorSE3::new(EXTRINSIC_KEY, hold_at, &hold_dirs_t, settings.hold_translation_std)
                .map_err(hold_error)?,
        );
    }
    let (values, factors, final_cost, iterations) = if holds.len() == input.inherited_holds.len() {
        (values, factors, cost0, iterations0)
    } else {
        solve_rounds(input, settings, values, &holds)?
    };

    // Covariance of the final (held) problem.
    let mut graph = FactorGraph::new();
    for f in &factors {
        graph.add(f.clone());
    }
    if let Some((mean, cov)) = &input.prior {
        if let Ok(noise) = rigcal_engine::NoiseModel::from_covariance(&DMatrix::from_column_slice(6, 6, cov.as_slice()))
        {
            graph.add(PriorSE3::new(EXTRINSIC_KEY, *mean, noise));
        }
    }
    for h in &holds {
        graph.add(h.clone());
    }
    let mut opt = Optimizer::new(&graph, &values, &[], settings.solver.clone())?;
    let marginal = opt.marginal_covariance(&keys)?;
    let m = &(marginal.matrix.clone() * (variance_factor * correlation_factor));
    let covariance = Matrix6::from_fn(|r, c| m[(r, c)]);
    let mut scale_std = Vec::new();
    let mut scales = Vec::new();
    if settings.estimate_scale {
        for k in 0..segments {
            scales.push(values.get::<VectorVariable>(scale_key(k)).map(|v| v.0[0]).unwrap_or(f64::NAN));
            scale_std.push(m[(6 + k, 6 + k)].max(0.0).sqrt());
        }
    } else {
        scales.push(1.0);
    }
    let (time_offset, time_offset_std) = if settings.estimate_time_offset {
        let i = m.nrows() - 1;
        (
            values.get::<VectorVariable>(TIME_OFFSET_KEY).map(|v| v.0[0]).unwrap_or(input.time_offset),
            Some(m[(i, i)].max(0.0).sqrt()),
        )
    } else {
        (input.time_offset, None)
    };
    // Inliers: χ² of each pair at the solution.
    // (against the threshold scaled by the variance factor: the noise the data show)
    let inliers = factors
        .iter()
        .map(|f| pair_chi2(f, &values).is_some_and(|c| c < settings.outlier_chi2 * variance_factor))
        .collect();
    Ok(Refined {
        extrinsic: *values.get::<SE3>(EXTRINSIC_KEY).unwrap_or(&input.extrinsic),
        scales,
        time_offset,
        covariance,
        scale_std,
        time_offset_std,
        inliers,
        weak,
        holds,
        information_eigenvalues: (ev_r, ev_t),
        variance_factor,
        correlation_factor,
        final_cost,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::integrated_autocorrelation_time;
    use super::{scale_key, EXTRINSIC_KEY, TIME_OFFSET_KEY};
    use crate::calibrate::trajectory_fusion::camera_pose_key;

    #[test]
    fn calibration_keys_are_named_and_distinct() {
        assert_eq!(EXTRINSIC_KEY.to_string(), "x0");
        assert_eq!(TIME_OFFSET_KEY.to_string(), "d0");
        assert_eq!(scale_key(2).to_string(), "s2");
        assert_eq!(camera_pose_key(17).to_string(), "c17");
        let n = 1000;
        let mut keys = vec![EXTRINSIC_KEY, TIME_OFFSET_KEY];
        keys.extend((0..n).map(scale_key));
        keys.extend((0..n).map(camera_pose_key));
        let unique: std::collections::HashSet<_> = keys.iter().copied().collect();
        assert_eq!(unique.len(), keys.len());
    }
    use rand::{rngs::StdRng, Rng, SeedableRng};

    fn ar1(rho: f64, n: usize, seed: u64) -> Vec<f64> {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut x = 0.0;
        (0..n)
            .map(|_| {
                // Box-Muller.
                let (u, v): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
                let e = (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos();
                x = rho * x + (1.0 - rho * rho).sqrt() * e;
                x
            })
            .collect()
    }

    #[test]
    fn white_noise_has_unit_correlation_time() {
        let tau = integrated_autocorrelation_time(&ar1(0.0, 4000, 1));
        assert!(tau < 1.3, "τ = {tau}");
    }

    #[test]
    fn ar1_correlation_time_matches_its_formula() {
        // AR(1): ρ_k = ρ^k, τ = (1 + ρ) / (1 − ρ) = 9 for ρ = 0.8.
        for seed in 0..3 {
            let tau = integrated_autocorrelation_time(&ar1(0.8, 20000, seed));
            assert!((tau - 9.0).abs() < 1.5, "seed {seed}: τ = {tau}, expected 9");
        }
    }

    #[test]
    fn anticorrelated_series_is_not_used_to_shrink() {
        let x: Vec<f64> = (0..1000).map(|i| if i % 2 == 0 { 1.0 } else { -1.0 }).collect();
        assert_eq!(integrated_autocorrelation_time(&x), 1.0);
    }
}
