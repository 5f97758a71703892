//! SO(3), the group of 3-D rotations, stored as a Hamilton unit quaternion.
//!
//! # Conventions
//!
//! * Quaternions are Hamilton (`ijk = -1`), `q = (w, x, y, z)`, and rotate a
//!   point as `p' = q p q*`. `q` and `-q` are the same rotation.
//! * The tangent space is `so(3) ≅ ℝ³` with `hat(ω) = ω^` the skew matrix,
//!   `ω^ p = ω × p`, and [`vee`] its inverse.
//! * Perturbations are on the right: `R ⊕ δ = R · Exp(δ)`.
//!
//! # Formulas
//!
//! With `θ = |ω|` and `W = ω^`:
//!
//! * `Exp(ω) = q(cos(θ/2), sin(θ/2) ω/θ)`, as a matrix (Rodrigues)
//!   `R = I + (sin θ/θ) W + ((1 - cos θ)/θ²) W²`.
//! * `Log(q)`: with the sign chosen so that `w ≥ 0` and `n = |(x, y, z)|`,
//!   `θ = 2 atan2(n, w) ∈ [0, π]` and `ω = θ (x, y, z)/n`. `atan2` keeps the
//!   angle accurate near `θ = π` (where `w → 0`) and near 0 (where the series
//!   `ω = (2/w)(1 - n²/(3w²) + n⁴/(5w⁴)) (x, y, z)` is used). At exactly
//!   `θ = π` both `ω` and `-ω` are logarithms; the one returned is the one
//!   with the sign of the quaternion's vector part (after `w ≥ 0`).
//! * Adjoint: `Ad_R = R` (`R Exp(ω) Rᵀ = Exp(R ω)`).
//! * Right Jacobian, `Exp(ω + δ) ≈ Exp(ω) Exp(Jr(ω) δ)`:
//!   `Jr(ω) = I - ((1 - cos θ)/θ²) W + ((θ - sin θ)/θ³) W²`.
//! * Left Jacobian, `Exp(ω + δ) ≈ Exp(Jl(ω) δ) Exp(ω)`:
//!   `Jl(ω) = Jr(-ω) = I + ((1 - cos θ)/θ²) W + ((θ - sin θ)/θ³) W²`,
//!   and `Jl(ω) = R Jr(ω)`.
//! * Inverses: `Jr⁻¹(ω) = I + ½ W + (1/θ² - (1 + cos θ)/(2θ sin θ)) W²`,
//!   `Jl⁻¹(ω) = Jr⁻¹(-ω) = I - ½ W + (same) W²`. The `W²` coefficient equals
//!   `(1 - (θ/2)cot(θ/2))/θ²`, finite at `θ = π` (value `1/π²`); it is singular
//!   at `θ = 2π`, where the Jacobians are not invertible.
//!
//! Every coefficient has a Taylor branch near `θ = 0` (see the private
//! `coeffs` module); all are accurate to ~1e-14 relative for all `θ`.

use super::coeffs;
use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::ops::Mul;

/// Skew-symmetric matrix of `w`: `hat(w) p = w × p`.
pub fn hat(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// Inverse of [`hat`]: the vector of the skew-symmetric part `½(m - mᵀ)`.
///
/// For a skew-symmetric `m` this is exactly `(m₂₁, m₀₂, m₁₀)`.
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(0.5 * (m[(2, 1)] - m[(1, 2)]), 0.5 * (m[(0, 2)] - m[(2, 0)]), 0.5 * (m[(1, 0)] - m[(0, 1)]))
}

/// A 3-D rotation, stored as a Hamilton unit quaternion.
///
/// Equality (`PartialEq`) compares quaternion coefficients, so `q` and `-q`
/// (the same rotation) compare unequal; compare rotations through
/// `a.inverse().compose(&b).log()` or their matrices when that matters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SO3 {
    q: UnitQuaternion<f64>,
}

impl SO3 {
    /// The identity rotation.
    pub fn identity() -> Self {
        Self { q: UnitQuaternion::identity() }
    }

    /// Wraps a unit quaternion (Hamilton convention).
    pub fn from_quaternion(q: UnitQuaternion<f64>) -> Self {
        Self { q }
    }

    /// Builds a rotation from quaternion coefficients `w + x i + y j + z k`,
    /// normalizing them. Returns `None` if a coefficient is not finite or all
    /// are zero. (The coefficients are first scaled by the largest magnitude,
    /// so tiny or huge but finite quaternions normalize correctly.)
    pub fn from_quaternion_coeffs(w: f64, x: f64, y: f64, z: f64) -> Option<Self> {
        let q = Quaternion::new(w, x, y, z);
        if !q.coords.iter().all(|c| c.is_finite()) {
            return None;
        }
        let m = q.coords.amax();
        if m == 0.0 {
            return None;
        }
        let qs = q / m;
        Some(Self { q: UnitQuaternion::new_normalize(qs) })
    }

    /// The rotation nearest (in Frobenius norm) to an arbitrary 3x3 matrix:
    /// with the SVD `m = U Σ Vᵀ`, `R = U diag(1, 1, det(U Vᵀ)) Vᵀ`.
    ///
    /// For a rotation matrix this is the rotation itself. A matrix with a
    /// non-finite entry (or whose SVD does not converge) yields a rotation
    /// whose quaternion is all NaN, so that the error propagates visibly.
    pub fn from_matrix(m: &Matrix3<f64>) -> Self {
        let nan = Self { q: UnitQuaternion::new_unchecked(Quaternion::new(f64::NAN, f64::NAN, f64::NAN, f64::NAN)) };
        if !m.iter().all(|c| c.is_finite()) {
            return nan;
        }
        let Some(svd) = m.try_svd(true, true, f64::EPSILON, 10_000) else {
            return nan;
        };
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            return nan;
        };
        // Singular values are sorted in descending order: flip the last one.
        let d = (u * v_t).determinant().signum();
        let mut u = u;
        let last = u.column(2) * d;
        u.set_column(2, &last);
        let r = u * v_t;
        Self { q: UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)) }
    }

    /// The unit quaternion of this rotation.
    pub fn quaternion(&self) -> &UnitQuaternion<f64> {
        &self.q
    }

    /// The 3x3 rotation matrix.
    pub fn matrix(&self) -> Matrix3<f64> {
        self.q.to_rotation_matrix().into_inner()
    }

    /// Exponential map `Exp(ω) = q(cos(θ/2), sin(θ/2) ω/θ)`, `θ = |ω|`.
    pub fn exp(w: &Vector3<f64>) -> Self {
        let theta = w.norm();
        let half = 0.5 * theta;
        // sin(θ/2)/θ = ½ sinc(θ/2)
        let k = 0.5 * coeffs::sinc(half);
        let v = w * k;
        Self { q: UnitQuaternion::new_unchecked(Quaternion::new(half.cos(), v.x, v.y, v.z)) }
    }

    /// Logarithm map: the rotation vector `ω` with `|ω| ∈ [0, π]`.
    ///
    /// Uses the quaternion with `w ≥ 0` and `θ = 2 atan2(|v|, w)`; robust
    /// at `θ = π` and near 0.
    pub fn log(&self) -> Vector3<f64> {
        let mut w = self.q.scalar();
        let mut v = self.q.imag();
        if w < 0.0 {
            w = -w;
            v = -v;
        }
        let n2 = v.norm_squared();
        let factor = if n2 < 1e-8 && w > 0.5 {
            // 2 atan(n/w)/n = (2/w)(1 - x²/3 + x⁴/5 - …), x = n/w; x⁶/7 < 1e-24.
            let x2 = n2 / (w * w);
            2.0 / w * (1.0 - x2 * (1.0 / 3.0 - x2 / 5.0))
        } else {
            let n = n2.sqrt();
            2.0 * n.atan2(w) / n
        };
        v * factor
    }

    /// Composition `self · other` (apply `other` first). The result is
    /// renormalized to keep the quaternion unit over long chains.
    pub fn compose(&self, other: &Self) -> Self {
        Self { q: UnitQuaternion::new_normalize(self.q.into_inner() * other.q.into_inner()) }
    }

    /// Inverse rotation (the conjugate quaternion).
    pub fn inverse(&self) -> Self {
        Self { q: self.q.inverse() }
    }

    /// Rotates a point: `R p`.
    pub fn act(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.q.transform_vector(p)
    }

    /// Adjoint matrix, `Ad_R = R`: `R Exp(ω) R⁻¹ = Exp(R ω)`.
    pub fn adjoint(&self) -> Matrix3<f64> {
        self.matrix()
    }

    /// Right Jacobian `Jr(ω) = I - ((1 - cos θ)/θ²) W + ((θ - sin θ)/θ³) W²`,
    /// so that `Exp(ω + δ) ≈ Exp(ω) Exp(Jr(ω) δ)`.
    pub fn right_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
        let theta = w.norm();
        let wh = hat(w);
        Matrix3::identity() - wh * coeffs::one_minus_cos_over_t2(theta) + wh * wh * coeffs::t_minus_sin_over_t3(theta)
    }

    /// Inverse right Jacobian
    /// `Jr⁻¹(ω) = I + ½ W + (1/θ² - (1 + cos θ)/(2θ sin θ)) W²`
    /// (singular at `θ = 2π`).
    pub fn right_jacobian_inv(w: &Vector3<f64>) -> Matrix3<f64> {
        let theta = w.norm();
        let wh = hat(w);
        Matrix3::identity() + wh * 0.5 + wh * wh * coeffs::jr_inv_coeff(theta)
    }

    /// Left Jacobian `Jl(ω) = Jr(-ω) = I + ((1 - cos θ)/θ²) W + ((θ - sin θ)/θ³) W²`,
    /// so that `Exp(ω + δ) ≈ Exp(Jl(ω) δ) Exp(ω)`.
    pub fn left_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
        Self::right_jacobian(&-w)
    }

    /// Inverse left Jacobian `Jl⁻¹(ω) = Jr⁻¹(-ω)` (singular at `θ = 2π`).
    pub fn left_jacobian_inv(w: &Vector3<f64>) -> Matrix3<f64> {
        Self::right_jacobian_inv(&-w)
    }

    /// Geodesic interpolation `self · Exp(α · Log(self⁻¹ · other))`:
    /// `α = 0` gives `self`, `α = 1` gives `other`, along the shortest arc.
    pub fn slerp(&self, other: &Self, alpha: f64) -> Self {
        let d = self.inverse().compose(other).log();
        self.compose(&Self::exp(&(d * alpha)))
    }
}

impl Mul for SO3 {
    type Output = SO3;
    /// Composition, see [`SO3::compose`].
    fn mul(self, rhs: SO3) -> SO3 {
        self.compose(&rhs)
    }
}

impl Mul<Vector3<f64>> for SO3 {
    type Output = Vector3<f64>;
    /// Rotates a point, see [`SO3::act`].
    fn mul(self, rhs: Vector3<f64>) -> Vector3<f64> {
        self.act(&rhs)
    }
}
