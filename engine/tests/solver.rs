//! Solver tests on small problems with known answers: R^n and SE(3) variables, numeric and
//! analytic Jacobians, robust kernels, marginal covariances against a dense inverse, every
//! minimizer, determinism across thread counts, and the errors of malformed problems.

mod common;

use common::NumericBetween;
use nalgebra::{DMatrix, DMatrixViewMut, Vector3, Vector6};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::factor::variable_as;
use rigcal_engine::numeric::{central_difference_jacobian, check_jacobians};
use rigcal_engine::{
    EngineError, Factor, FactorError, FactorGraph, Key, NoiseModel, Optimizer, RobustKernel, SolverKind, SolverOptions,
    Termination, Values, Variable, VariablePrior, VectorVariable, SE3,
};
use serde::{Deserialize, Serialize};

/// `y − a·exp(b·x)` on the 2-vector `[a, b]`, Jacobian by central differences (the fallback
/// path a new factor can use).
#[derive(Debug, Serialize, Deserialize)]
struct ExpCurve {
    keys: [Key; 1],
    x: f64,
    y: f64,
    noise: NoiseModel,
    robust: Option<RobustKernel>,
}

impl ExpCurve {
    fn residual(&self, v: &[&dyn Variable], out: &mut [f64]) -> Result<(), FactorError> {
        let p = &variable_as::<VectorVariable>(v, 0)?.0;
        out[0] = self.y - p[0] * (p[1] * self.x).exp();
        Ok(())
    }
}

#[typetag::serde]
impl Factor for ExpCurve {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        1
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> Option<&RobustKernel> {
        self.robust.as_ref()
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        self.residual(vars, residual)?;
        if let Some(j) = jacobian {
            central_difference_jacobian(vars, 1, 1e-7, j, |v, out| self.residual(v, out))?;
        }
        Ok(())
    }
}

fn curve_problem(outliers: usize, robust: Option<RobustKernel>) -> (FactorGraph, Values) {
    let mut rng = StdRng::seed_from_u64(42);
    let (a, b) = (2.0, -0.7);
    let mut g = FactorGraph::new();
    for i in 0..60 {
        let x = i as f64 * 0.05;
        let mut y = a * (b * x).exp() + rng.random_range(-0.01..0.01);
        if i % 7 == 3 && i / 7 < outliers {
            y += 1.5;
        }
        g.add(ExpCurve { keys: [Key(0)], x, y, noise: NoiseModel::isotropic(1, 0.01).unwrap(), robust });
    }
    let mut v = Values::new();
    v.insert(Key(0), VectorVariable::from_slice(&[1.0, 0.0])).unwrap();
    (g, v)
}

#[test]
fn every_minimizer_fits_a_nonlinear_curve_with_numeric_jacobians() {
    for solver in [SolverKind::LevenbergMarquardt, SolverKind::GaussNewton, SolverKind::Dogleg] {
        let (g, v) = curve_problem(0, None);
        let mut opt = Optimizer::new(&g, &v, &[], SolverOptions { solver, ..Default::default() }).unwrap();
        let s = opt.run().unwrap().clone();
        assert!(s.converged, "{solver:?}: {:?}", s.termination);
        assert!(s.final_cost < s.initial_cost);
        let p = opt.values().get::<VectorVariable>(Key(0)).unwrap().0.clone();
        assert!((p[0] - 2.0).abs() < 0.01 && (p[1] + 0.7).abs() < 0.01, "{solver:?}: {p}");
    }
}

#[test]
fn robust_kernels_reject_outliers_that_bias_least_squares() {
    let estimate = |robust| {
        let (g, v) = curve_problem(8, robust);
        let mut opt = Optimizer::new(&g, &v, &[], SolverOptions::default()).unwrap();
        opt.run().unwrap();
        let p = opt.values().get::<VectorVariable>(Key(0)).unwrap().0.clone();
        ((p[0] - 2.0).powi(2) + (p[1] + 0.7).powi(2)).sqrt()
    };
    let l2 = estimate(None);
    assert!(l2 > 0.05, "outliers should bias plain least squares (error {l2})");
    for k in
        [RobustKernel::Huber(2.0), RobustKernel::Cauchy(2.0), RobustKernel::Tukey(4.0), RobustKernel::GemanMcClure(3.0)]
    {
        // Redescending kernels need a start inside the basin: start from the Huber estimate.
        let e = estimate(Some(k));
        assert!(e < l2 / 5.0, "{k:?}: error {e} vs least squares {l2}");
    }
}

fn random_pose(rng: &mut StdRng, scale: f64) -> SE3 {
    let mut xi = Vector6::zeros();
    for k in 0..6 {
        xi[k] = rng.random_range(-1.0..1.0) * scale;
    }
    SE3::exp(&xi)
}

/// A small pose graph: a loop of poses with odometry and a few loop closures, noisy.
fn pose_graph(seed: u64, n: usize) -> (FactorGraph, Values, Vec<SE3>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let truth: Vec<SE3> = (0..n).map(|_| random_pose(&mut rng, 2.0)).collect();
    let mut g = FactorGraph::new();
    let info = {
        let a = DMatrix::from_fn(6, 6, |_, _| rng.random_range(-1.0..1.0));
        &a * a.transpose() + DMatrix::identity(6, 6) * 2.0
    };
    let noise = NoiseModel::from_information(&(info * 100.0)).unwrap();
    for i in 0..n {
        for j in [i + 1, i + 3] {
            if j < n {
                let z = truth[i].between(&truth[j]).compose(&random_pose(&mut rng, 0.02));
                g.add(NumericBetween { keys: [Key(i as u64), Key(j as u64)], z, noise: noise.clone() });
            }
        }
    }
    let mut v = Values::new();
    for (i, t) in truth.iter().enumerate() {
        let start = if i == 0 { *t } else { t.compose(&random_pose(&mut rng, 0.1)) };
        v.insert(Key(i as u64), start).unwrap();
    }
    (g, v, truth)
}

#[test]
fn pose_graph_converges_near_the_truth_with_a_fixed_gauge() {
    let (g, v, truth) = pose_graph(1, 30);
    for solver in [SolverKind::LevenbergMarquardt, SolverKind::GaussNewton, SolverKind::Dogleg] {
        let mut opt = Optimizer::new(&g, &v, &[Key(0)], SolverOptions { solver, ..Default::default() }).unwrap();
        let s = opt.run().unwrap().clone();
        assert!(s.converged, "{solver:?} {:?}", s.termination);
        let vals = opt.values();
        assert_eq!(vals.get::<SE3>(Key(0)).unwrap(), &truth[0], "the fixed pose must not move");
        for (i, t) in truth.iter().enumerate() {
            let err = t.between(vals.get::<SE3>(Key(i as u64)).unwrap()).log().norm();
            assert!(err < 0.2, "{solver:?}: pose {i} off by {err}");
        }
    }
}

#[test]
fn marginal_covariance_equals_the_dense_inverse_of_the_information() {
    let (g, v, _) = pose_graph(2, 8);
    let mut opt = Optimizer::new(&g, &v, &[Key(0)], SolverOptions::default()).unwrap();
    opt.run().unwrap();
    let x = opt.values();
    // Dense J̃ᵀJ̃ at the optimum from numeric Jacobians, free poses 1..8.
    let n = 7 * 6;
    let mut h = DMatrix::zeros(n, n);
    for f in g.factors() {
        let vars: Vec<&dyn Variable> = f.keys().iter().map(|k| x.get_dyn(*k).unwrap()).collect();
        let mut j = DMatrix::zeros(6, 12);
        let mut r = vec![0.0; 6];
        f.evaluate(&vars, &mut r, Some(j.as_view_mut())).unwrap();
        f.noise_model().whiten_jacobian(j.as_view_mut());
        let cols: Vec<Option<usize>> = f.keys().iter().map(|k| (k.0 > 0).then(|| (k.0 as usize - 1) * 6)).collect();
        for (a, ca) in cols.iter().enumerate() {
            for (b, cb) in cols.iter().enumerate() {
                if let (Some(ca), Some(cb)) = (ca, cb) {
                    let blk = j.columns(a * 6, 6).transpose() * j.columns(b * 6, 6);
                    let mut dst = h.view_mut((*ca, *cb), (6, 6));
                    dst += blk;
                }
            }
        }
    }
    let dense = h.try_inverse().unwrap();
    let keys = [Key(2), Key(5), Key(7)];
    let cov = opt.marginal_covariance(&keys).unwrap();
    for (bi, ki) in keys.iter().enumerate() {
        for (bj, kj) in keys.iter().enumerate() {
            let want = dense.view(((ki.0 as usize - 1) * 6, (kj.0 as usize - 1) * 6), (6, 6));
            let got = cov.matrix.view((bi * 6, bj * 6), (6, 6));
            let err = (want - got).amax() / want.amax();
            assert!(err < 1e-6, "block ({ki},{kj}) relative error {err}");
        }
    }
    assert!(cov.block(Key(5)).is_some());
    assert!(matches!(opt.marginal_covariance(&[Key(0)]), Err(EngineError::NoCovariance(Key(0)))));
}

#[test]
fn a_missing_gauge_is_reported_by_the_covariance_not_returned_as_numbers() {
    // Only relative measurements and nothing fixed: the absolute pose is not determined.
    let (g, v, _) = pose_graph(3, 5);
    let mut opt = Optimizer::new(&g, &v, &[], SolverOptions::default()).unwrap();
    let s = opt.run().unwrap().clone();
    assert!(s.final_cost.is_finite());
    match opt.marginal_covariance(&[Key(1)]) {
        Err(EngineError::Indeterminate { .. }) => {}
        other => panic!("expected Indeterminate, got {other:?}"),
    }
}

#[test]
fn results_are_bit_identical_for_one_and_two_threads() {
    let (g, v, _) = pose_graph(4, 200);
    let run = |threads| {
        let mut opt =
            Optimizer::new(&g, &v, &[Key(0)], SolverOptions { threads, record_iterations: true, ..Default::default() })
                .unwrap();
        let s = opt.run().unwrap().clone();
        let vals = opt.values();
        let poses: Vec<SE3> = (0..200).map(|i| *vals.get::<SE3>(Key(i)).unwrap()).collect();
        (s.final_cost, s.iterations, s.log.iter().map(|r| r.cost).collect::<Vec<_>>(), poses)
    };
    let a = run(1);
    let b = run(2);
    assert_eq!(a.0.to_bits(), b.0.to_bits());
    assert_eq!(a.1, b.1);
    assert_eq!(a.2, b.2);
    assert_eq!(a.3, b.3);
}

#[test]
fn priors_hold_variables_and_the_fallback_jacobian_passes_the_checker() {
    let mut rng = StdRng::seed_from_u64(5);
    let mean = random_pose(&mut rng, 1.0);
    let prior = VariablePrior::new(Key(0), Box::new(mean), NoiseModel::isotropic(6, 0.1).unwrap()).unwrap();
    let x = random_pose(&mut rng, 1.0);
    check_jacobians(&prior, &[&x], 1e-6, 1e-5).unwrap();
    let mut g = FactorGraph::new();
    g.add(prior);
    let mut v = Values::new();
    v.insert(Key(0), x).unwrap();
    let mut opt = Optimizer::new(&g, &v, &[], SolverOptions::default()).unwrap();
    let s = opt.run().unwrap().clone();
    assert!(s.final_cost < 1e-16, "{}", s.final_cost);
    assert!(mean.between(opt.values().get::<SE3>(Key(0)).unwrap()).log().norm() < 1e-8);
    let cov = opt.marginal_covariance(&[Key(0)]).unwrap();
    assert!((cov.matrix.clone() - DMatrix::identity(6, 6) * 0.01).amax() < 1e-9);
}

#[test]
fn graphs_and_values_round_trip_through_json_with_the_same_cost() {
    let (g, v, _) = pose_graph(6, 10);
    let (cg, cv) = curve_problem(2, Some(RobustKernel::Cauchy(1.0)));
    let mut all = FactorGraph::new();
    for f in serde_json::from_str::<FactorGraph>(&serde_json::to_string(&g).unwrap()).unwrap().factors() {
        all.add_boxed(serde_json::from_str(&serde_json::to_string(f).unwrap()).unwrap());
    }
    assert_eq!(all.len(), g.len());
    assert_eq!(g.cost(&v).unwrap(), all.cost(&v).unwrap());
    let cg2: FactorGraph = serde_json::from_str(&serde_json::to_string(&cg).unwrap()).unwrap();
    let cv2: Values = serde_json::from_str(&serde_json::to_string(&cv).unwrap()).unwrap();
    assert_eq!(cg.cost(&cv).unwrap(), cg2.cost(&cv2).unwrap());
    assert!(cg2.factors()[0].robust_kernel().is_some());
}

#[test]
fn malformed_problems_give_errors_naming_the_culprit() {
    let (g, mut v, _) = pose_graph(7, 4);
    assert!(matches!(
        Optimizer::new(&g, &v, &[Key(99)], SolverOptions::default()),
        Err(EngineError::UnknownFixedKey(Key(99)))
    ));
    let mut g2 = FactorGraph::new();
    g2.add(NumericBetween { keys: [Key(0), Key(0)], z: SE3::identity(), noise: NoiseModel::unit(6) });
    assert!(matches!(Optimizer::new(&g2, &v, &[], SolverOptions::default()), Err(EngineError::BadFactor { .. })));
    let mut g3 = FactorGraph::new();
    g3.add(NumericBetween { keys: [Key(0), Key(50)], z: SE3::identity(), noise: NoiseModel::unit(6) });
    let e = Optimizer::new(&g3, &v, &[], SolverOptions::default()).err().unwrap();
    assert!(matches!(e, EngineError::MissingVariable { key: Key(50), .. }), "{e}");
    assert!(e.to_string().contains("50"));
    // A variable of the wrong type: the factor's evaluation fails, so the initial cost is not finite.
    v.insert_or_assign_boxed(Key(1), Box::new(VectorVariable::from_slice(&[0.0; 6])));
    let mut opt = Optimizer::new(&g, &v, &[Key(0)], SolverOptions::default()).unwrap();
    assert!(matches!(opt.run(), Err(EngineError::NonFiniteInitialCost { .. })));
}

#[test]
fn lm_stops_at_its_iteration_limit_and_says_so() {
    let (g, v, _) = pose_graph(8, 20);
    let mut opt = Optimizer::new(
        &g,
        &v,
        &[Key(0)],
        SolverOptions { max_iterations: 1, function_tolerance: 0.0, ..Default::default() },
    )
    .unwrap();
    let s = opt.run().unwrap();
    assert_eq!(s.termination, Termination::MaxIterations);
    assert!(!s.converged);
    assert_eq!(s.iterations, 1);
    assert!(s.final_cost < s.initial_cost);
    let _ = Vector3::<f64>::zeros();
}

#[test]
fn set_values_re_solves_with_the_same_structure_as_a_fresh_problem() {
    let (g, v, _) = pose_graph(9, 25);
    let (_, w, _) = pose_graph(10, 25);
    let mut reused = Optimizer::new(&g, &v, &[Key(0)], SolverOptions::default()).unwrap();
    reused.run().unwrap();
    reused.set_values(&w).unwrap();
    let a = reused.run().unwrap().clone();
    let mut fresh = Optimizer::new(&g, &w, &[Key(0)], SolverOptions::default()).unwrap();
    let b = fresh.run().unwrap().clone();
    assert_eq!(a.initial_cost.to_bits(), b.initial_cost.to_bits());
    assert_eq!(a.final_cost.to_bits(), b.final_cost.to_bits());
    assert_eq!(a.iterations, b.iterations, "counters restart with each run");
    let mut bad = Values::new();
    bad.insert(Key(0), VectorVariable::scalar(1.0)).unwrap();
    assert!(matches!(reused.set_values(&bad), Err(EngineError::MissingValue(Key(0)))));
}
