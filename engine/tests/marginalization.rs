//! Marginalization (`rigcal_engine::marginalization`): eliminating variables by the Schur
//! complement and re-solving gives the full problem's estimate and marginal covariance; the
//! `MarginalPrior`'s Jacobian matches central differences; undetermined directions give a prior
//! of reduced rank, never NaN.

mod common;

use common::LinearFactor;
use nalgebra::{DMatrix, DMatrixViewMut, DVector, Vector2, Vector3, Vector6};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::factor::variable_as;
use rigcal_engine::marginalization::{marginalize, Marginalization};
use rigcal_engine::numeric::check_jacobians;
use rigcal_engine::{
    Factor, FactorError, FactorGraph, Key, MarginalPrior, NoiseModel, Optimizer, Point3, Sim3, SolverKind,
    SolverOptions, Values, Variable, VariablePrior, VectorVariable, SE2, SE3, SO3,
};
use serde::{Deserialize, Serialize};

/// `Log(Z⁻¹ T_i⁻¹ T_j)` with analytic Jacobians (the engine has no SE(3) between factor of its
/// own; `rigcal-factors` does).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct TestBetween {
    keys: [Key; 2],
    z: SE3,
    noise: NoiseModel,
}

#[typetag::serde(name = "MarginalizationTestBetween")]
impl Factor for TestBetween {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        6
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
        let a = variable_as::<SE3>(vars, 0)?;
        let b = variable_as::<SE3>(vars, 1)?;
        let rel = a.between(b);
        let r = self.z.between(&rel).log();
        residual.copy_from_slice(r.as_slice());
        if let Some(mut j) = jacobian {
            let jr = SE3::right_jacobian_inv(&r);
            j.fixed_view_mut::<6, 6>(0, 0).copy_from(&(-jr * rel.inverse().adjoint()));
            j.fixed_view_mut::<6, 6>(0, 6).copy_from(&jr);
        }
        Ok(())
    }
}

/// `Σ_i A_i x_i − z` on vector variables: a linear factor.
fn x(i: u64) -> Key {
    Key::symbol('x', i)
}

fn random_tangent(rng: &mut StdRng, angle: f64, dist: f64) -> Vector6<f64> {
    Vector6::from_fn(|k, _| rng.random_range(-1.0..1.0) * if k < 3 { angle } else { dist })
}

fn options() -> SolverOptions {
    SolverOptions {
        solver: SolverKind::GaussNewton,
        max_iterations: 50,
        function_tolerance: 1e-15,
        gradient_tolerance: 1e-14,
        step_tolerance: 1e-14,
        ..SolverOptions::default()
    }
}

/// A nonlinear SE(3) chain x0..x5 with a prior on x0, noisy betweens, and a loop x0–x3 (so the
/// eliminated x0, x1 connect to x2 and x3).
fn se3_chain(seed: u64, noise_scale: f64) -> (FactorGraph, Values, Vec<Key>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let n = 6;
    let mut truth = vec![SE3::exp(&random_tangent(&mut rng, 1.0, 2.0))];
    for _ in 1..n {
        let step = SE3::exp(&random_tangent(&mut rng, 0.6, 1.5));
        truth.push(truth.last().unwrap().compose(&step));
    }
    let sigmas = [0.02, 0.03, 0.025, 0.1, 0.08, 0.12];
    let noise = NoiseModel::diagonal(&sigmas).unwrap();
    let measure = |rng: &mut StdRng, z: SE3| {
        let n = Vector6::from_fn(|k, _| rng.random_range(-1.0..1.0) * sigmas[k] * noise_scale);
        z.compose(&SE3::exp(&n))
    };
    let mut graph = FactorGraph::new();
    let prior_mean = measure(&mut rng, truth[0]);
    graph.add(VariablePrior::new(x(0), Box::new(prior_mean), noise.clone()).unwrap());
    for i in 0..n - 1 {
        let z = measure(&mut rng, truth[i].between(&truth[i + 1]));
        graph.add(TestBetween { keys: [x(i as u64), x(i as u64 + 1)], z, noise: noise.clone() });
    }
    let z = measure(&mut rng, truth[0].between(&truth[3]));
    graph.add(TestBetween { keys: [x(0), x(3)], z, noise: noise.clone() });
    let z = measure(&mut rng, truth[2].between(&truth[5]));
    graph.add(TestBetween { keys: [x(2), x(5)], z, noise: noise.clone() });
    let mut values = Values::new();
    for (i, t) in truth.iter().enumerate() {
        values.insert(x(i as u64), t.compose(&SE3::exp(&random_tangent(&mut rng, 0.05, 0.1)))).unwrap();
    }
    let remaining = (2..n as u64).map(x).collect();
    (graph, values, remaining)
}

/// The factors of `graph` not replaced by the marginalization, plus its prior.
fn reduced_graph(graph: &FactorGraph, m: &Marginalization) -> FactorGraph {
    let mut g = FactorGraph::new();
    for (i, f) in graph.factors().iter().enumerate() {
        if !m.factors.contains(&i) {
            // Round-trip through JSON: copies the boxed factor and checks serialization.
            let s = serde_json::to_string(f).unwrap();
            g.add_boxed(serde_json::from_str(&s).unwrap());
        }
    }
    if let Some(p) = &m.prior {
        let s = serde_json::to_string(&(Box::new(p.clone()) as Box<dyn Factor>)).unwrap();
        g.add_boxed(serde_json::from_str(&s).unwrap());
    }
    g
}

fn solve(graph: &FactorGraph, values: &Values, keys: &[Key]) -> (Values, DMatrix<f64>) {
    let mut opt = Optimizer::new(graph, values, &[], options()).unwrap();
    let summary = opt.run().unwrap().clone();
    assert!(summary.final_cost.is_finite(), "{summary:?}");
    let cov = opt.marginal_covariance(keys).unwrap().matrix;
    (opt.values(), cov)
}

/// Largest tangent distance between the poses of two value sets.
fn max_pose_difference(a: &Values, b: &Values, keys: &[Key]) -> f64 {
    keys.iter().map(|k| a.get::<SE3>(*k).unwrap().between(b.get::<SE3>(*k).unwrap()).log().amax()).fold(0.0, f64::max)
}

fn relative_difference(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).amax() / b.amax()
}

#[test]
fn marginalizing_at_the_optimum_reproduces_estimate_and_covariance() {
    for seed in 0..5 {
        let (graph, init, remaining) = se3_chain(seed, 1.0);
        let (full, full_cov) = solve(&graph, &init, &remaining);
        let m = marginalize(&graph, &full, &[x(0), x(1)], &[]).unwrap();
        assert_eq!(m.markov_blanket, vec![x(2), x(3)]);
        assert_eq!(m.eliminated_rank, 12);
        let prior = m.prior.as_ref().unwrap();
        assert_eq!(prior.rank(), 12);
        let reduced = reduced_graph(&graph, &m);
        // From the optimum moved away, the reduced problem comes back to it.
        let mut start = Values::new();
        let mut rng = StdRng::seed_from_u64(100 + seed);
        for k in &remaining {
            let p = full.get::<SE3>(*k).unwrap().compose(&SE3::exp(&random_tangent(&mut rng, 0.02, 0.05)));
            start.insert(*k, p).unwrap();
        }
        let (est, cov) = solve(&reduced, &start, &remaining);
        let dp = max_pose_difference(&est, &full, &remaining);
        let dc = relative_difference(&cov, &full_cov);
        eprintln!("seed {seed}: at optimum: estimate {dp:.2e}, covariance {dc:.2e}");
        // The solver accepts steps by comparing costs (about 5 here), which resolves the optimum
        // to ~1e-9 (measured: up to 5e-9 rad / m, i.e. 2e-7 σ); the covariance to 8e-10.
        assert!(dp < 2e-8, "seed {seed}: estimate differs by {dp:e}");
        assert!(dc < 5e-9, "seed {seed}: covariance differs by {dc:e} (relative)");
    }
}

#[test]
fn marginalizing_away_from_the_optimum_differs_only_by_linearization_error() {
    // Small noise and a start 1e-3 from the truth: the off-optimum linearization error is
    // second order in the distance to the optimum.
    let mut worst = (0.0f64, 0.0f64);
    for seed in 0..5 {
        let (graph, init, remaining) = se3_chain(seed, 0.01);
        let mut near = Values::new();
        let mut rng = StdRng::seed_from_u64(200 + seed);
        let (full, full_cov) = solve(&graph, &init, &remaining);
        for (k, v) in full.iter() {
            let p = *rigcal_engine::variable::downcast::<SE3>(v).unwrap();
            near.insert(k, p.compose(&SE3::exp(&random_tangent(&mut rng, 1e-3, 1e-3)))).unwrap();
        }
        let m = marginalize(&graph, &near, &[x(0), x(1)], &[]).unwrap();
        let reduced = reduced_graph(&graph, &m);
        let (est, cov) = solve(&reduced, &near, &remaining);
        worst.0 = worst.0.max(max_pose_difference(&est, &full, &remaining));
        worst.1 = worst.1.max(relative_difference(&cov, &full_cov));
    }
    // Measured: 1.3e-6 in the estimate, 1.8e-4 relative in the covariance (linearization at
    // poses 1e-3 away, so second order); the bounds are a few times that.
    eprintln!("off-optimum marginalization: estimate {:.2e}, covariance {:.2e}", worst.0, worst.1);
    assert!(worst.0 < 5e-6, "estimate differs by {:e}", worst.0);
    assert!(worst.1 < 1e-3, "covariance differs by {:e}", worst.1);
}

fn v(i: u64) -> Key {
    Key::symbol('v', i)
}

/// A linear-Gaussian problem on 3-D vectors: a chain v0..v6 with random linear factors.
fn linear_problem(seed: u64) -> (FactorGraph, Values) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut mat = |r: usize, c: usize| DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0));
    let mut graph = FactorGraph::new();
    graph.add(LinearFactor {
        keys: vec![v(0)],
        a: vec![mat(3, 3) + DMatrix::identity(3, 3) * 2.0],
        z: DVector::from_fn(3, |i, _| i as f64),
        noise: NoiseModel::isotropic(3, 0.5).unwrap(),
    });
    for i in 0..6 {
        graph.add(LinearFactor {
            keys: vec![v(i), v(i + 1)],
            a: vec![mat(4, 3), mat(4, 3)],
            z: DVector::from_fn(4, |k, _| (k as f64 - 1.5) * 0.3 + i as f64),
            noise: NoiseModel::diagonal(&[0.3, 0.4, 0.5, 0.6]).unwrap(),
        });
    }
    graph.add(LinearFactor {
        keys: vec![v(1), v(4)],
        a: vec![mat(2, 3), mat(2, 3)],
        z: DVector::from_vec(vec![1.0, -1.0]),
        noise: NoiseModel::unit(2),
    });
    let mut values = Values::new();
    for i in 0..7 {
        values.insert(v(i), VectorVariable::from_slice(&[rng.random_range(-5.0..5.0), 3.0, -2.0])).unwrap();
    }
    (graph, values)
}

#[test]
fn linear_problem_is_exact_from_any_linearization_point() {
    for seed in 0..5 {
        let (graph, init) = linear_problem(seed);
        let remaining: Vec<Key> = (2..7).map(v).collect();
        let (full, full_cov) = solve(&graph, &init, &remaining);
        // Linearize at the (arbitrary) initial values, not at the optimum.
        let m = marginalize(&graph, &init, &[v(0), v(1)], &[]).unwrap();
        assert_eq!(m.markov_blanket, vec![v(2), v(4)]);
        let reduced = reduced_graph(&graph, &m);
        let (est, cov) = solve(&reduced, &init, &remaining);
        for k in &remaining {
            let a = &est.get::<VectorVariable>(*k).unwrap().0;
            let b = &full.get::<VectorVariable>(*k).unwrap().0;
            assert!((a - b).amax() < 1e-9 * (1.0 + b.amax()), "seed {seed} {k}: {a} vs {b}");
        }
        assert!(relative_difference(&cov, &full_cov) < 1e-9, "seed {seed}: covariance");
        // Sequential elimination (two steps) equals eliminating both at once.
        let m1 = marginalize(&graph, &init, &[v(0)], &[]).unwrap();
        let g1 = reduced_graph(&graph, &m1);
        let m2 = marginalize(&g1, &init, &[v(1)], &[]).unwrap();
        let g2 = reduced_graph(&g1, &m2);
        let (est2, cov2) = solve(&g2, &init, &remaining);
        for k in &remaining {
            let a = &est2.get::<VectorVariable>(*k).unwrap().0;
            let b = &full.get::<VectorVariable>(*k).unwrap().0;
            assert!((a - b).amax() < 1e-9 * (1.0 + b.amax()), "seed {seed} {k}: sequential {a} vs {b}");
        }
        assert!(relative_difference(&cov2, &full_cov) < 1e-9, "seed {seed}: sequential covariance");
    }
}

#[test]
fn prior_cost_is_the_schur_complement_quadratic() {
    // ½‖e(x̄ ⊕ Δ)‖² − ½‖e(x̄)‖² = b*ᵀΔ + ½ΔᵀH*Δ on the linear problem, where the marginal
    // prior is exactly quadratic; H*, b* computed here independently from the dense system.
    let (graph, values) = linear_problem(7);
    // Only the factors touching v0 are marginalized; remaining blanket = v1.
    let only = |i: usize| graph.factors()[i].keys().contains(&v(0));
    let mut sub = FactorGraph::new();
    let mut hs = DMatrix::<f64>::zeros(6, 6);
    let mut bs = DVector::<f64>::zeros(6);
    for (i, f) in graph.factors().iter().enumerate() {
        if only(i) {
            let s = serde_json::to_string(f).unwrap();
            sub.add_boxed(serde_json::from_str(&s).unwrap());
            let vars: Vec<&dyn Variable> = f.keys().iter().map(|k| values.get_dyn(*k).unwrap()).collect();
            let mut r = vec![0.0; f.residual_dim()];
            let mut j = DMatrix::zeros(f.residual_dim(), 3 * vars.len());
            f.evaluate(&vars, &mut r, Some(j.as_view_mut())).unwrap();
            f.noise_model().whiten(&mut r);
            f.noise_model().whiten_jacobian(j.as_view_mut());
            let mut full = DMatrix::zeros(r.len(), 6);
            for (c, k) in f.keys().iter().enumerate() {
                let o = if *k == v(0) { 3 } else { 0 };
                full.columns_mut(o, 3).copy_from(&j.columns(3 * c, 3));
            }
            hs += full.transpose() * &full;
            bs += full.transpose() * DVector::from_vec(r);
        }
    }
    let hmm_inv = hs.view((3, 3), (3, 3)).into_owned().try_inverse().unwrap();
    let h_star = hs.view((0, 0), (3, 3)) - hs.view((0, 3), (3, 3)) * &hmm_inv * hs.view((3, 0), (3, 3));
    let b_star = bs.rows(0, 3) - hs.view((0, 3), (3, 3)) * &hmm_inv * bs.rows(3, 3);
    let m = marginalize(&sub, &values, &[v(0)], &[]).unwrap();
    let prior = m.prior.unwrap();
    assert!(relative_difference(&prior.information(), &h_star) < 1e-12);
    let x1 = values.get::<VectorVariable>(v(1)).unwrap();
    let cost = |d: &DVector<f64>| {
        let xv = VectorVariable(&x1.0 + d);
        let mut e = vec![0.0; prior.rank()];
        prior.evaluate(&[&xv], &mut e, None).unwrap();
        0.5 * e.iter().map(|q| q * q).sum::<f64>()
    };
    let c0 = cost(&DVector::zeros(3));
    for d in [DVector::from_vec(vec![0.3, -1.0, 2.0]), DVector::from_vec(vec![-4.0, 0.1, 0.5])] {
        let expected = b_star.dot(&d) + 0.5 * (d.transpose() * &h_star * &d)[(0, 0)];
        let got = cost(&d) - c0;
        assert!((got - expected).abs() < 1e-9 * (1.0 + expected.abs()), "{got} vs {expected}");
    }
}

#[test]
fn marginal_prior_jacobian_matches_central_differences() {
    let mut rng = StdRng::seed_from_u64(11);
    let mut checked = 0;
    for trial in 0..60 {
        let scale = [1e-7, 0.1, 0.8, 1.5][trial % 4];
        let xbar: Vec<Box<dyn Variable>> = vec![
            Box::new(SE3::exp(&random_tangent(&mut rng, 2.0, 3.0))),
            Box::new(SO3::exp(&Vector3::from_fn(|_, _| rng.random_range(-1.5..1.5)))),
            Box::new(VectorVariable::from_slice(&[rng.random_range(-2.0..2.0), 0.5])),
            Box::new(Point3::new(1.0, -2.0, rng.random_range(0.0..3.0))),
            Box::new(SE2::new(rng.random_range(-3.0..3.0), Vector2::new(1.0, rng.random_range(-1.0..1.0)))),
            Box::new(Sim3::new(SO3::exp(&Vector3::new(0.3, -0.2, 0.5)), Vector3::new(1.0, 2.0, -1.0), 1.7)),
        ];
        let n: usize = xbar.iter().map(|x| x.dim()).sum();
        let k = [n, n - 5, 3][trial % 3];
        let s = DMatrix::from_fn(k, n, |_, _| rng.random_range(-2.0..2.0));
        let e0 = DVector::from_fn(k, |_, _| rng.random_range(-1.0..1.0));
        let keys: Vec<Key> = (0..xbar.len() as u64).map(|i| Key::symbol('k', i)).collect();
        let prior = MarginalPrior::new(keys, xbar.clone(), s, e0).unwrap();
        let points: Vec<Box<dyn Variable>> = xbar
            .iter()
            .map(|x| {
                let mut y = x.clone_box();
                let d: Vec<f64> = (0..y.dim()).map(|_| rng.random_range(-1.0..1.0) * scale).collect();
                y.retract(&d);
                y
            })
            .collect();
        let refs: Vec<&dyn Variable> = points.iter().map(|p| p.as_ref()).collect();
        check_jacobians(&prior, &refs, 1e-6, 1e-6).unwrap_or_else(|e| panic!("trial {trial}: {e}"));
        // At x̄ the residual is e₀.
        let at: Vec<&dyn Variable> = xbar.iter().map(|p| p.as_ref()).collect();
        let mut r = vec![0.0; k];
        prior.evaluate(&at, &mut r, None).unwrap();
        assert!(r.iter().zip(prior.offset().iter()).all(|(a, b)| (a - b).abs() < 1e-12));
        checked += 1;
    }
    assert_eq!(checked, 60);
    // And a prior made by marginalization, at points away from its linearization point.
    let (graph, init, remaining) = se3_chain(3, 1.0);
    let m = marginalize(&graph, &init, &[x(0), x(1)], &[]).unwrap();
    let prior = m.prior.unwrap();
    for _ in 0..10 {
        let pts: Vec<SE3> = [x(2), x(3)]
            .iter()
            .map(|k| init.get::<SE3>(*k).unwrap().compose(&SE3::exp(&random_tangent(&mut rng, 0.5, 1.0))))
            .collect();
        check_jacobians(&prior, &[&pts[0], &pts[1]], 1e-6, 1e-6).unwrap();
    }
    assert_eq!(remaining.len(), 4);
}

#[test]
fn undetermined_directions_give_a_prior_of_reduced_rank() {
    // m = (m0, m1) eliminated; factors m0 − r0 = z1 and m0 − r1 = z2; m1 appears in no
    // residual. H_mm = diag(2, 0) is singular; H* = [[½, −½], [−½, ½]] has rank 1 (only
    // r0 − r1 is determined).
    let (m, r0, r1) = (Key::symbol('m', 0), Key::symbol('r', 0), Key::symbol('r', 1));
    let row = |a: f64, b: f64| DMatrix::from_row_slice(1, 2, &[a, b]);
    let one = |a: f64| DMatrix::from_row_slice(1, 1, &[a]);
    let (z1, z2) = (0.4, -0.3);
    let mut graph = FactorGraph::new();
    graph.add(LinearFactor {
        keys: vec![m, r0],
        a: vec![row(1.0, 0.0), one(-1.0)],
        z: DVector::from_vec(vec![z1]),
        noise: NoiseModel::unit(1),
    });
    graph.add(LinearFactor {
        keys: vec![m, r1],
        a: vec![row(1.0, 0.0), one(-1.0)],
        z: DVector::from_vec(vec![z2]),
        noise: NoiseModel::unit(1),
    });
    let mut values = Values::new();
    values.insert(m, VectorVariable::from_slice(&[1.0, 5.0])).unwrap();
    values.insert(r0, VectorVariable::scalar(0.2)).unwrap();
    values.insert(r1, VectorVariable::scalar(-0.7)).unwrap();
    let marg = marginalize(&graph, &values, &[m], &[]).unwrap();
    assert_eq!(marg.eliminated_rank, 1);
    assert_eq!(marg.eliminated_dim, 2);
    let prior = marg.prior.expect("a rank-1 prior");
    assert_eq!(prior.rank(), 1);
    let info = prior.information();
    let expected = DMatrix::from_row_slice(2, 2, &[0.5, -0.5, -0.5, 0.5]);
    assert!((info - expected).amax() < 1e-12);
    assert!(prior.offset().iter().chain(prior.sqrt_information().iter()).all(|x| x.is_finite()));
    // Its minimum: r0 − r1 = z2 − z1 (m0 = r0 + z1 = r1 + z2), at zero cost.
    let cost = |a: f64, b: f64| {
        let (va, vb) = (VectorVariable::scalar(a), VectorVariable::scalar(b));
        let mut e = [0.0];
        prior.evaluate(&[&va, &vb], &mut e, None).unwrap();
        e[0] * e[0]
    };
    assert!(cost(z2 - z1 + 3.0, 3.0) < 1e-20);
    assert!(cost(1.0, 1.0) > 1e-3);

    // An eliminated pose connected by a single between factor and nothing else: its
    // neighbour gets no information (rank 0): no prior, no NaN; the factor is reported.
    let mut g = FactorGraph::new();
    g.add(TestBetween {
        keys: [x(0), x(1)],
        z: SE3::exp(&Vector6::new(0.1, 0.2, 0.3, 1.0, 0.0, 0.5)),
        noise: NoiseModel::unit(6),
    });
    let mut vals = Values::new();
    vals.insert(x(0), SE3::identity()).unwrap();
    vals.insert(x(1), SE3::exp(&Vector6::new(0.0, 0.1, 0.0, 1.0, 1.0, 0.0))).unwrap();
    let marg = marginalize(&g, &vals, &[x(0)], &[]).unwrap();
    assert!(marg.prior.is_none());
    assert_eq!(marg.factors, vec![0]);
    assert_eq!(marg.markov_blanket, vec![x(1)]);
    assert_eq!(marg.eliminated_rank, 6);

    // A pose eliminated with no factor at all (rank 0 of 6).
    let marg = marginalize(&g, &vals, &[x(1), x(0)], &[]).unwrap();
    assert!(marg.prior.is_none() && marg.markov_blanket.is_empty());

    // Fixed neighbours get no columns; eliminating a missing or fixed key is an error.
    let marg = marginalize(&graph, &values, &[m], &[r1]).unwrap();
    assert_eq!(marg.markov_blanket, vec![r0]);
    assert_eq!(marg.prior.as_ref().map(|p| p.rank()), Some(1));
    assert!(marginalize(&graph, &values, &[Key::symbol('q', 9)], &[]).is_err());
    assert!(marginalize(&graph, &values, &[m], &[m]).is_err());
}
