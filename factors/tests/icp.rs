//! ICP factors: Jacobians of the point-to-plane and point-to-point factors (one and two pose
//! keys, every robust kernel) against central differences, the robust cost they define, and
//! normals from local PCA on analytic surfaces. (Registration is tested in `rigcal-solvers`.)

use nalgebra::{Vector3, Vector6};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::numeric::check_jacobians;
use rigcal_engine::{Factor, Key, RobustKernel, Variable, SE3};
use rigcal_factors::icp_point_to_plane::{IcpPointToPlaneFactor, PlaneCorrespondence};
use rigcal_factors::icp_point_to_point::{IcpPointToPointFactor, PointCorrespondence};
use rigcal_factors::point_cloud_map::{MapError, MapOptions, PointCloudMap};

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
