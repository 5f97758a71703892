//! Closed-form hand-eye calibration `A X = X B` with unknown camera scale, and its RANSAC
//! wrapper that drops visual-odometry failures.
//!
//! # Problem
//!
//! Motion pairs `i` over the same time interval: the LiDAR motion `A_i = (R_Ai, t_Ai)` in metres
//! and the camera motion `B_i = (R_Bi, t_Bi)` in camera units. With `X = T_lidar_camera` and the
//! scale `s` (camera units per metre; `λ = 1/s`) of the VO map segment `k(i)` that pair `i`
//! belongs to, the rigid rig gives `A_i X = X B̃_i`, `B̃_i = (R_Bi, λ_k t_Bi)`:
//!
//! ```text
//! R_Ai R_X = R_X R_Bi                                   (rotation)
//! (R_Ai − I) t_X − λ_k R_X t_Bi = −t_Ai                 (translation, metres)
//! ```
//!
//! # Rotation (Park & Martin 1994, as a weighted Kabsch problem)
//!
//! With the rotation vectors `α_i = Log(R_Ai)`, `β_i = Log(R_Bi)` the rotation equation is
//! `α_i = R_X β_i`. `R_X = argmin Σ ‖α_i − R β_i‖²` is `R_X = V diag(1, 1, det(V Uᵀ)) Uᵀ` with
//! `H = Σ β_i α_iᵀ = U Σ Vᵀ`. It is determined when the rotation axes span at least two
//! directions: `σ₂(H) / σ₁(H)` above [`ClosedFormOptions::axis_spread_threshold`].
//!
//! **Planar motion** (all axes parallel, `α̂` in the LiDAR frame, `β̂` in the camera frame): the
//! axes only fix `R_X = Rot(α̂, φ) R₀` with `R₀` the smallest rotation taking `β̂` to `α̂`. The
//! angle `φ` then comes from the translations: in a LiDAR-aligned basis `Q` (`Q α̂ = e_z`),
//! with `u_i = Q R₀ t_Bi`, `y = Q t_X`, `M_i = Q (R_Ai − I) Qᵀ`, `p = λ cos φ`, `q = λ sin φ`:
//!
//! ```text
//! [M_i y]_x − (p u_x − q u_y) = −[Q t_Ai]_x
//! [M_i y]_y − (q u_x + p u_y) = −[Q t_Ai]_y
//! [M_i y]_z − λ u_z           = −[Q t_Ai]_z
//! ```
//!
//! which is linear in `(y, p, q, λ)`; `φ = atan2(q, p)`. The component of `t_X` along the axis
//! stays unobservable (`R_Ai − I` annihilates it): it is reported and held at the given value.
//!
//! # Translation and scale (Andreff et al. 2001, linear)
//!
//! With `R_X` known the translation equation is linear in `z = [t_X; λ_1 … λ_m]` (or in `t_X`
//! alone for a metric camera, `λ = 1`). The system's columns are scaled to unit norm and solved
//! by SVD; singular values below [`ClosedFormOptions::translation_rank_threshold`] times the
//! largest mark weak directions, along which the solution is held at
//! [`ClosedFormOptions::hold_translation`] (and the scale at its previous value) instead of
//! being filled with noise. Weak directions are reported as LiDAR-frame axes.
//!
//! # RANSAC over motion pairs
//!
//! A VO failure (tracking loss, a frozen pose, a relocalization jump) makes `B_i` wrong while
//! `A_i` is right. First the **screw invariant** drops pairs whose rotation angles disagree:
//! `|‖α_i‖ − ‖β_i‖| > angle_tolerance` (the angle of a rotation is invariant under conjugation,
//! so it does not depend on `X` or `s`). Then minimal samples of three pairs give hypotheses
//! `(R_X, t_X)`; each segment's `λ_k` is the median over its pairs of the least-squares `λ` of
//! one pair; a pair is an inlier when its rotation residual `∠(α_i, R_X β_i)`-style
//! `‖Log(R_Aiᵀ R_X R_Bi R_Xᵀ)‖` and translation residual
//! `‖(R_Ai − I) t_X + t_Ai − λ_k R_X t_Bi‖` are below the thresholds; the translation threshold
//! grows with the pair's LiDAR travel (`translation_threshold + translation_threshold_per_metre ·
//! ‖t_Ai‖`), as odometry errors grow with distance. The largest consensus set
//! is refit with the closed form. The random generator is seeded: same input, same result.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::{SE3, SO3};

/// One motion pair: the LiDAR motion (metres) and the camera motion (camera units) over the
/// same interval, and the VO map segment the camera motion belongs to (a new segment starts
/// after a relocalization into a new map, with its own scale).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionPair {
    /// `A = T_world_lidar(t_a)⁻¹ T_world_lidar(t_b)`.
    pub lidar: SE3,
    /// `B = T_world_camera(t_a)⁻¹ T_world_camera(t_b)`, camera units.
    pub camera: SE3,
    /// VO map segment (0-based, consecutive).
    pub segment: usize,
}

/// Settings of [`solve_hand_eye`].
#[derive(Clone, Debug, PartialEq)]
pub struct ClosedFormOptions {
    /// Estimate one scale per segment (else the camera is metric: `s = 1`).
    pub estimate_scale: bool,
    /// `σ₂/σ₁` of the axis matrix below which the motion counts as planar (one rotation axis).
    pub axis_spread_threshold: f64,
    /// Relative singular value below which a translation / scale direction is weak.
    pub translation_rank_threshold: f64,
    /// Value at which weak translation directions are held (metres, LiDAR frame).
    pub hold_translation: Vector3<f64>,
    /// Pairs rotating less than this (radians) carry no rotation information; at least two
    /// pairs must rotate more.
    pub min_rotation: f64,
}

impl Default for ClosedFormOptions {
    fn default() -> Self {
        Self {
            estimate_scale: true,
            axis_spread_threshold: 0.05,
            translation_rank_threshold: 1e-3,
            hold_translation: Vector3::zeros(),
            min_rotation: 0.5f64.to_radians(),
        }
    }
}

/// A direction of `t_X` (and possibly a scale) that the data do not determine.
#[derive(Clone, Debug, PartialEq)]
pub struct WeakTranslation {
    /// Unit axis in the LiDAR frame (the translation part of the weak singular vector).
    pub axis_lidar: Vector3<f64>,
    /// Its singular value relative to the largest.
    pub relative_singular_value: f64,
}

/// The closed-form estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct ClosedFormSolution {
    /// `X = T_lidar_camera`.
    pub extrinsic: SE3,
    /// Camera scale `s_k` (camera units per metre) per segment; 1 for a metric camera; NaN for a
    /// segment whose scale is undetermined (listed in `undetermined_scales`).
    pub scales: Vec<f64>,
    /// Whether the rotation axes were (nearly) parallel and the planar branch was used.
    pub planar: bool,
    /// Common rotation axis in the LiDAR frame, for planar motion.
    pub planar_axis_lidar: Option<Vector3<f64>>,
    /// `σ₁, σ₂, σ₃` of the rotation-axis matrix `H`.
    pub axis_singular_values: [f64; 3],
    /// Weak translation / scale directions.
    pub weak_translation: Vec<WeakTranslation>,
    /// Segments whose scale is not determined (no translation in them).
    pub undetermined_scales: Vec<usize>,
    /// RMS rotation residual over the pairs, radians.
    pub rms_rotation: f64,
    /// RMS translation residual over the pairs, metres.
    pub rms_translation: f64,
}

/// Why no closed-form estimate exists.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ClosedFormError {
    /// Not enough motion pairs.
    #[error("hand-eye needs at least {needed} motion pairs, got {got}")]
    TooFewPairs {
        /// Needed.
        needed: usize,
        /// Given.
        got: usize,
    },
    /// Too little rotation to determine anything.
    #[error("too little rotation: {rotating} motion pair(s) rotate more than {min_deg:.2}° (the largest rotates {max_deg:.3}°); at least 2 are needed")]
    TooLittleRotation {
        /// The threshold, degrees.
        min_deg: f64,
        /// The largest pair rotation, degrees.
        max_deg: f64,
        /// Pairs above the threshold.
        rotating: usize,
    },
    /// A pose is not finite.
    #[error("motion pair {0} is not finite")]
    NonFinite(usize),
    /// Segment numbers must be 0-based and consecutive.
    #[error("motion pair {index}: segment {segment} but only segments 0..{count} exist")]
    BadSegment {
        /// The pair.
        index: usize,
        /// Its segment.
        segment: usize,
        /// Number of segments seen.
        count: usize,
    },
    /// The linear system has no solution (numerical failure).
    #[error("the {0} system could not be solved")]
    Singular(&'static str),
}

fn finite(p: &SE3) -> bool {
    p.translation.iter().all(|v| v.is_finite()) && p.rotation.matrix().iter().all(|v| v.is_finite())
}

fn segment_count(pairs: &[MotionPair]) -> Result<usize, ClosedFormError> {
    let count = pairs.iter().map(|p| p.segment + 1).max().unwrap_or(0);
    let mut seen = vec![false; count];
    for p in pairs {
        seen[p.segment] = true;
    }
    if let Some(missing) = seen.iter().position(|s| !s) {
        let index = pairs.iter().position(|p| p.segment > missing).unwrap_or(0);
        return Err(ClosedFormError::BadSegment { index, segment: pairs[index].segment, count: missing });
    }
    Ok(count)
}

/// The smallest rotation taking unit `from` to unit `to`.
fn align(from: &Vector3<f64>, to: &Vector3<f64>) -> SO3 {
    let axis = from.cross(to);
    let s = axis.norm();
    let c = from.dot(to);
    if s < 1e-12 {
        if c > 0.0 {
            return SO3::identity();
        }
        // Opposite: rotate by π about any axis orthogonal to `from`.
        let helper = if from.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let ortho = from.cross(&helper).normalize();
        return SO3::exp(&(ortho * std::f64::consts::PI));
    }
    SO3::exp(&(axis / s * s.atan2(c)))
}

/// An orthonormal basis whose third row is `axis`.
fn basis_with_z(axis: &Vector3<f64>) -> Matrix3<f64> {
    let helper = if axis.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let e1 = axis.cross(&helper).normalize();
    let e2 = axis.cross(&e1);
    Matrix3::from_rows(&[e1.transpose(), e2.transpose(), axis.transpose()])
}

/// Closed-form `X` and scales from motion pairs; see the module documentation.
pub fn solve_hand_eye(
    pairs: &[MotionPair],
    options: &ClosedFormOptions,
) -> Result<ClosedFormSolution, ClosedFormError> {
    if pairs.len() < 3 {
        return Err(ClosedFormError::TooFewPairs { needed: 3, got: pairs.len() });
    }
    if let Some(i) = pairs.iter().position(|p| !finite(&p.lidar) || !finite(&p.camera)) {
        return Err(ClosedFormError::NonFinite(i));
    }
    let segments = if options.estimate_scale { segment_count(pairs)? } else { 1 };
    let alphas: Vec<Vector3<f64>> = pairs.iter().map(|p| p.lidar.rotation.log()).collect();
    let betas: Vec<Vector3<f64>> = pairs.iter().map(|p| p.camera.rotation.log()).collect();
    let rotating = alphas.iter().filter(|a| a.norm() > options.min_rotation).count();
    if rotating < 2 {
        let max = alphas.iter().map(|a| a.norm()).fold(0.0, f64::max);
        return Err(ClosedFormError::TooLittleRotation {
            min_deg: options.min_rotation.to_degrees(),
            max_deg: max.to_degrees(),
            rotating,
        });
    }
    let mut h = Matrix3::zeros();
    for (a, b) in alphas.iter().zip(&betas) {
        h += b * a.transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(ClosedFormError::Singular("rotation"));
    };
    // nalgebra does not sort singular values: order them.
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
    let sv = [svd.singular_values[order[0]], svd.singular_values[order[1]], svd.singular_values[order[2]]];
    let planar = sv[1] <= options.axis_spread_threshold * sv[0];
    let v = v_t.transpose();
    let (rotation, planar_axis) = if !planar {
        let mut d = Matrix3::identity();
        if (v * u.transpose()).determinant() < 0.0 {
            d[(2, 2)] = -1.0;
        }
        (SO3::from_matrix(&(v * d * u.transpose())), None)
    } else {
        let beta_axis: Vector3<f64> = u.column(order[0]).into_owned();
        let alpha_axis: Vector3<f64> = v.column(order[0]).into_owned();
        let r0 = align(&beta_axis, &alpha_axis);
        let phi = planar_angle(pairs, &alpha_axis, &r0, options, segments)?;
        (SO3::exp(&(alpha_axis * phi)).compose(&r0), Some(alpha_axis))
    };
    let (translation, scales, weak, undetermined) = solve_translation(pairs, &rotation, options, segments)?;
    let extrinsic = SE3::new(rotation, translation);
    let (rms_rotation, rms_translation) = rms_residuals(pairs, &extrinsic, &scales, options.estimate_scale);
    Ok(ClosedFormSolution {
        extrinsic,
        scales,
        planar,
        planar_axis_lidar: planar_axis,
        axis_singular_values: sv,
        weak_translation: weak,
        undetermined_scales: undetermined,
        rms_rotation,
        rms_translation,
    })
}

/// The angle `φ` of the planar branch (see the module documentation).
fn planar_angle(
    pairs: &[MotionPair],
    axis: &Vector3<f64>,
    r0: &SO3,
    options: &ClosedFormOptions,
    segments: usize,
) -> Result<f64, ClosedFormError> {
    let q = basis_with_z(axis);
    // Unknowns: y (3), then (p, q, λ) per segment (or one (p, q) with λ = 1 fixed in z).
    let per = if options.estimate_scale { 3 } else { 2 };
    let cols = 3 + per * segments;
    let mut a = DMatrix::zeros(3 * pairs.len(), cols);
    let mut b = DVector::zeros(3 * pairs.len());
    for (i, p) in pairs.iter().enumerate() {
        let m = q * (p.lidar.rotation.matrix() - Matrix3::identity()) * q.transpose();
        let u = q * r0.act(&p.camera.translation);
        let ta = q * p.lidar.translation;
        let k = if options.estimate_scale { p.segment } else { 0 };
        let c = 3 + per * k;
        for r in 0..3 {
            for j in 0..3 {
                a[(3 * i + r, j)] = m[(r, j)];
            }
            b[3 * i + r] = -ta[r];
        }
        a[(3 * i, c)] = -u.x;
        a[(3 * i, c + 1)] = u.y;
        a[(3 * i + 1, c)] = -u.y;
        a[(3 * i + 1, c + 1)] = -u.x;
        if options.estimate_scale {
            a[(3 * i + 2, c + 2)] = -u.z;
        } else {
            b[3 * i + 2] += u.z;
        }
    }
    let z = truncated_solve(&a, &b, options.translation_rank_threshold, &DVector::zeros(cols))
        .ok_or(ClosedFormError::Singular("planar rotation"))?
        .0;
    let (mut sp, mut sq) = (0.0, 0.0);
    for k in 0..segments {
        sp += z[3 + per * k];
        sq += z[3 + per * k + 1];
    }
    Ok(sq.atan2(sp))
}

/// Solves `A z ≈ b` by SVD of the column-scaled `A`, keeping singular values above
/// `threshold · σ_max`; along the dropped directions `z` stays at `hold`. Returns `z` and the
/// dropped right singular vectors (in unscaled coordinates, not normalized) with their relative
/// singular values.
#[allow(clippy::type_complexity)]
fn truncated_solve(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    threshold: f64,
    hold: &DVector<f64>,
) -> Option<(DVector<f64>, Vec<(DVector<f64>, f64)>)> {
    let n = a.ncols();
    if a.nrows() < n {
        return None;
    }
    // Unit-norm columns, but a column that is numerically zero (e.g. `R_A − I` along the axis of
    // planar motion, 1e-17 from rounding) is not blown up to unit norm.
    let norms: Vec<f64> = (0..n).map(|j| a.column(j).norm()).collect();
    let max_norm = norms.iter().cloned().fold(0.0, f64::max);
    let negligible = |norm: f64| norm <= 1e-9 * max_norm;
    let scale = DVector::from_iterator(n, norms.iter().map(|&norm| if negligible(norm) { 1.0 } else { 1.0 / norm }));
    let mut a_s = a * DMatrix::from_diagonal(&scale);
    for (j, &norm) in norms.iter().enumerate() {
        if negligible(norm) {
            a_s.column_mut(j).fill(0.0);
        }
    }
    // Solve for the deviation from `hold`: A (hold + S w) = b.
    let rhs = b - a * hold;
    let svd = a_s.clone().svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let s_max = svd.singular_values.iter().cloned().fold(0.0, f64::max);
    if s_max <= 0.0 || !s_max.is_finite() {
        return None;
    }
    let mut w = DVector::zeros(n);
    let mut dropped = Vec::new();
    for (k, &s) in svd.singular_values.iter().enumerate() {
        let vk = v_t.row(k).transpose();
        if s > threshold * s_max {
            let coef = u.column(k).dot(&rhs) / s;
            w += vk * coef;
        } else {
            dropped.push((vk.component_mul(&scale), s / s_max));
        }
    }
    let z = hold + w.component_mul(&scale);
    z.iter().all(|v| v.is_finite()).then_some((z, dropped))
}

type TranslationEstimate = (Vector3<f64>, Vec<f64>, Vec<WeakTranslation>, Vec<usize>);

fn solve_translation(
    pairs: &[MotionPair],
    rotation: &SO3,
    options: &ClosedFormOptions,
    segments: usize,
) -> Result<TranslationEstimate, ClosedFormError> {
    let cols = if options.estimate_scale { 3 + segments } else { 3 };
    let mut a = DMatrix::zeros(3 * pairs.len(), cols);
    let mut b = DVector::zeros(3 * pairs.len());
    for (i, p) in pairs.iter().enumerate() {
        let m = p.lidar.rotation.matrix() - Matrix3::identity();
        let w = rotation.act(&p.camera.translation);
        for r in 0..3 {
            for j in 0..3 {
                a[(3 * i + r, j)] = m[(r, j)];
            }
            b[3 * i + r] = -p.lidar.translation[r];
            if options.estimate_scale {
                a[(3 * i + r, 3 + p.segment)] = -w[r];
            } else {
                b[3 * i + r] += w[r];
            }
        }
    }
    let mut hold = DVector::zeros(cols);
    hold.fixed_rows_mut::<3>(0).copy_from(&options.hold_translation);
    if options.estimate_scale {
        for k in 0..segments {
            hold[3 + k] = 1.0;
        }
    }
    let (z, dropped) = truncated_solve(&a, &b, options.translation_rank_threshold, &hold)
        .ok_or(ClosedFormError::Singular("translation"))?;
    let t = Vector3::new(z[0], z[1], z[2]);
    let mut weak = Vec::new();
    let mut undetermined = Vec::new();
    for (v, rel) in dropped {
        let tv = Vector3::new(v[0], v[1], v[2]);
        let lambda_part = v.rows(3, cols - 3).norm();
        if tv.norm() > 0.3 * v.norm() || lambda_part == 0.0 {
            weak.push(WeakTranslation { axis_lidar: tv.normalize(), relative_singular_value: rel });
        }
        if options.estimate_scale {
            for k in 0..segments {
                if v[3 + k].abs() > 0.3 * v.norm() && !undetermined.contains(&k) {
                    undetermined.push(k);
                }
            }
        }
    }
    let scales = if options.estimate_scale {
        (0..segments)
            .map(|k| {
                let lambda = z[3 + k];
                if lambda > 0.0 {
                    1.0 / lambda
                } else {
                    if !undetermined.contains(&k) {
                        undetermined.push(k);
                    }
                    f64::NAN
                }
            })
            .collect()
    } else {
        vec![1.0]
    };
    undetermined.sort_unstable();
    Ok((t, scales, weak, undetermined))
}

/// Rotation residual `‖Log(R_Aᵀ R_X R_B R_Xᵀ)‖` (radians) and translation residual
/// `‖(R_A − I) t_X + t_A − R_X t_B / s‖` (metres) of one pair.
pub fn pair_residuals(pair: &MotionPair, extrinsic: &SE3, scale: f64) -> (f64, f64) {
    let rx = &extrinsic.rotation;
    let rot = pair.lidar.rotation.inverse().compose(rx).compose(&pair.camera.rotation).compose(&rx.inverse());
    let t = pair.lidar.rotation.act(&extrinsic.translation) - extrinsic.translation + pair.lidar.translation
        - rx.act(&pair.camera.translation) / scale;
    (rot.log().norm(), t.norm())
}

fn rms_residuals(pairs: &[MotionPair], x: &SE3, scales: &[f64], per_segment: bool) -> (f64, f64) {
    let (mut r, mut t) = (0.0, 0.0);
    for p in pairs {
        let s = if per_segment { scales.get(p.segment).copied().unwrap_or(1.0) } else { scales[0] };
        let (er, et) = pair_residuals(p, x, s);
        r += er * er;
        t += et * et;
    }
    let n = pairs.len().max(1) as f64;
    ((r / n).sqrt(), (t / n).sqrt())
}

/// Settings of [`solve_hand_eye_ransac`].
#[derive(Clone, Debug, PartialEq)]
pub struct RansacOptions {
    /// The closed-form settings (also used for the final refit).
    pub closed_form: ClosedFormOptions,
    /// Screw-invariant tolerance `|‖α‖ − ‖β‖|`, radians.
    pub angle_tolerance: f64,
    /// Inlier threshold on the rotation residual, radians.
    pub rotation_threshold: f64,
    /// Inlier threshold on the translation residual, metres, for a pair that does not move.
    pub translation_threshold: f64,
    /// Growth of the translation threshold with the pair's LiDAR travel `‖t_A‖` (metres per
    /// metre): a pair's threshold is `translation_threshold + translation_threshold_per_metre ·
    /// ‖t_A‖`. Odometry errors grow with the distance travelled (KITTI's relative-error metric),
    /// so a fixed threshold keeps the slow pairs of a car and rejects every fast one.
    pub translation_threshold_per_metre: f64,
    /// Maximum number of samples.
    pub max_iterations: usize,
    /// Stop early once this confidence of having drawn an outlier-free sample is reached.
    pub confidence: f64,
    /// Seed of the random generator.
    pub seed: u64,
}

impl Default for RansacOptions {
    fn default() -> Self {
        Self {
            closed_form: ClosedFormOptions::default(),
            angle_tolerance: 1.0f64.to_radians(),
            rotation_threshold: 1.0f64.to_radians(),
            translation_threshold: 0.05,
            translation_threshold_per_metre: 0.02,
            max_iterations: 500,
            confidence: 0.999,
            seed: 0x5eed,
        }
    }
}

/// The RANSAC estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct RansacSolution {
    /// The closed form refit on the inliers.
    pub solution: ClosedFormSolution,
    /// Inlier flag per input pair.
    pub inliers: Vec<bool>,
    /// Pairs dropped by the screw invariant before sampling.
    pub screw_rejected: usize,
    /// Samples drawn.
    pub iterations: usize,
}

impl RansacSolution {
    /// Number of inliers.
    pub fn inlier_count(&self) -> usize {
        self.inliers.iter().filter(|&&b| b).count()
    }
}

/// Per-segment `λ = 1/s` as the median of the per-pair least-squares `λ` (robust to outliers).
fn robust_lambdas(pairs: &[MotionPair], x: &SE3, segments: usize) -> Vec<Option<f64>> {
    let mut per: Vec<Vec<f64>> = vec![Vec::new(); segments];
    for p in pairs {
        let v = p.lidar.rotation.act(&x.translation) - x.translation + p.lidar.translation;
        let w = x.rotation.act(&p.camera.translation);
        let ww = w.norm_squared();
        if ww > 1e-12 {
            per[p.segment].push(v.dot(&w) / ww);
        }
    }
    per.into_iter()
        .map(|mut l| {
            if l.is_empty() {
                return None;
            }
            l.sort_by(f64::total_cmp);
            Some(l[l.len() / 2])
        })
        .collect()
}

/// RANSAC over motion pairs around [`solve_hand_eye`]; see the module documentation.
pub fn solve_hand_eye_ransac(pairs: &[MotionPair], options: &RansacOptions) -> Result<RansacSolution, ClosedFormError> {
    let cf = &options.closed_form;
    let segments = if cf.estimate_scale { segment_count(pairs)? } else { 1 };
    let screw_ok: Vec<bool> = pairs
        .iter()
        .map(|p| (p.lidar.rotation.log().norm() - p.camera.rotation.log().norm()).abs() <= options.angle_tolerance)
        .collect();
    let candidates: Vec<usize> = (0..pairs.len()).filter(|&i| screw_ok[i]).collect();
    let screw_rejected = pairs.len() - candidates.len();
    if candidates.len() < 3 {
        return Err(ClosedFormError::TooFewPairs { needed: 3, got: candidates.len() });
    }
    let mut rng = StdRng::seed_from_u64(options.seed);
    let mut best: Option<(usize, f64, Vec<bool>)> = None;
    let mut needed = options.max_iterations;
    let mut iterations = 0;
    // Samples are drawn among rotating pairs (they carry the rotation information).
    let rotating: Vec<usize> =
        candidates.iter().copied().filter(|&i| pairs[i].lidar.rotation.log().norm() > cf.min_rotation).collect();
    let pool = if rotating.len() >= 3 { &rotating } else { &candidates };
    let sample_options = cf.clone();
    while iterations < needed.min(options.max_iterations) {
        iterations += 1;
        let mut idx = [0usize; 3];
        for k in 0..3 {
            loop {
                let c = pool[rng.random_range(0..pool.len())];
                if !idx[..k].contains(&c) {
                    idx[k] = c;
                    break;
                }
            }
        }
        // The sample fixes R_X and (with the sample's own scale) t_X.
        let sample: Vec<MotionPair> = idx.iter().map(|&i| MotionPair { segment: 0, ..pairs[i] }).collect();
        let Ok(hyp) = solve_hand_eye(&sample, &sample_options) else {
            continue;
        };
        let x = hyp.extrinsic;
        let lambdas = if cf.estimate_scale { robust_lambdas(pairs, &x, segments) } else { vec![Some(1.0)] };
        let mut inliers = vec![false; pairs.len()];
        let mut count = 0;
        let mut score = 0.0;
        for &i in &candidates {
            let p = &pairs[i];
            let k = if cf.estimate_scale { p.segment } else { 0 };
            let Some(lambda) = lambdas[k].filter(|l| *l > 0.0) else { continue };
            let (er, et) = pair_residuals(p, &x, 1.0 / lambda);
            let t_threshold =
                options.translation_threshold + options.translation_threshold_per_metre * p.lidar.translation.norm();
            if er < options.rotation_threshold && et < t_threshold {
                inliers[i] = true;
                count += 1;
                score += (er / options.rotation_threshold).powi(2) + (et / t_threshold).powi(2);
            }
        }
        let better = match &best {
            None => true,
            Some((c, s, _)) => count > *c || (count == *c && score < *s),
        };
        if better && count >= 3 {
            let w = count as f64 / candidates.len() as f64;
            let p_good = w.powi(3);
            if p_good >= 1.0 {
                needed = iterations;
            } else if p_good > 0.0 {
                needed = ((1.0 - options.confidence).ln() / (1.0 - p_good).ln()).ceil() as usize;
            }
            best = Some((count, score, inliers));
        }
    }
    let Some((_, _, inliers)) = best else {
        return Err(ClosedFormError::TooFewPairs { needed: 3, got: 0 });
    };
    let chosen: Vec<MotionPair> = pairs.iter().zip(&inliers).filter(|(_, &b)| b).map(|(p, _)| *p).collect();
    // Renumber segments that kept no inlier so the refit sees consecutive segments.
    let mut map: Vec<Option<usize>> = vec![None; segments];
    let mut next = 0;
    for p in &chosen {
        if map[p.segment].is_none() {
            map[p.segment] = Some(next);
            next += 1;
        }
    }
    let renumbered: Vec<MotionPair> =
        chosen.iter().map(|p| MotionPair { segment: map[p.segment].unwrap_or(0), ..*p }).collect();
    let mut solution = solve_hand_eye(&renumbered, cf)?;
    if cf.estimate_scale {
        // Back to the caller's segment numbering; segments without inliers get NaN scale and
        // are reported undetermined.
        let mut scales = vec![f64::NAN; segments];
        let mut undetermined = Vec::new();
        for (k, m) in map.iter().enumerate() {
            match m {
                Some(j) => {
                    scales[k] = solution.scales[*j];
                    if solution.undetermined_scales.contains(j) {
                        undetermined.push(k);
                    }
                }
                None => undetermined.push(k),
            }
        }
        solution.scales = scales;
        solution.undetermined_scales = undetermined;
    }
    Ok(RansacSolution { solution, inliers, screw_rejected, iterations })
}
