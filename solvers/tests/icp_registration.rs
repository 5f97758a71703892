//! ICP registration: a synthetic structured scene with noise and 20 % outliers registered with
//! both metrics, and degeneracy reports (one plane, a corridor).

use nalgebra::{Vector3, Vector6};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::{RobustKernel, SE3};
use rigcal_factors::point_cloud_map::{MapOptions, PointCloudMap};
use rigcal_solvers::icp_registration::{register_icp, IcpError, IcpMetric, IcpOptions};

fn normal(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn random_vec(rng: &mut StdRng, scale: f64) -> Vector3<f64> {
    Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)) * scale
}

fn random_pose(rng: &mut StdRng, angle: f64, translation: f64) -> SE3 {
    let w = random_vec(rng, angle);
    let v = random_vec(rng, translation);
    SE3::exp(&Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z))
}

/// A rectangle `origin + a u + b v`, `a, b ∈ [0, 1]`.
struct Rect {
    origin: Vector3<f64>,
    u: Vector3<f64>,
    v: Vector3<f64>,
}

fn rect(origin: [f64; 3], u: [f64; 3], v: [f64; 3]) -> Rect {
    Rect { origin: Vector3::from(origin), u: Vector3::from(u), v: Vector3::from(v) }
}

/// Samples `n` points on the rectangles, proportionally to their areas.
fn sample(rng: &mut StdRng, rects: &[Rect], n: usize) -> Vec<Vector3<f64>> {
    let areas: Vec<f64> = rects.iter().map(|r| r.u.cross(&r.v).norm()).collect();
    let total: f64 = areas.iter().sum();
    let mut out = Vec::with_capacity(n);
    for (r, a) in rects.iter().zip(&areas) {
        let k = (n as f64 * a / total).round() as usize;
        for _ in 0..k {
            out.push(r.origin + r.u * rng.random::<f64>() + r.v * rng.random::<f64>());
        }
    }
    out
}

/// A room 8 × 6 × 3 m (floor, three walls) with a 1 × 1.5 × 1 m box on the floor.
fn room() -> Vec<Rect> {
    vec![
        rect([0.0, 0.0, 0.0], [8.0, 0.0, 0.0], [0.0, 6.0, 0.0]),
        rect([0.0, 0.0, 0.0], [0.0, 6.0, 0.0], [0.0, 0.0, 3.0]),
        rect([0.0, 0.0, 0.0], [8.0, 0.0, 0.0], [0.0, 0.0, 3.0]),
        rect([8.0, 0.0, 0.0], [0.0, 6.0, 0.0], [0.0, 0.0, 3.0]),
        rect([3.0, 2.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.5, 0.0]),
        rect([3.0, 2.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        rect([3.0, 3.5, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        rect([3.0, 2.0, 0.0], [0.0, 1.5, 0.0], [0.0, 0.0, 1.0]),
        rect([4.0, 2.0, 0.0], [0.0, 1.5, 0.0], [0.0, 0.0, 1.0]),
    ]
}

/// The scene sampled again (other points than the map's), seen from `t_map_scan`, with
/// Gaussian noise `sigma` and a fraction `outliers` of uniform outliers in the room's volume.
fn scan_of(
    rng: &mut StdRng,
    rects: &[Rect],
    n: usize,
    t_map_scan: &SE3,
    sigma: f64,
    outliers: f64,
) -> Vec<Vector3<f64>> {
    let inv = t_map_scan.inverse();
    let mut scan: Vec<Vector3<f64>> = sample(rng, rects, n)
        .into_iter()
        .map(|q| inv.act(&q) + Vector3::new(normal(rng), normal(rng), normal(rng)) * sigma)
        .collect();
    let n_out = (scan.len() as f64 * outliers / (1.0 - outliers)).round() as usize;
    for _ in 0..n_out {
        let q = Vector3::new(rng.random_range(0.0..8.0), rng.random_range(0.0..6.0), rng.random_range(0.0..3.0));
        scan.push(inv.act(&q));
    }
    scan
}

fn pose_error(a: &SE3, b: &SE3) -> (f64, f64) {
    let d = a.between(b).log();
    (d.fixed_rows::<3>(0).norm(), a.translation.metric_distance(&b.translation))
}

fn registration_case(metric: IcpMetric, map_points: usize, sigma: f64, rot_tol: f64, trans_tol: f64) {
    let mut rng = StdRng::seed_from_u64(31);
    let scene = room();
    let map_pts = sample(&mut rng, &scene, map_points);
    let viewpoint = Vector3::new(4.0, 3.0, 1.5);
    let map = PointCloudMap::new(&map_pts, &MapOptions { viewpoint, ..MapOptions::default() }).unwrap();
    let options = IcpOptions {
        metric,
        max_correspondence_distance: 1.0,
        final_correspondence_distance: 0.1,
        shrink: 0.7,
        sigma,
        robust: Some(RobustKernel::Cauchy(1.0)),
        // Point-to-point ICP creeps along surfaces (linear convergence): more associations.
        max_iterations: 200,
        rotation_tolerance: 1e-6,
        translation_tolerance: 1e-6,
        ..IcpOptions::default()
    };
    for trial in 0..3 {
        let truth = SE3::exp(&Vector6::new(0.02, -0.03, 0.4 + 0.3 * trial as f64, 4.2, 2.7, 1.3));
        let scan = scan_of(&mut rng, &scene, 4000, &truth, 0.005, 0.2);
        let initial = truth.compose(&random_pose(&mut rng, 0.1, 0.3));
        let res = register_icp(&map, &scan, &initial, &options).unwrap();
        let (dr, dt) = pose_error(&truth, &res.pose);
        let (dr0, dt0) = pose_error(&truth, &initial);
        println!(
            "{metric:?} trial {trial}: initial error {:.4} rad {:.4} m -> {:.2e} rad {:.2e} m; {} iterations, {} inliers of {}, rms {:.4} m, {:.1} ms, σ_rot {:.1e} σ_t {:.1e}",
            dr0,
            dt0,
            dr,
            dt,
            res.iterations,
            res.inliers,
            res.scan_points,
            res.rms,
            res.seconds * 1e3,
            res.covariance[(2, 2)].sqrt(),
            res.covariance[(3, 3)].sqrt()
        );
        assert!(res.converged);
        assert!(dr < rot_tol && dt < trans_tol, "error {dr:.2e} rad, {dt:.2e} m");
        // About 80 % of the scan are surface points; most of them find a map point within 10 cm.
        assert!(res.inliers as f64 > 0.6 * res.scan_points as f64);
        assert!(res.rms < 2.0 * sigma);
        // The covariance is positive definite and its rotation part is of the size of the error
        // the noise explains (σ/√N ≈ 1e-4), not a meaningless number.
        let cov = res.covariance;
        assert!(cov.cholesky().is_some());
        assert!(cov[(0, 0)].sqrt() < 1e-3 && cov[(3, 3)].sqrt() < 1e-3);
    }
}

#[test]
fn point_to_plane_recovers_a_known_transform_with_noise_and_outliers() {
    // σ = 1 cm: the scan noise (5 mm) plus the map's deviation from its tangent planes.
    registration_case(IcpMetric::PointToPlane, 20000, 0.01, 5e-4, 2e-3);
}

#[test]
fn point_to_point_recovers_a_known_transform_with_noise_and_outliers() {
    // σ = 3 cm: point-to-point residuals are dominated by the map's point spacing (≈ 5 cm).
    registration_case(IcpMetric::PointToPoint, 40000, 0.03, 2e-3, 5e-3);
}

fn degenerate_case(rects: &[Rect], metric: IcpMetric) -> IcpError {
    let mut rng = StdRng::seed_from_u64(41);
    let map_pts = sample(&mut rng, rects, 8000);
    let viewpoint = Vector3::new(0.0, 0.0, 1.0);
    let map = PointCloudMap::new(&map_pts, &MapOptions { viewpoint, ..MapOptions::default() }).unwrap();
    let truth = SE3::exp(&Vector6::new(0.0, 0.0, 0.0, 0.1, 0.2, 0.9));
    let scan = scan_of(&mut rng, rects, 3000, &truth, 0.002, 0.0);
    let options = IcpOptions {
        metric,
        sigma: 0.01,
        max_correspondence_distance: 0.3,
        final_correspondence_distance: 0.3,
        ..IcpOptions::default()
    };
    let err = register_icp(&map, &scan, &truth, &options).unwrap_err();
    println!("{metric:?}: {err}");
    err
}

/// Fraction of `d` inside the span of the given unit tangent axes.
fn in_span(d: &Vector6<f64>, axes: &[usize]) -> f64 {
    axes.iter().map(|&a| d[a] * d[a]).sum::<f64>().sqrt() / d.norm()
}

#[test]
fn a_single_plane_is_reported_with_three_weak_directions() {
    // The floor z = 0, 10 × 10 m: free are ω_z (index 2) and v_x, v_y (3, 4).
    let plane = vec![rect([-5.0, -5.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0])];
    for metric in [IcpMetric::PointToPlane, IcpMetric::PointToPoint] {
        let err = degenerate_case(&plane, metric);
        let IcpError::Degenerate { weak_directions, eigenvalues, .. } = err else { panic!("not degenerate: {err}") };
        assert_eq!(weak_directions.len(), 3, "{eigenvalues:?}");
        for d in &weak_directions {
            assert!(in_span(d, &[2, 3, 4]) > 1.0 - 1e-6, "{d:?}");
        }
        assert!(eigenvalues[3] > 1e3 * eigenvalues[2].abs().max(1e-300));
    }
}

#[test]
fn a_corridor_is_reported_with_one_weak_direction_along_it() {
    // Two parallel walls x = ±1.5 and a floor, 20 m along y: only v_y (index 4) is free.
    let corridor = vec![
        rect([-1.5, -10.0, 0.0], [3.0, 0.0, 0.0], [0.0, 20.0, 0.0]),
        rect([-1.5, -10.0, 0.0], [0.0, 20.0, 0.0], [0.0, 0.0, 2.5]),
        rect([1.5, -10.0, 0.0], [0.0, 20.0, 0.0], [0.0, 0.0, 2.5]),
    ];
    for metric in [IcpMetric::PointToPlane, IcpMetric::PointToPoint] {
        let err = degenerate_case(&corridor, metric);
        let IcpError::Degenerate { weak_directions, .. } = err else { panic!("not degenerate: {err}") };
        assert_eq!(weak_directions.len(), 1);
        assert!(in_span(&weak_directions[0], &[4]) > 1.0 - 1e-6, "{:?}", weak_directions[0]);
    }
}

#[test]
fn too_few_correspondences_and_empty_scans_are_errors() {
    let mut rng = StdRng::seed_from_u64(51);
    let scene = room();
    let map = PointCloudMap::new(&sample(&mut rng, &scene, 5000), &MapOptions::default()).unwrap();
    let far: Vec<Vector3<f64>> = (0..100).map(|i| Vector3::new(100.0 + i as f64, 0.0, 0.0)).collect();
    let err = register_icp(&map, &far, &SE3::identity(), &IcpOptions::default()).unwrap_err();
    assert!(matches!(err, IcpError::TooFewCorrespondences { found: 0, .. }), "{err}");
    let nan = vec![Vector3::new(f64::NAN, 1.0, 1.0); 10];
    assert!(matches!(register_icp(&map, &nan, &SE3::identity(), &IcpOptions::default()), Err(IcpError::EmptyScan)));
    let bad = IcpOptions { sigma: 0.0, ..IcpOptions::default() };
    assert!(matches!(register_icp(&map, &far, &SE3::identity(), &bad), Err(IcpError::InvalidOption(_))));
}

#[test]
fn a_well_constrained_scan_far_from_its_origin_is_not_degenerate() {
    // The room seen from a scan frame 200 m away (as a scan in a map or UTM frame is): a
    // rotation about that far origin is mostly a translation of the points, so the degeneracy
    // test must look at rotations about the scan's centroid, not about its origin.
    let mut rng = StdRng::seed_from_u64(43);
    let scene = room();
    let map_pts = sample(&mut rng, &scene, 20000);
    let viewpoint = Vector3::new(4.0, 3.0, 1.5);
    let map = PointCloudMap::new(&map_pts, &MapOptions { viewpoint, ..MapOptions::default() }).unwrap();
    let truth = SE3::exp(&Vector6::new(0.01, -0.02, 0.3, -200.0, 40.0, 1.0));
    let scan = scan_of(&mut rng, &scene, 4000, &truth, 0.005, 0.0);
    let options = IcpOptions {
        sigma: 0.01,
        max_correspondence_distance: 0.3,
        final_correspondence_distance: 0.1,
        ..IcpOptions::default()
    };
    let res = register_icp(&map, &scan, &truth.compose(&random_pose(&mut rng, 0.002, 0.02)), &options)
        .unwrap_or_else(|e| panic!("flagged or failed: {e}"));
    // The error where the points are (at the origin it is the rotation error × 200 m).
    let centroid = scan.iter().sum::<Vector3<f64>>() / scan.len() as f64;
    let (dr, _) = pose_error(&truth, &res.pose);
    let dt = (res.pose.act(&centroid) - truth.act(&centroid)).norm();
    assert!(dr < 5e-4 && dt < 5e-3, "error {dr:.2e} rad, {dt:.2e} m at the centroid");
    // The same room seen from a scan frame at its middle gives the same (scaled) eigenvalues.
    let near = SE3::exp(&Vector6::new(0.01, -0.02, 0.3, 4.0, 3.0, 1.0));
    let scan_near = scan_of(&mut rng, &scene, 4000, &near, 0.005, 0.0);
    let res_near = register_icp(&map, &scan_near, &near, &options).unwrap();
    let ratio = |e: &Vector6<f64>| e[0] / e[5];
    let (far, close) = (ratio(&res.information_eigenvalues), ratio(&res_near.information_eigenvalues));
    assert!(far > 0.3 * close && far < 3.0 * close, "λ_min / λ_max {far:.2e} far, {close:.2e} near");
}
