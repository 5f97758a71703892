//! Scalar coefficient functions shared by the Lie groups, evaluated so that
//! they are accurate to a few ulps for every angle.
//!
//! All functions below are even functions of `θ` except
//! [`one_minus_cos_over_t`], which is odd. They are written in terms of `θ`
//! (any sign) and never divide by zero.
//!
//! | function | value | series at 0 |
//! | --- | --- | --- |
//! | [`sinc`] | `sin θ / θ` | `1 - θ²/6 + θ⁴/120 - …` |
//! | [`one_minus_cos_over_t2`] | `(1 - cos θ)/θ²` | `1/2 - θ²/24 + …` |
//! | [`one_minus_cos_over_t`] | `(1 - cos θ)/θ` | `θ/2 - θ³/24 + …` |
//! | [`t_minus_sin_over_t3`] | `(θ - sin θ)/θ³` | `Σ (-1)ⁿ θ²ⁿ/(2n+3)!` |
//! | [`se3_q_c`] | `(θ² + 2cos θ - 2)/(2θ⁴)` | `Σ (-1)ⁿ θ²ⁿ/(2n+4)!` |
//! | [`se3_q_d`] | `(2θ - 3 sin θ + θ cos θ)/(2θ⁵)` | `Σ (-1)ⁿ (n+1) θ²ⁿ/(2n+5)!` |
//! | [`half_cot`] | `(θ/2) cot(θ/2)` | `1 - θ²/12 - θ⁴/720 - …` |
//! | [`jr_inv_coeff`] | `1/θ² - (1 + cos θ)/(2θ sin θ)` | `1/12 + θ²/720 + …` |
//!
//! Cancellation-free rewrites are used wherever possible:
//! `(1 - cos θ)/θ² = ½ sinc²(θ/2)` (no subtraction at all), and
//! `(θ/2)cot(θ/2) = sinc θ / sinc²(θ/2)`. The quantities that do suffer from
//! cancellation (`(θ - sin θ)/θ³`, the `Q` coefficients, the `Jr⁻¹`
//! coefficient) are rewritten as differences of the accurate functions above,
//! whose relative error grows like `ε/θ²` (`ε` = machine epsilon); for
//! `θ² < 0.25` they switch to their (rapidly converging, factorial) Taylor
//! series, so the worst relative error anywhere is about `60 ε / 0.25 ≈ 5e-14`
//! and the two branches agree at the switch to that accuracy.

/// Below this value of `θ²` the cancellation-prone coefficients are evaluated
/// by their Taylor series (10 terms, truncation error < 1e-20 at the switch).
pub(crate) const SERIES_T2: f64 = 0.25;

/// Number of terms of the alternating factorial series.
const SERIES_TERMS: u32 = 10;

/// Evaluates `Σ_{n=0}^{N-1} (-1)ⁿ w(n) t2ⁿ / (2n+k)!`.
fn alt_factorial_series(t2: f64, k: u32, w: impl Fn(u32) -> f64) -> f64 {
    let mut inv_fact = 1.0;
    for i in 2..=k {
        inv_fact /= f64::from(i);
    }
    let mut pow = 1.0;
    let mut sum = 0.0;
    for n in 0..SERIES_TERMS {
        sum += w(n) * pow * inv_fact;
        pow *= -t2;
        let m = 2 * n + k;
        inv_fact /= f64::from((m + 1) * (m + 2));
    }
    sum
}

/// `sin θ / θ`, with the limit 1 at `θ = 0`.
pub(crate) fn sinc(theta: f64) -> f64 {
    let t2 = theta * theta;
    if t2 < 1e-8 {
        // Next term θ⁶/5040 < 2e-28.
        1.0 - t2 / 6.0 * (1.0 - t2 / 20.0)
    } else {
        theta.sin() / theta
    }
}

/// `(1 - cos θ)/θ² = ½ sinc²(θ/2)`, with the limit ½ at `θ = 0`.
pub(crate) fn one_minus_cos_over_t2(theta: f64) -> f64 {
    let s = sinc(0.5 * theta);
    0.5 * s * s
}

/// `(1 - cos θ)/θ`, an odd function with value 0 at `θ = 0`.
pub(crate) fn one_minus_cos_over_t(theta: f64) -> f64 {
    theta * one_minus_cos_over_t2(theta)
}

/// `(θ - sin θ)/θ³`, with the limit 1/6 at `θ = 0`.
pub(crate) fn t_minus_sin_over_t3(theta: f64) -> f64 {
    let t2 = theta * theta;
    if t2 < SERIES_T2 {
        alt_factorial_series(t2, 3, |_| 1.0)
    } else {
        (1.0 - sinc(theta)) / t2
    }
}

/// `(θ² + 2cos θ - 2)/(2θ⁴) = (½ - (1 - cos θ)/θ²)/θ²`, limit 1/24 at 0.
///
/// Third coefficient of Barfoot's `Q(ρ, θ)` block.
pub(crate) fn se3_q_c(theta: f64) -> f64 {
    let t2 = theta * theta;
    if t2 < SERIES_T2 {
        alt_factorial_series(t2, 4, |_| 1.0)
    } else {
        (0.5 - one_minus_cos_over_t2(theta)) / t2
    }
}

/// `(2θ - 3 sin θ + θ cos θ)/(2θ⁵) = (3(θ - sin θ)/θ³ - (1 - cos θ)/θ²)/(2θ²)`,
/// limit 1/120 at 0.
///
/// Fourth coefficient of Barfoot's `Q(ρ, θ)` block.
pub(crate) fn se3_q_d(theta: f64) -> f64 {
    let t2 = theta * theta;
    if t2 < SERIES_T2 {
        alt_factorial_series(t2, 5, |n| f64::from(n + 1))
    } else {
        (3.0 * t_minus_sin_over_t3(theta) - one_minus_cos_over_t2(theta)) / (2.0 * t2)
    }
}

/// `(θ/2) cot(θ/2) = sinc θ / sinc²(θ/2)`, limit 1 at 0, value 0 at `θ = ±π`,
/// singular at `θ = ±2π`.
pub(crate) fn half_cot(theta: f64) -> f64 {
    let s = sinc(0.5 * theta);
    sinc(theta) / (s * s)
}

/// `1/θ² - (1 + cos θ)/(2θ sin θ) = (1 - (θ/2)cot(θ/2))/θ²`, the `W²`
/// coefficient of the inverse SO(3) Jacobians. Limit 1/12 at 0, value `1/π²`
/// at `θ = π`, singular at `θ = 2π`.
///
/// For small `θ` it is evaluated as `p/(2g)` with
/// `p = (2g - sinc θ)/θ² = Σ (-1)ⁿ 2(n+1) θ²ⁿ/(2n+4)!` and
/// `g = (1 - cos θ)/θ²`.
pub(crate) fn jr_inv_coeff(theta: f64) -> f64 {
    let t2 = theta * theta;
    if t2 < SERIES_T2 {
        let p = alt_factorial_series(t2, 4, |n| 2.0 * f64::from(n + 1));
        p / (2.0 * one_minus_cos_over_t2(theta))
    } else {
        (1.0 - half_cot(theta)) / t2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The two branches of every switched coefficient agree at the switch.
    #[test]
    fn branches_agree_at_switch() {
        let t = SERIES_T2.sqrt();
        let lo = t * (1.0 - 1e-12);
        let hi = t * (1.0 + 1e-12);
        for f in [t_minus_sin_over_t3, se3_q_c, se3_q_d, jr_inv_coeff] {
            let (a, b) = (f(lo), f(hi));
            assert!((a - b).abs() <= 1e-12 * a.abs(), "{a} vs {b}");
        }
    }

    #[test]
    fn closed_forms_at_moderate_angle() {
        let t: f64 = 0.3;
        let (s, c) = t.sin_cos();
        let cases = [
            (t_minus_sin_over_t3(t), (t - s) / t.powi(3)),
            (se3_q_c(t), (t * t + 2.0 * c - 2.0) / (2.0 * t.powi(4))),
            (se3_q_d(t), (2.0 * t - 3.0 * s + t * c) / (2.0 * t.powi(5))),
            (jr_inv_coeff(t), 1.0 / (t * t) - (1.0 + c) / (2.0 * t * s)),
            (half_cot(t), 0.5 * t / (0.5 * t).tan()),
            (one_minus_cos_over_t2(t), (1.0 - c) / (t * t)),
        ];
        for (a, b) in cases {
            assert!((a - b).abs() <= 1e-11 * b.abs(), "{a} vs {b}");
        }
    }
}
