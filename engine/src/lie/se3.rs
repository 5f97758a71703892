//! SE(3), rigid-body transformations `T = (R, t)`.
//!
//! # Conventions
//!
//! * `T_a_b` maps points of frame `b` into frame `a`: `p_a = R p_b + t`,
//!   and `T_a_c = T_a_b · T_b_c`.
//! * Tangent vectors are ordered rotation first, `ξ = [ω; v]` (as GTSAM), with
//!   `ξ^ = [[ω^, v], [0, 0]]` (4x4).
//! * Perturbations are on the right: `T ⊕ δ = T · Exp(δ)`.
//!
//! # Formulas
//!
//! With `θ = |ω|`, `W = ω^`, `Jl(ω)` the SO(3) left Jacobian:
//!
//! * `Exp([ω; v]) = (Exp(ω), Jl(ω) v)` (the full exponential, equal to the
//!   matrix exponential of `ξ^`; not the "rotation + translation" retraction).
//! * `Log(R, t) = [ω; Jl(ω)⁻¹ t]` with `ω = Log(R)`.
//! * Adjoint (`T Exp(ξ) T⁻¹ = Exp(Ad_T ξ)`): `Ad_T = [[R, 0], [t^ R, R]]`.
//! * Left Jacobian (`Exp(ξ + δ) ≈ Exp(Jl(ξ) δ) Exp(ξ)`):
//!   `Jl(ξ) = [[Jl(ω), 0], [Q(v, ω), Jl(ω)]]` with Barfoot's block
//!   ```text
//!   Q(ρ, φ) = ½ ρ^
//!           + (θ - sin θ)/θ³            (φ^ρ^ + ρ^φ^ + φ^ρ^φ^)
//!           + (θ² + 2cos θ - 2)/(2θ⁴)   (φ^φ^ρ^ + ρ^φ^φ^ - 3 φ^ρ^φ^)
//!           + (2θ - 3sin θ + θcos θ)/(2θ⁵) (φ^ρ^φ^φ^ + φ^φ^ρ^φ^)
//!   ```
//!   (coefficients by Taylor series for small `θ`).
//! * Right Jacobian (`Exp(ξ + δ) ≈ Exp(ξ) Exp(Jr(ξ) δ)`): `Jr(ξ) = Jl(-ξ)`,
//!   i.e. `[[Jr(ω), 0], [Q(-v, -ω), Jr(ω)]]`; also `Jl(ξ) = Ad_{Exp ξ} Jr(ξ)`.
//! * Inverses: `[[J, 0], [Q, J]]⁻¹ = [[J⁻¹, 0], [-J⁻¹ Q J⁻¹, J⁻¹]]`, with the
//!   closed-form SO(3) `J⁻¹` (singular at `θ = 2π`).

use super::coeffs;
use super::so3::{hat, SO3};
use nalgebra::{Matrix3, Matrix4, Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};
use std::ops::Mul;

/// A rigid-body transformation `p ↦ R p + t`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SE3 {
    /// Rotation part `R`.
    pub rotation: SO3,
    /// Translation part `t`.
    pub translation: Vector3<f64>,
}

/// Splits `ξ = [ω; v]`.
fn split(xi: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (xi.fixed_rows::<3>(0).into_owned(), xi.fixed_rows::<3>(3).into_owned())
}

/// Assembles `[[a, 0], [c, d]]`.
fn lower_block(a: &Matrix3<f64>, c: &Matrix3<f64>, d: &Matrix3<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(a);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(c);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(d);
    m
}

/// Barfoot's `Q(ρ, φ)` block of the SE(3) left Jacobian (in `[ω; v]` order it
/// is the lower-left block).
fn q_block(rho: &Vector3<f64>, phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let p = hat(rho);
    let w = hat(phi);
    let wp = w * p;
    let pw = p * w;
    let wpw = wp * w;
    let wwp = w * wp;
    let pww = pw * w;
    let wpww = wpw * w;
    let wwpw = w * wpw;
    p * 0.5
        + (wp + pw + wpw) * coeffs::t_minus_sin_over_t3(theta)
        + (wwp + pww - wpw * 3.0) * coeffs::se3_q_c(theta)
        + (wpww + wwpw) * coeffs::se3_q_d(theta)
}

impl SE3 {
    /// Builds a transformation from its rotation and translation.
    pub fn new(rotation: SO3, translation: Vector3<f64>) -> Self {
        Self { rotation, translation }
    }

    /// The identity transformation.
    pub fn identity() -> Self {
        Self::new(SO3::identity(), Vector3::zeros())
    }

    /// From a homogeneous 4x4 matrix `[[R, t], [0, 1]]`. The upper-left block
    /// is projected onto the nearest rotation ([`SO3::from_matrix`]); the last
    /// row is ignored.
    pub fn from_matrix(m: &Matrix4<f64>) -> Self {
        let r = m.fixed_view::<3, 3>(0, 0).into_owned();
        let t = m.fixed_view::<3, 1>(0, 3).into_owned();
        Self::new(SO3::from_matrix(&r), t)
    }

    /// Homogeneous 4x4 matrix `[[R, t], [0, 1]]`.
    pub fn matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rotation.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// The 4x4 matrix `ξ^ = [[ω^, v], [0, 0]]` of a tangent vector `[ω; v]`.
    pub fn hat(xi: &Vector6<f64>) -> Matrix4<f64> {
        let (w, v) = split(xi);
        let mut m = Matrix4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&hat(&w));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&v);
        m
    }

    /// Lie-algebra adjoint `ad_ξ = [[ω^, 0], [v^, ω^]]`, so that
    /// `ad_ξ η = (ξ^ η^ - η^ ξ^)ˇ` and `Ad_{Exp ξ} = exp(ad_ξ)`.
    pub fn ad(xi: &Vector6<f64>) -> Matrix6<f64> {
        let (w, v) = split(xi);
        let wh = hat(&w);
        lower_block(&wh, &hat(&v), &wh)
    }

    /// Exponential map `Exp([ω; v]) = (Exp(ω), Jl(ω) v)`.
    pub fn exp(xi: &Vector6<f64>) -> Self {
        let (w, v) = split(xi);
        Self::new(SO3::exp(&w), SO3::left_jacobian(&w) * v)
    }

    /// Logarithm map `[ω; Jl(ω)⁻¹ t]` with `ω = Log(R)`, `|ω| ∈ [0, π]`.
    pub fn log(&self) -> Vector6<f64> {
        let w = self.rotation.log();
        let v = SO3::left_jacobian_inv(&w) * self.translation;
        Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)
    }

    /// Composition `self · other`: `(R₁R₂, R₁t₂ + t₁)`.
    pub fn compose(&self, other: &Self) -> Self {
        Self::new(self.rotation.compose(&other.rotation), self.rotation.act(&other.translation) + self.translation)
    }

    /// Inverse `(Rᵀ, -Rᵀ t)`.
    pub fn inverse(&self) -> Self {
        let r_inv = self.rotation.inverse();
        Self::new(r_inv, -r_inv.act(&self.translation))
    }

    /// Transforms a point: `R p + t`.
    pub fn act(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.act(p) + self.translation
    }

    /// Relative transformation `self⁻¹ · other` (e.g. `T_w_a.between(T_w_b)
    /// = T_a_b`).
    pub fn between(&self, other: &Self) -> Self {
        let r_inv = self.rotation.inverse();
        Self::new(r_inv.compose(&other.rotation), r_inv.act(&(other.translation - self.translation)))
    }

    /// Adjoint `Ad_T = [[R, 0], [t^ R, R]]` in `[ω; v]` order, so that
    /// `T Exp(ξ) T⁻¹ = Exp(Ad_T ξ)`.
    pub fn adjoint(&self) -> Matrix6<f64> {
        let r = self.rotation.matrix();
        lower_block(&r, &(hat(&self.translation) * r), &r)
    }

    /// Right Jacobian `Jr(ξ) = Jl(-ξ) = [[Jr(ω), 0], [Q(-v, -ω), Jr(ω)]]`,
    /// so that `Exp(ξ + δ) ≈ Exp(ξ) Exp(Jr(ξ) δ)`.
    pub fn right_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
        Self::left_jacobian(&-xi)
    }

    /// Inverse right Jacobian `Jr(ξ)⁻¹ = Jl(-ξ)⁻¹` (closed form).
    pub fn right_jacobian_inv(xi: &Vector6<f64>) -> Matrix6<f64> {
        Self::left_jacobian_inv(&-xi)
    }

    /// Left Jacobian `Jl(ξ) = [[Jl(ω), 0], [Q(v, ω), Jl(ω)]]`, so that
    /// `Exp(ξ + δ) ≈ Exp(Jl(ξ) δ) Exp(ξ)`.
    pub fn left_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
        let (w, v) = split(xi);
        let j = SO3::left_jacobian(&w);
        lower_block(&j, &q_block(&v, &w), &j)
    }

    /// Inverse left Jacobian
    /// `Jl(ξ)⁻¹ = [[Jl⁻¹, 0], [-Jl⁻¹ Q(v, ω) Jl⁻¹, Jl⁻¹]]` (singular at `θ = 2π`).
    pub fn left_jacobian_inv(xi: &Vector6<f64>) -> Matrix6<f64> {
        let (w, v) = split(xi);
        let ji = SO3::left_jacobian_inv(&w);
        lower_block(&ji, &(-ji * q_block(&v, &w) * ji), &ji)
    }

    /// Trajectory interpolation between `self` (`α = 0`) and `other`
    /// (`α = 1`): rotation by [`SO3::slerp`], translation linearly,
    /// `t = (1 - α) t₀ + α t₁`. (This is not the SE(3) geodesic, whose
    /// translation follows a screw motion.)
    pub fn interpolate(&self, other: &Self, alpha: f64) -> Self {
        Self::new(
            self.rotation.slerp(&other.rotation, alpha),
            self.translation * (1.0 - alpha) + other.translation * alpha,
        )
    }
}

impl Mul for SE3 {
    type Output = SE3;
    /// Composition, see [`SE3::compose`].
    fn mul(self, rhs: SE3) -> SE3 {
        self.compose(&rhs)
    }
}

impl Mul<Vector3<f64>> for SE3 {
    type Output = Vector3<f64>;
    /// Transforms a point, see [`SE3::act`].
    fn mul(self, rhs: Vector3<f64>) -> Vector3<f64> {
        self.act(&rhs)
    }
}
