//! A graph holding one factor of every type of `rigcal-factors` (and the engine's generic
//! prior) goes through JSON and back (typetag): same factor types in the same order, same keys,
//! and the same cost at the same values. (The chordal initialization's internal linear
//! factors are built only inside it and are exercised by its own tests.)

use nalgebra::{Matrix6, Vector2, Vector3, Vector6};
use rigcal_engine::{FactorGraph, Key, NoiseModel, Point3, Values, VariablePrior, VectorVariable, SE3};
use rigcal_factors::hand_eye::HandEyeReference;
use rigcal_factors::lidar_trajectory_prior::LidarPriorReference;
use rigcal_factors::{
    BetweenSE2, BetweenSE3, BoardPnpFactor, BoardTarget, CameraModel, Distortion, HandEyeFactor, LidarBoardPlaneFactor,
    LidarTrajectoryPrior, MeasuredMotion, PoseSnippet, PriorSE2, PriorSE3, ReprojectionFactor, SnavelyCamera,
    SnavelyReprojection, SpeedDependentNoise, VoBetweenFactor,
};

fn pose(a: f64, b: f64, c: f64, x: f64, y: f64, z: f64) -> SE3 {
    SE3::exp(&Vector6::new(a, b, c, x, y, z))
}

#[test]
fn a_graph_with_every_factor_type_round_trips_through_json() {
    let k = |c: char, i: u64| Key::symbol(c, i);
    let (x, s, d) = (k('X', 0), k('s', 0), k('d', 0));
    let mut values = Values::new();
    let t_lc = pose(0.3, -0.2, 0.1, 0.1, 0.2, -0.1);
    values.insert(x, t_lc).unwrap();
    values.insert(s, VectorVariable::scalar(2.5)).unwrap();
    values.insert(d, VectorVariable::scalar(0.01)).unwrap();
    for i in 0..3 {
        values.insert(k('c', i), pose(0.1 * i as f64, 0.2, -0.1, i as f64, 0.5, 4.0)).unwrap();
    }
    values.insert(k('l', 0), Point3::new(0.2, -0.1, 8.0)).unwrap();
    values.insert(k('b', 0), pose(0.1, 0.2, 0.0, -0.2, 0.1, 2.0)).unwrap();
    values.insert(k('q', 0), rigcal_engine::SE2::new(0.2, Vector2::new(1.0, 2.0))).unwrap();
    values.insert(k('q', 1), rigcal_engine::SE2::new(0.4, Vector2::new(2.0, 2.5))).unwrap();
    values.insert(k('t', 0), VectorVariable::from_slice(&[1.0, 2.0, 3.0])).unwrap();
    values.insert(k('S', 0), SnavelyCamera::from_bal(&[0.1, 0.2, 0.3, 0.1, 0.2, 0.3, 500.0, 0.01, 0.001])).unwrap();
    values.insert(k('P', 0), Point3::new(0.5, -0.3, -6.0)).unwrap();

    let mut g = FactorGraph::new();
    let unit6 = NoiseModel::unit(6);
    g.add(BetweenSE3::new(k('c', 0), k('c', 1), pose(0.1, 0.0, 0.0, 1.0, 0.0, 0.0), unit6.clone()));
    g.add(PriorSE3::new(k('c', 0), pose(0.0, 0.2, -0.1, 0.0, 0.5, 4.0), unit6.clone()));
    g.add(BetweenSE2::new(
        k('q', 0),
        k('q', 1),
        rigcal_engine::SE2::new(0.1, Vector2::new(1.0, 0.0)),
        NoiseModel::unit(3),
    ));
    g.add(PriorSE2::new(k('q', 0), rigcal_engine::SE2::identity(), NoiseModel::unit(3)));
    g.add(
        VariablePrior::new(k('t', 0), Box::new(VectorVariable::from_slice(&[1.0, 2.0, 2.0])), NoiseModel::unit(3))
            .unwrap(),
    );
    g.add(SnavelyReprojection::new(k('S', 0), k('P', 0), Vector2::new(10.0, -4.0), NoiseModel::unit(2)));
    // Hand-eye with scale and time offset, VO between with speed-dependent noise, LiDAR prior.
    let cov = Matrix6::from_diagonal(&Vector6::new(1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3));
    let a = pose(0.2, 0.1, 0.0, 0.5, 0.1, 0.0);
    let stamps: Vec<f64> = (0..6).map(|i| 0.1 * i as f64).collect();
    let cams: Vec<SE3> = (0..6).map(|i| pose(0.05 * i as f64, 0.0, 0.02, 0.3 * i as f64, 0.0, 0.0)).collect();
    let snippet = PoseSnippet::new(stamps, cams).unwrap();
    let reference = HandEyeReference::new(t_lc, 2.5, 0.01);
    g.add(
        HandEyeFactor::with_time_offset(
            x,
            Some(s),
            d,
            MeasuredMotion::new(a, cov),
            [0.2, 0.3],
            snippet.clone(),
            cov,
            reference,
        )
        .unwrap(),
    );
    g.add(
        HandEyeFactor::with_scale(x, s, MeasuredMotion::new(a, cov), MeasuredMotion::new(a, cov), reference).unwrap(),
    );
    let vo_noise = SpeedDependentNoise::from_std_devs([0.01, 0.01, 0.01, 0.05, 0.05, 0.05], 0.1, 2.0).unwrap();
    g.add(VoBetweenFactor::with_scale(k('c', 1), k('c', 2), s, a, 0.1, &vo_noise, 2.5).unwrap());
    g.add(
        LidarTrajectoryPrior::with_time_offset(
            k('c', 2),
            x,
            d,
            0.25,
            snippet,
            cov,
            LidarPriorReference::new(t_lc, 0.01),
        )
        .unwrap(),
    );
    // Camera side: reprojection, board PnP, LiDAR board plane.
    let camera = CameraModel::new(
        500.0,
        510.0,
        320.0,
        240.0,
        Distortion::RadialTangential { k1: -0.1, k2: 0.01, p1: 1e-4, p2: -1e-4, k3: 0.0 },
    )
    .unwrap();
    g.add(
        ReprojectionFactor::camera_pose(k('c', 0), k('l', 0), Vector2::new(300.0, 200.0), camera, NoiseModel::unit(2))
            .unwrap(),
    );
    let board = BoardTarget::checkerboard(3, 4, 0.05).unwrap();
    let corners: Vec<Vector2<f64>> =
        (0..12).map(|i| Vector2::new(300.0 + 10.0 * (i % 4) as f64, 200.0 + 10.0 * (i / 4) as f64)).collect();
    g.add(BoardPnpFactor::new(k('b', 0), &board, &corners, camera, 0.5).unwrap());
    let plane_points = [Vector3::new(1.0, 0.0, 2.0), Vector3::new(0.0, 1.0, 2.1), Vector3::new(1.0, 1.0, 2.05)];
    g.add(LidarBoardPlaneFactor::new(x, k('b', 0), &plane_points, 0.02).unwrap());
    let json = serde_json::to_string(&g).unwrap();
    let back: FactorGraph = serde_json::from_str(&json).unwrap();
    assert_eq!(back.len(), g.len());
    for (a, b) in g.factors().iter().zip(back.factors()) {
        assert_eq!(a.type_name(), b.type_name());
        assert_eq!(a.keys(), b.keys());
    }
    let (c1, c2) = (g.cost(&values).unwrap(), back.cost(&values).unwrap());
    assert!(c1.is_finite() && c1 > 0.0);
    assert_eq!(c1.to_bits(), c2.to_bits(), "cost {c1} vs {c2} after the round trip");
    // Every factor type of the crate is in the graph.
    let mut names: Vec<&str> = g.factors().iter().map(|f| f.type_name()).collect();
    names.sort();
    names.dedup();
    for expected in [
        "BetweenSE3",
        "PriorSE3",
        "BetweenSE2",
        "PriorSE2",
        "VariablePrior",
        "SnavelyReprojection",
        "HandEyeFactor",
        "VoBetweenFactor",
        "LidarTrajectoryPrior",
        "ReprojectionFactor",
        "BoardPnpFactor",
        "LidarBoardPlaneFactor",
    ] {
        assert!(names.contains(&expected), "{expected} missing from {names:?}");
    }
}

/// The serialized layout of the factors: `keys`, `noise` and (only when set) `robust` at the top
/// level next to the factor's own fields, as when every factor declared them itself; the ICP
/// factors keep their per-correspondence `kernel`. A fixed-arity factor refuses another number
/// of keys when read back.
#[test]
fn factor_fields_sit_at_the_top_level_of_the_json() {
    use rigcal_engine::{Factor, RobustKernel};
    use rigcal_factors::{IcpPointToPlaneFactor, ImuBiasRandomWalk, LidarBoardRangeFactor, PlaneCorrespondence};
    let fields = |f: Box<dyn Factor>| -> Vec<String> {
        let v = serde_json::to_value(&f).unwrap();
        let mut names: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        names.sort();
        names
    };
    let names = |list: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = list.iter().map(|s| s.to_string()).collect();
        v.sort();
        v
    };
    let k = |i: u64| Key::symbol('x', i);
    let between = BetweenSE3::new(k(0), k(1), SE3::identity(), NoiseModel::unit(6));
    assert_eq!(fields(Box::new(between.clone())), names(&["type", "keys", "measured", "noise"]));
    let robust = between.with_robust(RobustKernel::Huber(1.0));
    assert_eq!(fields(Box::new(robust.clone())), names(&["type", "keys", "measured", "noise", "robust"]));
    let bias = ImuBiasRandomWalk::new(k(0), k(1), 1e-3, 1e-4, 0.1).unwrap();
    assert_eq!(fields(Box::new(bias)), names(&["type", "keys", "noise"]));
    let camera = CameraModel::new(500.0, 500.0, 320.0, 240.0, Distortion::None).unwrap();
    let reprojection = ReprojectionFactor::new(k(0), k(1), k(2), Vector2::new(1.0, 2.0), camera, NoiseModel::unit(2))
        .unwrap()
        .with_intrinsics(k(3));
    assert_eq!(
        fields(Box::new(reprojection)),
        names(&["type", "keys", "measured", "camera", "has_intrinsics", "noise"])
    );
    let plane_points = [Vector3::new(1.0, 0.0, 2.0), Vector3::new(0.0, 1.0, 2.1), Vector3::new(1.0, 1.0, 2.05)];
    let range = LidarBoardRangeFactor::new(k(0), k(1), &plane_points, 0.02).unwrap();
    let v = serde_json::to_value(&(Box::new(range) as Box<dyn Factor>)).unwrap();
    let mut board: Vec<String> = v["board"].as_object().unwrap().keys().cloned().collect();
    board.sort();
    assert_eq!(board, names(&["keys", "points", "noise"]));
    let c = PlaneCorrespondence { point: Vector3::new(1.0, 2.0, 3.0), target: Vector3::zeros(), normal: Vector3::z() };
    let icp = IcpPointToPlaneFactor::new(k(0), vec![c], 0.01).unwrap().with_robust(RobustKernel::Cauchy(1.0));
    assert!(icp.robust_kernel().is_none());
    assert_eq!(fields(Box::new(icp)), names(&["type", "keys", "correspondences", "sigma", "noise", "kernel"]));
    // Two keys for a one-key prior: refused, as before.
    let mut json =
        serde_json::to_value(&(Box::new(PriorSE3::new(k(0), SE3::identity(), NoiseModel::unit(6))) as Box<dyn Factor>))
            .unwrap();
    json["keys"] = serde_json::to_value([k(0), k(1)]).unwrap();
    assert!(serde_json::from_value::<Box<dyn Factor>>(json).is_err());
    let back: Box<dyn Factor> =
        serde_json::from_value(serde_json::to_value(&(Box::new(robust) as Box<dyn Factor>)).unwrap()).unwrap();
    assert_eq!(back.robust_kernel(), Some(&RobustKernel::Huber(1.0)));
}
