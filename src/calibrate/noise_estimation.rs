//! The trajectories' noise estimated from the data: the [`TrajectoryNoise`] of the LiDAR and of
//! the camera fitted to the hand-eye residuals of motion pairs of several lengths.
//!
//! # Problem
//!
//! At the refinement's estimate (`X`, the scales, `δ`), motion pair `i` over `T_i` seconds has
//! the hand-eye residual `r_i = Log((X B̃_i)⁻¹ A_i X)` ([`HandEyeFactor`]) with covariance
//!
//! ```text
//! Σ_i = J_A,i Σ_A,i J_A,iᵀ + J_B,i Σ_B,i J_B,iᵀ
//! Σ_A,i = Σ_k θ_L,k S_k(A_i, T_i, L_i, 1),   Σ_B,i = Σ_k θ_C,k S_k(B_i, T_i, L_i, s)
//! ```
//!
//! with `S_k` the unit shapes of the six components of a trajectory's noise (jitter, random walk
//! and drift per metre, each for rotation and translation; [`TrajectoryNoise::component_shapes`]),
//! `L_i` the metres the pair travels and `s` the camera scale of its segment. The twelve
//! variances `θ` are estimated by [`estimate_covariance_components`] (maximum likelihood; the
//! few calibration parameters fitted to hundreds of pairs bias it by about `p / (6 n)`, under
//! 1 %). Pairs of several lengths (`PAIR_INTERVALS_S`, one chain each) let the data tell the
//! jitter (the same for every length) from the walk (growing with `T`) and the drift (growing
//! with `L²`). The LiDAR and the camera enter the residual almost the same way (their rotation
//! noise differs only by the lever arm), so their split is mostly not determined: the estimate
//! then keeps the configured ratio and says so ([`EstimatedNoise::determined`]), while their
//! sum, which is what the calibration's covariance needs, is.
//!
//! Outliers: before the first fit, pairs whose χ² under the starting noise, scaled so that the
//! median χ² is `χ²₆`'s, exceeds `χ²₆(0.999) = 22.46` are left out (a robust start: failed VO
//! stretches would otherwise inflate the first fit so much that nothing is rejected); then pairs
//! whose χ² under the fitted noise exceeds it are left out and the fit repeated (at most three
//! rounds).
//!
//! A LiDAR trajectory's own per-pose covariances are not used here: the estimate replaces them
//! (their level is seldom calibrated), with the jitter's shape of the configured noise.

use super::refine::{scale_key, EXTRINSIC_KEY};
use super::trajectory_noise::{TrajectoryNoise, COMPONENT_NAMES};
use nalgebra::{DMatrix, DVector, Matrix6};
use rigcal_engine::{estimate_covariance_components, ComponentObservation, CovarianceComponentOptions, SE3};
use rigcal_factors::{HandEyeFactor, HandEyeReference, MeasuredMotion, PoseSnippet};

/// The lengths of the motion pairs the noise is estimated from, seconds.
pub const PAIR_INTERVALS_S: [f64; 4] = [0.3, 1.0, 3.0, 8.0];
/// `χ²₆(0.999)`: a pair above it under the fitted noise is an outlier.
pub const OUTLIER_CHI2: f64 = 22.458;
/// A component's variance is kept at or above this share of its starting value.
pub const FLOOR_SHARE: f64 = 1e-10;
/// The estimate of the six LiDAR + camera sums (the split held at its current ratio). Components
/// the data put near zero approach it slowly, by a nearly constant factor per update, gaining
/// little: it stops once an update gains less than 1e-3 nats (on a 3-minute walk after ~60
/// updates, 0.07 nats below where 200 end; one standard error of a component is ½ nat).
const SUM_OPTIONS: CovarianceComponentOptions =
    CovarianceComponentOptions { max_iterations: 200, tolerance: 1e-6, likelihood_tolerance: 1e-3 };
/// The estimate of all twelve from there: the split of components the data do not tell apart
/// creeps along a flat ridge of the likelihood (a few tenths of a nat over hundreds of
/// updates, the sums unchanged), so it stops once an update gains less than 1e-3 nats, after
/// at most 40 updates.
const SPLIT_OPTIONS: CovarianceComponentOptions =
    CovarianceComponentOptions { max_iterations: 40, tolerance: 1e-6, likelihood_tolerance: 1e-3 };

/// One motion pair of the estimate: camera stamps (camera clock) and VO segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoisePair {
    /// Start, camera clock, seconds.
    pub tau_a: f64,
    /// End, camera clock, seconds.
    pub tau_b: f64,
    /// VO segment.
    pub segment: usize,
}

/// The inputs of [`estimate_trajectory_noise`].
pub struct NoiseEstimationInput<'a> {
    /// The LiDAR trajectory (LiDAR clock).
    pub lidar: &'a PoseSnippet,
    /// The camera trajectory (camera clock).
    pub camera: &'a PoseSnippet,
    /// The pairs (of several lengths).
    pub pairs: &'a [NoisePair],
    /// `X` at which the residuals are taken.
    pub extrinsic: SE3,
    /// Scale per segment.
    pub scales: &'a [f64],
    /// `δ`.
    pub time_offset: f64,
}

/// The noise the data show.
#[derive(Clone, Debug, PartialEq)]
pub struct EstimatedNoise {
    /// The LiDAR trajectory's noise.
    pub lidar: TrajectoryNoise,
    /// The camera trajectory's noise (translations metric).
    pub camera: TrajectoryNoise,
    /// Whether the data determine each component, LiDAR then camera, in the order of
    /// [`COMPONENT_NAMES`].
    pub determined: [[bool; 6]; 2],
    /// Whether they determine the sum of the LiDAR's and the camera's variance of each
    /// component (what the calibration's covariance mostly needs), or it is at its floor.
    pub sum_determined: [bool; 6],
    /// Pairs used and left out as outliers.
    pub pairs_used: usize,
    /// See `pairs_used`.
    pub pairs_rejected: usize,
    /// Whether the fixed point converged.
    pub converged: bool,
}

impl EstimatedNoise {
    /// What the data do not determine: a component whose LiDAR + camera sum is not determined
    /// (`"walk rotation"`), or whose sum is but not its split between the two
    /// (`"jitter rotation (LiDAR / camera split)"`).
    pub fn undetermined(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (k, c) in COMPONENT_NAMES.iter().enumerate() {
            if !self.sum_determined[k] {
                out.push(c.to_string());
            } else if !(self.determined[0][k] && self.determined[1][k]) {
                out.push(format!("{c} (LiDAR / camera split)"));
            }
        }
        out
    }
}

/// Why the noise could not be estimated.
#[derive(Debug, thiserror::Error)]
pub enum NoiseEstimationError {
    /// Too few pairs to estimate anything.
    #[error("the noise estimate needs at least 10 motion pairs, {0} could be used")]
    TooFewPairs(usize),
    /// The estimator failed.
    #[error(transparent)]
    Components(#[from] rigcal_engine::CovarianceComponentError),
}

/// One pair's residual and shapes.
struct PairTerms {
    residual: DVector<f64>,
    shapes: Vec<(usize, DMatrix<f64>)>,
}

fn to_dmatrix(m: &Matrix6<f64>) -> DMatrix<f64> {
    DMatrix::from_column_slice(6, 6, m.as_slice())
}

fn pair_terms(
    input: &NoiseEstimationInput,
    lidar0: &TrajectoryNoise,
    camera0: &TrajectoryNoise,
    p: &NoisePair,
) -> Option<PairTerms> {
    let (ta, tb) = (p.tau_a + input.time_offset, p.tau_b + input.time_offset);
    let a = input.lidar.pose_at(ta).ok()?.between(&input.lidar.pose_at(tb).ok()?);
    let b = input.camera.pose_at(p.tau_a).ok()?.between(&input.camera.pose_at(p.tau_b).ok()?);
    let s = input.scales.get(p.segment).copied().filter(|s| s.is_finite() && *s > 0.0)?;
    let reference = HandEyeReference::new(input.extrinsic, s, input.time_offset);
    let f = HandEyeFactor::with_scale(
        EXTRINSIC_KEY,
        scale_key(p.segment),
        MeasuredMotion::new(a, Matrix6::identity()),
        MeasuredMotion::new(b, Matrix6::identity()),
        reference,
    )
    .ok()?;
    let lin = f.noise_linearization(&reference).ok()?;
    let duration = p.tau_b - p.tau_a;
    let distance = a.translation.norm();
    let mut shapes = Vec::with_capacity(12);
    let (ja, jb) = (lin.lidar_jacobian, lin.camera_jacobian);
    for (k, shape) in TrajectoryNoise::component_shapes(&lidar0.jitter, &a, duration, distance, 1.0).iter().enumerate()
    {
        shapes.push((k, to_dmatrix(&(ja * shape * ja.transpose()))));
    }
    for (k, shape) in TrajectoryNoise::component_shapes(&camera0.jitter, &b, duration, distance, s).iter().enumerate() {
        shapes.push((6 + k, to_dmatrix(&(jb * shape * jb.transpose()))));
    }
    let residual = DVector::from_column_slice(lin.residual.as_slice());
    residual.iter().all(|v| v.is_finite()).then_some(PairTerms { residual, shapes })
}

/// The starting variances: the configured ones, a term configured as zero started at a small
/// share of its family's jitter (a multiplicative fixed point cannot leave 0).
fn starting_variances(noise: &TrajectoryNoise) -> [f64; 6] {
    let mut v = noise.component_variances();
    let fallback = [v[0].max(1e-10), v[1].max(1e-10)];
    for (k, x) in v.iter_mut().enumerate() {
        if x.is_nan() || *x <= 0.0 {
            *x = 0.1 * fallback[k % 2];
        }
    }
    v
}

/// Estimates the LiDAR and camera noise, starting from `lidar0` and `camera0`; see the module
/// documentation.
pub fn estimate_trajectory_noise(
    input: &NoiseEstimationInput,
    lidar0: &TrajectoryNoise,
    camera0: &TrajectoryNoise,
) -> Result<EstimatedNoise, NoiseEstimationError> {
    let terms: Vec<PairTerms> = input.pairs.iter().filter_map(|p| pair_terms(input, lidar0, camera0, p)).collect();
    if terms.len() < 10 {
        return Err(NoiseEstimationError::TooFewPairs(terms.len()));
    }
    let (l0, c0) = (starting_variances(lidar0), starting_variances(camera0));
    let mut theta: Vec<f64> = l0.iter().chain(&c0).copied().collect();
    let floors: Vec<f64> = theta.iter().map(|t| t * FLOOR_SHARE).collect();
    // A robust start: the pairs' χ² under the starting noise, scaled so that their median is
    // χ²₆'s (5.348); a failed VO stretch far beyond it is left out of the first fit.
    let chi2_at = |t: &PairTerms, theta: &[f64]| {
        let mut cov = DMatrix::zeros(6, 6);
        for (k, q) in &t.shapes {
            cov += q * theta[*k];
        }
        cov.cholesky().map(|c| t.residual.dot(&c.solve(&t.residual)))
    };
    let start: Vec<f64> = terms.iter().map(|t| chi2_at(t, &theta).unwrap_or(f64::INFINITY)).collect();
    let mut sorted = start.clone();
    sorted.sort_by(f64::total_cmp);
    let level = (sorted[sorted.len() / 2] / 5.348).max(f64::MIN_POSITIVE);
    let mut kept: Vec<bool> = start.iter().map(|c| c / level < OUTLIER_CHI2).collect();
    let mut estimate = None;
    for _round in 0..3 {
        let obs: Vec<ComponentObservation> = terms
            .iter()
            .zip(&kept)
            .filter(|(_, &k)| k)
            .map(|(t, _)| ComponentObservation {
                residual: t.residual.clone(),
                known: None,
                components: t.shapes.clone(),
                jacobian: None,
            })
            .collect();
        if obs.len() < 10 {
            return Err(NoiseEstimationError::TooFewPairs(obs.len()));
        }
        // The sums first, with each component's LiDAR share `ρ_k` held (shape
        // `ρ_k Q_L,k + (1 − ρ_k) Q_C,k`), then all twelve from there.
        let share: Vec<f64> = (0..6).map(|k| theta[k] / (theta[k] + theta[6 + k])).collect();
        let summed: Vec<ComponentObservation> = obs
            .iter()
            .map(|o| {
                let mut shapes: Vec<(usize, DMatrix<f64>)> = (0..6).map(|k| (k, DMatrix::zeros(6, 6))).collect();
                for (k, q) in &o.components {
                    let (j, w) = if *k < 6 { (*k, share[*k]) } else { (*k - 6, 1.0 - share[*k - 6]) };
                    shapes[j].1 += q * w;
                }
                ComponentObservation { components: shapes, ..o.clone() }
            })
            .collect();
        let sums0: Vec<f64> = (0..6).map(|k| theta[k] + theta[6 + k]).collect();
        let sum_floors: Vec<f64> = (0..6).map(|k| floors[k] + floors[6 + k]).collect();
        let sums = estimate_covariance_components(&summed, &sums0, &sum_floors, &SUM_OPTIONS)?;
        let split: Vec<f64> = (0..12)
            .map(|k| {
                let j = k % 6;
                let s = sums.variances[j] * if k < 6 { share[j] } else { 1.0 - share[j] };
                s.max(floors[k])
            })
            .collect();
        let e = estimate_covariance_components(&obs, &split, &floors, &SPLIT_OPTIONS)?;
        theta = e.variances.clone();
        // χ² of every pair under the fitted noise.
        let next: Vec<bool> = terms.iter().map(|t| chi2_at(t, &theta).is_some_and(|c| c < OUTLIER_CHI2)).collect();
        let changed = next != kept;
        kept = next;
        estimate = Some(e);
        if !changed {
            break;
        }
    }
    let e = estimate.ok_or(NoiseEstimationError::TooFewPairs(0))?;
    let mut lv = [0.0; 6];
    let mut cv = [0.0; 6];
    lv.copy_from_slice(&theta[..6]);
    cv.copy_from_slice(&theta[6..]);
    let mut determined = [[false; 6]; 2];
    let mut sum_determined = [false; 6];
    for k in 0..6 {
        determined[0][k] = e.determined[k];
        determined[1][k] = e.determined[6 + k];
        let mut c = vec![0.0; 12];
        c[k] = 1.0;
        c[6 + k] = 1.0;
        let sum = (if e.at_floor[k] { 0.0 } else { theta[k] }) + (if e.at_floor[6 + k] { 0.0 } else { theta[6 + k] });
        sum_determined[k] =
            (e.at_floor[k] && e.at_floor[6 + k]) || e.standard_error_of(&c).is_some_and(|se| se < 0.5 * sum);
    }
    let used = kept.iter().filter(|&&k| k).count();
    Ok(EstimatedNoise {
        lidar: lidar0.with_component_variances(&lv),
        camera: camera0.with_component_variances(&cv),
        determined,
        sum_determined,
        pairs_used: used,
        pairs_rejected: terms.len() - used,
        converged: e.converged,
    })
}
