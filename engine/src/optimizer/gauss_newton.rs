//! Gauss-Newton: `H δ = −g`, step always tried undamped.
//!
//! Unlike a textbook Gauss-Newton it never *accepts* a step that raises the cost: such a step
//! ends the run with [`Termination::CostIncreased`] at the last good point (GTSAM's GN accepts it
//! and diverges on hard problems). A singular `H` ends it with [`Termination::SingularSystem`]
//! (the variables of the failing column in [`super::Summary::singular_variables`]); a step to a
//! point where a residual or Jacobian is not finite is not taken and ends it with
//! [`Termination::CostIncreased`].

use super::{max_abs, norm, Optimizer, Termination};
use crate::error::EngineError;

pub(super) fn run(opt: &mut Optimizer<'_>, initial_cost: f64) -> Result<(Termination, f64), EngineError> {
    let n = opt.structure.n;
    let mut cost = initial_cost;
    let mut delta = vec![0.0; n];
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
        if let Err(c) = opt.factorize_damped(0.0) {
            opt.record_singular(c);
            return Ok((Termination::SingularSystem, cost));
        }
        opt.solve_step(&mut delta);
        let step = norm(&delta);
        if step <= opt.options.step_tolerance * (1.0 + opt.parameter_norm()) {
            return Ok((Termination::StepTolerance, cost));
        }
        let new_cost = opt.cost_at_step(&delta);
        if !new_cost.is_finite() || new_cost > cost {
            return Ok((Termination::CostIncreased, cost));
        }
        let decrease = (cost - new_cost) / cost.max(f64::MIN_POSITIVE);
        if new_cost <= opt.options.absolute_cost_tolerance || decrease < opt.options.function_tolerance {
            opt.accept_candidate();
            opt.record(new_cost, 0.0, step, 1);
            let t = if new_cost <= opt.options.absolute_cost_tolerance {
                Termination::CostTolerance
            } else {
                Termination::FunctionTolerance
            };
            return Ok((t, new_cost));
        }
        let Some(next) = opt.accept_candidate_and_linearize() else {
            return Ok((Termination::CostIncreased, cost));
        };
        opt.record(new_cost, 0.0, step, 1);
        cost = next;
    }
}
