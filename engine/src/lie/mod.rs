//! Matrix Lie groups used as optimization manifolds: [`SO3`], [`SE3`],
//! [`Sim3`] and [`SE2`].
//!
//! # Conventions (shared by every group)
//!
//! * Hamilton quaternions for rotations (`ijk = -1`).
//! * Tangent vectors are ordered **rotation first**, as in GTSAM:
//!   SO(3) `ω`, SE(3) `[ω; v]`, Sim(3) `[ω; v; σ]` (scale `s = e^σ`),
//!   SE(2) `[ω; vx; vy]`.
//! * `Exp` / `Log` are the group exponential and logarithm (the matrix
//!   exponential of the hat matrix `ξ^`, not a "rotation + translation"
//!   retraction); `Log` returns rotation angles in `[0, π]`.
//! * Right perturbation: `X ⊕ δ = X · Exp(δ)`, `Y ⊖ X = Log(X⁻¹ Y)`.
//! * `T_a_b` maps points of frame `b` into frame `a`; `T_a_c = T_a_b · T_b_c`.
//! * Adjoint: `X · Exp(ξ) · X⁻¹ = Exp(Ad_X ξ)`.
//! * Right Jacobian: `Exp(ξ + δ) ≈ Exp(ξ) · Exp(Jr(ξ) δ)`, i.e.
//!   `Jr(ξ) = ∂/∂δ Log(Exp(ξ)⁻¹ Exp(ξ + δ))|₀ = Σₖ (-ad_ξ)ᵏ/(k+1)!`.
//! * Left Jacobian: `Exp(ξ + δ) ≈ Exp(Jl(ξ) δ) · Exp(ξ)`, i.e.
//!   `Jl(ξ) = ∂/∂δ Log(Exp(ξ + δ) Exp(ξ)⁻¹)|₀ = Σₖ (ad_ξ)ᵏ/(k+1)!`;
//!   `Jr(ξ) = Jl(-ξ)` and `Jl(ξ) = Ad_{Exp ξ} Jr(ξ)`.
//!
//! All formulas are closed form (except the Sim(3) Jacobians, see
//! [`sim3`]) and carry Taylor branches near zero angle; logarithms are robust
//! at rotation angle `π`. The formulas of each group are stated in its module.

mod coeffs;
pub mod se2;
pub mod se3;
pub mod sim3;
pub mod so3;

pub use se2::SE2;
pub use se3::SE3;
pub use sim3::Sim3;
pub use so3::{hat, vee, SO3};
