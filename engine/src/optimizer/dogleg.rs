//! Powell's dogleg trust region.
//!
//! With the Gauss-Newton step `δ_gn = −H⁻¹ g` and the Cauchy point `δ_sd = −α g`,
//! `α = gᵀg / gᵀHg`, the step inside radius `Δ` is `δ_gn` if `‖δ_gn‖ ≤ Δ`, else `−Δ g/‖g‖` if
//! `‖δ_sd‖ ≥ Δ`, else `δ_sd + β (δ_gn − δ_sd)` with `β ∈ [0,1]` so that `‖δ‖ = Δ`. Gain ratio
//! `ϱ = (F(x) − F(x ⊕ δ)) / (−gᵀδ − ½ δᵀHδ)`; `ϱ > 0.75` grows `Δ` to `max(Δ, 3‖δ‖)`,
//! `ϱ < 0.25` halves it; the step is accepted when `ϱ > 0`. If `H` is singular, the
//! Gauss-Newton step is computed with the smallest damping `μ D` (`μ = 1e-12, 1e-10, ...`)
//! that makes it positive definite. The run stops with [`Termination::DampingLimit`] when
//! `Δ` collapses below `1e-12 (1 + ‖x‖)`. A trial point where a residual or Jacobian is not
//! finite is rejected (and `Δ` halved) like a step that raised the cost.

use super::{dot, max_abs, norm, Optimizer, Termination};
use crate::error::EngineError;

pub(super) fn run(opt: &mut Optimizer<'_>, initial_cost: f64) -> Result<(Termination, f64), EngineError> {
    let n = opt.structure.n;
    let mut cost = initial_cost;
    let mut radius = opt.options.initial_trust_radius;
    let mut gn = vec![0.0; n];
    let mut hg = vec![0.0; n];
    let mut hd = vec![0.0; n];
    let mut step = vec![0.0; n];
    let mut g = vec![0.0; n];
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
        // Gauss-Newton step (minimally regularized if needed).
        let mut mu = 0.0;
        while let Err(c) = opt.factorize_damped(mu) {
            mu = if mu == 0.0 { 1e-12 } else { mu * 100.0 };
            if mu > opt.options.max_damping {
                opt.record_singular(c);
                return Ok((Termination::SingularSystem, cost));
            }
        }
        opt.solve_step(&mut gn);
        g.copy_from_slice(&opt.lin.gradient);
        opt.lin.hessian_times(&opt.structure, &g, &mut hg);
        let gg = dot(&g, &g);
        let ghg = dot(&g, &hg);
        let alpha = if ghg > 0.0 { gg / ghg } else { 0.0 };
        let gn_norm = norm(&gn);
        let g_norm = gg.sqrt();
        let sd_norm = alpha * g_norm;
        let mut tries = 0;
        loop {
            tries += 1;
            if gn_norm <= radius {
                step.copy_from_slice(&gn);
            } else if sd_norm >= radius || alpha == 0.0 {
                let s = radius / g_norm;
                step.iter_mut().zip(&g).for_each(|(d, gi)| *d = -s * gi);
            } else {
                // δ = a + β (b − a), a = −α g, b = δ_gn, ‖δ‖ = Δ.
                let mut ab = 0.0;
                let mut bb = 0.0;
                for (gi, bi) in g.iter().zip(&gn) {
                    let a = -alpha * gi;
                    let d = bi - a;
                    ab += a * d;
                    bb += d * d;
                }
                let aa = sd_norm * sd_norm;
                let disc = (ab * ab + bb * (radius * radius - aa)).max(0.0);
                let beta = (-ab + disc.sqrt()) / bb;
                for ((d, gi), bi) in step.iter_mut().zip(&g).zip(&gn) {
                    let a = -alpha * gi;
                    *d = a + beta * (bi - a);
                }
            }
            let step_norm = norm(&step);
            let xnorm = opt.parameter_norm();
            if step_norm <= opt.options.step_tolerance * (1.0 + xnorm) {
                return Ok((Termination::StepTolerance, cost));
            }
            opt.lin.hessian_times(&opt.structure, &step, &mut hd);
            let predicted = -dot(&g, &step) - 0.5 * dot(&step, &hd);
            let new_cost = opt.cost_at_step(&step);
            let ratio = (cost - new_cost) / predicted;
            if ratio > 0.75 {
                radius = radius.max(3.0 * step_norm);
            } else if ratio < 0.25 || !new_cost.is_finite() {
                radius = 0.5 * radius.min(step_norm);
            }
            if new_cost.is_finite() && predicted > 0.0 && ratio > 0.0 {
                let decrease = (cost - new_cost) / cost.max(f64::MIN_POSITIVE);
                let stop = if new_cost <= opt.options.absolute_cost_tolerance {
                    Some(Termination::CostTolerance)
                } else if decrease < opt.options.function_tolerance {
                    Some(Termination::FunctionTolerance)
                } else {
                    None
                };
                if let Some(t) = stop {
                    opt.accept_candidate();
                    opt.record(new_cost, radius, step_norm, tries);
                    return Ok((t, new_cost));
                }
                if let Some(next) = opt.accept_candidate_and_linearize() {
                    opt.record(new_cost, radius, step_norm, tries);
                    cost = next;
                    break;
                }
                // Not finite at the trial point: rejected, the trust region shrinks.
                radius = 0.5 * radius.min(step_norm);
            }
            if radius < 1e-12 * (1.0 + xnorm) {
                return Ok((Termination::DampingLimit, cost));
            }
        }
    }
}
