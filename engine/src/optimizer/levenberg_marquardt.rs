//! Levenberg-Marquardt with Nielsen's damping update (as Ceres's trust-region LM).
//!
//! Step: `(H + μ D) δ = −g`, `D = clamp(diag H, min_diagonal, 1e32)` (scale invariant damping).
//! Gain ratio `ϱ = (F(x) − F(x ⊕ δ)) / (L(0) − L(δ))` with the model decrease
//! `L(0) − L(δ) = −gᵀδ − ½ δᵀHδ = ½ δᵀ(μ D δ − g)`.
//! Accept if `ϱ > 0` and the cost is finite: `μ ← μ · max(1/3, 1 − (2ϱ − 1)³)`, `ν ← 2`;
//! otherwise (or when `H + μD` is not positive definite) `μ ← μ ν`, `ν ← 2ν` and try again
//! without relinearizing. A trial point where a residual or a Jacobian is not finite (or a step
//! that is not finite) is rejected in the same way: the run goes on from the last good point
//! with more damping. If `H + μD` cannot be factorized up to `max_damping`, the run ends with
//! [`Termination::DampingLimit`] and the variables of the failing column in
//! [`super::Summary::singular_variables`]. Stops as described in [`super`].

use super::{dot, max_abs, norm, Optimizer, Termination};
use crate::error::EngineError;

pub(super) fn run(opt: &mut Optimizer<'_>, initial_cost: f64) -> Result<(Termination, f64), EngineError> {
    let n = opt.structure.n;
    let mut cost = initial_cost;
    let mut mu = opt.options.initial_damping;
    let mut nu = 2.0;
    let mut delta = vec![0.0; n];
    let mut damp = vec![0.0; n];
    if cost <= opt.options.absolute_cost_tolerance {
        return Ok((Termination::CostTolerance, cost));
    }
    loop {
        if opt.summary.iterations >= opt.options.max_iterations {
            return Ok((Termination::MaxIterations, cost));
        }
        if opt.interrupted() {
            return Ok((Termination::Interrupted, cost));
        }
        if max_abs(&opt.lin.gradient) < opt.options.gradient_tolerance {
            return Ok((Termination::GradientTolerance, cost));
        }
        let mut tries = 0;
        let mut failed_column: Option<usize> = None;
        loop {
            tries += 1;
            if mu > opt.options.max_damping {
                if let Some(c) = failed_column {
                    opt.record_singular(c);
                }
                return Ok((Termination::DampingLimit, cost));
            }
            if let Err(c) = opt.factorize_damped(mu) {
                failed_column = Some(c);
                mu *= nu;
                nu *= 2.0;
                continue;
            }
            failed_column = None;
            opt.solve_step(&mut delta);
            let step = norm(&delta);
            if step <= opt.options.step_tolerance * (1.0 + opt.parameter_norm()) {
                return Ok((Termination::StepTolerance, cost));
            }
            for (d, x) in damp.iter_mut().zip(opt.lin.damping_diagonal(opt.options.min_diagonal)) {
                *d = x;
            }
            let d_delta: f64 = delta.iter().zip(&damp).map(|(x, d)| d * x * x).sum();
            let predicted = 0.5 * (mu * d_delta - dot(&opt.lin.gradient, &delta));
            let new_cost = opt.cost_at_step(&delta);
            let ratio = (cost - new_cost) / predicted;
            if new_cost.is_finite() && predicted > 0.0 && ratio > 0.0 {
                let decrease = (cost - new_cost) / cost.max(f64::MIN_POSITIVE);
                let stop = if new_cost <= opt.options.absolute_cost_tolerance {
                    Some(Termination::CostTolerance)
                } else if decrease < opt.options.function_tolerance {
                    Some(Termination::FunctionTolerance)
                } else {
                    None
                };
                let next_cost = match stop {
                    Some(_) => {
                        opt.accept_candidate();
                        new_cost
                    }
                    None => match opt.accept_candidate_and_linearize() {
                        Some(c) => c,
                        None => {
                            // Not finite there: rejected, as a step that raised the cost.
                            mu *= nu;
                            nu *= 2.0;
                            continue;
                        }
                    },
                };
                mu *= opt.options.min_damping_decrease.max(1.0 - (2.0 * ratio - 1.0).powi(3));
                mu = mu.max(1e-16);
                nu = 2.0;
                opt.record(new_cost, mu, step, tries);
                if let Some(t) = stop {
                    return Ok((t, new_cost));
                }
                cost = next_cost;
                break;
            }
            mu *= nu;
            nu *= 2.0;
        }
    }
}
