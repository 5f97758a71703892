//! A singular information matrix is reported with the variable that is not determined: one
//! variable in the middle of a loopy graph (neither the first nor the last key, and moved by
//! the fill-reducing ordering) has a coordinate no factor measures; the covariance must refuse
//! and name exactly that key, for the simplicial (small) and the supernodal (large) sparse
//! Cholesky.

use nalgebra::DMatrixViewMut;
use rigcal_engine::factor::variable_as;
use rigcal_engine::{
    EngineError, Factor, FactorError, FactorGraph, Key, NoiseModel, Optimizer, SolverOptions, Values, Variable,
    VectorVariable,
};
use serde::{Deserialize, Serialize};

/// `x_j[c] − x_i[c] − z` for the measured coordinates `c` of two 3-vectors (or `x_i[c] − z`
/// for one key): a linear odometry / prior factor that can leave coordinates unmeasured.
#[derive(Debug, Serialize, Deserialize)]
struct CoordinateDifference {
    keys: Vec<Key>,
    coords: Vec<usize>,
    z: f64,
    noise: NoiseModel,
}

#[typetag::serde]
impl Factor for CoordinateDifference {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        self.coords.len()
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
        let a = &variable_as::<VectorVariable>(vars, 0)?.0;
        let b = if self.keys.len() == 2 { Some(&variable_as::<VectorVariable>(vars, 1)?.0) } else { None };
        for (r, &c) in self.coords.iter().enumerate() {
            residual[r] = match b {
                Some(b) => b[c] - a[c] - self.z,
                None => a[c] - self.z,
            };
        }
        if let Some(mut j) = jacobian {
            j.fill(0.0);
            for (r, &c) in self.coords.iter().enumerate() {
                match b {
                    Some(_) => {
                        j[(r, c)] = -1.0;
                        j[(r, 3 + c)] = 1.0;
                    }
                    None => j[(r, c)] = 1.0,
                }
            }
        }
        Ok(())
    }
}

/// `n` 3-vectors, a prior on the first, odometry `i → i+1` and loop closures `i → i+7`; every
/// factor touching `blind` measures only its coordinates 0 and 1, so its coordinate 2 (the last
/// scalar of its block) is undetermined.
fn graph_with_a_blind_coordinate(n: u64, blind: u64) -> (FactorGraph, Values) {
    let noise = |d: usize| NoiseModel::isotropic(d, 0.1).unwrap();
    let mut g = FactorGraph::new();
    g.add(CoordinateDifference { keys: vec![Key(0)], coords: vec![0, 1, 2], z: 0.0, noise: noise(3) });
    for i in 0..n {
        for j in [i + 1, i + 7] {
            if j < n {
                let coords = if i == blind || j == blind { vec![0, 1] } else { vec![0, 1, 2] };
                let d = coords.len();
                g.add(CoordinateDifference { keys: vec![Key(i), Key(j)], coords, z: 1.0, noise: noise(d) });
            }
        }
    }
    let mut v = Values::new();
    for i in 0..n {
        v.insert(Key(i), VectorVariable::from_slice(&[i as f64, 0.5 * i as f64, 0.1])).unwrap();
    }
    (g, v)
}

fn assert_names_exactly(n: u64, blind: u64, supernodal: bool) {
    let (g, v) = graph_with_a_blind_coordinate(n, blind);
    let mut opt = Optimizer::new(&g, &v, &[], SolverOptions::default()).unwrap();
    assert_eq!(opt.summary().supernodal, supernodal, "n = {n}: not the factorization this case is meant to test");
    let keys: Vec<Key> = (0..n).map(Key).collect();
    match opt.marginal_covariance(&keys) {
        Err(EngineError::Indeterminate { keys }) => assert_eq!(keys, vec![Key(blind)], "n = {n}"),
        other => panic!("n = {n}: expected Indeterminate naming {}, got {other:?}", Key(blind)),
    }
    // Asking only for a well-determined variable reports the same culprit.
    match opt.marginal_covariance(&[Key(1)]) {
        Err(EngineError::Indeterminate { keys }) => assert_eq!(keys, vec![Key(blind)], "n = {n}"),
        other => panic!("n = {n}: expected Indeterminate naming {}, got {other:?}", Key(blind)),
    }
}

#[test]
fn the_simplicial_factorization_names_the_undetermined_variable() {
    assert_names_exactly(30, 11, false);
}

#[test]
fn the_supernodal_factorization_names_the_undetermined_variable() {
    assert_names_exactly(200, 83, true);
}
