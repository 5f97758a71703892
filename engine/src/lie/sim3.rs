//! Sim(3), 3-D similarity transformations `S = (R, t, s)`, `s > 0`.
//!
//! # Conventions
//!
//! * `S` acts on points as `p ↦ s R p + t`; as a matrix `S = [[s R, t], [0, 1]]`,
//!   and `S_a_b` maps points of `b` into `a` (`S_a_c = S_a_b · S_b_c`).
//! * Tangent vectors are 7-vectors `ξ = [ω; v; σ]` (rotation first, then
//!   translation, then log-scale), with `s = e^σ` and
//!   `ξ^ = [[ω^ + σ I, v], [0, 0]]` (4x4).
//! * Perturbations are on the right: `S ⊕ δ = S · Exp(δ)`.
//!
//! # Formulas
//!
//! * `Exp([ω; v; σ]) = (Exp(ω), W(ω, σ) v, e^σ)` where (Strasdat's thesis,
//!   Sophus) `W = ∫₀¹ e^{στ} Exp(τω) dτ = A I + B Ω + C Ω²`, `Ω = ω^`,
//!   `θ = |ω|`, `s = e^σ`:
//!   ```text
//!   A = (s - 1)/σ
//!   B = (σ s sin θ/θ + 1 - s cos θ) / (σ² + θ²)
//!   C = (s σ² (1 - cos θ)/θ² + (s - 1) - σ s sin θ/θ) / (σ (σ² + θ²))
//!   ```
//!   (Sophus names these `C`, `A`, `B`.) Limits: for `σ → 0`,
//!   `A → 1`, `B → (1 - cos θ)/θ²`, `C → (θ - sin θ)/θ³` (the SE(3) case);
//!   for `σ, θ → 0`, `A → 1`, `B → 1/2`, `C → 1/6`. For `σ² + θ² < 1/4` the
//!   double series `B = Σⱼₖ σʲ/j! (-1)ᵏ θ²ᵏ/(2k+1)! /(j+2k+2)`,
//!   `C = Σⱼₖ σʲ/j! (-1)ᵏ θ²ᵏ/(2k+2)! /(j+2k+3)`, `A = Σⱼ σʲ/(j+1)!` is used;
//!   `s - 1` is computed with `exp_m1`.
//! * `Log(R, t, s) = [ω; W(ω, σ)⁻¹ t; ln s]`, `ω = Log(R)`, with the closed-form
//!   inverse `W⁻¹ = (1/A) I - (B/Δ) Ω + ((B² - C D)/(A Δ)) Ω²`, where
//!   `D = A - θ² C` and `Δ = D² + θ² B²` (from `Ω³ = -θ² Ω`). `W` is
//!   invertible except at `σ = 0, θ = 2πk`, `k ≠ 0`.
//! * Adjoint (`S Exp(ξ) S⁻¹ = Exp(Ad_S ξ)`):
//!   `Ad_S = [[R, 0, 0], [t^ R, s R, -t], [0, 0, 1]]`.
//! * Lie-algebra adjoint: `ad_ξ = [[ω^, 0, 0], [v^, ω^ + σ I, -v], [0, 0, 0]]`.
//! * Jacobians, computed numerically from their defining power series in the
//!   7x7 matrix `ad_ξ` (no closed form is implemented for Sim(3)):
//!   `Jr(ξ) = Σₖ (-ad_ξ)ᵏ/(k+1)!`, `Jl(ξ) = Σₖ (ad_ξ)ᵏ/(k+1)!`, summed until a
//!   term is below `1e-16` relative to the sum for two consecutive terms
//!   (at most 60 terms, accurate for `|ω|, |σ|` up to about `2π`; the
//!   translation part of `ad_ξ` is nilpotent and does not slow convergence).
//!   The inverses `Jr⁻¹`, `Jl⁻¹` are obtained by 7x7 LU inversion of these
//!   (a matrix of NaN if LU reports an exactly singular matrix).

use super::coeffs;
use super::so3::{hat, SO3};
use nalgebra::{Matrix3, Matrix4, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};
use std::ops::Mul;

/// 7-vector of Sim(3) tangent coordinates `[ω; v; σ]`.
type Vector7 = SVector<f64, 7>;
/// 7x7 matrix on the Sim(3) tangent space.
type Matrix7 = SMatrix<f64, 7, 7>;

/// A similarity transformation `p ↦ s R p + t`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sim3 {
    /// Rotation part `R`.
    pub rotation: SO3,
    /// Translation part `t`.
    pub translation: Vector3<f64>,
    /// Scale `s > 0`.
    pub scale: f64,
}

/// Splits `ξ = [ω; v; σ]`.
fn split(xi: &Vector7) -> (Vector3<f64>, Vector3<f64>, f64) {
    (xi.fixed_rows::<3>(0).into_owned(), xi.fixed_rows::<3>(3).into_owned(), xi[6])
}

/// Coefficients `(A, B, C)` of `W(ω, σ) = A I + B Ω + C Ω²` as functions of
/// `θ = |ω|` and `σ`.
fn w_coeffs(theta: f64, sigma: f64) -> (f64, f64, f64) {
    let t2 = theta * theta;
    let r2 = t2 + sigma * sigma;
    if r2 < coeffs::SERIES_T2 {
        // Double series (|σ|, θ < 1/2): A = Σ σʲ/j! · 1/(j+1), and B, C as in
        // the module documentation; all terms are < 1 in magnitude.
        let mut a = 0.0;
        let mut b = 0.0;
        let mut c = 0.0;
        // pj = σʲ/j!
        let mut pj = 1.0;
        for j in 0..40u32 {
            let jf = f64::from(j);
            a += pj / (jf + 1.0);
            // qk = (-1)ᵏ θ²ᵏ/(2k+1)!, rk = (-1)ᵏ θ²ᵏ/(2k+2)!
            let mut qk = 1.0;
            let mut rk = 0.5;
            for k in 0..20u32 {
                let kf = f64::from(k);
                b += pj * qk / (jf + 2.0 * kf + 2.0);
                c += pj * rk / (jf + 2.0 * kf + 3.0);
                qk *= -t2 / ((2.0 * kf + 2.0) * (2.0 * kf + 3.0));
                rk *= -t2 / ((2.0 * kf + 3.0) * (2.0 * kf + 4.0));
                if qk.abs() < 1e-20 {
                    break;
                }
            }
            pj *= sigma / (jf + 1.0);
            if pj.abs() < 1e-20 {
                break;
            }
        }
        return (a, b, c);
    }
    let sinc = coeffs::sinc(theta);
    let g = coeffs::one_minus_cos_over_t2(theta);
    if sigma.abs() < 1e-150 {
        // σ = 0 (to far below one ulp of every coefficient): the SE(3) values.
        return (1.0, g, coeffs::t_minus_sin_over_t3(theta));
    }
    let s = sigma.exp();
    let em1 = sigma.exp_m1();
    let a = em1 / sigma;
    let b = (sigma * s * sinc - em1 + s * t2 * g) / r2;
    let c = (s * sigma * sigma * g + em1 - sigma * s * sinc) / (sigma * r2);
    (a, b, c)
}

/// `W(ω, σ) = A I + B ω^ + C ω^²`.
fn w_matrix(w: &Vector3<f64>, sigma: f64) -> Matrix3<f64> {
    let (a, b, c) = w_coeffs(w.norm(), sigma);
    let o = hat(w);
    Matrix3::identity() * a + o * b + o * o * c
}

/// Closed-form `W(ω, σ)⁻¹ = (1/A) I - (B/Δ) Ω + ((B² - C D)/(A Δ)) Ω²`.
fn w_matrix_inv(w: &Vector3<f64>, sigma: f64) -> Matrix3<f64> {
    let theta = w.norm();
    let t2 = theta * theta;
    let (a, b, c) = w_coeffs(theta, sigma);
    let d = a - t2 * c;
    let delta = d * d + t2 * b * b;
    let o = hat(w);
    Matrix3::identity() * (1.0 / a) - o * (b / delta) + o * o * ((b * b - c * d) / (a * delta))
}

/// Power series `Σₖ Mᵏ/(k+1)!`, see the module documentation.
fn phi_series(m: &Matrix7) -> Matrix7 {
    let mut sum = Matrix7::identity();
    let mut term = Matrix7::identity();
    let mut small = 0;
    for k in 1..=60u32 {
        term = term * m / f64::from(k + 1);
        sum += term;
        if term.norm() <= 1e-16 * sum.norm() {
            small += 1;
            if small == 2 {
                break;
            }
        } else {
            small = 0;
        }
    }
    sum
}

/// 7x7 LU inverse, or a matrix of NaN if exactly singular.
fn inverse7(m: &Matrix7) -> Matrix7 {
    m.lu().try_inverse().unwrap_or_else(|| Matrix7::from_element(f64::NAN))
}

impl Sim3 {
    /// Builds a similarity from rotation, translation and scale (`scale > 0`
    /// is a precondition, checked in debug builds).
    pub fn new(rotation: SO3, translation: Vector3<f64>, scale: f64) -> Self {
        debug_assert!(scale > 0.0, "Sim3 scale must be positive, got {scale}");
        Self { rotation, translation, scale }
    }

    /// The identity similarity.
    pub fn identity() -> Self {
        Self::new(SO3::identity(), Vector3::zeros(), 1.0)
    }

    /// The 4x4 matrix `ξ^ = [[ω^ + σ I, v], [0, 0]]` of `[ω; v; σ]`.
    pub fn hat(xi: &SVector<f64, 7>) -> Matrix4<f64> {
        let (w, v, sigma) = split(xi);
        let mut m = Matrix4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(hat(&w) + Matrix3::identity() * sigma));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&v);
        m
    }

    /// Lie-algebra adjoint `ad_ξ = [[ω^, 0, 0], [v^, ω^ + σ I, -v], [0, 0, 0]]`.
    pub fn ad(xi: &SVector<f64, 7>) -> SMatrix<f64, 7, 7> {
        let (w, v, sigma) = split(xi);
        let wh = hat(&w);
        let mut m = Matrix7::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&wh);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&hat(&v));
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(wh + Matrix3::identity() * sigma));
        m.fixed_view_mut::<3, 1>(3, 6).copy_from(&-v);
        m
    }

    /// Exponential map `Exp([ω; v; σ]) = (Exp(ω), W(ω, σ) v, e^σ)`.
    pub fn exp(xi: &SVector<f64, 7>) -> Self {
        let (w, v, sigma) = split(xi);
        Self::new(SO3::exp(&w), w_matrix(&w, sigma) * v, sigma.exp())
    }

    /// Logarithm map `[ω; W(ω, σ)⁻¹ t; ln s]`, `|ω| ∈ [0, π]`.
    pub fn log(&self) -> SVector<f64, 7> {
        let w = self.rotation.log();
        let sigma = self.scale.ln();
        let v = w_matrix_inv(&w, sigma) * self.translation;
        SVector::<f64, 7>::from_column_slice(&[w.x, w.y, w.z, v.x, v.y, v.z, sigma])
    }

    /// Composition `self · other`: `(R₁R₂, s₁R₁t₂ + t₁, s₁s₂)`.
    pub fn compose(&self, other: &Self) -> Self {
        Self::new(
            self.rotation.compose(&other.rotation),
            self.rotation.act(&other.translation) * self.scale + self.translation,
            self.scale * other.scale,
        )
    }

    /// Inverse `(Rᵀ, -Rᵀ t / s, 1/s)`.
    pub fn inverse(&self) -> Self {
        let r_inv = self.rotation.inverse();
        let inv_s = 1.0 / self.scale;
        Self::new(r_inv, -r_inv.act(&self.translation) * inv_s, inv_s)
    }

    /// Transforms a point: `s R p + t`.
    pub fn act(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.act(p) * self.scale + self.translation
    }

    /// Relative similarity `self⁻¹ · other`.
    pub fn between(&self, other: &Self) -> Self {
        self.inverse().compose(other)
    }

    /// Homogeneous 4x4 matrix `[[s R, t], [0, 1]]`.
    pub fn matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(self.rotation.matrix() * self.scale));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// Adjoint `Ad_S = [[R, 0, 0], [t^ R, s R, -t], [0, 0, 1]]` in
    /// `[ω; v; σ]` order, so that `S Exp(ξ) S⁻¹ = Exp(Ad_S ξ)`.
    pub fn adjoint(&self) -> SMatrix<f64, 7, 7> {
        let r = self.rotation.matrix();
        let mut m = Matrix7::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&(hat(&self.translation) * r));
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&(r * self.scale));
        m.fixed_view_mut::<3, 1>(3, 6).copy_from(&-self.translation);
        m[(6, 6)] = 1.0;
        m
    }

    /// Right Jacobian `Jr(ξ) = Σₖ (-ad_ξ)ᵏ/(k+1)!` (power series), so that
    /// `Exp(ξ + δ) ≈ Exp(ξ) Exp(Jr(ξ) δ)`.
    pub fn right_jacobian(xi: &SVector<f64, 7>) -> SMatrix<f64, 7, 7> {
        phi_series(&-Self::ad(xi))
    }

    /// Inverse right Jacobian, by 7x7 LU inversion of [`Sim3::right_jacobian`].
    pub fn right_jacobian_inv(xi: &SVector<f64, 7>) -> SMatrix<f64, 7, 7> {
        inverse7(&Self::right_jacobian(xi))
    }

    /// Left Jacobian `Jl(ξ) = Σₖ (ad_ξ)ᵏ/(k+1)! = Jr(-ξ)` (power series), so
    /// that `Exp(ξ + δ) ≈ Exp(Jl(ξ) δ) Exp(ξ)`.
    pub fn left_jacobian(xi: &SVector<f64, 7>) -> SMatrix<f64, 7, 7> {
        phi_series(&Self::ad(xi))
    }

    /// Inverse left Jacobian, by 7x7 LU inversion of [`Sim3::left_jacobian`].
    pub fn left_jacobian_inv(xi: &SVector<f64, 7>) -> SMatrix<f64, 7, 7> {
        inverse7(&Self::left_jacobian(xi))
    }
}

impl Mul for Sim3 {
    type Output = Sim3;
    /// Composition, see [`Sim3::compose`].
    fn mul(self, rhs: Sim3) -> Sim3 {
        self.compose(&rhs)
    }
}

impl Mul<Vector3<f64>> for Sim3 {
    type Output = Vector3<f64>;
    /// Transforms a point, see [`Sim3::act`].
    fn mul(self, rhs: Vector3<f64>) -> Vector3<f64> {
        self.act(&rhs)
    }
}
