//! Stamped pose snippets interpolated on SE(3), with the time derivative of the interpolated
//! pose; and the input checks shared by the calibration factors ([`CalibrationInputError`]).
//!
//! A [`PoseSnippet`] holds poses `T_k` (any frame pair, e.g. `T_world_lidar`) at strictly
//! increasing stamps `t_k` (seconds). Between samples `k` and `k+1` it is the SE(3) geodesic:
//!
//! ```text
//! ξ_k  = Log(T_k⁻¹ T_{k+1})            (full SE(3) logarithm, [ω; v])
//! α    = (τ − t_k) / (t_{k+1} − t_k)    ∈ [0, 1]
//! T(τ) = T_k · Exp(α ξ_k)
//! ```
//!
//! i.e. a constant body twist `ξ_k / Δt_k` over the interval. Its derivative in the right tangent
//! (`T(τ + dτ) = T(τ) · Exp(w dτ)`) is
//!
//! ```text
//! w = Jr(α ξ_k) ξ_k / Δt_k = ξ_k / Δt_k
//! ```
//!
//! exactly, because `αξ_k` and `ξ_k` commute (`ad_ξ ξ = 0`, so `Jr(αξ) ξ = ξ` and
//! `Exp((α + dα) ξ) = Exp(αξ) Exp(dα ξ)`). The derivative is piecewise constant; at a knot
//! `τ = t_k` the segment starting at `t_k` is used (the last segment at the last stamp), so it
//! is the right derivative there. A factor whose time offset moves a query across a knot sees a
//! kink of the cost (continuous, not differentiable), which Levenberg-Marquardt handles.
//!
//! This is the SE(3) geodesic, not the "slerp + linear translation" of
//! [`SE3::interpolate`]: the two agree to second order in the motion of one interval, and the
//! geodesic has the exact, simple derivative above, which the time-offset Jacobians use. The
//! interpolation error of a smooth trajectory is `O(Δt² · acceleration)` per query.
//!
//! # Cubic Hermite interpolation ([`Interpolation::CubicHermite`])
//!
//! At 10 Hz the geodesic's error on a handheld sway is not negligible (≈ `Δt²/8 · ω̇`: 0.4 mrad
//! for 0.3 rad/s², as much as a LiDAR odometry's per-pose noise), and it changes with the query's
//! place in the interval, i.e. with a time offset. The cubic variant is C¹ and passes through the
//! samples. Each sample gets a right-tangent velocity `v_k` from the parabola through its
//! neighbours in its own tangent space (`ξ₋ = Log(T_k⁻¹ T_{k−1})`, `ξ₊ = Log(T_k⁻¹ T_{k+1})`,
//! `h₋ = t_k − t_{k−1}`, `h₊ = t_{k+1} − t_k`):
//!
//! ```text
//! v_k = (h₋² ξ₊ − h₊² ξ₋) / (h₋ h₊ (h₋ + h₊))          (exact for quadratic local motion)
//! ```
//!
//! (one-sided parabola through `k, k±1, k±2` at the first and last sample). Inside
//! `[t_k, t_{k+1}]`, with `h = t_{k+1} − t_k`, `u = (τ − t_k) / h`, `ξ₁ = Log(T_k⁻¹ T_{k+1})`:
//!
//! ```text
//! m₀ = v_k,   m₁ = Jr(ξ₁)⁻¹ v_{k+1}                     (v_{k+1} as a rate of the local coordinate)
//! p(u) = h (H₁₀(u) m₀ + H₁₁(u) m₁) + H₀₁(u) ξ₁
//! H₁₀ = u³ − 2u² + u,  H₀₁ = −2u³ + 3u²,  H₁₁ = u³ − u²
//! T(τ) = T_k · Exp(p(u))
//! w(τ) = Jr(p) · dp/dτ,   dp/dτ = H₁₀'(u) m₀ + H₁₁'(u) m₁ + H₀₁'(u) ξ₁ / h
//! ```
//!
//! (`T(τ + dτ) = T(τ) Exp(w dτ)` because `Exp(p + dp) = Exp(p) Exp(Jr(p) dp)`). At `u = 1`,
//! `p = ξ₁` and `w = Jr(ξ₁) m₁ = v_{k+1}`, the velocity the next interval starts with: pose and
//! velocity are continuous across samples (no kink of a cost in a time offset). With two samples
//! it is the geodesic. It reproduces quadratic local motion exactly; its error is
//! `O(Δt³ · jerk)`. Noise on the samples enters with weights `(−1/16, 9/16, 9/16, −1/16)` at
//! mid-interval (uniform stamps), so the interpolated pose's noise changes much less between a
//! sample and mid-interval than with the geodesic (variance ratio 0.64 instead of 0.5).

use nalgebra::{DMatrix, Matrix6, Vector6};
use rigcal_engine::{NoiseModel, Variable, SE3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Invalid input to a calibration factor or a pose snippet (returned by constructors; the
/// factors never panic on bad input).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CalibrationInputError {
    /// A pose, stamp or number is NaN or infinite.
    #[error("{what} is not finite")]
    NonFinite {
        /// What was checked.
        what: String,
    },
    /// A quantity that must be strictly positive is not.
    #[error("{what} must be a finite value > 0, got {value}")]
    NotPositive {
        /// What was checked.
        what: String,
        /// Its value.
        value: f64,
    },
    /// A quantity that must be non-negative is not.
    #[error("{what} must be a finite value >= 0, got {value}")]
    Negative {
        /// What was checked.
        what: String,
        /// Its value.
        value: f64,
    },
    /// A covariance is not symmetric positive definite (or not finite).
    #[error("{what} is not a valid covariance: {reason}")]
    BadCovariance {
        /// Which covariance.
        what: String,
        /// Why (from the noise-model check).
        reason: String,
    },
    /// A pose snippet is malformed (too short, stamps not strictly increasing, lengths differ).
    #[error("pose snippet: {0}")]
    BadSnippet(String),
    /// The operation does not apply to this factor (e.g. a new scale for a factor without one).
    #[error("{0}")]
    NotApplicable(String),
    /// A time needed by a factor lies outside its pose snippet.
    #[error("{what}: time {time} s is outside the pose snippet [{start}, {end}] s")]
    NotCovered {
        /// Which time.
        what: String,
        /// The time queried.
        time: f64,
        /// First stamp of the snippet.
        start: f64,
        /// Last stamp of the snippet.
        end: f64,
    },
}

/// Checks that a pose is finite.
pub(crate) fn check_pose(what: &str, pose: &SE3) -> Result<(), CalibrationInputError> {
    if pose.is_finite() {
        Ok(())
    } else {
        Err(CalibrationInputError::NonFinite { what: what.to_string() })
    }
}

/// Checks that a number is finite.
pub(crate) fn check_finite(what: &str, value: f64) -> Result<(), CalibrationInputError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(CalibrationInputError::NonFinite { what: format!("{what} ({value})") })
    }
}

/// Checks that a number is finite and `> 0`.
pub(crate) fn check_positive(what: &str, value: f64) -> Result<(), CalibrationInputError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(CalibrationInputError::NotPositive { what: what.to_string(), value })
    }
}

/// A Gaussian noise model from a 6x6 covariance, which must be finite, symmetric (to 1e-9
/// relative) and positive definite.
pub(crate) fn noise_from_covariance6(what: &str, cov: &Matrix6<f64>) -> Result<NoiseModel, CalibrationInputError> {
    let m = DMatrix::from_column_slice(6, 6, cov.as_slice());
    NoiseModel::from_covariance(&m)
        .map_err(|e| CalibrationInputError::BadCovariance { what: what.to_string(), reason: e.to_string() })
}

/// Checks a 6x6 covariance (see [`noise_from_covariance6`]).
pub(crate) fn check_covariance6(what: &str, cov: &Matrix6<f64>) -> Result<(), CalibrationInputError> {
    noise_from_covariance6(what, cov).map(|_| ())
}

/// `½ (M + Mᵀ)`.
pub(crate) fn symmetrize6(m: &Matrix6<f64>) -> Matrix6<f64> {
    (m + m.transpose()) * 0.5
}

/// `diag(I₃, I₃ / s)`: maps a tangent `[ω; v]` in camera units to metric units (`v / s`).
pub(crate) fn unscale_tangent(s: f64) -> Matrix6<f64> {
    let mut m = Matrix6::identity();
    for i in 3..6 {
        m[(i, i)] = 1.0 / s;
    }
    m
}

/// How a [`PoseSnippet`] interpolates between its samples (module documentation).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// The SE(3) geodesic between neighbouring samples (piecewise constant velocity).
    #[default]
    Geodesic,
    /// C¹ cubic Hermite in the tangent space of the interval's first sample, with velocities
    /// from the neighbouring samples.
    CubicHermite,
}

/// Poses at strictly increasing stamps, interpolated on SE(3); see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PoseSnippetData", into = "PoseSnippetData")]
pub struct PoseSnippet {
    stamps: Vec<f64>,
    poses: Vec<SE3>,
    interpolation: Interpolation,
    /// The cubic variant's knot velocities, one per sample (empty for the geodesic one),
    /// computed once from the samples: a function of them, so the derived equality and the
    /// serialized form (which leaves them out) stay exact.
    knot_velocities: Vec<Vector6<f64>>,
}

/// The serialized form of a [`PoseSnippet`] (validated on deserialization).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct PoseSnippetData {
    stamps: Vec<f64>,
    poses: Vec<SE3>,
    #[serde(default, skip_serializing_if = "is_geodesic")]
    interpolation: Interpolation,
}

fn is_geodesic(i: &Interpolation) -> bool {
    *i == Interpolation::Geodesic
}

impl TryFrom<PoseSnippetData> for PoseSnippet {
    type Error = CalibrationInputError;
    fn try_from(d: PoseSnippetData) -> Result<Self, Self::Error> {
        PoseSnippet::new(d.stamps, d.poses).map(|s| s.with_interpolation(d.interpolation))
    }
}

impl From<PoseSnippet> for PoseSnippetData {
    fn from(s: PoseSnippet) -> Self {
        PoseSnippetData { stamps: s.stamps, poses: s.poses, interpolation: s.interpolation }
    }
}

/// The cubic Hermite basis `(H₁₀, H₀₁, H₁₁)` at `u` and its derivative in `u`.
fn hermite(u: f64) -> ([f64; 3], [f64; 3]) {
    let (u2, u3) = (u * u, u * u * u);
    (
        [u3 - 2.0 * u2 + u, -2.0 * u3 + 3.0 * u2, u3 - u2],
        [3.0 * u2 - 4.0 * u + 1.0, -6.0 * u2 + 6.0 * u, 3.0 * u2 - 2.0 * u],
    )
}

impl PoseSnippet {
    /// A snippet from stamps (seconds, finite, strictly increasing) and one finite pose per
    /// stamp; at least two samples.
    pub fn new(stamps: Vec<f64>, poses: Vec<SE3>) -> Result<Self, CalibrationInputError> {
        if stamps.len() != poses.len() {
            return Err(CalibrationInputError::BadSnippet(format!(
                "{} stamps but {} poses",
                stamps.len(),
                poses.len()
            )));
        }
        if stamps.len() < 2 {
            return Err(CalibrationInputError::BadSnippet(format!(
                "{} sample(s); at least 2 are needed to interpolate",
                stamps.len()
            )));
        }
        for (i, t) in stamps.iter().enumerate() {
            if !t.is_finite() {
                return Err(CalibrationInputError::BadSnippet(format!("stamp {i} is not finite ({t})")));
            }
        }
        for (i, w) in stamps.windows(2).enumerate() {
            if w[1] <= w[0] {
                return Err(CalibrationInputError::BadSnippet(format!(
                    "stamps not strictly increasing: stamp {} = {} s, stamp {} = {} s",
                    i,
                    w[0],
                    i + 1,
                    w[1]
                )));
            }
        }
        for (i, p) in poses.iter().enumerate() {
            if !p.is_finite() {
                return Err(CalibrationInputError::BadSnippet(format!("pose {i} is not finite")));
            }
        }
        Ok(Self { stamps, poses, interpolation: Interpolation::Geodesic, knot_velocities: Vec::new() })
    }

    /// The same samples interpolated by `interpolation`.
    pub fn with_interpolation(mut self, interpolation: Interpolation) -> Self {
        self.interpolation = interpolation;
        self.knot_velocities = if interpolation == Interpolation::CubicHermite && self.stamps.len() >= 3 {
            (0..self.stamps.len()).map(|k| self.knot_velocity(k)).collect()
        } else {
            Vec::new()
        };
        self
    }

    /// How the snippet interpolates.
    pub fn interpolation(&self) -> Interpolation {
        self.interpolation
    }

    /// The stamps (seconds).
    pub fn stamps(&self) -> &[f64] {
        &self.stamps
    }

    /// The poses, one per stamp.
    pub fn poses(&self) -> &[SE3] {
        &self.poses
    }

    /// First stamp.
    pub fn start(&self) -> f64 {
        self.stamps[0]
    }

    /// Last stamp.
    pub fn end(&self) -> f64 {
        self.stamps[self.stamps.len() - 1]
    }

    /// `true` if `start ≤ t ≤ end`.
    pub fn covers(&self, t: f64) -> bool {
        t >= self.start() && t <= self.end()
    }

    /// An error naming `what` unless the snippet covers `t`.
    pub fn check_covers(&self, what: &str, t: f64) -> Result<(), CalibrationInputError> {
        if self.covers(t) {
            Ok(())
        } else {
            Err(CalibrationInputError::NotCovered {
                what: what.to_string(),
                time: t,
                start: self.start(),
                end: self.end(),
            })
        }
    }

    /// The segment `k` (samples `k`, `k+1`) that contains `t`, and `α`.
    fn segment(&self, t: f64) -> Option<(usize, f64)> {
        if !self.covers(t) {
            return None;
        }
        let n = self.stamps.len();
        let k = self.stamps.partition_point(|&s| s <= t).saturating_sub(1).min(n - 2);
        let (t0, t1) = (self.stamps[k], self.stamps[k + 1]);
        Some((k, (t - t0) / (t1 - t0)))
    }

    /// The interpolated pose `T(t)` and its right-tangent time derivative `w` (`T(t + dt) ≈
    /// T(t) Exp(w dt)`, `[ω; v]` per second); an error if `t` is outside the snippet.
    pub fn interpolate(&self, t: f64) -> Result<(SE3, Vector6<f64>), CalibrationInputError> {
        let Some((k, alpha)) = self.segment(t) else {
            return Err(CalibrationInputError::NotCovered {
                what: "interpolation".to_string(),
                time: t,
                start: self.start(),
                end: self.end(),
            });
        };
        let xi = self.poses[k].between(&self.poses[k + 1]).log();
        let dt = self.stamps[k + 1] - self.stamps[k];
        if self.interpolation == Interpolation::Geodesic || self.stamps.len() < 3 {
            let pose = self.poses[k].compose(&SE3::exp(&(xi * alpha)));
            return Ok((pose, xi / dt));
        }
        let m0 = self.knot_velocities[k];
        let m1 = SE3::right_jacobian_inv(&xi) * self.knot_velocities[k + 1];
        let ([h10, h01, h11], [d10, d01, d11]) = hermite(alpha);
        let p = (m0 * h10 + m1 * h11) * dt + xi * h01;
        let dp = m0 * d10 + m1 * d11 + xi * (d01 / dt);
        Ok((self.poses[k].compose(&SE3::exp(&p)), SE3::right_jacobian(&p) * dp))
    }

    /// The right-tangent velocity at sample `k` of the cubic variant (module documentation).
    /// Needs at least three samples.
    fn knot_velocity(&self, k: usize) -> Vector6<f64> {
        let n = self.stamps.len();
        let log_to = |j: usize| self.poses[k].between(&self.poses[j]).log();
        if k == 0 || k + 1 == n {
            // One-sided parabola through (0, 0), (d₁, ξ₁), (d₂, ξ₂), d signed time from t_k.
            let (j1, j2) = if k == 0 { (1, 2) } else { (n - 2, n - 3) };
            let (d1, d2) = (self.stamps[j1] - self.stamps[k], self.stamps[j2] - self.stamps[k]);
            let (x1, x2) = (log_to(j1), log_to(j2));
            return (x1 * (d2 * d2) - x2 * (d1 * d1)) / (d1 * d2 * (d2 - d1));
        }
        let (hm, hp) = (self.stamps[k] - self.stamps[k - 1], self.stamps[k + 1] - self.stamps[k]);
        let xp = log_to(k + 1);
        let xm = log_to(k - 1);
        (xp * (hm * hm) - xm * (hp * hp)) / (hm * hp * (hm + hp))
    }

    /// The interpolated pose `T(t)` (see [`PoseSnippet::interpolate`]).
    pub fn pose_at(&self, t: f64) -> Result<SE3, CalibrationInputError> {
        self.interpolate(t).map(|(p, _)| p)
    }

    /// The smallest sub-snippet that covers `[t0, t1]` (from the last sample at or before `t0`
    /// to the first at or after `t1`): what a factor stores to interpolate inside that window.
    /// A cubic snippet keeps one more sample on each side (where there is one), so that inside
    /// `[t0, t1]` the window interpolates exactly as the whole snippet does.
    pub fn window(&self, t0: f64, t1: f64) -> Result<PoseSnippet, CalibrationInputError> {
        check_finite("window start", t0)?;
        check_finite("window end", t1)?;
        if t1 < t0 {
            return Err(CalibrationInputError::BadSnippet(format!("window end {t1} s is before its start {t0} s")));
        }
        self.check_covers("window start", t0)?;
        self.check_covers("window end", t1)?;
        let mut first = self.stamps.partition_point(|&s| s <= t0).saturating_sub(1);
        let mut last = self.stamps.partition_point(|&s| s < t1).min(self.stamps.len() - 1);
        if last <= first {
            last = first + 1;
        }
        if self.interpolation == Interpolation::CubicHermite {
            first = first.saturating_sub(1);
            last = (last + 1).min(self.stamps.len() - 1);
        }
        // The window's own knot velocities (its end samples get the one-sided ones), as a
        // snippet made from these samples would have.
        Ok(PoseSnippet::new(self.stamps[first..=last].to_vec(), self.poses[first..=last].to_vec())?
            .with_interpolation(self.interpolation))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use rand::{rngs::StdRng, Rng, SeedableRng};

    fn random_snippet(rng: &mut StdRng, n: usize, angle: f64) -> PoseSnippet {
        let mut t = rng.random_range(-5.0..5.0);
        let mut pose = SE3::exp(&Vector6::from_fn(|i, _| rng.random_range(-1.0..1.0) * if i < 3 { 2.0 } else { 5.0 }));
        let mut stamps = Vec::new();
        let mut poses = Vec::new();
        for _ in 0..n {
            stamps.push(t);
            poses.push(pose);
            t += rng.random_range(0.01..0.2);
            let step = Vector6::from_fn(|i, _| rng.random_range(-1.0..1.0) * if i < 3 { angle } else { 1.0 });
            pose = pose.compose(&SE3::exp(&step));
        }
        PoseSnippet::new(stamps, poses).unwrap()
    }

    #[test]
    fn interpolation_hits_the_samples_and_the_derivative_matches_finite_differences() {
        let mut rng = StdRng::seed_from_u64(11);
        for trial in 0..200 {
            let angle = [1e-7, 0.05, 0.5, 1.5][trial % 4];
            let s = random_snippet(&mut rng, 6, angle);
            for (t, p) in s.stamps().iter().zip(s.poses()) {
                let q = s.pose_at(*t).unwrap();
                assert!(p.between(&q).log().norm() < 1e-9);
            }
            // Away from the knots, w = Log(T(t)⁻¹ T(t + h)) / h (central: between t − h and t + h).
            let t = rng.random_range(s.start()..s.end());
            let h = 1e-6;
            if s.stamps().iter().any(|k| (k - t).abs() < 10.0 * h) {
                continue;
            }
            let (_, w) = s.interpolate(t).unwrap();
            let num = s.pose_at(t - h).unwrap().between(&s.pose_at(t + h).unwrap()).log() / (2.0 * h);
            let err = (w - num).amax() / num.amax().max(1.0);
            assert!(err < 1e-6, "trial {trial}: analytic {w:?} vs numeric {num:?}");
        }
    }

    #[test]
    fn geodesic_is_close_to_slerp_plus_linear_for_small_steps() {
        let a = SE3::exp(&Vector6::new(0.1, 0.2, -0.3, 1.0, 2.0, 3.0));
        let b = a.compose(&SE3::exp(&Vector6::new(0.01, -0.02, 0.01, 0.05, 0.02, -0.01)));
        let s = PoseSnippet::new(vec![0.0, 1.0], vec![a, b]).unwrap();
        let g = s.pose_at(0.3).unwrap();
        let l = a.interpolate(&b, 0.3);
        // They differ by α(1 − α)/2 · (ω × v) to leading order: second order in the step.
        let (w, v) = (Vector3::new(0.01, -0.02, 0.01), Vector3::new(0.05, 0.02, -0.01));
        let bound = 0.3 * 0.7 * 0.5 * w.cross(&v).norm();
        let d = g.between(&l).log().norm();
        assert!(d < 1.5 * bound && d > 0.5 * bound, "difference {d} vs leading term {bound}");
    }

    #[test]
    fn bad_snippets_are_rejected_with_messages() {
        let p = SE3::identity();
        let e = PoseSnippet::new(vec![0.0, 0.0], vec![p, p]).unwrap_err();
        assert!(e.to_string().contains("strictly increasing"), "{e}");
        assert!(PoseSnippet::new(vec![0.0], vec![p]).is_err());
        assert!(PoseSnippet::new(vec![0.0, 1.0], vec![p]).is_err());
        assert!(PoseSnippet::new(vec![0.0, f64::NAN], vec![p, p]).is_err());
        let mut bad = p;
        bad.translation.x = f64::INFINITY;
        assert!(PoseSnippet::new(vec![0.0, 1.0], vec![p, bad]).is_err());
        let s = PoseSnippet::new(vec![0.0, 1.0, 2.0], vec![p, p, p]).unwrap();
        assert!(matches!(s.interpolate(2.5), Err(CalibrationInputError::NotCovered { .. })));
        assert!(s.interpolate(2.0).is_ok());
        // Deserialization validates too.
        let mut json: serde_json::Value = serde_json::to_value(&s).unwrap();
        json["stamps"] = serde_json::json!([0.0, 2.0, 1.0]);
        let e = serde_json::from_value::<PoseSnippet>(json).unwrap_err();
        assert!(e.to_string().contains("strictly increasing"), "{e}");
    }

    #[test]
    fn cubic_hits_the_samples_is_c1_and_its_derivative_matches_finite_differences() {
        let mut rng = StdRng::seed_from_u64(12);
        for trial in 0..200 {
            let angle = [1e-7, 0.05, 0.5, 1.2][trial % 4];
            let n = [2, 3, 4, 7][trial % 4];
            let s = random_snippet(&mut rng, n, angle).with_interpolation(Interpolation::CubicHermite);
            for (t, p) in s.stamps().iter().zip(s.poses()) {
                assert!(p.between(&s.pose_at(*t).unwrap()).log().norm() < 1e-9);
            }
            // C¹: pose and velocity agree on both sides of every inner sample.
            for k in 1..n - 1 {
                let t = s.stamps()[k];
                let eps = 1e-9;
                let (pl, wl) = s.interpolate(t - eps).unwrap();
                let (pr, wr) = s.interpolate(t + eps).unwrap();
                assert!(pl.between(&pr).log().norm() < 1e-6);
                assert!((wl - wr).amax() < 1e-5 * wl.amax().max(1.0), "trial {trial}, sample {k}: {wl:?} vs {wr:?}");
            }
            // Central differences anywhere (also across samples: the velocity is continuous).
            let t = rng.random_range(s.start() + 1e-3..s.end() - 1e-3);
            let h = 1e-6;
            let (_, w) = s.interpolate(t).unwrap();
            let num = s.pose_at(t - h).unwrap().between(&s.pose_at(t + h).unwrap()).log() / (2.0 * h);
            let err = (w - num).amax() / num.amax().max(1.0);
            assert!(err < 1e-5, "trial {trial}: analytic {w:?} vs numeric {num:?}");
            // With two samples the cubic is the geodesic.
            if n == 2 {
                let g = s.clone().with_interpolation(Interpolation::Geodesic);
                assert!(g.pose_at(t).unwrap().between(&s.pose_at(t).unwrap()).log().norm() < 1e-12);
            }
        }
    }

    #[test]
    fn cubic_is_much_closer_to_a_smooth_trajectory_than_the_geodesic() {
        // Handheld-like sway sampled at 10 Hz.
        let truth = |t: f64| {
            SE3::new(
                rigcal_engine::SO3::exp(&Vector3::new(0.21 * (0.9 * t).sin(), 0.18 * (1.3 * t + 1.0).sin(), 0.12 * t)),
                Vector3::new(10.0 * (0.12 * t).cos(), 10.0 * (0.12 * t).sin(), 0.05 * (1.8 * t).sin()),
            )
        };
        let stamps: Vec<f64> = (0..200).map(|k| k as f64 * 0.1).collect();
        let poses = stamps.iter().map(|&t| truth(t)).collect();
        let geodesic = PoseSnippet::new(stamps, poses).unwrap();
        let cubic = geodesic.clone().with_interpolation(Interpolation::CubicHermite);
        let (mut eg, mut ec) = (0.0f64, 0.0f64);
        for i in 0..1990 {
            let t = 0.1 + i as f64 * 0.0093;
            if t > 19.8 {
                break;
            }
            eg = eg.max(geodesic.pose_at(t).unwrap().between(&truth(t)).log().norm());
            ec = ec.max(cubic.pose_at(t).unwrap().between(&truth(t)).log().norm());
        }
        assert!(eg > 1e-4, "the geodesic's error should be visible: {eg}");
        assert!(ec < eg / 10.0, "cubic {ec} vs geodesic {eg}");
    }

    #[test]
    fn cubic_window_interpolates_as_the_whole_snippet() {
        let mut rng = StdRng::seed_from_u64(6);
        let s = random_snippet(&mut rng, 40, 0.2).with_interpolation(Interpolation::CubicHermite);
        for (i, j) in [(0, 3), (5, 9), (30, 39), (12, 12)] {
            let (t0, t1) = (s.stamps()[i] + 1e-3, s.stamps()[j] - 1e-3);
            let (t0, t1) = if t1 < t0 { (s.stamps()[i], s.stamps()[i]) } else { (t0, t1) };
            let w = s.window(t0, t1).unwrap();
            assert_eq!(w.interpolation(), Interpolation::CubicHermite);
            for k in 0..=10 {
                let t = t0 + (t1 - t0) * k as f64 / 10.0;
                let (pw, vw) = w.interpolate(t).unwrap();
                let (ps, vs) = s.interpolate(t).unwrap();
                assert!(pw.between(&ps).log().norm() < 1e-12 && (vw - vs).amax() < 1e-9, "window {i}..{j}, t = {t}");
            }
        }
        let json = serde_json::to_string(&s).unwrap();
        assert!(json.contains("cubic_hermite"), "{json}");
        assert_eq!(serde_json::from_str::<PoseSnippet>(&json).unwrap(), s);
    }

    #[test]
    fn window_covers_the_requested_interval() {
        let mut rng = StdRng::seed_from_u64(5);
        let s = random_snippet(&mut rng, 40, 0.2);
        let (t0, t1) = (s.stamps()[5] + 0.001, s.stamps()[9] - 0.001);
        let w = s.window(t0, t1).unwrap();
        assert_eq!(w.stamps().first(), Some(&s.stamps()[5]));
        assert_eq!(w.stamps().last(), Some(&s.stamps()[9]));
        let t = 0.5 * (t0 + t1);
        assert!(w.pose_at(t).unwrap().between(&s.pose_at(t).unwrap()).log().norm() < 1e-12);
        let exact = s.window(s.stamps()[3], s.stamps()[3]).unwrap();
        assert!(exact.covers(s.stamps()[3]));
        assert!(s.window(s.start() - 1.0, t1).is_err());
        let json = serde_json::to_string(&w).unwrap();
        assert_eq!(serde_json::from_str::<PoseSnippet>(&json).unwrap(), w);
    }
}
