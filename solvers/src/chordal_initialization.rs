//! Chordal initialization of SE(3) pose graphs (Carlone et al., "Initialization techniques for
//! 3D SLAM", ICRA 2015), solved on the engine itself.
//!
//! Local minima of the pose-graph cost come mostly from rotations. The chordal relaxation drops
//! the constraint `R ∈ SO(3)` and solves the *linear* least-squares problem
//!
//! ```text
//! min Σ_(i,j) w_ij ‖R_j − R_i Z_ij‖²_F     (R_i ∈ R^{3×3}, fixed poses keep their rotation)
//! ```
//!
//! The problem separates by rows: row `r` of `R_j − R_i Z` involves only row `r` of `R_i` and
//! `R_j`, so with `x = R[r,:]ᵀ` the residual is `x_j − Zᵀ x_i` ([`ChordalRotationFactor`]) and the
//! three rows are one 3n-dimensional linear system solved for three sets of fixed values
//! (cheaper than the coupled 9n system by the cube of the block size; the structure and
//! symbolic factorization are built once, [`Optimizer::set_values`]). Each solution is
//! projected to the nearest rotation (SVD). With the rotations fixed, translations solve the
//! linear problem `t_j − t_i − R_i t_ij = 0` ([`TranslationFactor`]), weighted by the
//! translation block of each edge's information. Both stages are one Gauss-Newton step on the
//! engine. The weight `w_ij` is the mean diagonal of the edge's rotation information.

use nalgebra::{DMatrix, DMatrixViewMut, Matrix3, Vector3};
use rigcal_engine::factor::{factor_as, variable_as};
use rigcal_engine::{
    EngineError, Factor, FactorCore, FactorError, FactorGraph, Key, NoiseModel, Optimizer, SolverKind, SolverOptions,
    Values, Variable, VectorVariable, SE3, SO3,
};
use rigcal_factors::BetweenSE3;
use serde::{Deserialize, Serialize};

/// `x_j − Zᵀ x_i` for rotation rows `x = R[r,:]ᵀ`; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ChordalRotationFactor {
    #[serde(flatten)]
    core: FactorCore<[Key; 2]>,
    /// The measured relative rotation `Z` (row-major 3×3).
    pub rotation: [f64; 9],
}

impl ChordalRotationFactor {
    fn z(&self) -> Matrix3<f64> {
        Matrix3::from_row_slice(&self.rotation)
    }
}

#[typetag::serde]
impl Factor for ChordalRotationFactor {
    rigcal_engine::impl_factor_core!();
    fn residual_dim(&self) -> usize {
        3
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let xi = &variable_as::<VectorVariable>(vars, 0)?.0;
        let xj = &variable_as::<VectorVariable>(vars, 1)?.0;
        let z = self.z();
        for c in 0..3 {
            let mut v = xj[c];
            for k in 0..3 {
                v -= z[(k, c)] * xi[k];
            }
            residual[c] = v;
        }
        if let Some(mut jac) = jacobian {
            jac.fill(0.0);
            for c in 0..3 {
                for k in 0..3 {
                    jac[(c, k)] = -z[(k, c)];
                }
                jac[(c, 3 + c)] = 1.0;
            }
        }
        Ok(())
    }
}

/// `t_j − t_i − R_i t_ij` with `R_i` known; residual in metres.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TranslationFactor {
    #[serde(flatten)]
    core: FactorCore<[Key; 2]>,
    /// `R_i t_ij`, the measured translation rotated into the world frame.
    pub rotated_translation: Vector3<f64>,
}

#[typetag::serde]
impl Factor for TranslationFactor {
    rigcal_engine::impl_factor_core!();
    fn residual_dim(&self) -> usize {
        3
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let ti = &variable_as::<VectorVariable>(vars, 0)?.0;
        let tj = &variable_as::<VectorVariable>(vars, 1)?.0;
        for r in 0..3 {
            residual[r] = tj[r] - ti[r] - self.rotated_translation[r];
        }
        if let Some(mut jac) = jacobian {
            jac.fill(0.0);
            for r in 0..3 {
                jac[(r, r)] = -1.0;
                jac[(r, 3 + r)] = 1.0;
            }
        }
        Ok(())
    }
}

/// Chordal initialization of every SE(3) pose touched by the [`BetweenSE3`] factors of
/// `graph`. Poses in `fixed` keep their values; the others get new rotations and translations.
/// Other factor types are ignored. Returns the new values (same keys as `values`).
pub fn chordal_initialization(graph: &FactorGraph, values: &Values, fixed: &[Key]) -> Result<Values, EngineError> {
    chordal_initialization_interruptible(graph, values, fixed, &|| false)
}

/// [`chordal_initialization`] that polls `should_stop` between its linear solves (and the
/// solver polls it too) and returns [`EngineError::Interrupted`] once it answers `true`.
pub fn chordal_initialization_interruptible(
    graph: &FactorGraph,
    values: &Values,
    fixed: &[Key],
    should_stop: &(dyn Fn() -> bool + Sync),
) -> Result<Values, EngineError> {
    let stop = || if should_stop() { Err(EngineError::Interrupted) } else { Ok(()) };
    let edges: Vec<&BetweenSE3> = graph.factors().iter().filter_map(|f| factor_as::<BetweenSE3>(f.as_ref())).collect();
    // Stage 1: relaxed rotations. The three rows share one linear system (one 3-vector
    // variable per pose), solved three times with the same structure and symbolic analysis.
    let poses: Vec<(Key, SE3)> =
        values.iter().filter_map(|(k, v)| rigcal_engine::downcast::<SE3>(v).map(|p| (k, *p))).collect();
    let row_values = |r: usize| -> Result<Values, EngineError> {
        let mut v = Values::new();
        for (k, p) in &poses {
            let m = p.rotation.matrix();
            v.insert(*k, VectorVariable::from_slice(&[m[(r, 0)], m[(r, 1)], m[(r, 2)]]))?;
        }
        Ok(v)
    };
    let mut rot_graph = FactorGraph::new();
    for e in &edges {
        let (i, j) = (e.keys()[0], e.keys()[1]);
        if values.get::<SE3>(i).is_none() || values.get::<SE3>(j).is_none() {
            continue;
        }
        let w = rotation_weight(&e.noise_model().information());
        let z = e.measured.rotation.matrix();
        let mut rotation = [0.0; 9];
        for r in 0..3 {
            for c in 0..3 {
                rotation[3 * r + c] = z[(r, c)];
            }
        }
        let noise = NoiseModel::isotropic(3, 1.0 / w.sqrt()).map_err(|e| EngineError::Linear(e.to_string()))?;
        rot_graph.add(ChordalRotationFactor { core: FactorCore::new([i, j], noise), rotation });
    }
    let rot_fixed: Vec<Key> = fixed.iter().copied().filter(|k| values.get::<SE3>(*k).is_some()).collect();
    let linear = SolverOptions { solver: SolverKind::GaussNewton, max_iterations: 1, ..SolverOptions::default() };
    stop()?;
    let mut opt = Optimizer::new(&rot_graph, &row_values(0)?, &rot_fixed, linear.clone())?;
    opt.set_interrupt(should_stop);
    let mut rows = Vec::with_capacity(3);
    for r in 0..3 {
        stop()?;
        opt.set_values(&row_values(r)?)?;
        opt.run()?;
        stop()?;
        rows.push(opt.values());
    }
    let rotation_of = |k: Key| -> Option<SO3> {
        let mut m = Matrix3::zeros();
        for (r, row) in rows.iter().enumerate() {
            let x = row.get::<VectorVariable>(k)?;
            for c in 0..3 {
                m[(r, c)] = x.0[c];
            }
        }
        Some(SO3::from_matrix(&m))
    };
    // Stage 2: translations given the rotations.
    let mut tr_graph = FactorGraph::new();
    let mut tr_values = Values::new();
    for (k, v) in values.iter() {
        if let Some(p) = rigcal_engine::downcast::<SE3>(v) {
            tr_values.insert(k, VectorVariable::from_slice(p.translation.as_slice()))?;
        }
    }
    for e in &edges {
        let (i, j) = (e.keys()[0], e.keys()[1]);
        let ri = if fixed.contains(&i) { values.get::<SE3>(i).map(|p| p.rotation) } else { rotation_of(i) };
        let Some(ri) = ri else { continue };
        let info = e.noise_model().information();
        let block = info.view((3, 3), (3, 3)).into_owned();
        // Express the translation information in the world frame: Λ_w = R Λ Rᵀ.
        let rm = DMatrix::from_column_slice(3, 3, ri.matrix().as_slice());
        let world = &rm * block * rm.transpose();
        let noise = NoiseModel::from_information(&world)
            .or_else(|_| NoiseModel::isotropic(3, 1.0 / (world.trace() / 3.0).max(1e-12).sqrt()))
            .map_err(|e| EngineError::Linear(e.to_string()))?;
        tr_graph.add(TranslationFactor {
            core: FactorCore::new([i, j], noise),
            rotated_translation: ri.act(&e.measured.translation),
        });
    }
    stop()?;
    let mut opt = Optimizer::new(&tr_graph, &tr_values, fixed, linear)?;
    opt.set_interrupt(should_stop);
    opt.run()?;
    stop()?;
    let translations = opt.values();
    let mut out = values.clone();
    for (k, v) in values.iter() {
        if fixed.contains(&k) || rigcal_engine::downcast::<SE3>(v).is_none() {
            continue;
        }
        if let (Some(r), Some(t)) = (rotation_of(k), translations.get::<VectorVariable>(k)) {
            out.insert_or_assign_boxed(k, Box::new(SE3::new(r, Vector3::from_column_slice(t.0.as_slice()))));
        }
    }
    Ok(out)
}

fn rotation_weight(info: &DMatrix<f64>) -> f64 {
    let w = (info[(0, 0)] + info[(1, 1)] + info[(2, 2)]) / 3.0;
    if w.is_finite() && w > 0.0 {
        w
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector6;
    use rand::{rngs::StdRng, Rng, SeedableRng};
    use rigcal_engine::numeric::check_jacobians;

    #[test]
    fn jacobians_match_central_differences() {
        let mut rng = StdRng::seed_from_u64(5);
        let z = SO3::exp(&Vector3::new(0.3, -0.2, 1.0)).matrix();
        let mut rotation = [0.0; 9];
        for r in 0..3 {
            for c in 0..3 {
                rotation[3 * r + c] = z[(r, c)];
            }
        }
        let f = ChordalRotationFactor { core: FactorCore::new([Key(0), Key(1)], NoiseModel::unit(9)), rotation };
        let xi = VectorVariable::from_slice(&(0..3).map(|_| rng.random_range(-1.0..1.0)).collect::<Vec<_>>());
        let xj = VectorVariable::from_slice(&(0..3).map(|_| rng.random_range(-1.0..1.0)).collect::<Vec<_>>());
        check_jacobians(&f, &[&xi, &xj], 1e-6, 1e-8).unwrap();
        // At consistent rotations the residual is zero.
        let ri = SO3::exp(&Vector3::new(1.0, 2.0, 0.5)).matrix();
        let rj = ri * z;
        for row in 0..3 {
            let mut r = [1.0; 3];
            let (a, b) = (ri.row(row).transpose(), rj.row(row).transpose());
            f.evaluate(
                &[&VectorVariable::from_slice(a.as_slice()), &VectorVariable::from_slice(b.as_slice())],
                &mut r,
                None,
            )
            .unwrap();
            assert!(r.iter().all(|x| x.abs() < 1e-12));
        }
        let t = TranslationFactor {
            core: FactorCore::new([Key(0), Key(1)], NoiseModel::unit(3)),
            rotated_translation: Vector3::new(1.0, 2.0, 3.0),
        };
        check_jacobians(
            &t,
            &[&VectorVariable::from_slice(&[1.0, 0.0, 2.0]), &VectorVariable::from_slice(&[0.0, 1.0, 1.0])],
            1e-6,
            1e-8,
        )
        .unwrap();
    }

    #[test]
    fn recovers_noise_free_poses_from_a_bad_start() {
        let mut rng = StdRng::seed_from_u64(9);
        let truth: Vec<SE3> = (0..30)
            .map(|_| {
                let mut xi = Vector6::zeros();
                for k in 0..6 {
                    xi[k] = rng.random_range(-2.5..2.5);
                }
                SE3::exp(&xi)
            })
            .collect();
        let mut graph = FactorGraph::new();
        for i in 0..30 {
            for j in [i + 1, i + 7] {
                if j < 30 {
                    graph.add(BetweenSE3::new(
                        Key(i as u64),
                        Key(j as u64),
                        truth[i].between(&truth[j]),
                        NoiseModel::unit(6),
                    ));
                }
            }
        }
        let mut start = Values::new();
        start.insert(Key(0), truth[0]).unwrap();
        for (i, _) in truth.iter().enumerate().skip(1) {
            start.insert(Key(i as u64), SE3::identity()).unwrap();
        }
        let init = chordal_initialization(&graph, &start, &[Key(0)]).unwrap();
        for (i, t) in truth.iter().enumerate() {
            let p = init.get::<SE3>(Key(i as u64)).unwrap();
            assert!(t.between(p).log().norm() < 1e-8, "pose {i} off by {}", t.between(p).log().norm());
        }
    }
}
