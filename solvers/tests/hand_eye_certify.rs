#![cfg(feature = "certify")]
//! The SDP hand-eye certificate (`hand_eye_certify`): exact and noisy synthetic rigs, a metric
//! camera, clarabel's PSD vectorization, and bad input.

use nalgebra::{DMatrix, Vector3};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::{SE3, SO3};
use rigcal_solvers::hand_eye_certify::{certify_hand_eye, solve_sdp, CertifyError, CertifyOptions};
use rigcal_solvers::hand_eye_closed_form::{solve_hand_eye, ClosedFormOptions, MotionPair};

fn truth() -> SE3 {
    SE3::new(SO3::exp(&Vector3::new(0.4, -1.2, 0.7)), Vector3::new(0.12, -0.34, 0.56))
}

fn unit(rng: &mut StdRng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

fn gauss(rng: &mut StdRng) -> f64 {
    // Box-Muller.
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// `count` motion pairs of a rig with extrinsic `x` and camera scale `scale`; rotations of
/// 0.2–1 rad about random axes, translations up to 1 m; rotation noise of `rot_noise` rad
/// (random axis, per sensor) and Gaussian translation noise of `trans_noise` metres per axis.
fn rig(x: &SE3, scale: f64, count: usize, rot_noise: f64, trans_noise: f64, seed: u64) -> Vec<MotionPair> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let axis = unit(&mut rng);
            let angle = rng.random_range(0.2..1.0);
            let t = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
            let a = SE3::new(SO3::exp(&(axis * angle)), t);
            let b = x.inverse().compose(&a).compose(x);
            let mut perturb = |p: &SE3, unit_scale: f64| {
                let w = unit(&mut rng) * rot_noise;
                let dt = Vector3::new(gauss(&mut rng), gauss(&mut rng), gauss(&mut rng)) * trans_noise;
                SE3::new(p.rotation.compose(&SO3::exp(&w)), (p.translation + dt) * unit_scale)
            };
            let lidar = perturb(&a, 1.0);
            let camera = perturb(&b, scale);
            MotionPair { lidar, camera, segment: 0 }
        })
        .collect()
}

fn rotation_error(a: &SE3, b: &SE3) -> f64 {
    a.rotation.inverse().compose(&b.rotation).log().norm()
}

#[test]
fn noise_free_rig_is_recovered_exactly_and_certified() {
    let x = truth();
    let pairs = rig(&x, 2.3, 40, 0.0, 0.0, 1);
    let est = certify_hand_eye(&pairs, &CertifyOptions::default()).unwrap();
    println!("{est:#?}");
    assert!(rotation_error(&est.extrinsic, &x) < 1e-6, "rotation error {}", rotation_error(&est.extrinsic, &x));
    assert!((est.extrinsic.translation - x.translation).norm() < 1e-6, "{:?}", est.extrinsic.translation);
    assert!((est.scale - 2.3).abs() < 1e-6, "scale {}", est.scale);
    assert!(est.cost.abs() < 1e-12, "cost {}", est.cost);
    assert!(est.absolute_gap.abs() < 1e-12, "gap {}", est.absolute_gap);
    assert!(est.lower_bound <= est.cost + 1e-15);
    assert!(est.eigenvalue_ratio < 1e-4, "ratio {}", est.eigenvalue_ratio);
    assert!(est.certified);
    assert_eq!(est.translation_rank, 4);
}

#[test]
fn noisy_rig_is_certified_and_agrees_with_the_closed_form() {
    let x = truth();
    // 0.05° rotation noise per sensor and 1 mm per translation axis.
    let pairs = rig(&x, 2.3, 40, 0.05f64.to_radians(), 1e-3, 7);
    let est = certify_hand_eye(&pairs, &CertifyOptions::default()).unwrap();
    println!("{est:#?}");
    assert!(est.certified, "not certified: {est:?}");
    assert!(est.lower_bound <= est.cost, "bound {} above cost {}", est.lower_bound, est.cost);
    assert!(est.relative_gap < 1e-6 && est.relative_gap > -1e-6);
    // The cost is at noise level, not zero: the test would notice a cost that ignores the data.
    assert!(est.cost > 1e-9, "cost {}", est.cost);
    let rot_err = rotation_error(&est.extrinsic, &x).to_degrees();
    let trans_err = (est.extrinsic.translation - x.translation).norm();
    println!("certified: rotation error {rot_err:.4}°, translation error {trans_err:.5} m, scale {}", est.scale);
    assert!(rot_err < 0.05, "rotation error {rot_err}°");
    assert!(trans_err < 5e-3, "translation error {trans_err} m");
    assert!((est.scale - 2.3).abs() < 5e-3, "scale {}", est.scale);

    let cf = solve_hand_eye(&pairs, &ClosedFormOptions::default()).unwrap();
    let cf_rot = rotation_error(&cf.extrinsic, &est.extrinsic).to_degrees();
    let cf_trans = (cf.extrinsic.translation - est.extrinsic.translation).norm();
    println!("vs closed form: {cf_rot:.4}°, {cf_trans:.5} m, scale {} vs {}", cf.scales[0], est.scale);
    assert!(cf_rot < 0.05, "{cf_rot}°");
    assert!(cf_trans < 5e-3, "{cf_trans} m");
    assert!((cf.scales[0] - est.scale).abs() < 5e-3);

    // Larger noise (0.1°) is still certified and the bound stays below the cost.
    let pairs = rig(&x, 2.3, 40, 0.1f64.to_radians(), 2e-3, 8);
    let est = certify_hand_eye(&pairs, &CertifyOptions::default()).unwrap();
    println!("0.1°: {est:#?}");
    assert!(est.certified && est.lower_bound <= est.cost);
    assert!(rotation_error(&est.extrinsic, &x).to_degrees() < 0.1);
    assert!((est.extrinsic.translation - x.translation).norm() < 1e-2);
}

#[test]
fn metric_camera_keeps_scale_one() {
    let x = truth();
    let options = CertifyOptions { estimate_scale: false, ..CertifyOptions::default() };
    let exact = rig(&x, 1.0, 30, 0.0, 0.0, 3);
    let est = certify_hand_eye(&exact, &options).unwrap();
    println!("metric exact: {est:#?}");
    assert_eq!(est.scale, 1.0);
    assert!(rotation_error(&est.extrinsic, &x) < 1e-6);
    assert!((est.extrinsic.translation - x.translation).norm() < 1e-6);
    assert!(est.certified);
    assert_eq!(est.translation_rank, 3);

    let noisy = rig(&x, 1.0, 30, 0.05f64.to_radians(), 1e-3, 4);
    let est = certify_hand_eye(&noisy, &options).unwrap();
    println!("metric noisy: {est:#?}");
    assert_eq!(est.scale, 1.0);
    assert!(est.certified && est.lower_bound <= est.cost);
    assert!(rotation_error(&est.extrinsic, &x).to_degrees() < 0.05);
    assert!((est.extrinsic.translation - x.translation).norm() < 5e-3);

    // A metric camera ignores segments (one scale, 1, for all).
    let mut segmented = exact.clone();
    for (i, p) in segmented.iter_mut().enumerate() {
        p.segment = i % 2;
    }
    assert!(certify_hand_eye(&segmented, &options).unwrap().certified);
}

/// clarabel's PSD triangle: column-major upper triangle, off-diagonals scaled by √2. A wrong
/// convention changes these optimal values.
#[test]
fn psd_vectorization_convention() {
    // min X00 + X11  s.t. X01 = 1/2, X ⪰ 0: X00 X11 ≥ 1/4, so the optimum is 1 at
    // X = [[1/2, 1/2], [1/2, 1/2]]. (Without the √2 it would be √2 or 1/√2.)
    let c = DMatrix::identity(2, 2);
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 0.5, 0.5, 0.0]);
    let sol = solve_sdp(&c, &[(a.clone(), 0.5)], &[]).unwrap();
    assert!((sol.primal_objective - 1.0).abs() < 1e-7, "{}", sol.primal_objective);
    assert!((sol.dual_objective - 1.0).abs() < 1e-7, "{}", sol.dual_objective);
    for v in sol.primal.iter() {
        assert!((v - 0.5).abs() < 1e-6, "{}", sol.primal);
    }
    // Dual: C + λ A ⪰ 0 and −λ b is the optimum: λ = −2.
    assert!((sol.multipliers[0] + 2.0).abs() < 1e-6, "{:?}", sol.multipliers);

    // min tr(C X) s.t. tr X = 1: λ_min(C), at X = v vᵀ. The off-diagonal entries of C matter.
    let c = DMatrix::from_row_slice(3, 3, &[2.0, 1.0, 0.3, 1.0, 3.0, -0.7, 0.3, -0.7, 1.5]);
    let sol = solve_sdp(&c, &[(DMatrix::identity(3, 3), 1.0)], &[]).unwrap();
    let eig = c.clone().symmetric_eigen();
    let (k, lmin) =
        eig.eigenvalues.iter().enumerate().fold((0, f64::INFINITY), |m, (i, &v)| if v < m.1 { (i, v) } else { m });
    assert!((sol.primal_objective - lmin).abs() < 1e-7, "{} vs {lmin}", sol.primal_objective);
    let v = eig.eigenvectors.column(k);
    let expected = v * v.transpose();
    assert!((&sol.primal - expected).abs().max() < 1e-5, "{}", sol.primal);
    // Dual feasibility: C + λ I ⪰ 0 with λ = −λ_min.
    assert!((sol.multipliers[0] + lmin).abs() < 1e-6);

    // An inequality: min 2 X01 s.t. tr X = 1 is −1; with 2 X01 ≥ −0.4 it is −0.4, with
    // multiplier μ = 1 (C + λ I − μ B = 0 for B = C, λ = 0).
    let c = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 1.0, 0.0]);
    let free = solve_sdp(&c, &[(DMatrix::identity(2, 2), 1.0)], &[]).unwrap();
    assert!((free.primal_objective + 1.0).abs() < 1e-7, "{}", free.primal_objective);
    let sol = solve_sdp(&c, &[(DMatrix::identity(2, 2), 1.0)], &[(c.clone(), -0.4)]).unwrap();
    assert!((sol.primal_objective + 0.4).abs() < 1e-7, "{}", sol.primal_objective);
    assert!((sol.primal[(0, 1)] + 0.2).abs() < 1e-6, "{}", sol.primal);
    assert!((sol.inequality_multipliers[0] - 1.0).abs() < 1e-6, "{:?}", sol.inequality_multipliers);
    assert!(sol.multipliers[0].abs() < 1e-6, "{:?}", sol.multipliers);
}

#[test]
fn bad_input_is_an_error() {
    let x = truth();
    let pairs = rig(&x, 2.3, 10, 0.0, 0.0, 5);
    let options = CertifyOptions::default();
    assert_eq!(certify_hand_eye(&pairs[..2], &options), Err(CertifyError::TooFewPairs { needed: 3, got: 2 }));
    assert_eq!(certify_hand_eye(&[], &options), Err(CertifyError::TooFewPairs { needed: 3, got: 0 }));

    let mut nan = pairs.clone();
    nan[4].camera.translation.y = f64::NAN;
    assert_eq!(certify_hand_eye(&nan, &options), Err(CertifyError::NonFinite(4)));
    let mut inf = pairs.clone();
    inf[1].lidar.translation.x = f64::INFINITY;
    assert_eq!(certify_hand_eye(&inf, &options), Err(CertifyError::NonFinite(1)));

    let mut segmented = pairs.clone();
    segmented[7].segment = 1;
    assert_eq!(certify_hand_eye(&segmented, &options), Err(CertifyError::MultipleSegments { count: 2 }));

    // Camera translations flipped: the only consistent scale is negative.
    let mut flipped = pairs.clone();
    for p in &mut flipped {
        p.camera.translation = -p.camera.translation;
    }
    match certify_hand_eye(&flipped, &options) {
        Err(CertifyError::NonPositiveScale(s)) => assert!(s < 0.0, "{s}"),
        other => panic!("expected a negative scale, got {other:?}"),
    }

    let bad = CertifyOptions { rotation_weight: f64::NAN, ..CertifyOptions::default() };
    assert!(matches!(certify_hand_eye(&pairs, &bad), Err(CertifyError::InvalidOptions(_))));

    // Huge (finite) poses overflow the cost: an error, not a panic.
    let mut huge = pairs.clone();
    huge[0].lidar.translation.x = 1e200;
    assert!(certify_hand_eye(&huge, &options).is_err());
}

#[test]
fn degenerate_motion_does_not_panic() {
    // Planar motion (one rotation axis) and pure translation: whatever the outcome, no panic,
    // and any estimate returned is finite with a bound below its cost.
    let x = truth();
    let mut rng = StdRng::seed_from_u64(11);
    let planar: Vec<MotionPair> = (0..20)
        .map(|_| {
            let a = SE3::new(
                SO3::exp(&(Vector3::z() * rng.random_range(-1.0..1.0))),
                Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0),
            );
            let b = x.inverse().compose(&a).compose(&x);
            MotionPair { lidar: a, camera: SE3::new(b.rotation, b.translation * 2.0), segment: 0 }
        })
        .collect();
    let translation_only: Vec<MotionPair> = (0..5)
        .map(|i| {
            let a = SE3::new(SO3::identity(), Vector3::new(i as f64, 1.0, 0.0));
            MotionPair { lidar: a, camera: x.inverse().compose(&a).compose(&x), segment: 0 }
        })
        .collect();
    let zero: Vec<MotionPair> =
        (0..5).map(|_| MotionPair { lidar: SE3::identity(), camera: SE3::identity(), segment: 0 }).collect();
    for (name, pairs) in [("planar", &planar), ("translation only", &translation_only), ("zero", &zero)] {
        for estimate_scale in [true, false] {
            let options = CertifyOptions { estimate_scale, ..CertifyOptions::default() };
            match certify_hand_eye(pairs, &options) {
                Ok(est) => {
                    println!("{name} (scale {estimate_scale}): {est:?}");
                    assert!(est.cost.is_finite() && est.lower_bound <= est.cost + 1e-12);
                    assert!(est.extrinsic.translation.iter().all(|v| v.is_finite()));
                }
                Err(e) => println!("{name} (scale {estimate_scale}): {e}"),
            }
        }
    }
    // Planar motion, metric camera: the rotation is fixed by the translations, the translation
    // along the axis is not (rank 2 of 3); certified.
    let metric = CertifyOptions { estimate_scale: false, ..CertifyOptions::default() };
    let est = certify_hand_eye(&planar, &metric).unwrap();
    assert_eq!(est.translation_rank, 2);
    assert!(est.certified, "{est:?}");
    // Planar motion with the scale: the (Rot(z, π) R, −s) twin makes the relaxation rank 2:
    // never certified (the known limitation of the module documentation).
    match certify_hand_eye(&planar, &CertifyOptions::default()) {
        Ok(est) => {
            assert!(!est.certified, "{est:?}");
            assert!(est.eigenvalue_ratio > 0.1, "{est:?}");
        }
        Err(e) => assert!(matches!(e, CertifyError::NonPositiveScale(_)), "{e}"),
    }
}
