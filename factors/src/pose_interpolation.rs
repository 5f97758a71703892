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

/// Poses at strictly increasing stamps, interpolated on SE(3); see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PoseSnippetData", into = "PoseSnippetData")]
pub struct PoseSnippet {
    stamps: Vec<f64>,
    poses: Vec<SE3>,
}

/// The serialized form of a [`PoseSnippet`] (validated on deserialization).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct PoseSnippetData {
    stamps: Vec<f64>,
    poses: Vec<SE3>,
}

impl TryFrom<PoseSnippetData> for PoseSnippet {
    type Error = CalibrationInputError;
    fn try_from(d: PoseSnippetData) -> Result<Self, Self::Error> {
        PoseSnippet::new(d.stamps, d.poses)
    }
}

impl From<PoseSnippet> for PoseSnippetData {
    fn from(s: PoseSnippet) -> Self {
        PoseSnippetData { stamps: s.stamps, poses: s.poses }
    }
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
        Ok(Self { stamps, poses })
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
        let pose = self.poses[k].compose(&SE3::exp(&(xi * alpha)));
        Ok((pose, xi / dt))
    }

    /// The interpolated pose `T(t)` (see [`PoseSnippet::interpolate`]).
    pub fn pose_at(&self, t: f64) -> Result<SE3, CalibrationInputError> {
        self.interpolate(t).map(|(p, _)| p)
    }

    /// The smallest sub-snippet that covers `[t0, t1]` (from the last sample at or before `t0`
    /// to the first at or after `t1`): what a factor stores to interpolate inside that window.
    pub fn window(&self, t0: f64, t1: f64) -> Result<PoseSnippet, CalibrationInputError> {
        check_finite("window start", t0)?;
        check_finite("window end", t1)?;
        if t1 < t0 {
            return Err(CalibrationInputError::BadSnippet(format!("window end {t1} s is before its start {t0} s")));
        }
        self.check_covers("window start", t0)?;
        self.check_covers("window end", t1)?;
        let first = self.stamps.partition_point(|&s| s <= t0).saturating_sub(1);
        let mut last = self.stamps.partition_point(|&s| s < t1).min(self.stamps.len() - 1);
        if last <= first {
            last = first + 1;
        }
        Ok(PoseSnippet { stamps: self.stamps[first..=last].to_vec(), poses: self.poses[first..=last].to_vec() })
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
