//! End-to-end tests of the camera-side factors on the engine: board PnP (accuracy and covariance
//! consistency), target-based LiDAR–camera calibration (board PnP + LiDAR board-plane factors,
//! solved jointly), and bundle adjustment with reprojection factors.

use nalgebra::{DMatrix, Matrix3, Matrix6, Vector2, Vector3, Vector6};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::{FactorGraph, Key, NoiseModel, Optimizer, Point3, SolverOptions, Values, SE3, SO3};
use rigcal_factors::board_pnp::{solve_board_pose, BoardPnpFactor, BoardTarget};
use rigcal_factors::camera_model::{CameraModel, Distortion};
use rigcal_factors::lidar_board_plane::{extrinsic_from_planes, fit_plane, LidarBoardPlaneFactor, Plane};
use rigcal_factors::reprojection::ReprojectionFactor;

const WIDTH: f64 = 752.0;
const HEIGHT: f64 = 480.0;

/// EuRoC cam0-like intrinsics with radial-tangential distortion.
fn camera() -> CameraModel {
    CameraModel::new(
        458.654,
        457.296,
        367.215,
        248.375,
        Distortion::RadialTangential { k1: -0.28340811, k2: 0.07395907, p1: 0.00019359, p2: 1.76187114e-05, k3: 0.0 },
    )
    .unwrap()
}

fn normal(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn in_image(uv: &Vector2<f64>) -> bool {
    uv.x >= 0.0 && uv.x < WIDTH && uv.y >= 0.0 && uv.y < HEIGHT
}

/// A 9x6 (inner corners), 0.05 m checkerboard.
fn target() -> BoardTarget {
    BoardTarget::checkerboard(6, 9, 0.05).unwrap()
}

/// A board pose at 1–3 m, tilted up to ~40° about x and y and rolled freely, whose corners
/// are all in the image.
fn board_pose(rng: &mut StdRng, camera: &CameraModel, target: &BoardTarget) -> SE3 {
    let centre = Vector3::new(0.2, 0.125, 0.0);
    loop {
        let r = SO3::exp(&Vector3::new(
            rng.random_range(-0.7..0.7),
            rng.random_range(-0.7..0.7),
            rng.random_range(-3.1..3.1),
        ));
        let depth = rng.random_range(1.0..3.0);
        let pos = Vector3::new(rng.random_range(-0.4..0.4) * depth, rng.random_range(-0.25..0.25) * depth, depth);
        let pose = SE3::new(r, pos - r.act(&centre));
        let ok = target.points().iter().all(|p| {
            let q = pose.act(p);
            q.z > 0.1 && camera.project_point(&q).is_ok_and(|uv| in_image(&uv))
        });
        if ok {
            return pose;
        }
    }
}

fn observe(camera: &CameraModel, target: &BoardTarget, pose: &SE3, sigma: f64, rng: &mut StdRng) -> Vec<Vector2<f64>> {
    target
        .points()
        .iter()
        .map(|p| camera.project_point(&pose.act(p)).unwrap() + Vector2::new(normal(rng), normal(rng)) * sigma)
        .collect()
}

/// `ξᵀ Σ⁻¹ ξ`.
fn mahalanobis(xi: &Vector6<f64>, cov: &Matrix6<f64>) -> f64 {
    (xi.transpose() * cov.try_inverse().unwrap() * xi)[0]
}

fn rotation_angle(a: &SE3, b: &SE3) -> f64 {
    a.between(b).rotation.log().norm()
}

#[test]
fn board_pnp_recovers_the_pose_and_its_covariance_is_consistent() {
    let cam = camera();
    let target = target();
    // Noise-free: exact.
    let mut rng = StdRng::seed_from_u64(100);
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..30 {
        let truth = board_pose(&mut rng, &cam, &target);
        let corners = observe(&cam, &target, &truth, 0.0, &mut rng);
        let sol = solve_board_pose(&target, &corners, &cam, 0.3).unwrap();
        let rot = rotation_angle(&sol.camera_board, &truth);
        let trans = (sol.camera_board.translation - truth.translation).norm();
        worst = (worst.0.max(rot), worst.1.max(trans));
    }
    eprintln!("noise-free board PnP: worst rotation error {:.3e} rad, translation {:.3e} m", worst.0, worst.1);
    assert!(worst.0 < 1e-6 && worst.1 < 1e-6, "{worst:?}");

    // 0.3 px noise over 100 seeds: NEES (right-perturbation error at the estimate) ~ χ²(6).
    let sigma = 0.3;
    let mut nees = Vec::new();
    let mut rms = Vec::new();
    for seed in 0..100 {
        let mut rng = StdRng::seed_from_u64(1000 + seed);
        let truth = board_pose(&mut rng, &cam, &target);
        let corners = observe(&cam, &target, &truth, sigma, &mut rng);
        let sol = solve_board_pose(&target, &corners, &cam, sigma).unwrap();
        assert!(sol.termination.converged(), "{:?}", sol.termination);
        // truth = estimate · Exp(ξ).
        let xi = sol.camera_board.between(&truth).log();
        nees.push(mahalanobis(&xi, &sol.covariance));
        rms.push(sol.rms_px);
    }
    let mean = nees.iter().sum::<f64>() / nees.len() as f64;
    let mean_rms = rms.iter().sum::<f64>() / rms.len() as f64;
    eprintln!("board PnP with 0.3 px noise: mean NEES {mean:.3} (expected 6), mean RMS {mean_rms:.3} px");
    // Sum of 100 χ²(6) is χ²(600): 99.9% interval [489, 718] → mean in [4.89, 7.18].
    assert!((4.89..7.18).contains(&mean), "mean NEES {mean}");
    // RMS per coordinate ≈ σ √(1 − 6/108).
    assert!((0.25..0.32).contains(&mean_rms), "mean RMS {mean_rms}");
}

/// One simulated board pose for the target-based calibration: corners seen by the camera and
/// LiDAR points on the board.
struct BoardShot {
    truth: SE3,
    corners: Vec<Vector2<f64>>,
    lidar: Vec<Vector3<f64>>,
}

fn lidar_camera_truth() -> SE3 {
    // LiDAR x forward, y left, z up; camera z forward, x right, y down; then a small offset.
    let base = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    let tweak = SO3::exp(&Vector3::new(0.02, -0.03, 0.05)).matrix();
    SE3::new(SO3::from_matrix(&(base * tweak)), Vector3::new(0.12, -0.06, 0.08))
}

fn simulate_shots(rng: &mut StdRng, n: usize, pixel_sigma: f64, range_sigma: f64) -> Vec<BoardShot> {
    let cam = camera();
    let target = target();
    let t_lc = lidar_camera_truth();
    (0..n)
        .map(|_| {
            let truth = board_pose(rng, &cam, &target);
            let corners = observe(&cam, &target, &truth, pixel_sigma, rng);
            // ~200 LiDAR returns on the physical board (0.6 m x 0.45 m: a 10 cm margin around the
            // corner grid),
            // with range noise along the ray from the LiDAR origin.
            let lidar = (0..200)
                .map(|_| {
                    let b = Vector3::new(rng.random_range(-0.1..0.5), rng.random_range(-0.1..0.35), 0.0);
                    let p = t_lc.act(&truth.act(&b));
                    p + p.normalize() * (range_sigma * normal(rng))
                })
                .collect();
            BoardShot { truth, corners, lidar }
        })
        .collect()
}

#[test]
fn target_based_lidar_camera_calibration_recovers_the_extrinsic() {
    let cam = camera();
    let target = target();
    let (pixel_sigma, range_sigma) = (0.3, 0.02);
    let t_lc_true = lidar_camera_truth();
    for seed in 0..3u64 {
        let mut rng = StdRng::seed_from_u64(7000 + seed);
        let shots = simulate_shots(&mut rng, 20, pixel_sigma, range_sigma);
        let x = Key::symbol('x', 0);
        let mut graph = FactorGraph::new();
        let mut values = Values::new();
        let mut cam_planes = Vec::new();
        let mut lidar_planes = Vec::new();
        for (i, s) in shots.iter().enumerate() {
            let b = Key::symbol('b', i as u64);
            let pnp = solve_board_pose(&target, &s.corners, &cam, pixel_sigma).unwrap();
            cam_planes.push(Plane::from_board_pose(&pnp.camera_board));
            lidar_planes.push(fit_plane(&s.lidar).unwrap());
            values.insert(b, pnp.camera_board).unwrap();
            graph.add(BoardPnpFactor::new(b, &target, &s.corners, cam, pixel_sigma).unwrap());
            graph.add(LidarBoardPlaneFactor::new(x, b, &s.lidar, range_sigma).unwrap());
        }
        let init = extrinsic_from_planes(&cam_planes, &lidar_planes).unwrap();
        values.insert(x, init).unwrap();
        let mut opt = Optimizer::new(&graph, &values, &[], SolverOptions::default()).unwrap();
        let summary = opt.run().unwrap().clone();
        assert!(summary.converged, "{:?}", summary.termination);
        let est = *opt.values().get::<SE3>(x).unwrap();
        let cov = opt.marginal_covariance(&[x]).unwrap().matrix;
        let cov = Matrix6::from_fn(|i, j| cov[(i, j)]);
        let xi = est.between(&t_lc_true).log();
        let rot_deg = rotation_angle(&est, &t_lc_true).to_degrees();
        let trans = (est.translation - t_lc_true.translation).norm();
        let init_rot = rotation_angle(&init, &t_lc_true).to_degrees();
        let init_trans = (init.translation - t_lc_true.translation).norm();
        let m = mahalanobis(&xi, &cov);
        let sd: Vec<f64> = (0..6).map(|k| cov[(k, k)].sqrt()).collect();
        eprintln!(
            "seed {seed}: closed form {init_rot:.3}° / {:.1} mm; joint {rot_deg:.4}° / {:.2} mm; Mahalanobis {m:.2}; \
             σ(rot) {:.4}° σ(trans) {:.2} mm; final cost {:.1} ({} residuals)",
            init_trans * 1e3,
            trans * 1e3,
            sd[..3].iter().fold(0.0f64, |a, b| a.max(*b)).to_degrees(),
            sd[3..].iter().fold(0.0f64, |a, b| a.max(*b)) * 1e3,
            summary.final_cost,
            20 * (108 + 200)
        );
        assert!(rot_deg < 0.5, "rotation error {rot_deg}°");
        assert!(trans < 0.02, "translation error {trans} m");
        // χ²(6) 99.9% quantile (the range noise along the ray is at most σ across the plane, so
        // the covariance is if anything conservative).
        assert!(m < 22.46, "Mahalanobis distance² {m}");
        for k in 0..6 {
            assert!(xi[k].abs() < 4.0 * sd[k], "component {k}: {} vs σ {}", xi[k], sd[k]);
        }
        // The board poses stay where PnP puts them (a sanity bound: at 3 m a 0.4 m board at
        // 0.3 px is good to a few tenths of a degree).
        for (i, s) in shots.iter().enumerate() {
            let b = opt.values().get::<SE3>(Key::symbol('b', i as u64)).copied().unwrap();
            assert!(rotation_angle(&b, &s.truth) < 0.05 && (b.translation - s.truth.translation).norm() < 0.05);
        }
    }
}

/// Camera poses `T_world_camera` on an arc, looking at the landmark cloud around (0, 0, 6).
fn ba_scene(rng: &mut StdRng) -> (Vec<SE3>, Vec<Vector3<f64>>) {
    let poses: Vec<SE3> = (0..6)
        .map(|i| {
            let a = (i as f64 - 2.5) * 0.12;
            let pos = Vector3::new(6.0 * a.sin(), 0.2 * (i % 2) as f64, 6.0 - 6.0 * a.cos());
            // Camera z axis towards the cloud centre (rotation about world y by a), plus a wobble.
            let r = SO3::exp(&Vector3::new(0.0, -a, 0.0)).compose(&SO3::exp(&Vector3::new(
                rng.random_range(-0.03..0.03),
                rng.random_range(-0.03..0.03),
                rng.random_range(-0.1..0.1),
            )));
            SE3::new(r, pos)
        })
        .collect();
    let landmarks = (0..150)
        .map(|_| Vector3::new(rng.random_range(-2.5..2.5), rng.random_range(-1.5..1.5), rng.random_range(4.5..8.0)))
        .collect();
    (poses, landmarks)
}

fn perturb(pose: &SE3, rng: &mut StdRng, angle: f64, dist: f64) -> SE3 {
    let xi = Vector6::from_fn(|k, _| normal(rng) * if k < 3 { angle } else { dist });
    pose.compose(&SE3::exp(&xi))
}

#[test]
fn bundle_adjustment_with_reprojection_factors() {
    let cam = camera();
    let mut rng = StdRng::seed_from_u64(42);
    let (poses, landmarks) = ba_scene(&mut rng);
    let sigma = 1.0;
    let noise = NoiseModel::isotropic(2, sigma).unwrap();
    let mut graph = FactorGraph::new();
    let mut observations = 0;
    for (j, lm) in landmarks.iter().enumerate() {
        for (i, t_wc) in poses.iter().enumerate() {
            let Ok(uv) = cam.project_point(&t_wc.inverse().act(lm)) else { continue };
            if !in_image(&uv) {
                continue;
            }
            let z = uv + Vector2::new(normal(&mut rng), normal(&mut rng)) * sigma;
            let f = ReprojectionFactor::camera_pose(
                Key::symbol('x', i as u64),
                Key::symbol('l', j as u64),
                z,
                cam,
                noise.clone(),
            )
            .unwrap();
            graph.add(f);
            observations += 1;
        }
    }
    assert!(observations > 600, "{observations} observations");
    // Initial values: poses off by ~1.5° / 10 cm, landmarks by ~15 cm; gauge: pose 0 and
    // landmark 0 held at their true values (landmark 0 fixes the scale).
    let mut values = Values::new();
    for (i, p) in poses.iter().enumerate() {
        let v = if i == 0 { *p } else { perturb(p, &mut rng, 0.025, 0.1) };
        values.insert(Key::symbol('x', i as u64), v).unwrap();
    }
    for (j, l) in landmarks.iter().enumerate() {
        let noise = if j == 0 { Vector3::zeros() } else { Vector3::from_fn(|_, _| normal(&mut rng) * 0.15) };
        values.insert(Key::symbol('l', j as u64), Point3(l + noise)).unwrap();
    }
    let fixed = [Key::symbol('x', 0), Key::symbol('l', 0)];
    let mut opt = Optimizer::new(&graph, &values, &fixed, SolverOptions::default()).unwrap();
    let summary = opt.run().unwrap().clone();
    assert!(summary.converged, "{:?}", summary.termination);
    let m = 2.0 * observations as f64;
    let rms0 = (2.0 * summary.initial_cost / m).sqrt() * sigma;
    let rms = (2.0 * summary.final_cost / m).sqrt() * sigma;
    let free = 6.0 * 5.0 + 3.0 * (landmarks.len() as f64 - 1.0);
    let expected = sigma * (1.0 - free / m).sqrt();
    let result = opt.values();
    let pose_keys: Vec<Key> = (1..poses.len() as u64).map(|i| Key::symbol('x', i)).collect();
    let cov = opt.marginal_covariance(&pose_keys).unwrap();
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    for (i, k) in pose_keys.iter().enumerate() {
        let est = result.get::<SE3>(*k).unwrap();
        let truth = &poses[i + 1];
        let xi = est.between(truth).log();
        let c = cov.block(*k).unwrap();
        let c6 = Matrix6::from_fn(|a, b| c[(a, b)]);
        let md = mahalanobis(&xi, &c6);
        worst = (
            worst.0.max(rotation_angle(est, truth)),
            worst.1.max((est.translation - truth.translation).norm()),
            worst.2.max(md),
        );
        assert!(md < 22.46, "pose {}: Mahalanobis distance² {md}", i + 1);
    }
    eprintln!(
        "BA: {observations} observations, RMS {rms0:.2} px → {rms:.3} px (expected {expected:.3}), {} iterations; \
         worst pose error {:.2e} rad / {:.2} mm, worst Mahalanobis {:.2}",
        summary.iterations,
        worst.0,
        worst.1 * 1e3,
        worst.2
    );
    assert!(rms0 > 5.0, "initial RMS {rms0}");
    assert!((rms - expected).abs() < 0.1 * expected, "RMS {rms} vs expected {expected}");
    assert!(worst.0 < 5e-3 && worst.1 < 0.03, "{worst:?}");
    // Landmarks recovered to within a few centimetres at 4.5–8 m.
    let mut lm_err = 0.0f64;
    for (j, l) in landmarks.iter().enumerate() {
        lm_err = lm_err.max((result.get::<Point3>(Key::symbol('l', j as u64)).unwrap().0 - l).norm());
    }
    assert!(lm_err < 0.3, "worst landmark error {lm_err}");
}

#[test]
fn extrinsic_from_reprojection_with_known_body_poses_and_landmarks() {
    // A rig: body poses and landmarks known (held fixed); the extrinsic T_body_camera and the
    // intrinsics are estimated through ReprojectionFactor's [T_world_body, T_body_camera,
    // landmark, intrinsics] keys.
    let cam = camera();
    let mut rng = StdRng::seed_from_u64(5);
    let t_bc = SE3::new(SO3::exp(&Vector3::new(-1.2, 0.1, -1.5)), Vector3::new(0.05, -0.02, 0.1));
    let (cam_poses, landmarks) = ba_scene(&mut rng);
    let bodies: Vec<SE3> = cam_poses.iter().map(|t_wc| t_wc.compose(&t_bc.inverse())).collect();
    let (x, k) = (Key::symbol('e', 0), Key::symbol('k', 0));
    let mut graph = FactorGraph::new();
    let mut values = Values::new();
    let mut fixed = Vec::new();
    let noise = NoiseModel::isotropic(2, 0.5).unwrap();
    for (i, b) in bodies.iter().enumerate() {
        let bk = Key::symbol('x', i as u64);
        values.insert(bk, *b).unwrap();
        fixed.push(bk);
        for (j, l) in landmarks.iter().enumerate() {
            let Ok(uv) = cam.project_point(&t_bc.inverse().act(&b.inverse().act(l))) else { continue };
            if !in_image(&uv) {
                continue;
            }
            let z = uv + Vector2::new(normal(&mut rng), normal(&mut rng)) * 0.5;
            let lk = Key::symbol('l', j as u64);
            graph.add(ReprojectionFactor::new(bk, x, lk, z, cam, noise.clone()).unwrap().with_intrinsics(k));
        }
    }
    for (j, l) in landmarks.iter().enumerate() {
        let lk = Key::symbol('l', j as u64);
        values.insert(lk, Point3(*l)).unwrap();
        fixed.push(lk);
    }
    values.insert(x, perturb(&t_bc, &mut rng, 0.03, 0.05)).unwrap();
    let mut p0 = cam.parameters();
    p0[0] *= 1.02;
    p0[1] *= 0.98;
    p0[2] += 5.0;
    p0[4] = -0.25;
    values.insert(k, rigcal_engine::VectorVariable::from_slice(&p0)).unwrap();
    let mut opt = Optimizer::new(&graph, &values, &fixed, SolverOptions::default()).unwrap();
    let summary = opt.run().unwrap().clone();
    assert!(summary.converged, "{:?}", summary.termination);
    let est = *opt.values().get::<SE3>(x).unwrap();
    let intr = opt.values().get::<rigcal_engine::VectorVariable>(k).unwrap().0.clone();
    let cov = opt.marginal_covariance(&[x]).unwrap().matrix;
    let xi = est.between(&t_bc).log();
    let md = mahalanobis(&xi, &Matrix6::from_fn(|a, b| cov[(a, b)]));
    let truth = DMatrix::from_column_slice(9, 1, &cam.parameters());
    eprintln!(
        "extrinsic + intrinsics from reprojection: {:.2e} rad / {:.2} mm, Mahalanobis {md:.2}, fx error {:.3} px",
        rotation_angle(&est, &t_bc),
        (est.translation - t_bc.translation).norm() * 1e3,
        (intr[0] - truth[0]).abs()
    );
    // With the intrinsics free, the camera rotation trades off against the principal point
    // (a few mrad here): judge the error by the covariance, and loosely in absolute terms.
    assert!(rotation_angle(&est, &t_bc) < 1e-2);
    assert!((est.translation - t_bc.translation).norm() < 0.02);
    assert!(md < 22.46, "{md}");
    assert!((intr[0] - truth[0]).abs() < 2.0 && (intr[2] - truth[2]).abs() < 2.0);
}
