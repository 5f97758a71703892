//! The Schur complement (dense and sparse reduced systems) against the plain sparse Cholesky
//! on a small bundle-adjustment-like problem: same steps, same optimum, same marginals; and
//! the checks of the elimination set (coupled landmarks are kept, not eliminated).

use nalgebra::{DMatrixViewMut, Vector3, Vector6};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::factor::variable_as;
use rigcal_engine::numeric::central_difference_jacobian;
use rigcal_engine::{
    Factor, FactorError, FactorGraph, Key, LinearSolverKind, NoiseModel, Optimizer, Point3, SolverOptions, Values,
    Variable, VariablePrior, SE3,
};
use serde::{Deserialize, Serialize};

/// A landmark seen from a pose as a 3-D point in the pose frame (a stand-in for a
/// reprojection): `r = T⁻¹ p − z`.
#[derive(Debug, Serialize, Deserialize)]
struct PointInPose {
    keys: [Key; 2],
    z: Vector3<f64>,
    noise: NoiseModel,
}

impl PointInPose {
    fn residual(&self, v: &[&dyn Variable], out: &mut [f64]) -> Result<(), FactorError> {
        let t = variable_as::<SE3>(v, 0)?;
        let p = variable_as::<Point3>(v, 1)?;
        let q = t.inverse().act(&p.0) - self.z;
        out.copy_from_slice(q.as_slice());
        Ok(())
    }
}

#[typetag::serde]
impl Factor for PointInPose {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        3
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
        self.residual(vars, residual)?;
        if let Some(j) = jacobian {
            central_difference_jacobian(vars, 3, 1e-6, j, |v, out| self.residual(v, out))?;
        }
        Ok(())
    }
}

/// Poses `x0..`, landmarks `l0..` (each seen from 3 poses), a prior on pose 0 and one on
/// landmark 0 (gauge), odometry-like landmark chains optional.
fn problem(poses: usize, landmarks: usize, couple_landmarks: bool) -> (FactorGraph, Values, Values) {
    let mut rng = StdRng::seed_from_u64(11);
    let mut truth = Values::new();
    let mut init = Values::new();
    let mut g = FactorGraph::new();
    for i in 0..poses {
        let xi = Vector6::new(0.1 * i as f64, -0.05 * i as f64, 0.02, i as f64, 0.3 * i as f64, 0.1);
        let t = SE3::exp(&xi);
        let mut noise = Vector6::zeros();
        noise.iter_mut().for_each(|x| *x = rng.random_range(-0.05..0.05));
        truth.insert(Key::symbol('x', i as u64), t).unwrap();
        init.insert(Key::symbol('x', i as u64), t.compose(&SE3::exp(&noise))).unwrap();
    }
    for j in 0..landmarks {
        let p = Vector3::new(rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0), rng.random_range(2.0..8.0));
        truth.insert(Key::symbol('l', j as u64), Point3(p)).unwrap();
        let off = Vector3::new(rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2));
        init.insert(Key::symbol('l', j as u64), Point3(p + off)).unwrap();
        for k in 0..3 {
            let i = (j + k * 5) % poses;
            let t = truth.get::<SE3>(Key::symbol('x', i as u64)).unwrap();
            let z =
                t.inverse().act(&p) + Vector3::new(rng.random_range(-0.01..0.01), rng.random_range(-0.01..0.01), 0.0);
            g.add(PointInPose {
                keys: [Key::symbol('x', i as u64), Key::symbol('l', j as u64)],
                z,
                noise: NoiseModel::isotropic(3, 0.01).unwrap(),
            });
        }
    }
    if couple_landmarks {
        // A factor between two landmarks: those two cannot both be eliminated.
        g.add(
            VariablePrior::new(
                Key::symbol('l', 1),
                Box::new(*truth.get::<Point3>(Key::symbol('l', 1)).unwrap()),
                NoiseModel::unit(3),
            )
            .unwrap(),
        );
        g.add(LandmarkDistance { keys: [Key::symbol('l', 2), Key::symbol('l', 3)], d: 1.0 });
    }
    let p0 = *truth.get::<SE3>(Key::symbol('x', 0)).unwrap();
    g.add(VariablePrior::new(Key::symbol('x', 0), Box::new(p0), NoiseModel::isotropic(6, 1e-3).unwrap()).unwrap());
    (g, init, truth)
}

/// `|p_a − p_b| − d`, coupling two landmarks.
#[derive(Debug, Serialize, Deserialize)]
struct LandmarkDistance {
    keys: [Key; 2],
    d: f64,
}

#[typetag::serde]
impl Factor for LandmarkDistance {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        1
    }
    fn noise_model(&self) -> &NoiseModel {
        static UNIT: std::sync::OnceLock<NoiseModel> = std::sync::OnceLock::new();
        UNIT.get_or_init(|| NoiseModel::isotropic(1, 100.0).unwrap())
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let f = |v: &[&dyn Variable], out: &mut [f64]| -> Result<(), FactorError> {
            let a = variable_as::<Point3>(v, 0)?;
            let b = variable_as::<Point3>(v, 1)?;
            out[0] = (a.0 - b.0).norm();
            Ok(())
        };
        f(vars, residual)?;
        residual[0] -= self.d;
        if let Some(j) = jacobian {
            central_difference_jacobian(vars, 1, 1e-6, j, f)?;
        }
        Ok(())
    }
}

fn solve<'g>(
    g: &'g FactorGraph,
    init: &Values,
    kind: LinearSolverKind,
    threads: usize,
) -> (Values, f64, Optimizer<'g>) {
    let options = SolverOptions { linear_solver: kind, threads, ..Default::default() };
    let mut opt = Optimizer::new(g, init, &[], options).unwrap();
    let cost = opt.run().unwrap().final_cost;
    (opt.values(), cost, opt)
}

fn max_difference(a: &Values, b: &Values) -> f64 {
    let mut worst = 0.0f64;
    for (k, v) in a.iter() {
        let mut out = vec![0.0; v.dim()];
        assert!(v.local(b.get_dyn(k).unwrap(), &mut out));
        worst = worst.max(out.iter().fold(0.0, |m, x| m.max(x.abs())));
    }
    worst
}

#[test]
fn schur_dense_and_sparse_match_the_full_cholesky() {
    let (g, init, truth) = problem(12, 60, false);
    let (v_full, c_full, opt_full) = solve(&g, &init, LinearSolverKind::SparseCholesky, 1);
    assert_eq!(opt_full.summary().linear_solver, LinearSolverKind::SparseCholesky);
    for kind in [LinearSolverKind::DenseSchur, LinearSolverKind::SparseSchur, LinearSolverKind::Auto] {
        let (v, c, opt) = solve(&g, &init, kind, 1);
        let s = opt.summary();
        assert_eq!(s.eliminated_blocks, 60, "{kind}");
        assert_eq!(s.factorized_dimension, 12 * 6, "{kind}");
        assert!((c - c_full).abs() <= 1e-9 * c_full.max(1.0), "{kind}: cost {c} vs {c_full}");
        assert!(max_difference(&v, &v_full) < 1e-8, "{kind}: values differ by {}", max_difference(&v, &v_full));
    }
    // And the solve found the truth (within the noise).
    assert!(max_difference(&v_full, &truth) < 0.05);
}

#[test]
fn schur_marginal_covariances_match_the_full_cholesky() {
    let (g, init, _) = problem(8, 40, false);
    let keys = [Key::symbol('x', 3), Key::symbol('l', 5)];
    let (_, _, mut full) = solve(&g, &init, LinearSolverKind::SparseCholesky, 1);
    let m_full = full.marginal_covariance(&keys).unwrap();
    for kind in [LinearSolverKind::DenseSchur, LinearSolverKind::SparseSchur] {
        let (_, _, mut opt) = solve(&g, &init, kind, 1);
        let m = opt.marginal_covariance(&keys).unwrap();
        let diff = (&m.matrix - &m_full.matrix).abs().max();
        assert!(diff < 1e-9 * m_full.matrix.abs().max(), "{kind}: marginals differ by {diff}");
    }
}

#[test]
fn schur_is_bit_identical_across_thread_counts() {
    let (g, init, _) = problem(10, 200, false);
    let (v1, c1, _) = solve(&g, &init, LinearSolverKind::DenseSchur, 1);
    let (v2, c2, _) = solve(&g, &init, LinearSolverKind::DenseSchur, 2);
    assert_eq!(c1.to_bits(), c2.to_bits());
    // Debug prints every float exactly (shortest round-trip form).
    for (k, x) in v1.iter() {
        assert_eq!(format!("{x:?}"), format!("{:?}", v2.get_dyn(k).unwrap()), "{k}");
    }
}

#[test]
fn coupled_landmarks_are_kept_in_the_reduced_system() {
    let (g, init, _) = problem(12, 60, true);
    let (v_full, c_full, _) = solve(&g, &init, LinearSolverKind::SparseCholesky, 1);
    let (v, c, opt) = solve(&g, &init, LinearSolverKind::SparseSchur, 1);
    // l2 and l3 share a factor: one of them stays in the reduced system.
    assert_eq!(opt.summary().eliminated_blocks, 59);
    assert_eq!(opt.summary().factorized_dimension, 12 * 6 + 3);
    assert!((c - c_full).abs() <= 1e-9 * c_full.max(1.0));
    assert!(max_difference(&v, &v_full) < 1e-8);
}

#[test]
fn schur_without_landmarks_is_an_error_and_auto_falls_back() {
    let mut g = FactorGraph::new();
    let mut v = Values::new();
    v.insert(Key(0), SE3::identity()).unwrap();
    g.add(VariablePrior::new(Key(0), Box::new(SE3::identity()), NoiseModel::unit(6)).unwrap());
    let err = Optimizer::new(
        &g,
        &v,
        &[],
        SolverOptions { linear_solver: LinearSolverKind::DenseSchur, ..Default::default() },
    )
    .err()
    .expect("no landmarks to eliminate");
    assert!(err.to_string().contains("no landmark"), "{err}");
    let opt = Optimizer::new(&g, &v, &[], SolverOptions::default()).unwrap();
    assert_eq!(opt.summary().linear_solver, LinearSolverKind::SparseCholesky);
}
