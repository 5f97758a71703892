//! Serialization of graphs holding every factor type, and the g2o reader / writer.

use nalgebra::{Vector2, Vector6};
use rigcal_engine::{FactorGraph, Key, NoiseModel, RobustKernel, Values, SE2, SE3};
use rigcal_factors::{BetweenSE2, BetweenSE3, PriorSE2, PriorSE3};
use rigcal_io::graph::g2o::{self, G2oError, NonPositiveDefinite};
use std::path::Path;

fn data(rel: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel)
}

#[test]
fn a_graph_of_every_factor_type_round_trips_through_json() {
    let p = SE3::exp(&Vector6::new(0.1, 0.2, -0.3, 1.0, 2.0, 3.0));
    let q = SE2::new(0.4, Vector2::new(1.0, -1.0));
    let mut g = FactorGraph::new();
    g.add(BetweenSE3::new(Key(0), Key(1), p, NoiseModel::diagonal(&[0.1, 0.1, 0.1, 0.5, 0.5, 0.5]).unwrap()));
    g.add(BetweenSE3::new(Key(1), Key(0), p.inverse(), NoiseModel::unit(6)).with_robust(RobustKernel::Huber(1.0)));
    g.add(PriorSE3::new(Key(0), SE3::identity(), NoiseModel::isotropic(6, 0.01).unwrap()));
    g.add(BetweenSE2::new(Key(10), Key(11), q, NoiseModel::unit(3)));
    g.add(PriorSE2::new(Key(10), SE2::identity(), NoiseModel::unit(3)));
    let mut v = Values::new();
    v.insert(Key(0), SE3::identity()).unwrap();
    v.insert(Key(1), SE3::exp(&Vector6::new(0.0, 0.1, 0.0, 0.5, 0.0, 0.0))).unwrap();
    v.insert(Key(10), SE2::new(0.1, Vector2::new(0.0, 0.2))).unwrap();
    v.insert(Key(11), SE2::new(-0.3, Vector2::new(2.0, 0.2))).unwrap();
    let json = serde_json::to_string(&g).unwrap();
    for name in ["BetweenSE3", "PriorSE3", "BetweenSE2", "PriorSE2", "huber"] {
        assert!(json.contains(name), "{name} missing in {json}");
    }
    let back: FactorGraph = serde_json::from_str(&json).unwrap();
    let vback: Values = serde_json::from_str(&serde_json::to_string(&v).unwrap()).unwrap();
    assert_eq!(back.len(), g.len());
    assert_eq!(g.cost(&v).unwrap(), back.cost(&vback).unwrap());
    assert!(g.cost(&v).unwrap() > 0.0);
}

#[test]
fn g2o_write_then_read_gives_the_same_graph() {
    for (file, is_3d) in [("posegraph/smallGrid3D.g2o", true), ("posegraph2d/intel.g2o", false)] {
        let a = g2o::read(&data(file), NonPositiveDefinite::Error).unwrap();
        assert_eq!(a.is_3d, is_3d);
        let text = g2o::to_string(&a.graph, &a.values, &[Key(0)]).unwrap();
        let b = g2o::parse(&text, Path::new("roundtrip.g2o"), NonPositiveDefinite::Error).unwrap();
        assert_eq!(b.fixed, vec![Key(0)]);
        assert_eq!(a.graph.len(), b.graph.len());
        let (ca, cb) = (a.graph.cost(&a.values).unwrap(), b.graph.cost(&b.values).unwrap());
        assert!((ca - cb).abs() <= 1e-9 * ca, "{file}: cost {ca} vs {cb}");
    }
}

#[test]
fn g2o_cost_matches_gtsam_initial_error() {
    // GTSAM 4.3 `graph.error` at the file's values (../shared/bench/RESULTS.md, chi2 = 2 error).
    for (file, chi2) in [
        ("posegraph/sphere2500.g2o", 2.611315e6),
        ("posegraph/parking-garage.g2o", 1.672720e4),
        ("posegraph/smallGrid3D.g2o", 1.677887e5),
        ("posegraph2d/input_M3500_g2o.g2o", 2.634713e6),
        ("posegraph2d/intel.g2o", 5.539958e2),
    ] {
        let g = g2o::read(&data(file), NonPositiveDefinite::Error).unwrap();
        let c = 2.0 * g.graph.cost(&g.values).unwrap();
        assert!((c - chi2).abs() <= 1e-6 * chi2, "{file}: chi2 {c} vs GTSAM {chi2}");
    }
}

#[test]
fn edges_only_files_are_chained_from_odometry() {
    let g = g2o::read(&data("posegraph2d/manhattan.g2o"), NonPositiveDefinite::Error).unwrap();
    assert!(g.chained_initialization);
    assert_eq!(g.values.len(), 3500);
    // Odometry edges are satisfied exactly by the chained poses.
    let f = &g.graph.factors()[0];
    let vars: Vec<&dyn rigcal_engine::Variable> = f.keys().iter().map(|k| g.values.get_dyn(*k).unwrap()).collect();
    let mut r = [1.0; 3];
    f.evaluate(&vars, &mut r, None).unwrap();
    assert!(r.iter().all(|x| x.abs() < 1e-9), "{r:?}");
}

#[test]
fn malformed_g2o_lines_are_reported_with_their_line() {
    let cases = [
        ("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0\n", "t.g2o:2:", "expected 4 values"),
        ("VERTEX_SE2 0 0 0 0\nBOGUS 1 2\n", "t.g2o:2:", "unknown record 'BOGUS'"),
        ("VERTEX_SE2 0 0 x 0\n", "t.g2o:1:", "not a number"),
        ("VERTEX_SE2 0 0 nan 0\n", "t.g2o:1:", "finite"),
        ("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 0\n", "t.g2o:1:", "quaternion"),
        ("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 5 1 0 0 1 0 0 1 0 1\n", "t.g2o:", "vertex 5"),
        ("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 0 1 0 0 1 0 0 1 0 1\n", "t.g2o:2:", "itself"),
        ("VERTEX_SE2 -1 0 0 0\n", "t.g2o:1:", "non-negative integer"),
        ("", "t.g2o:", "no vertices"),
        ("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 0 1 0 0\n", "t.g2o:", "defined twice"),
        (
            "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 -1 0 1\n",
            "t.g2o:",
            "not positive definite",
        ),
    ];
    for (text, at, what) in cases {
        let e = g2o::parse(text, Path::new("t.g2o"), NonPositiveDefinite::Error).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with(at) && msg.contains(what), "{text:?}: got '{msg}', expected '{at}' and '{what}'");
    }
    assert!(matches!(g2o::read(Path::new("/nonexistent.g2o"), NonPositiveDefinite::Error), Err(G2oError::Io { .. })));
    // The same indefinite matrix is accepted, projected and counted on request.
    let g = g2o::parse(cases[10].0, Path::new("t.g2o"), NonPositiveDefinite::Project).unwrap();
    assert_eq!(g.projected_edges, 1);
}
