//! Numerical trouble: trial steps into a region where a factor's residual or
//! Jacobian is not finite are rejected (the step, not the run); an unobserved variable or a
//! missing gauge raises the damping or is reported with the variables involved, never as a NaN
//! result; every run says which criterion ended it.

mod common;

use common::LinearFactor;
use nalgebra::DMatrixViewMut;
use rigcal_engine::factor::variable_as;
use rigcal_engine::{
    EngineError, Factor, FactorError, FactorGraph, Key, NoiseModel, Optimizer, SolverKind, SolverOptions, Termination,
    Values, Variable, VectorVariable,
};
use serde::{Deserialize, Serialize};

/// `sqrt(p₀) − target`: NaN for `p₀ < 0` (the residual itself is undefined there).
#[derive(Debug, Serialize, Deserialize)]
struct SqrtFactor {
    keys: [Key; 1],
    target: f64,
    noise: NoiseModel,
}

#[typetag::serde]
impl Factor for SqrtFactor {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        1
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let p = variable_as::<VectorVariable>(vars, 0)?.0[0];
        residual[0] = p.sqrt() - self.target;
        if let Some(mut j) = jacobian {
            j[(0, 0)] = 0.5 / p.sqrt();
        }
        Ok(())
    }
}

/// `atan(p₀ − 3)`, whose Gauss-Newton step overshoots; its Jacobian is NaN for `p₀ < 2` while
/// the residual stays finite (a factor whose derivative is undefined in part of its domain).
#[derive(Debug, Serialize, Deserialize)]
struct AtanFactor {
    keys: [Key; 1],
    noise: NoiseModel,
}

#[typetag::serde]
impl Factor for AtanFactor {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        1
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let p = variable_as::<VectorVariable>(vars, 0)?.0[0];
        residual[0] = (p - 3.0).atan();
        if let Some(mut j) = jacobian {
            j[(0, 0)] = if p < 2.0 { f64::NAN } else { 1.0 / (1.0 + (p - 3.0).powi(2)) };
        }
        Ok(())
    }
}

/// `x_b − x_a − z` on scalar `VectorVariable`s, or `x_a − z` with one key (a prior); only the
/// first coordinate of 2-vectors is measured when `partial` (the second is unobserved).
fn unit() -> NoiseModel {
    NoiseModel::isotropic(1, 1.0).unwrap()
}

fn scalar(opt: &Optimizer<'_>, k: u64) -> Vec<f64> {
    opt.values().get::<VectorVariable>(Key(k)).unwrap().0.iter().copied().collect()
}

#[test]
fn a_step_into_an_undefined_residual_is_rejected_not_the_run() {
    let mut g = FactorGraph::new();
    g.add(SqrtFactor { keys: [Key(0)], target: 1.5, noise: unit() });
    let mut v = Values::new();
    // At p = 100 the Gauss-Newton step is −170: p would be −70, where sqrt is NaN.
    v.insert(Key(0), VectorVariable::from_slice(&[100.0])).unwrap();
    for solver in [SolverKind::LevenbergMarquardt, SolverKind::Dogleg] {
        let options = SolverOptions { solver, initial_trust_radius: 1e3, ..Default::default() };
        let mut opt = Optimizer::new(&g, &v, &[], options).unwrap();
        let s = opt.run().unwrap().clone();
        assert!(s.converged, "{solver:?}: {:?}", s.termination);
        assert!(s.non_finite_steps >= 1, "{solver:?}: the NaN trial step was not seen: {s:?}");
        assert!(s.final_cost.is_finite() && s.final_cost < 1e-12, "{solver:?}: {}", s.final_cost);
        let p = scalar(&opt, 0)[0];
        assert!((p - 2.25).abs() < 1e-5, "{solver:?}: p = {p}");
    }
    // Undamped Gauss-Newton does not take the step and stops, naming why, at the start.
    let options = SolverOptions { solver: SolverKind::GaussNewton, ..Default::default() };
    let mut opt = Optimizer::new(&g, &v, &[], options).unwrap();
    let s = opt.run().unwrap().clone();
    assert_eq!(s.termination, Termination::CostIncreased);
    assert!(!s.converged && s.termination.description().contains("raised the cost"));
    assert_eq!(scalar(&opt, 0), vec![100.0]);
}

#[test]
fn a_step_to_a_point_with_a_non_finite_jacobian_is_rejected() {
    let mut g = FactorGraph::new();
    g.add(AtanFactor { keys: [Key(0)], noise: unit() });
    let mut v = Values::new();
    // From p = 4.3 the Gauss-Newton step (−2.46) lands at p ≈ 1.84 < 2: a lower, finite cost
    // but a NaN Jacobian there.
    v.insert(Key(0), VectorVariable::from_slice(&[4.3])).unwrap();
    for solver in [SolverKind::LevenbergMarquardt, SolverKind::Dogleg, SolverKind::GaussNewton] {
        let options = SolverOptions { solver, initial_trust_radius: 1e3, ..Default::default() };
        let mut opt = Optimizer::new(&g, &v, &[], options).unwrap();
        let s = opt.run().unwrap().clone();
        let p = scalar(&opt, 0)[0];
        assert!(p.is_finite() && s.final_cost.is_finite(), "{solver:?}: p = {p}, {s:?}");
        assert!(s.non_finite_steps >= 1, "{solver:?}: {s:?}");
        if solver == SolverKind::GaussNewton {
            assert_eq!(s.termination, Termination::CostIncreased, "{s:?}");
            assert_eq!(p, 4.3);
        } else {
            assert!(s.converged, "{solver:?}: {:?}", s.termination);
            assert!((p - 3.0).abs() < 1e-5, "{solver:?}: p = {p}");
        }
    }
}

#[test]
fn an_unobserved_variable_raises_damping_or_is_named() {
    // x0 = [a, b] with only `a` measured; x1 − x0 measured on the first coordinate.
    let mut g = FactorGraph::new();
    g.add(LinearFactor::coordinate_difference(&[Key(0)], &[2], &[0], 1.0, 1.0));
    g.add(LinearFactor::coordinate_difference(&[Key(0), Key(1)], &[2, 1], &[0], 2.0, 1.0));
    let mut v = Values::new();
    v.insert(Key(0), VectorVariable::from_slice(&[0.0, 5.0])).unwrap();
    v.insert(Key(1), VectorVariable::from_slice(&[0.0])).unwrap();

    // LM: H is singular (the column of b is zero); the damping makes it solvable and b stays.
    for solver in [SolverKind::LevenbergMarquardt, SolverKind::Dogleg] {
        let mut opt = Optimizer::new(&g, &v, &[], SolverOptions { solver, ..Default::default() }).unwrap();
        let s = opt.run().unwrap().clone();
        assert!(s.converged, "{solver:?}: {:?}", s.termination);
        let (x0, x1) = (scalar(&opt, 0), scalar(&opt, 1));
        assert!((x0[0] - 1.0).abs() < 1e-6 && (x1[0] - 3.0).abs() < 1e-6, "{solver:?}: {x0:?} {x1:?}");
        assert_eq!(x0[1], 5.0, "{solver:?}: the unobserved coordinate must not move");
        // Its covariance is refused.
        match opt.marginal_covariance(&[Key(0)]) {
            Err(EngineError::Indeterminate { .. }) => {}
            other => panic!("{solver:?}: expected Indeterminate, got {other:?}"),
        }
    }

    // Undamped Gauss-Newton cannot factorize: it stops and names the variable.
    let options = SolverOptions { solver: SolverKind::GaussNewton, ..Default::default() };
    let mut opt = Optimizer::new(&g, &v, &[], options).unwrap();
    let s = opt.run().unwrap().clone();
    assert_eq!(s.termination, Termination::SingularSystem);
    assert_eq!(s.singular_variables, vec![Key(0)]);
    assert!(scalar(&opt, 0).iter().all(|x| x.is_finite()));
}

#[test]
fn a_missing_gauge_gives_a_finite_result_and_a_refused_covariance() {
    // A chain of relative measurements and nothing fixed: the absolute position is free.
    let mut g = FactorGraph::new();
    let mut v = Values::new();
    for k in 0..20u64 {
        v.insert(Key(k), VectorVariable::from_slice(&[k as f64 * 0.3])).unwrap();
        if k > 0 {
            g.add(LinearFactor::coordinate_difference(&[Key(k - 1), Key(k)], &[1, 1], &[0], 1.0, 1.0));
        }
    }
    for solver in [SolverKind::LevenbergMarquardt, SolverKind::Dogleg, SolverKind::GaussNewton] {
        let mut opt = Optimizer::new(&g, &v, &[], SolverOptions { solver, ..Default::default() }).unwrap();
        let s = opt.run().unwrap().clone();
        let values: Vec<f64> = (0..20).map(|k| scalar(&opt, k)[0]).collect();
        assert!(values.iter().all(|x| x.is_finite()), "{solver:?}: {values:?}");
        assert!(s.final_cost.is_finite() && s.final_cost <= s.initial_cost, "{solver:?}: {s:?}");
        if s.termination == Termination::SingularSystem {
            assert!(!s.singular_variables.is_empty(), "{solver:?}: the singular variables are not named");
        } else {
            assert!(s.converged && s.final_cost < 1e-12, "{solver:?}: {s:?}");
            for w in values.windows(2) {
                assert!((w[1] - w[0] - 1.0).abs() < 1e-6, "{solver:?}: {values:?}");
            }
        }
        if let Ok(c) = opt.marginal_covariance(&[Key(3)]) {
            panic!("{solver:?}: a covariance of an undetermined variable was returned: {:?}", c.matrix);
        }
    }
}

#[test]
fn every_run_says_which_criterion_ended_it() {
    let mut g = FactorGraph::new();
    g.add(SqrtFactor { keys: [Key(0)], target: 1.5, noise: unit() });
    let mut v = Values::new();
    v.insert(Key(0), VectorVariable::from_slice(&[100.0])).unwrap();
    let options = SolverOptions { max_iterations: 1, ..Default::default() };
    let mut opt = Optimizer::new(&g, &v, &[], options).unwrap();
    let s = opt.run().unwrap().clone();
    assert_eq!(s.termination, Termination::MaxIterations);
    assert_eq!(s.termination.to_string(), "the iteration limit (max_iterations) was reached");
    assert!(scalar(&opt, 0)[0].is_finite());
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(json["termination"], "max_iterations");
    assert!(json["non_finite_steps"].as_u64().is_some());

    let options = SolverOptions { max_damping: 1e-6, initial_damping: 1e-4, ..Default::default() };
    let mut opt = Optimizer::new(&g, &v, &[], options).unwrap();
    let s = opt.run().unwrap().clone();
    assert_eq!(s.termination, Termination::DampingLimit, "{s:?}");
    assert!(s.termination.description().contains("damping"));
    assert_eq!(scalar(&opt, 0), vec![100.0], "no step was accepted: the start is returned");
}
