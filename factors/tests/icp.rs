//! ICP: Jacobians of the point-to-plane and point-to-point factors (one and two pose keys, every
//! robust kernel) against central differences, the robust cost they define, normals from local
//! PCA on analytic surfaces, registration of a synthetic structured scene with noise and 20 %
//! outliers, and degeneracy reports (one plane, a corridor).

use nalgebra::{Vector3, Vector6};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::numeric::check_jacobians;
use rigcal_engine::{Factor, Key, RobustKernel, Variable, SE3};
use rigcal_factors::icp_point_to_plane::{IcpPointToPlaneFactor, PlaneCorrespondence};
use rigcal_factors::icp_point_to_point::{IcpPointToPointFactor, PointCorrespondence};
use rigcal_factors::icp_registration::{register_icp, IcpError, IcpMetric, IcpOptions};
use rigcal_factors::point_cloud_map::{MapError, MapOptions, PointCloudMap};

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

const KERNELS: [Option<RobustKernel>; 5] = [
    None,
    Some(RobustKernel::Huber(1.0)),
    Some(RobustKernel::Cauchy(1.5)),
    Some(RobustKernel::Tukey(6.0)),
    Some(RobustKernel::GemanMcClure(2.0)),
];

/// Correspondences whose residuals at `t` are a few σ (so every kernel branch is exercised).
fn plane_correspondences(rng: &mut StdRng, t: &SE3, n: usize) -> Vec<PlaneCorrespondence> {
    (0..n)
        .map(|_| {
            let p = random_vec(rng, 5.0);
            let target = t.act(&p) + random_vec(rng, 0.15);
            PlaneCorrespondence { point: p, target, normal: random_vec(rng, 1.0).normalize() }
        })
        .collect()
}

fn point_correspondences(rng: &mut StdRng, t: &SE3, n: usize) -> Vec<PointCorrespondence> {
    (0..n)
        .map(|_| {
            let p = random_vec(rng, 5.0);
            PointCorrespondence { point: p, target: t.act(&p) + random_vec(rng, 0.15) }
        })
        .collect()
}

#[test]
fn point_to_plane_jacobians_match_central_differences() {
    let mut rng = StdRng::seed_from_u64(11);
    for trial in 0..60 {
        let kernel = KERNELS[trial % KERNELS.len()];
        let a = random_pose(&mut rng, 1.5, 3.0);
        let b = random_pose(&mut rng, 1.5, 3.0);
        // One key: T_map_scan = b.
        let c = plane_correspondences(&mut rng, &b, 8);
        let mut f = IcpPointToPlaneFactor::new(Key(1), c, 0.05).unwrap();
        if let Some(k) = kernel {
            f = f.with_robust(k);
        }
        check_jacobians(&f, &[&b], 1e-6, 1e-6).unwrap();
        // Two keys: T_world_map = a, T_world_scan = b.
        let c = plane_correspondences(&mut rng, &a.between(&b), 8);
        let mut f = IcpPointToPlaneFactor::between(Key(0), Key(1), c, 0.05).unwrap();
        if let Some(k) = kernel {
            f = f.with_robust(k);
        }
        check_jacobians(&f, &[&a, &b], 1e-6, 1e-6).unwrap();
    }
}

#[test]
fn point_to_point_jacobians_match_central_differences() {
    let mut rng = StdRng::seed_from_u64(12);
    for trial in 0..60 {
        let kernel = KERNELS[trial % KERNELS.len()];
        let a = random_pose(&mut rng, 1.5, 3.0);
        let b = random_pose(&mut rng, 1.5, 3.0);
        let c = point_correspondences(&mut rng, &b, 8);
        let mut f = IcpPointToPointFactor::new(Key(1), c, 0.05).unwrap();
        if let Some(k) = kernel {
            f = f.with_robust(k);
        }
        check_jacobians(&f, &[&b], 1e-6, 1e-6).unwrap();
        let c = point_correspondences(&mut rng, &a.between(&b), 8);
        let mut f = IcpPointToPointFactor::between(Key(0), Key(1), c, 0.05).unwrap();
        if let Some(k) = kernel {
            f = f.with_robust(k);
        }
        check_jacobians(&f, &[&a, &b], 1e-6, 1e-6).unwrap();
    }
}

/// The whitened squared residual of each correspondence equals `ρ(s)`: the factor's cost is the
/// robust cost `0.5 Σ ρ(‖e_i‖²/σ²)`, not a reweighted one.
#[test]
fn whitened_residuals_square_to_the_kernel_of_each_correspondence() {
    let mut rng = StdRng::seed_from_u64(13);
    let sigma = 0.05;
    let t = random_pose(&mut rng, 1.0, 2.0);
    for kernel in KERNELS {
        let c = plane_correspondences(&mut rng, &t, 20);
        let mut f = IcpPointToPlaneFactor::new(Key(0), c.clone(), sigma).unwrap();
        let mut g = IcpPointToPointFactor::new(
            Key(0),
            c.iter().map(|c| PointCorrespondence { point: c.point, target: c.target }).collect(),
            sigma,
        )
        .unwrap();
        if let Some(k) = kernel {
            f = f.with_robust(k);
            g = g.with_robust(k);
        }
        let vars: [&dyn Variable; 1] = [&t];
        let mut r = vec![0.0; f.residual_dim()];
        f.evaluate(&vars, &mut r, None).unwrap();
        f.noise_model().whiten(&mut r);
        let mut r3 = vec![0.0; g.residual_dim()];
        g.evaluate(&vars, &mut r3, None).unwrap();
        g.noise_model().whiten(&mut r3);
        for (i, c) in c.iter().enumerate() {
            let e = c.normal.dot(&(t.act(&c.point) - c.target));
            let s = e * e / (sigma * sigma);
            let rho = kernel.map_or(s, |k| k.evaluate(s)[0]);
            assert!((r[i] * r[i] - rho).abs() <= 1e-9 * rho.max(1.0), "{kernel:?}: {} vs {rho}", r[i] * r[i]);
            assert_eq!(r[i].signum(), e.signum());
            let e3 = t.act(&c.point) - c.target;
            let s3 = e3.norm_squared() / (sigma * sigma);
            let rho3 = kernel.map_or(s3, |k| k.evaluate(s3)[0]);
            let got: f64 = r3[3 * i..3 * i + 3].iter().map(|x| x * x).sum();
            assert!((got - rho3).abs() <= 1e-9 * rho3.max(1.0), "{kernel:?}: {got} vs {rho3}");
        }
    }
}

#[test]
fn factors_reject_bad_input_and_round_trip_through_json() {
    let bad = PlaneCorrespondence { point: Vector3::zeros(), target: Vector3::zeros(), normal: Vector3::zeros() };
    assert!(IcpPointToPlaneFactor::new(Key(0), vec![bad], 0.1).is_err());
    let nan = PointCorrespondence { point: Vector3::new(f64::NAN, 0.0, 0.0), target: Vector3::zeros() };
    assert!(IcpPointToPointFactor::new(Key(0), vec![nan], 0.1).is_err());
    assert!(IcpPointToPointFactor::new(Key(0), vec![], -1.0).is_err());
    assert!(IcpPointToPointFactor::between(Key(3), Key(3), vec![], 1.0).is_err());
    let mut rng = StdRng::seed_from_u64(14);
    let t = random_pose(&mut rng, 1.0, 1.0);
    let f = IcpPointToPlaneFactor::between(Key(0), Key(1), plane_correspondences(&mut rng, &t, 5), 0.1)
        .unwrap()
        .with_robust(RobustKernel::Cauchy(1.0));
    let boxed: Box<dyn Factor> = Box::new(f);
    let json = serde_json::to_string(&boxed).unwrap();
    let back: Box<dyn Factor> = serde_json::from_str(&json).unwrap();
    let a = SE3::identity();
    let (mut r1, mut r2) = (vec![0.0; 5], vec![0.0; 5]);
    boxed.evaluate(&[&a, &t], &mut r1, None).unwrap();
    back.evaluate(&[&a, &t], &mut r2, None).unwrap();
    assert_eq!(r1, r2);
}

// ---- normals from PCA ----

#[test]
fn pca_normals_on_a_plane_match_the_plane_normal() {
    let mut rng = StdRng::seed_from_u64(21);
    let n0 = Vector3::new(0.3, -0.5, 0.8).normalize();
    let u = n0.cross(&Vector3::x()).normalize();
    let v = n0.cross(&u);
    let origin = Vector3::new(1.0, 2.0, -0.5);
    let mut pts: Vec<Vector3<f64>> =
        (0..1500).map(|_| origin + u * rng.random_range(-2.0..2.0) + v * rng.random_range(-2.0..2.0)).collect();
    pts.push(Vector3::new(f64::NAN, 0.0, 0.0)); // dropped
    let viewpoint = origin + n0 * 3.0;
    let map = PointCloudMap::new(&pts, &MapOptions { viewpoint, ..MapOptions::default() }).unwrap();
    assert_eq!(map.len(), 1500);
    // A few random 10-neighbourhoods are elongated (λ_1 < 0.05 λ_2) and flagged non-planar.
    assert!(map.planar_count() >= 1485, "planar {} of 1500", map.planar_count());
    for (n, c) in map.normals().iter().zip(map.curvature()) {
        assert!(n.dot(&n0) > 1.0 - 1e-10, "normal {n:?} vs {n0:?}");
        assert!(*c < 1e-12);
    }
}

#[test]
fn pca_normals_on_a_sphere_match_the_radial_direction() {
    // Fibonacci sphere, radius 2, 20000 points (spacing ≈ 0.05 m). PCA gives the normal of the
    // sphere at its neighbourhood's centroid, a fraction of the spacing from the point, so the
    // error is a fraction of spacing / radius ≈ 1.4°.
    let centre = Vector3::new(0.5, -1.0, 2.0);
    let radius = 2.0;
    let n = 20000;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let pts: Vec<Vector3<f64>> = (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            centre + Vector3::new(r * phi.cos(), r * phi.sin(), z) * radius
        })
        .collect();
    let map = PointCloudMap::new(&pts, &MapOptions { viewpoint: centre, ..MapOptions::default() }).unwrap();
    let (mut worst, mut mean): (f64, f64) = (0.0, 0.0);
    for (q, nrm) in map.points().iter().zip(map.normals()) {
        let inward = (centre - q).normalize();
        let err = nrm.dot(&inward).clamp(-1.0, 1.0).acos();
        worst = worst.max(err);
        mean += err / n as f64;
    }
    println!("sphere normals: mean error {:.3}°, worst {:.3}°", mean.to_degrees(), worst.to_degrees());
    assert!(mean < 0.5f64.to_radians() && worst < 1.0f64.to_radians());
    // Curved but locally planar at this density: all flagged planar, with small curvature.
    assert_eq!(map.planar_count(), n);
    assert!(map.curvature().iter().all(|c| *c > 0.0 && *c < 0.01));
}

#[test]
fn line_like_neighbourhoods_are_not_planar_and_tiny_maps_are_errors() {
    let pts: Vec<Vector3<f64>> = (0..100).map(|i| Vector3::new(i as f64 * 0.1, 0.0, 0.001 * (i % 2) as f64)).collect();
    let map = PointCloudMap::new(&pts, &MapOptions::default()).unwrap();
    assert_eq!(map.planar_count(), 0);
    let few = vec![Vector3::zeros(); 5];
    assert!(matches!(PointCloudMap::new(&few, &MapOptions::default()), Err(MapError::TooFewPoints { .. })));
    let nan = vec![Vector3::new(f64::NAN, 0.0, 0.0); 50];
    assert!(matches!(PointCloudMap::new(&nan, &MapOptions::default()), Err(MapError::TooFewPoints { found: 0, .. })));
}

// ---- registration ----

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
