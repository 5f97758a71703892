//! Robust kernels and the Triggs correction (as Ceres's `LossFunction` and `Corrector`).
//!
//! A kernel `ρ(s)` acts on the squared norm `s = ‖r‖²` of a whitened residual; the cost of the
//! factor is `0.5 ρ(s)`. With scale `a` (in whitened units, i.e. standard deviations):
//!
//! | kernel | ρ(s) | ρ'(s) |
//! |---|---|---|
//! | Huber | `s` if `s ≤ a²`, else `2a√s − a²` | `1`, else `a/√s` |
//! | Cauchy | `a² ln(1 + s/a²)` | `1 / (1 + s/a²)` |
//! | Tukey | `a²/3 (1 − (1 − s/a²)³)` if `s ≤ a²`, else `a²/3` | `(1 − s/a²)²`, else `0` |
//! | Geman-McClure | `a² s / (a² + s)` | `a⁴ / (a² + s)²` |
//!
//! Gauss-Newton on `0.5 Σ ρ(‖r_i‖²)` is done by rescaling each residual and Jacobian so that the
//! ordinary normal equations of the corrected pair equal the second-order expansion of `ρ`
//! (Triggs et al., "Bundle adjustment — a modern synthesis", sec. 4.3; Ceres `corrector.cc`):
//!
//! ```text
//! if s = 0 or ρ'' ≤ 0:  r̃ = √ρ' r,                  J̃ = √ρ' J
//! else:                 α = 1 − √(1 + 2 s ρ''/ρ')
//!                       r̃ = √ρ' / (1 − α) r,        J̃ = √ρ' (I − α r rᵀ / s) J
//! ```
//!
//! (For the kernels above ρ'' ≤ 0, so the first branch applies: iteratively reweighted least
//! squares with weight ρ'. The general branch is kept for user kernels with ρ'' > 0.)

use nalgebra::DMatrixViewMut;
use serde::{Deserialize, Serialize};

/// A robust loss applied to a factor's squared whitened residual.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "scale", rename_all = "snake_case")]
pub enum RobustKernel {
    /// Huber: quadratic inside `a`, linear outside.
    Huber(f64),
    /// Cauchy (Lorentzian).
    Cauchy(f64),
    /// Tukey's biweight: residuals beyond `a` have no influence.
    Tukey(f64),
    /// Geman-McClure.
    GemanMcClure(f64),
}

impl RobustKernel {
    /// The kernel's scale `a`.
    pub fn scale(&self) -> f64 {
        match *self {
            RobustKernel::Huber(a)
            | RobustKernel::Cauchy(a)
            | RobustKernel::Tukey(a)
            | RobustKernel::GemanMcClure(a) => a,
        }
    }

    /// `[ρ(s), ρ'(s), ρ''(s)]`.
    pub fn evaluate(&self, s: f64) -> [f64; 3] {
        match *self {
            RobustKernel::Huber(a) => {
                let a2 = a * a;
                if s <= a2 {
                    [s, 1.0, 0.0]
                } else {
                    let r = s.sqrt();
                    let d1 = a / r;
                    [2.0 * a * r - a2, d1, -d1 / (2.0 * s)]
                }
            }
            RobustKernel::Cauchy(a) => {
                let a2 = a * a;
                let sum = 1.0 + s / a2;
                let inv = 1.0 / sum;
                [a2 * (s / a2).ln_1p(), inv, -inv * inv / a2]
            }
            RobustKernel::Tukey(a) => {
                let a2 = a * a;
                if s <= a2 {
                    let v = 1.0 - s / a2;
                    // a²/3 (1 − v³) = s/3 (1 + v + v²), without cancellation near s = 0.
                    [s / 3.0 * (1.0 + v + v * v), v * v, -2.0 * v / a2]
                } else {
                    [a2 / 3.0, 0.0, 0.0]
                }
            }
            RobustKernel::GemanMcClure(a) => {
                let a2 = a * a;
                let d = a2 + s;
                [a2 * s / d, a2 * a2 / (d * d), -2.0 * a2 * a2 / (d * d * d)]
            }
        }
    }

    /// The weight `ρ'(s)` a residual of squared norm `s` gets (1 = inlier, 0 = ignored).
    pub fn weight(&self, s: f64) -> f64 {
        self.evaluate(s)[1]
    }

    /// Applies the Triggs correction to a whitened residual and (optionally) its Jacobian, in
    /// place. Returns `ρ(s)`, the robust squared norm (the factor's cost is half of it).
    pub fn correct(&self, residual: &mut [f64], jacobian: Option<DMatrixViewMut<'_, f64>>) -> f64 {
        let s: f64 = residual.iter().map(|x| x * x).sum();
        let rho = self.evaluate(s);
        let sqrt_rho1 = rho[1].max(0.0).sqrt();
        let (residual_scaling, alpha_sq_norm) = if s == 0.0 || rho[2] <= 0.0 || rho[1] <= 0.0 {
            (sqrt_rho1, 0.0)
        } else {
            let d = 1.0 + 2.0 * s * rho[2] / rho[1];
            let alpha = 1.0 - d.sqrt();
            (sqrt_rho1 / (1.0 - alpha), alpha / s)
        };
        if let Some(mut jac) = jacobian {
            if alpha_sq_norm == 0.0 {
                jac.scale_mut(sqrt_rho1);
            } else {
                for c in 0..jac.ncols() {
                    let mut col = jac.column_mut(c);
                    let dot: f64 = col.iter().zip(residual.iter()).map(|(a, b)| a * b).sum();
                    for (j, r) in col.iter_mut().zip(residual.iter()) {
                        *j = sqrt_rho1 * (*j - alpha_sq_norm * r * dot);
                    }
                }
            }
        }
        residual.iter_mut().for_each(|x| *x *= residual_scaling);
        rho[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KERNELS: [RobustKernel; 4] = [
        RobustKernel::Huber(1.3),
        RobustKernel::Cauchy(0.7),
        RobustKernel::Tukey(2.0),
        RobustKernel::GemanMcClure(1.1),
    ];

    #[test]
    fn derivatives_match_central_differences() {
        for k in KERNELS {
            for &s in &[0.01, 0.3, 1.0, 1.5, 3.0, 10.0] {
                let h = 1e-6;
                let [_, d1, d2] = k.evaluate(s);
                let num1 = (k.evaluate(s + h)[0] - k.evaluate(s - h)[0]) / (2.0 * h);
                let num2 = (k.evaluate(s + h)[1] - k.evaluate(s - h)[1]) / (2.0 * h);
                assert!((d1 - num1).abs() < 1e-6, "{k:?} rho' at {s}: {d1} vs {num1}");
                assert!((d2 - num2).abs() < 1e-5, "{k:?} rho'' at {s}: {d2} vs {num2}");
            }
            // Quadratic near zero: rho(s) ≈ s.
            let [r0, d0, _] = k.evaluate(1e-12);
            assert!((r0 - 1e-12).abs() < 1e-20 && (d0 - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn correction_reweights_residual_and_jacobian() {
        let k = RobustKernel::Huber(1.0);
        let mut r = [3.0, 4.0]; // s = 25, rho' = 1/5
        let mut j = nalgebra::DMatrix::from_row_slice(2, 1, &[1.0, 2.0]);
        let rho = k.correct(&mut r, Some(j.as_view_mut()));
        assert!((rho - (2.0 * 5.0 - 1.0)).abs() < 1e-12);
        let w = (0.2f64).sqrt();
        assert!((r[0] - 3.0 * w).abs() < 1e-12 && (r[1] - 4.0 * w).abs() < 1e-12);
        assert!((j[(0, 0)] - w).abs() < 1e-12 && (j[(1, 0)] - 2.0 * w).abs() < 1e-12);
    }

    #[test]
    fn serialization_round_trip() {
        for k in KERNELS {
            let s = serde_json::to_string(&k).unwrap();
            assert_eq!(serde_json::from_str::<RobustKernel>(&s).unwrap(), k);
        }
    }
}
