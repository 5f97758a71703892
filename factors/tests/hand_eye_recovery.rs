//! End-to-end recovery of the LiDAR–camera extrinsic `X = T_lidar_camera`, the camera scale `s`
//! and the time offset `δ` (`t_lidar = t_camera + δ`) from synthetic trajectories, with the
//! calibration factors of this crate and the engine's Levenberg-Marquardt solver.
//!
//! The synthetic rig: a smooth 6-DoF LiDAR trajectory `T_world_lidar(t)` (60 s, sinusoidal
//! rotations of up to ±30° about all three axes, translations of a few metres), sampled at
//! 10 Hz at the LiDAR stamps. The camera is rigidly attached: in the LiDAR world its pose at
//! camera time `τ` is `T_world_lidar(τ + δ) · X`; monocular VO reports it in its own world frame
//! (the camera pose at `τ = 0`) and its own units, `T_c(τ) = D_s(T_c0⁻¹ · T_world_lidar(τ + δ) · X)`
//! with `D_s` multiplying translations by `s`, sampled at the camera's own 30 Hz stamps (offset
//! from the LiDAR's), so `δ` changes which camera motion matches which LiDAR motion.
//!
//! Tests: (a) noise-free recovery from a perturbed guess; (b) statistical consistency (NEES) of
//! the estimate and of the engine's marginal covariance over 100 noisy seeds; (c) the two-stage
//! method of Zhang et al. (2023): a drifting VO trajectory corrected by LiDAR-trajectory priors.

use nalgebra::{DMatrix, DVector, Matrix6, Vector3, Vector6};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::{FactorGraph, Key, Optimizer, SolverOptions, Values, Variable, VectorVariable, SE3, SO3};
use rigcal_factors::{
    HandEyeFactor, HandEyeReference, LidarPriorReference, LidarTrajectoryPrior, MeasuredMotion, PoseSnippet,
    SpeedDependentNoise, VoBetweenFactor,
};

const S_TRUE: f64 = 2.7;
const DELTA_TRUE: f64 = 0.023;
const LIDAR_RATE: f64 = 10.0;
const CAMERA_RATE: f64 = 30.0;
const DURATION: f64 = 60.0;
/// LiDAR pose steps between the two ends of a motion pair (0.5 s).
const PAIR_GAP: usize = 5;
/// Camera-time margin kept around each factor's interpolation times: the largest change of δ.
const MARGIN: f64 = 0.1;

fn kx() -> Key {
    Key::symbol('x', 0)
}
fn ks() -> Key {
    Key::symbol('s', 0)
}
fn kd() -> Key {
    Key::symbol('d', 0)
}

fn x_true() -> SE3 {
    // 30.1° rotation, 0.27 m translation.
    SE3::exp(&Vector6::new(0.35, -0.25, 0.3, 0.15, -0.2, 0.1))
}

/// The smooth LiDAR trajectory `T_world_lidar(t)`.
fn lidar_pose(t: f64) -> SE3 {
    let a = 30f64.to_radians();
    let tau = std::f64::consts::TAU;
    let w = Vector3::new(
        a * (tau * t / 11.0 + 0.3).sin(),
        a * (tau * t / 13.0 + 1.1).sin(),
        a * (tau * t / 17.0 + 2.0).sin(),
    );
    let p = Vector3::new(
        3.0 * (tau * t / 19.0).sin(),
        2.0 * (tau * t / 23.0 + 1.0).sin(),
        1.0 * (tau * t / 29.0 + 2.0).sin(),
    );
    SE3::new(SO3::exp(&w), p)
}

fn scale_translation(t: &SE3, s: f64) -> SE3 {
    SE3::new(t.rotation, t.translation * s)
}

/// The camera in the LiDAR world (metric) at camera time `τ`.
fn camera_in_lidar_world(tau: f64) -> SE3 {
    lidar_pose(tau + DELTA_TRUE).compose(&x_true())
}

/// The monocular camera trajectory in its own world and units, at its own stamps.
fn camera_trajectory() -> PoseSnippet {
    let origin = camera_in_lidar_world(0.0).inverse();
    let n = ((DURATION + 2.0) * CAMERA_RATE) as usize;
    let stamps: Vec<f64> = (0..n).map(|j| -1.0 + 0.0041 + j as f64 / CAMERA_RATE).collect();
    let poses = stamps.iter().map(|&t| scale_translation(&origin.compose(&camera_in_lidar_world(t)), S_TRUE)).collect();
    PoseSnippet::new(stamps, poses).expect("valid camera trajectory")
}

fn lidar_stamps() -> Vec<f64> {
    (0..=(DURATION * LIDAR_RATE) as usize).map(|i| i as f64 / LIDAR_RATE).collect()
}

/// A standard normal vector (Box–Muller).
fn normal6(rng: &mut StdRng) -> Vector6<f64> {
    Vector6::from_fn(|_, _| {
        let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
        let u2: f64 = rng.random_range(0.0..1.0);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    })
}

/// A correlated covariance with the given rotation / translation standard deviations.
fn covariance(sigma_rot: f64, sigma_trans: f64, seed: u64) -> Matrix6<f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    let m = Matrix6::identity() + Matrix6::from_fn(|_, _| rng.random_range(-0.2..0.2));
    let corr: Matrix6<f64> = m * m.transpose();
    let d = Matrix6::from_diagonal(&Vector6::from_fn(|i, _| {
        (if i < 3 { sigma_rot } else { sigma_trans }) / corr[(i, i)].sqrt()
    }));
    d * corr * d
}

fn sigma_a() -> Matrix6<f64> {
    covariance(0.002, 0.005, 1)
}

/// Camera motion covariance: translation in camera units (0.006 m · s).
fn sigma_b() -> Matrix6<f64> {
    covariance(0.003, 0.006 * S_TRUE, 2)
}

fn initial_guess() -> (SE3, f64, f64) {
    let x0 = x_true().compose(&SE3::exp(&Vector6::new(
        2f64.to_radians(),
        -3f64.to_radians(),
        2.5f64.to_radians(),
        0.03,
        -0.04,
        0.02,
    )));
    (x0, 1.2 * S_TRUE, DELTA_TRUE + 0.010)
}

/// One hand-eye factor per LiDAR motion pair `(i, i + PAIR_GAP)`, every second `i`. With `rng`,
/// the measurements get noise drawn from the stated covariances: `A ← A Exp(n_A)`, and the
/// camera motion `B ← B Exp(n_B)` at the true δ, by left-multiplying the factor's own camera
/// samples around `t_b − δ` by `G = T_c(t_b − δ) Exp(n_B) T_c(t_b − δ)⁻¹` (so that
/// `T_c(t_a − δ)⁻¹ G T_c(t_b − δ) = B Exp(n_B)`; each factor stores its own snippet, so the
/// noise of different factors is independent, as the factors assume).
fn hand_eye_factors(
    camera: &PoseSnippet,
    reference: HandEyeReference,
    mut rng: Option<&mut StdRng>,
) -> Vec<HandEyeFactor> {
    let stamps = lidar_stamps();
    let (la, lb) = (sigma_a().cholesky().unwrap().l(), sigma_b().cholesky().unwrap().l());
    let mut factors = Vec::new();
    for i in (0..stamps.len() - PAIR_GAP).step_by(2) {
        let (ta, tb) = (stamps[i], stamps[i + PAIR_GAP]);
        let mut a = lidar_pose(ta).between(&lidar_pose(tb));
        let mut window = camera.window(ta - DELTA_TRUE - MARGIN, tb - DELTA_TRUE + MARGIN).unwrap();
        if let Some(rng) = rng.as_deref_mut() {
            a = a.compose(&SE3::exp(&(la * normal6(rng))));
            let pb = window.pose_at(tb - DELTA_TRUE).unwrap();
            let g = pb.compose(&SE3::exp(&(lb * normal6(rng)))).compose(&pb.inverse());
            let mid = 0.5 * (ta + tb) - DELTA_TRUE;
            let poses = window
                .stamps()
                .iter()
                .zip(window.poses())
                .map(|(t, p)| if *t > mid { g.compose(p) } else { *p })
                .collect();
            window = PoseSnippet::new(window.stamps().to_vec(), poses).unwrap();
        }
        let f = HandEyeFactor::with_time_offset(
            kx(),
            Some(ks()),
            kd(),
            MeasuredMotion::new(a, sigma_a()),
            [ta, tb],
            window,
            sigma_b(),
            reference,
        )
        .unwrap();
        factors.push(f);
    }
    factors
}

fn options() -> SolverOptions {
    SolverOptions { function_tolerance: 1e-12, max_iterations: 100, ..SolverOptions::default() }
}

fn values_of(x: SE3, s: f64, d: f64) -> Values {
    let mut v = Values::new();
    v.insert(kx(), x).unwrap();
    v.insert(ks(), VectorVariable::scalar(s)).unwrap();
    v.insert(kd(), VectorVariable::scalar(d)).unwrap();
    v
}

fn graph_of(factors: &[HandEyeFactor]) -> FactorGraph {
    let mut g = FactorGraph::new();
    for f in factors {
        g.add(f.clone());
    }
    g
}

fn scalar(values: &Values, k: Key) -> f64 {
    values.get::<VectorVariable>(k).unwrap().0[0]
}

/// Solves, re-propagates the noise at the estimate and solves again (what the pipeline does).
/// Returns the final values and the joint marginal covariance of `(X, s, δ)`.
fn solve_with_repropagation(mut factors: Vec<HandEyeFactor>, start: &Values) -> (Values, DMatrix<f64>) {
    let mut values = start.clone();
    let mut covariance = DMatrix::zeros(8, 8);
    for round in 0..2 {
        let graph = graph_of(&factors);
        let mut opt = Optimizer::new(&graph, &values, &[], options()).unwrap();
        let summary = opt.run().unwrap();
        assert!(summary.converged, "round {round}: {:?}", summary.termination);
        values = opt.values();
        covariance = opt.marginal_covariance(&[kx(), ks(), kd()]).unwrap().matrix;
        for f in &mut factors {
            f.repropagate_noise_at(&values).unwrap();
        }
    }
    (values, covariance)
}

fn errors(values: &Values) -> (f64, f64, f64, f64) {
    let x = values.get::<SE3>(kx()).unwrap();
    let e = x_true().between(x);
    let rot_deg = e.rotation.log().norm().to_degrees();
    let trans_m = e.translation.norm();
    let s_rel = (scalar(values, ks()) - S_TRUE).abs() / S_TRUE;
    let d_ms = (scalar(values, kd()) - DELTA_TRUE).abs() * 1e3;
    (rot_deg, trans_m, s_rel, d_ms)
}

#[test]
fn noise_free_recovery_from_a_perturbed_guess() {
    let camera = camera_trajectory();
    let (x0, s0, d0) = initial_guess();
    let factors = hand_eye_factors(&camera, HandEyeReference::new(x0, s0, d0), None);
    let (values, _) = solve_with_repropagation(factors, &values_of(x0, s0, d0));
    let (rot_deg, trans_m, s_rel, d_ms) = errors(&values);
    println!(
        "noise-free: rotation error {rot_deg:.3e} deg, translation {:.3e} mm, scale {s_rel:.3e} rel, δ {d_ms:.3e} ms",
        trans_m * 1e3
    );
    assert!(rot_deg < 0.01, "rotation error {rot_deg} deg");
    assert!(trans_m < 1e-3, "translation error {trans_m} m");
    assert!(s_rel < 1e-4, "scale error {s_rel}");
    assert!(d_ms < 0.5, "time offset error {d_ms} ms");
}

/// `χ²_k` quantile by the Wilson–Hilferty approximation: `(χ²/k)^(1/3)` is nearly normal with
/// mean `1 − 2/(9k)` and variance `2/(9k)`, so `χ²_p ≈ k (1 − 2/(9k) + z_p √(2/(9k)))³`
/// (relative error well below 1e-3 for k = 800).
fn chi2_quantile_wilson_hilferty(k: f64, z: f64) -> f64 {
    let c = 2.0 / (9.0 * k);
    k * (1.0 - c + z * c.sqrt()).powi(3)
}

#[test]
fn estimate_and_covariance_are_consistent_over_100_seeds() {
    let camera = camera_trajectory();
    let (x0, s0, d0) = initial_guess();
    let start = values_of(x0, s0, d0);
    let seeds = 100;
    let mut total = 0.0;
    let mut per_block = [0.0; 3];
    for seed in 0..seeds {
        let mut rng = StdRng::seed_from_u64(1000 + seed);
        let factors = hand_eye_factors(&camera, HandEyeReference::new(x0, s0, d0), Some(&mut rng));
        let (values, cov) = solve_with_repropagation(factors, &start);
        // e = estimate − truth in every block: X_true.local(X_est) = Log(X_true⁻¹ X_est) =
        // −Log(X_est⁻¹ X_true), and the covariance is that of ε in X_est ⊕ ε (the engine's right
        // tangent at the estimate), so the X block has the same sign convention as s_est − s_true.
        let mut ex = [0.0; 6];
        assert!(x_true().local(values.get_dyn(kx()).unwrap(), &mut ex));
        let mut e = DVector::zeros(8);
        e.rows_mut(0, 6).copy_from_slice(&ex);
        e[6] = scalar(&values, ks()) - S_TRUE;
        e[7] = scalar(&values, kd()) - DELTA_TRUE;
        let info = cov.clone().cholesky().expect("positive definite covariance").inverse();
        total += (e.transpose() * &info * &e)[0];
        // Per-block NEES (marginal blocks) for diagnosis.
        for (b, (o, d)) in [(0, 6), (6, 1), (7, 1)].into_iter().enumerate() {
            let eb = e.rows(o, d).into_owned();
            let cb = cov.view((o, o), (d, d)).into_owned();
            per_block[b] += (eb.transpose() * cb.cholesky().unwrap().inverse() * &eb)[0];
        }
    }
    let dof = (seeds * 8) as f64;
    // Two-sided 99 %: z_{0.005} = −2.5758, z_{0.995} = 2.5758.
    let lower = chi2_quantile_wilson_hilferty(dof, -2.575_829_3);
    let upper = chi2_quantile_wilson_hilferty(dof, 2.575_829_3);
    println!(
        "NEES sum over {seeds} seeds: {total:.1} (99% interval [{lower:.1}, {upper:.1}] for {dof} dof); per block X {:.1} (/{}), s {:.1} (/{}), δ {:.1} (/{})",
        per_block[0],
        seeds * 6,
        per_block[1],
        seeds,
        per_block[2],
        seeds
    );
    assert!(total > lower && total < upper, "NEES sum {total} outside [{lower}, {upper}]");
}

/// Paper Section IV A/B, the two-stage front half: a drifting VO camera trajectory (speed-
/// dependent noise, eq. 13) fused with the LiDAR trajectory through LiDAR-trajectory priors
/// (eqs. 14–15) with the extrinsic and the time offset held fixed at their first-stage values
/// (Zhang et al. 2023 align time first); the scale is estimated. (With δ free as well, it is only
/// weakly determined here — a time shift of the whole camera trajectory along the path changes
/// the VO relative motions only through the acceleration — and came out ~9 ms off with this
/// LiDAR noise; δ belongs to the hand-eye stage.)
#[test]
fn lidar_priors_remove_vo_drift() {
    let mut rng = StdRng::seed_from_u64(77);
    let period = 0.1;
    let cam_stamps: Vec<f64> = (0..580).map(|j| 1.037 + j as f64 * period).collect();
    let truth: Vec<SE3> = cam_stamps.iter().map(|&t| camera_in_lidar_world(t)).collect();
    let vo_noise = SpeedDependentNoise::from_std_devs([0.002, 0.002, 0.002, 0.004, 0.004, 0.004], 0.5, 1.0).unwrap();
    // VO: metric relative motions with speed-dependent noise, reported in camera units.
    let mut vo = Vec::new();
    for j in 0..truth.len() - 1 {
        let zt = truth[j].between(&truth[j + 1]);
        let cov = vo_noise.covariance(zt.translation.norm() / period).unwrap();
        let noisy = zt.compose(&SE3::exp(&(cov.cholesky().unwrap().l() * normal6(&mut rng))));
        vo.push(scale_translation(&noisy, S_TRUE));
    }
    // LiDAR odometry: noisy poses at the LiDAR stamps.
    let sigma_l = covariance(0.001, 0.01, 3);
    let ll = sigma_l.cholesky().unwrap().l();
    let stamps = lidar_stamps();
    let lidar_poses = stamps.iter().map(|&t| lidar_pose(t).compose(&SE3::exp(&(ll * normal6(&mut rng))))).collect();
    let lidar = PoseSnippet::new(stamps, lidar_poses).unwrap();

    let kc = |j: usize| Key::symbol('c', j as u64);
    // VO alone: dead reckoning from the true first pose with the true scale (the least-squares
    // solution of the VO chain with the first pose fixed).
    let mut dead = vec![truth[0]];
    for z in &vo {
        let last = dead[dead.len() - 1];
        dead.push(last.compose(&scale_translation(z, 1.0 / S_TRUE)));
    }
    // Fused: VO factors + LiDAR priors, X and δ fixed at their (first-stage) values, s free, 10 % off.
    let (s0, d0) = (1.1 * S_TRUE, DELTA_TRUE);
    let mut graph = FactorGraph::new();
    for (j, z) in vo.iter().enumerate() {
        graph.add(VoBetweenFactor::with_scale(kc(j), kc(j + 1), ks(), *z, period, &vo_noise, s0).unwrap());
    }
    let reference = LidarPriorReference::new(x_true(), d0);
    for (j, &t) in cam_stamps.iter().enumerate() {
        let window = lidar.window(t + d0 - MARGIN, t + d0 + MARGIN).unwrap();
        graph.add(LidarTrajectoryPrior::with_time_offset(kc(j), kx(), kd(), t, window, sigma_l, reference).unwrap());
    }
    let mut values = Values::new();
    for (j, p) in dead.iter().enumerate() {
        values.insert(kc(j), *p).unwrap();
    }
    values.insert(kx(), x_true()).unwrap();
    values.insert(ks(), VectorVariable::scalar(s0)).unwrap();
    values.insert(kd(), VectorVariable::scalar(d0)).unwrap();
    // No pose prior is needed: the LiDAR priors fix the gauge.
    let mut opt = Optimizer::new(&graph, &values, &[kx(), kd()], options()).unwrap();
    let summary = opt.run().unwrap();
    assert!(summary.converged, "{:?}", summary.termination);
    let fused = opt.values();
    let sigma_s = opt.marginal_covariance(&[ks()]).unwrap().matrix[(0, 0)].sqrt();

    let rms = |poses: &dyn Fn(usize) -> SE3| -> (f64, f64) {
        let (mut p2, mut r2) = (0.0, 0.0);
        for (j, t) in truth.iter().enumerate() {
            let e = t.between(&poses(j));
            p2 += (poses(j).translation - t.translation).norm_squared();
            r2 += e.rotation.log().norm_squared();
        }
        let n = truth.len() as f64;
        ((p2 / n).sqrt(), (r2 / n).sqrt().to_degrees())
    };
    let (vo_pos, vo_rot) = rms(&|j| dead[j]);
    let (fu_pos, fu_rot) = rms(&|j| *fused.get::<SE3>(kc(j)).unwrap());
    let s_est = scalar(&fused, ks());
    println!(
        "two-stage: VO alone RMS {vo_pos:.3} m / {vo_rot:.3} deg; with LiDAR priors {fu_pos:.4} m / {fu_rot:.4} deg \
         (×{:.1} / ×{:.1}); scale {s_est:.5} ± {sigma_s:.5} (true {S_TRUE})",
        vo_pos / fu_pos,
        vo_rot / fu_rot,
    );
    assert!(vo_pos > 0.05, "the VO trajectory should drift (RMS {vo_pos} m)");
    assert!(fu_pos < vo_pos / 5.0, "position RMS {fu_pos} m vs VO alone {vo_pos} m");
    assert!(fu_rot < vo_rot / 5.0, "rotation RMS {fu_rot} deg vs VO alone {vo_rot} deg");
    assert!((s_est - S_TRUE).abs() < 4.0 * sigma_s && sigma_s < 0.01 * S_TRUE, "scale {s_est} ± {sigma_s}");
}
