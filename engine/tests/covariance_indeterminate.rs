//! A singular information matrix is reported with the variable that is not determined: one
//! variable in the middle of a loopy graph (neither the first nor the last key, and moved by
//! the fill-reducing ordering) has a coordinate no factor measures; the covariance must refuse
//! and name exactly that key, for the simplicial (small) and the supernodal (large) sparse
//! Cholesky.

mod common;

use common::LinearFactor;
use rigcal_engine::{EngineError, FactorGraph, Key, Optimizer, SolverOptions, Values, VectorVariable};

/// `n` 3-vectors, a prior on the first, odometry `i → i+1` and loop closures `i → i+7`; every
/// factor touching `blind` measures only its coordinates 0 and 1, so its coordinate 2 (the last
/// scalar of its block) is undetermined.
fn graph_with_a_blind_coordinate(n: u64, blind: u64) -> (FactorGraph, Values) {
    let mut g = FactorGraph::new();
    g.add(LinearFactor::coordinate_difference(&[Key(0)], &[3], &[0, 1, 2], 0.0, 0.1));
    for i in 0..n {
        for j in [i + 1, i + 7] {
            if j < n {
                let coords: &[usize] = if i == blind || j == blind { &[0, 1] } else { &[0, 1, 2] };
                g.add(LinearFactor::coordinate_difference(&[Key(i), Key(j)], &[3, 3], coords, 1.0, 0.1));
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
