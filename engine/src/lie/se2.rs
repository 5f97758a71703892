//! SE(2), planar rigid-body transformations `T = (θ, t)`.
//!
//! # Conventions
//!
//! * `T_a_b` maps points of `b` into `a`: `p_a = R(θ) p_b + t`, with
//!   `R(θ) = [[cos θ, -sin θ], [sin θ, cos θ]]`; the stored angle is wrapped
//!   to `(-π, π]`.
//! * Tangent vectors are ordered rotation first, `ξ = [ω; vx; vy]` (as the
//!   3-D groups here), with `ξ^ = [[ω J, v], [0, 0]]`, `J = [[0, -1], [1, 0]]`.
//! * Perturbations are on the right: `T ⊕ δ = T · Exp(δ)`.
//!
//! # Formulas
//!
//! With `a = sin θ/θ`, `b = (1 - cos θ)/θ`, `f = (θ - sin θ)/θ²`,
//! `g = (1 - cos θ)/θ²`, `h = (θ/2) cot(θ/2)` (all with Taylor branches at 0):
//!
//! * `Exp([ω; v]) = (ω, V(ω) v)`, `V(θ) = [[a, -b], [b, a]]`.
//! * `Log(θ, t) = [θ; V(θ)⁻¹ t]`, `V(θ)⁻¹ = [[h, θ/2], [-θ/2, h]]`
//!   (finite for `|θ| ≤ π`, since `h(π) = 0`).
//! * Adjoint (`T Exp(ξ) T⁻¹ = Exp(Ad_T ξ)`):
//!   `Ad_T = [[1, 0, 0], [t_y, R₀₀, R₀₁], [-t_x, R₁₀, R₁₁]]`.
//! * Lie-algebra adjoint: `ad_ξ = [[0, 0, 0], [v_y, 0, -ω], [-v_x, ω, 0]]`.
//! * Right Jacobian (`Exp(ξ + δ) ≈ Exp(ξ) Exp(Jr(ξ) δ)`), `ρ = v`:
//!   ```text
//!   Jr = [[1,               0,  0],
//!         [ρx f - ρy g,     a,  b],
//!         [ρx g + ρy f,    -b,  a]]
//!   ```
//! * Left Jacobian (`Exp(ξ + δ) ≈ Exp(Jl(ξ) δ) Exp(ξ)`), `Jl(ξ) = Jr(-ξ)`:
//!   ```text
//!   Jl = [[1,               0,  0],
//!         [ρx f + ρy g,     a, -b],
//!         [-ρx g + ρy f,    b,  a]]
//!   ```
//! * Inverses: `[[1, 0], [c, M]]⁻¹ = [[1, 0], [-M⁻¹ c, M⁻¹]]` with
//!   `[[a, b], [-b, a]]⁻¹ = [[h, -θ/2], [θ/2, h]]` and
//!   `[[a, -b], [b, a]]⁻¹ = [[h, θ/2], [-θ/2, h]]` (singular at `|θ| = 2π`).

use super::coeffs;
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::ops::Mul;

/// A planar rigid-body transformation `p ↦ R(θ) p + t`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SE2 {
    /// Rotation angle, wrapped to `(-π, π]`.
    theta: f64,
    /// Translation part `t`.
    pub translation: Vector2<f64>,
}

/// Wraps an angle to `(-π, π]` (non-finite values are returned unchanged).
fn wrap_angle(theta: f64) -> f64 {
    if !theta.is_finite() || (theta > -PI && theta <= PI) {
        return theta;
    }
    let two_pi = 2.0 * PI;
    let mut r = theta - two_pi * ((theta - PI) / two_pi).ceil();
    if r > PI {
        r -= two_pi;
    }
    if r <= -PI {
        r += two_pi;
    }
    r
}

/// `[[c, -s], [s, c]] v` style 2x2 helpers: `M(p, q) = [[p, -q], [q, p]]`.
fn rot_like(p: f64, q: f64) -> Matrix2<f64> {
    Matrix2::new(p, -q, q, p)
}

/// Assembles `[[1, 0], [c, m]]`.
fn lower_block(c: &Vector2<f64>, m: &Matrix2<f64>) -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, c.x, m[(0, 0)], m[(0, 1)], c.y, m[(1, 0)], m[(1, 1)])
}

/// Splits `ξ = [ω; v]`.
fn split(xi: &Vector3<f64>) -> (f64, Vector2<f64>) {
    (xi.x, Vector2::new(xi.y, xi.z))
}

impl SE2 {
    /// Builds a transformation from an angle (wrapped to `(-π, π]`) and a
    /// translation.
    pub fn new(theta: f64, translation: Vector2<f64>) -> Self {
        Self { theta: wrap_angle(theta), translation }
    }

    /// The identity transformation.
    pub fn identity() -> Self {
        Self::new(0.0, Vector2::zeros())
    }

    /// Rotation angle in `(-π, π]`.
    pub fn theta(&self) -> f64 {
        self.theta
    }

    /// 2x2 rotation matrix `R(θ)`.
    pub fn rotation_matrix(&self) -> Matrix2<f64> {
        let (s, c) = self.theta.sin_cos();
        rot_like(c, s)
    }

    /// Homogeneous 3x3 matrix `[[R, t], [0, 1]]`.
    pub fn matrix(&self) -> Matrix3<f64> {
        let (s, c) = self.theta.sin_cos();
        Matrix3::new(c, -s, self.translation.x, s, c, self.translation.y, 0.0, 0.0, 1.0)
    }

    /// The 3x3 matrix `ξ^ = [[ω J, v], [0, 0]]` of `[ω; vx; vy]`.
    pub fn hat(xi: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::new(0.0, -xi.x, xi.y, xi.x, 0.0, xi.z, 0.0, 0.0, 0.0)
    }

    /// Lie-algebra adjoint `ad_ξ = [[0, 0, 0], [v_y, 0, -ω], [-v_x, ω, 0]]`.
    pub fn ad(xi: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::new(0.0, 0.0, 0.0, xi.z, 0.0, -xi.x, -xi.y, xi.x, 0.0)
    }

    /// Exponential map `Exp([ω; v]) = (ω, V(ω) v)` (angle then wrapped).
    pub fn exp(xi: &Vector3<f64>) -> Self {
        let (w, v) = split(xi);
        let a = coeffs::sinc(w);
        let b = coeffs::one_minus_cos_over_t(w);
        Self::new(w, rot_like(a, b) * v)
    }

    /// Logarithm map `[θ; V(θ)⁻¹ t]`, `θ ∈ (-π, π]`.
    pub fn log(&self) -> Vector3<f64> {
        let th = wrap_angle(self.theta);
        let h = coeffs::half_cot(th);
        let v = rot_like(h, -0.5 * th) * self.translation;
        Vector3::new(th, v.x, v.y)
    }

    /// Composition `self · other`: `(θ₁ + θ₂, R₁ t₂ + t₁)`.
    pub fn compose(&self, other: &Self) -> Self {
        Self::new(self.theta + other.theta, self.rotation_matrix() * other.translation + self.translation)
    }

    /// Inverse `(-θ, -R(θ)ᵀ t)`.
    pub fn inverse(&self) -> Self {
        Self::new(-self.theta, -(self.rotation_matrix().transpose() * self.translation))
    }

    /// Transforms a point: `R p + t`.
    pub fn act(&self, p: &Vector2<f64>) -> Vector2<f64> {
        self.rotation_matrix() * p + self.translation
    }

    /// Relative transformation `self⁻¹ · other`.
    pub fn between(&self, other: &Self) -> Self {
        Self::new(other.theta - self.theta, self.rotation_matrix().transpose() * (other.translation - self.translation))
    }

    /// Adjoint `Ad_T = [[1, 0, 0], [t_y, R₀₀, R₀₁], [-t_x, R₁₀, R₁₁]]` in
    /// `[ω; v]` order, so that `T Exp(ξ) T⁻¹ = Exp(Ad_T ξ)`.
    pub fn adjoint(&self) -> Matrix3<f64> {
        let t = &self.translation;
        lower_block(&Vector2::new(t.y, -t.x), &self.rotation_matrix())
    }

    /// Right Jacobian (closed form, see the module documentation), so that
    /// `Exp(ξ + δ) ≈ Exp(ξ) Exp(Jr(ξ) δ)`.
    pub fn right_jacobian(xi: &Vector3<f64>) -> Matrix3<f64> {
        let (w, p) = split(xi);
        let a = coeffs::sinc(w);
        let b = coeffs::one_minus_cos_over_t(w);
        let f = w * coeffs::t_minus_sin_over_t3(w);
        let g = coeffs::one_minus_cos_over_t2(w);
        let c = Vector2::new(p.x * f - p.y * g, p.x * g + p.y * f);
        lower_block(&c, &rot_like(a, -b))
    }

    /// Inverse right Jacobian (closed form): `[[1, 0], [-M⁻¹ c, M⁻¹]]` with
    /// `M⁻¹ = [[h, -θ/2], [θ/2, h]]`.
    pub fn right_jacobian_inv(xi: &Vector3<f64>) -> Matrix3<f64> {
        let (w, p) = split(xi);
        let f = w * coeffs::t_minus_sin_over_t3(w);
        let g = coeffs::one_minus_cos_over_t2(w);
        let c = Vector2::new(p.x * f - p.y * g, p.x * g + p.y * f);
        let m_inv = rot_like(coeffs::half_cot(w), 0.5 * w);
        lower_block(&-(m_inv * c), &m_inv)
    }

    /// Left Jacobian `Jl(ξ) = Jr(-ξ)` (closed form), so that
    /// `Exp(ξ + δ) ≈ Exp(Jl(ξ) δ) Exp(ξ)`.
    pub fn left_jacobian(xi: &Vector3<f64>) -> Matrix3<f64> {
        Self::right_jacobian(&-xi)
    }

    /// Inverse left Jacobian `Jl(ξ)⁻¹ = Jr(-ξ)⁻¹` (closed form).
    pub fn left_jacobian_inv(xi: &Vector3<f64>) -> Matrix3<f64> {
        Self::right_jacobian_inv(&-xi)
    }
}

impl Mul for SE2 {
    type Output = SE2;
    /// Composition, see [`SE2::compose`].
    fn mul(self, rhs: SE2) -> SE2 {
        self.compose(&rhs)
    }
}

impl Mul<Vector2<f64>> for SE2 {
    type Output = Vector2<f64>;
    /// Transforms a point, see [`SE2::act`].
    fn mul(self, rhs: Vector2<f64>) -> Vector2<f64> {
        self.act(&rhs)
    }
}
