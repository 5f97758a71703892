//! Closed-form hand-eye with scale and its RANSAC: exact on noise-free motions, accurate on noisy
//! ones, planar motion handled (yaw from translations, the height reported weak and held), one
//! scale per VO map segment, VO failures rejected.

use nalgebra::{Vector3, Vector6};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::{SE3, SO3};
use rigcal_solvers::hand_eye_closed_form::{
    solve_hand_eye, solve_hand_eye_ransac, ClosedFormError, ClosedFormOptions, MotionPair, RansacOptions,
};

fn x_true() -> SE3 {
    SE3::new(SO3::exp(&Vector3::new(1.1, -0.4, 0.7)), Vector3::new(0.12, -0.07, 0.25))
}

fn gauss(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// A LiDAR motion `A` and the camera motion `B = D_s(X⁻¹ A X)` it implies.
fn pair_from(a: SE3, x: &SE3, scale: f64, segment: usize) -> MotionPair {
    let b_metric = x.inverse().compose(&a).compose(x);
    MotionPair { lidar: a, camera: SE3::new(b_metric.rotation, b_metric.translation * scale), segment }
}

fn random_motion(rng: &mut StdRng, rot: f64, trans: f64) -> SE3 {
    let w = Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * rot;
    let t = Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * trans;
    SE3::new(SO3::exp(&w), t)
}

fn add_noise(rng: &mut StdRng, p: &SE3, rot: f64, trans: f64) -> SE3 {
    let xi = Vector6::new(
        gauss(rng) * rot,
        gauss(rng) * rot,
        gauss(rng) * rot,
        gauss(rng) * trans,
        gauss(rng) * trans,
        gauss(rng) * trans,
    );
    p.compose(&SE3::exp(&xi))
}

fn rot_err_deg(a: &SE3, b: &SE3) -> f64 {
    a.rotation.inverse().compose(&b.rotation).log().norm().to_degrees()
}

#[test]
fn noise_free_motion_gives_the_exact_extrinsic_and_scale() {
    let mut rng = StdRng::seed_from_u64(1);
    let pairs: Vec<MotionPair> =
        (0..30).map(|_| pair_from(random_motion(&mut rng, 0.3, 0.5), &x_true(), 2.5, 0)).collect();
    let s = solve_hand_eye(&pairs, &ClosedFormOptions::default()).unwrap();
    assert!(!s.planar);
    assert!(rot_err_deg(&s.extrinsic, &x_true()) < 1e-9);
    assert!((s.extrinsic.translation - x_true().translation).norm() < 1e-9);
    assert!((s.scales[0] - 2.5).abs() < 1e-9);
    assert!(s.weak_translation.is_empty() && s.undetermined_scales.is_empty());
    assert!(s.rms_rotation < 1e-9 && s.rms_translation < 1e-9);

    // A metric camera: no scale unknown.
    let metric: Vec<MotionPair> =
        (0..30).map(|_| pair_from(random_motion(&mut rng, 0.3, 0.5), &x_true(), 1.0, 0)).collect();
    let opts = ClosedFormOptions { estimate_scale: false, ..ClosedFormOptions::default() };
    let s = solve_hand_eye(&metric, &opts).unwrap();
    assert!((s.extrinsic.translation - x_true().translation).norm() < 1e-9);
    assert_eq!(s.scales, vec![1.0]);
}

#[test]
fn each_vo_map_segment_gets_its_own_scale() {
    let mut rng = StdRng::seed_from_u64(2);
    let mut pairs = Vec::new();
    for (segment, scale) in [(0, 0.4), (1, 3.0), (2, 1.7)] {
        for _ in 0..15 {
            pairs.push(pair_from(random_motion(&mut rng, 0.3, 0.5), &x_true(), scale, segment));
        }
    }
    let s = solve_hand_eye(&pairs, &ClosedFormOptions::default()).unwrap();
    for (k, want) in [0.4, 3.0, 1.7].iter().enumerate() {
        assert!((s.scales[k] / want - 1.0).abs() < 1e-9, "segment {k}: {} vs {want}", s.scales[k]);
    }
    assert!((s.extrinsic.translation - x_true().translation).norm() < 1e-9);
    // A common scale would be biased: forcing one segment number gives a worse fit.
    let merged: Vec<MotionPair> = pairs.iter().map(|p| MotionPair { segment: 0, ..*p }).collect();
    let m = solve_hand_eye(&merged, &ClosedFormOptions::default()).unwrap();
    assert!(m.rms_translation > 1e3 * s.rms_translation.max(1e-12));
}

#[test]
fn planar_motion_recovers_the_rotation_and_reports_the_height_as_weak() {
    // Ground robot: rotations about the LiDAR z axis only, translations in the xy plane.
    let mut rng = StdRng::seed_from_u64(3);
    let pairs: Vec<MotionPair> = (0..40)
        .map(|_| {
            let a = SE3::new(
                SO3::exp(&Vector3::new(0.0, 0.0, gauss(&mut rng) * 0.5)),
                Vector3::new(gauss(&mut rng), gauss(&mut rng), 0.0) * 0.5,
            );
            pair_from(a, &x_true(), 1.8, 0)
        })
        .collect();
    let hold = Vector3::new(0.0, 0.0, 0.3);
    let opts = ClosedFormOptions { hold_translation: hold, ..ClosedFormOptions::default() };
    let s = solve_hand_eye(&pairs, &opts).unwrap();
    assert!(s.planar);
    let axis = s.planar_axis_lidar.unwrap();
    assert!(axis.z.abs() > 1.0 - 1e-9, "{axis:?}");
    assert!(rot_err_deg(&s.extrinsic, &x_true()) < 1e-7, "{}", rot_err_deg(&s.extrinsic, &x_true()));
    assert!((s.scales[0] - 1.8).abs() < 1e-7, "{:?}", s.scales);
    // x, y recovered; z is unobservable: reported and held at the requested value.
    assert!((s.extrinsic.translation.xy() - x_true().translation.xy()).norm() < 1e-7);
    assert_eq!(s.weak_translation.len(), 1, "{:?} {:?}", s.weak_translation, s);
    assert!(s.weak_translation[0].axis_lidar.z.abs() > 0.99);
    assert!((s.extrinsic.translation.z - hold.z).abs() < 1e-9);
}

#[test]
fn too_little_rotation_and_too_few_pairs_are_errors() {
    let mut rng = StdRng::seed_from_u64(4);
    let pairs: Vec<MotionPair> =
        (0..20).map(|_| pair_from(random_motion(&mut rng, 1e-4, 0.5), &x_true(), 1.0, 0)).collect();
    let e = solve_hand_eye(&pairs, &ClosedFormOptions::default()).unwrap_err();
    assert!(matches!(e, ClosedFormError::TooLittleRotation { .. }), "{e}");
    assert!(e.to_string().contains("too little rotation"));
    let e = solve_hand_eye(&pairs[..2], &ClosedFormOptions::default()).unwrap_err();
    assert_eq!(e, ClosedFormError::TooFewPairs { needed: 3, got: 2 });
    let mut bad = pairs.clone();
    bad[3].camera.translation.x = f64::NAN;
    assert_eq!(solve_hand_eye(&bad, &ClosedFormOptions::default()).unwrap_err(), ClosedFormError::NonFinite(3));
    let mut gap = pairs;
    gap[0].segment = 2;
    assert!(matches!(
        solve_hand_eye(&gap, &ClosedFormOptions::default()).unwrap_err(),
        ClosedFormError::BadSegment { .. }
    ));
}

#[test]
fn noisy_motion_is_close() {
    let mut rng = StdRng::seed_from_u64(5);
    let pairs: Vec<MotionPair> = (0..200)
        .map(|_| {
            let p = pair_from(random_motion(&mut rng, 0.3, 0.5), &x_true(), 2.0, 0);
            MotionPair {
                lidar: add_noise(&mut rng, &p.lidar, 0.001, 0.002),
                camera: add_noise(&mut rng, &p.camera, 0.001, 0.004),
                segment: 0,
            }
        })
        .collect();
    let s = solve_hand_eye(&pairs, &ClosedFormOptions::default()).unwrap();
    let r = rot_err_deg(&s.extrinsic, &x_true());
    let t = (s.extrinsic.translation - x_true().translation).norm();
    assert!(r < 0.05, "rotation error {r}°");
    assert!(t < 0.01, "translation error {t} m");
    assert!((s.scales[0] / 2.0 - 1.0).abs() < 0.01, "{:?}", s.scales);
}

#[test]
fn ransac_rejects_vo_failures() {
    let mut rng = StdRng::seed_from_u64(6);
    let mut pairs = Vec::new();
    let mut outlier = Vec::new();
    for i in 0..120 {
        let p = pair_from(random_motion(&mut rng, 0.3, 0.5), &x_true(), 2.0, 0);
        let mut q = MotionPair {
            lidar: add_noise(&mut rng, &p.lidar, 0.0005, 0.002),
            camera: add_noise(&mut rng, &p.camera, 0.0005, 0.004),
            segment: 0,
        };
        let bad = i % 5 == 0;
        if bad {
            q.camera = match i % 3 {
                0 => SE3::identity(),                   // frozen pose
                1 => random_motion(&mut rng, 0.3, 2.0), // relocalization jump
                _ => SE3::new(q.camera.rotation, q.camera.translation * 3.0 + Vector3::new(1.0, 0.0, 0.0)), // bad translation
            };
        }
        pairs.push(q);
        outlier.push(bad);
    }
    let plain = solve_hand_eye(&pairs, &ClosedFormOptions::default()).unwrap();
    let r = solve_hand_eye_ransac(&pairs, &RansacOptions::default()).unwrap();
    let rot = rot_err_deg(&r.solution.extrinsic, &x_true());
    let trans = (r.solution.extrinsic.translation - x_true().translation).norm();
    assert!(rot < 0.05, "RANSAC rotation error {rot}°");
    assert!(trans < 0.01, "RANSAC translation error {trans} m");
    assert!((r.solution.scales[0] / 2.0 - 1.0).abs() < 0.01);
    let plain_t = (plain.extrinsic.translation - x_true().translation).norm();
    assert!(plain_t > 5.0 * trans, "outliers should hurt the plain closed form: {plain_t} vs {trans}");
    for (i, (&inl, &bad)) in r.inliers.iter().zip(&outlier).enumerate() {
        assert_eq!(inl, !bad, "pair {i}");
    }
    assert!(r.screw_rejected > 0);
    // Deterministic: the same seed gives the same result.
    let again = solve_hand_eye_ransac(&pairs, &RansacOptions::default()).unwrap();
    assert_eq!(again, r);
}

#[test]
fn ransac_keeps_a_scale_per_segment_after_relocalization() {
    let mut rng = StdRng::seed_from_u64(7);
    let mut pairs = Vec::new();
    for (segment, scale) in [(0usize, 0.5), (1, 2.2)] {
        for _ in 0..40 {
            let p = pair_from(random_motion(&mut rng, 0.3, 0.5), &x_true(), scale, segment);
            pairs.push(MotionPair {
                lidar: add_noise(&mut rng, &p.lidar, 0.0005, 0.002),
                camera: add_noise(&mut rng, &p.camera, 0.0005, 0.002 * scale),
                segment,
            });
        }
    }
    let r = solve_hand_eye_ransac(&pairs, &RansacOptions::default()).unwrap();
    assert!((r.solution.scales[0] / 0.5 - 1.0).abs() < 0.01, "{:?}", r.solution.scales);
    assert!((r.solution.scales[1] / 2.2 - 1.0).abs() < 0.01, "{:?}", r.solution.scales);
    assert!(r.inlier_count() >= 76, "{}", r.inlier_count());
}
