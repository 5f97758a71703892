//! IMU preintegration and the IMU factors: analytic Jacobians of both factors (and the extrinsic
//! variant) against central differences, the bias-correction Jacobians against re-integration
//! with a perturbed bias, the propagated covariance against a Monte-Carlo of noisy integrations,
//! preintegration of analytic 6-DoF motions (exact where the discrete scheme is exact, first-order
//! convergence otherwise), and a small graph solved with the engine's LM that recovers a known
//! bias.

use nalgebra::{DMatrix, Matrix3, Vector3, Vector6};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::numeric::check_jacobians;
use rigcal_engine::{Factor, FactorGraph, Key, NoiseModel, Optimizer, SolverOptions, Values, VectorVariable, SE3, SO3};
use rigcal_factors::imu_preintegration::Matrix9;
use rigcal_factors::PositionPriorSE3;
use rigcal_factors::{
    ImuBiasRandomWalk, ImuError, ImuFactor, ImuFactorWithExtrinsic, ImuParams, NavState, PreintegratedImu, PriorSE3,
};

const G: f64 = 9.81;

fn normal(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn rand_vec3(rng: &mut StdRng, scale: f64) -> Vector3<f64> {
    Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)) * scale
}

fn rand_pose(rng: &mut StdRng) -> SE3 {
    SE3::new(SO3::exp(&rand_vec3(rng, 1.5)), rand_vec3(rng, 5.0))
}

fn vec_var(v: &[f64]) -> VectorVariable {
    VectorVariable::from_slice(v)
}

fn params() -> ImuParams {
    ImuParams::z_up(G, 2.0e-3, 1.7e-4, 1e-4)
}

/// A preintegration of `n` random samples around a moving, rotating body.
fn random_preintegration(rng: &mut StdRng, n: usize, bias_hat: Vector6<f64>) -> PreintegratedImu {
    let mut pim = PreintegratedImu::new(params(), bias_hat).unwrap();
    for _ in 0..n {
        let acc = Vector3::new(0.0, 0.0, G) + rand_vec3(rng, 3.0);
        let gyro = rand_vec3(rng, 1.0);
        pim.integrate(&acc, &gyro, 0.005).unwrap();
    }
    pim
}

fn rand_bias(rng: &mut StdRng, sa: f64, sg: f64) -> Vector6<f64> {
    let a = rand_vec3(rng, sa);
    let g = rand_vec3(rng, sg);
    Vector6::new(a.x, a.y, a.z, g.x, g.y, g.z)
}

// ------------------------------------------------------------------------------ Jacobians

#[test]
fn imu_factor_jacobians_match_central_differences() {
    let mut rng = StdRng::seed_from_u64(11);
    for trial in 0..40 {
        let bias_hat = rand_bias(&mut rng, 0.2, 0.02);
        let pim = random_preintegration(&mut rng, 20 + 10 * (trial % 5), bias_hat);
        let (ti, tj) = (rand_pose(&mut rng), rand_pose(&mut rng));
        let (vi, vj) = (rand_vec3(&mut rng, 3.0), rand_vec3(&mut rng, 3.0));
        // A bias away from the integration bias, so the rotation's bias correction is exercised.
        let b = bias_hat + rand_bias(&mut rng, 0.3, 0.3 * (trial % 3) as f64);
        let f = ImuFactor::new(Key(0), Key(1), Key(2), Key(3), Key(4), pim.clone()).unwrap();
        let (vvi, vvj, vb) = (vec_var(vi.as_slice()), vec_var(vj.as_slice()), vec_var(b.as_slice()));
        check_jacobians(&f, &[&ti, &vvi, &tj, &vvj, &vb], 1e-6, 1e-5).unwrap();

        let x = rand_pose(&mut rng);
        let fx = ImuFactorWithExtrinsic::new(Key(0), Key(1), Key(2), Key(3), Key(4), Key(5), pim).unwrap();
        check_jacobians(&fx, &[&ti, &vvi, &tj, &vvj, &vb, &x], 1e-6, 1e-5).unwrap();
    }
}

#[test]
fn bias_random_walk_jacobians_and_noise() {
    let mut rng = StdRng::seed_from_u64(3);
    let f = ImuBiasRandomWalk::new(Key(0), Key(1), 3e-3, 2e-5, 0.5).unwrap();
    let (bi, bj) = (rand_bias(&mut rng, 0.3, 0.1), rand_bias(&mut rng, 0.3, 0.1));
    let (vi, vj) = (vec_var(bi.as_slice()), vec_var(bj.as_slice()));
    check_jacobians(&f, &[&vi, &vj], 1e-6, 1e-8).unwrap();
    let mut r = [0.0; 6];
    f.evaluate(&[&vi, &vj], &mut r, None).unwrap();
    for (k, rk) in r.iter().enumerate() {
        assert!((rk - (bj[k] - bi[k])).abs() < 1e-15);
    }
    // Covariance B² Δt per axis.
    let cov = f.noise_model().covariance();
    assert!((cov[(0, 0)] - 3e-3f64.powi(2) * 0.5).abs() < 1e-15);
    assert!((cov[(5, 5)] - 2e-5f64.powi(2) * 0.5).abs() < 1e-18);
    assert!(ImuBiasRandomWalk::new(Key(0), Key(1), 0.0, 1e-5, 1.0).is_err());
    assert!(ImuBiasRandomWalk::new(Key(0), Key(1), 1e-3, 1e-5, f64::NAN).is_err());
    assert!(ImuBiasRandomWalk::with_noise(Key(0), Key(1), NoiseModel::unit(3)).is_err());
}

// ------------------------------------------------------------------------------ prediction

#[test]
fn predicted_state_has_zero_residual_and_the_factor_round_trips_through_json() {
    let mut rng = StdRng::seed_from_u64(5);
    for _ in 0..20 {
        let bias_hat = rand_bias(&mut rng, 0.2, 0.02);
        let pim = random_preintegration(&mut rng, 100, bias_hat);
        let si = NavState::new(rand_pose(&mut rng), rand_vec3(&mut rng, 2.0));
        let b = bias_hat + rand_bias(&mut rng, 0.1, 0.05);
        let sj = pim.predict(&si, &b);
        let f: Box<dyn Factor> = Box::new(ImuFactor::new(Key(0), Key(1), Key(2), Key(3), Key(4), pim.clone()).unwrap());
        let f: Box<dyn Factor> = serde_json::from_str(&serde_json::to_string(&f).unwrap()).unwrap();
        let mut r = [1.0; 9];
        let (vi, vj, vb) = (vec_var(si.velocity.as_slice()), vec_var(sj.velocity.as_slice()), vec_var(b.as_slice()));
        f.evaluate(&[&si.pose, &vi, &sj.pose, &vj, &vb], &mut r, None).unwrap();
        assert!(r.iter().all(|x| x.abs() < 1e-9), "residual at the prediction: {r:?}");
        // The extrinsic variant at body poses T_n_imu X⁻¹ gives the same zero residual.
        let x = rand_pose(&mut rng);
        let fx = ImuFactorWithExtrinsic::new(Key(0), Key(1), Key(2), Key(3), Key(4), Key(5), pim).unwrap();
        let (bi, bj) = (si.pose.compose(&x.inverse()), sj.pose.compose(&x.inverse()));
        fx.evaluate(&[&bi, &vi, &bj, &vj, &vb, &x], &mut r, None).unwrap();
        assert!(r.iter().all(|x| x.abs() < 1e-9), "extrinsic residual at the prediction: {r:?}");
        // And a wrong extrinsic does not.
        let wrong = x.compose(&SE3::exp(&Vector6::new(0.0, 0.0, 0.05, 0.1, 0.0, 0.0)));
        fx.evaluate(&[&bi, &vi, &bj, &vj, &vb, &wrong], &mut r, None).unwrap();
        assert!(r.iter().map(|x| x * x).sum::<f64>().sqrt() > 1e-3);
    }
}

#[test]
fn bad_inputs_are_errors() {
    let mut pim = PreintegratedImu::new(params(), Vector6::zeros()).unwrap();
    let (a, w) = (Vector3::new(0.0, 0.0, G), Vector3::zeros());
    assert!(matches!(pim.integrate(&a, &w, 0.0), Err(ImuError::BadMeasurement { .. })));
    assert!(matches!(pim.integrate(&a, &w, -0.005), Err(ImuError::BadMeasurement { .. })));
    assert!(matches!(pim.integrate(&a, &w, f64::NAN), Err(ImuError::BadMeasurement { .. })));
    assert!(matches!(
        pim.integrate(&Vector3::new(f64::NAN, 0.0, 0.0), &w, 0.005),
        Err(ImuError::BadMeasurement { .. })
    ));
    assert!(matches!(
        pim.integrate(&a, &Vector3::new(0.0, f64::INFINITY, 0.0), 0.005),
        Err(ImuError::BadMeasurement { .. })
    ));
    assert_eq!(pim.samples(), 0, "a rejected sample leaves the preintegration unchanged");
    assert!(matches!(ImuFactor::new(Key(0), Key(1), Key(2), Key(3), Key(4), pim.clone()), Err(ImuError::Empty)));
    let bad = ImuParams { accel_noise_density: -1.0, ..params() };
    assert!(matches!(PreintegratedImu::new(bad, Vector6::zeros()), Err(ImuError::BadParameter { .. })));
    let mut zero_noise = PreintegratedImu::new(ImuParams::z_up(G, 0.0, 0.0, 0.0), Vector6::zeros()).unwrap();
    zero_noise.integrate(&a, &w, 0.005).unwrap();
    assert!(matches!(ImuFactor::new(Key(0), Key(1), Key(2), Key(3), Key(4), zero_noise), Err(ImuError::Covariance(_))));
    // Wrong variable types / dimensions are factor errors, not panics.
    pim.integrate(&a, &w, 0.005).unwrap();
    let f = ImuFactor::new(Key(0), Key(1), Key(2), Key(3), Key(4), pim).unwrap();
    let p = SE3::identity();
    let (v, b) = (vec_var(&[0.0; 3]), vec_var(&[0.0; 6]));
    let mut r = [0.0; 9];
    assert!(f.evaluate(&[&p, &v, &p, &v, &v], &mut r, None).is_err());
    assert!(f.evaluate(&[&p, &b, &p, &v, &b], &mut r, None).is_err());
    assert!(f.evaluate(&[&v, &v, &p, &v, &b], &mut r, None).is_err());
}

// ------------------------------------------------------------------------------ bias Jacobians

fn integrate_all(
    samples: &[(Vector3<f64>, Vector3<f64>)],
    dt: f64,
    p: ImuParams,
    bias: Vector6<f64>,
) -> PreintegratedImu {
    let mut pim = PreintegratedImu::new(p, bias).unwrap();
    for (a, w) in samples {
        pim.integrate(a, w, dt).unwrap();
    }
    pim
}

#[test]
fn bias_correction_jacobians_match_reintegration() {
    let mut rng = StdRng::seed_from_u64(21);
    let motion = SmoothMotion::default();
    let dt = 0.005;
    let samples: Vec<_> = (0..400).map(|k| motion.imu(k as f64 * dt)).collect();
    let bias_hat = rand_bias(&mut rng, 0.1, 0.01);
    let pim = integrate_all(&samples, dt, params(), bias_hat);
    let h = 1e-5;
    let mut numeric = DMatrix::<f64>::zeros(9, 6);
    for c in 0..6 {
        let mut e = Vector6::zeros();
        e[c] = h;
        let plus = integrate_all(&samples, dt, params(), bias_hat + e);
        let minus = integrate_all(&samples, dt, params(), bias_hat - e);
        let dr = minus.delta_r().inverse().compose(plus.delta_r()).log() / (2.0 * h);
        let dv = (plus.delta_v() - minus.delta_v()) / (2.0 * h);
        let dp = (plus.delta_p() - minus.delta_p()) / (2.0 * h);
        for k in 0..3 {
            numeric[(k, c)] = dr[k];
            numeric[(3 + k, c)] = dv[k];
            numeric[(6 + k, c)] = dp[k];
        }
    }
    let mut analytic = DMatrix::<f64>::zeros(9, 6);
    let blocks: [(usize, usize, &Matrix3<f64>); 5] = [
        (0, 3, pim.d_r_d_bg()),
        (3, 0, pim.d_v_d_ba()),
        (3, 3, pim.d_v_d_bg()),
        (6, 0, pim.d_p_d_ba()),
        (6, 3, pim.d_p_d_bg()),
    ];
    for (r0, c0, m) in blocks {
        analytic.view_mut((r0, c0), (3, 3)).copy_from(m);
    }
    let err = (&analytic - &numeric).abs().max() / numeric.abs().max();
    println!(
        "bias Jacobians vs re-integration: max relative error {err:.2e}\nanalytic {analytic:.5}\nnumeric {numeric:.5}"
    );
    assert!(err < 1e-6, "bias Jacobians differ from re-integration by {err:.2e}");
    // ΔR does not depend on b_a: the numeric block is zero.
    assert!(numeric.view((0, 0), (3, 3)).abs().max() < 1e-9);

    // The first-order correction: its error shrinks quadratically with the bias change.
    let db = rand_bias(&mut rng, 0.1, 0.01);
    let mut errors = Vec::new();
    for s in [1.0, 0.5] {
        let b = bias_hat + db * s;
        let exact = integrate_all(&samples, dt, params(), b);
        let (r, v, p) = pim.corrected_deltas(&b);
        let e = exact.delta_r().inverse().compose(&r).log().norm()
            + (exact.delta_v() - v).norm()
            + (exact.delta_p() - p).norm();
        errors.push(e);
    }
    println!("first-order bias correction error at δb, δb/2: {:.3e}, {:.3e}", errors[0], errors[1]);
    let ratio = errors[0] / errors[1];
    assert!((3.3..4.8).contains(&ratio), "correction error should fall ~4× when δb halves, ratio {ratio:.2}");
}

// ------------------------------------------------------------------------------ covariance

#[test]
fn covariance_matches_monte_carlo_of_noisy_integrations() {
    let motion = SmoothMotion::default();
    let dt = 0.005;
    let n = 200;
    let samples: Vec<_> = (0..n).map(|k| motion.imu(k as f64 * dt)).collect();
    // Large densities so the noise dominates rounding; no integration noise (it is not simulated).
    let p = ImuParams::z_up(G, 0.2, 0.02, 0.0);
    let (sa, sg) = (p.accel_noise_density / dt.sqrt(), p.gyro_noise_density / dt.sqrt());
    let clean = integrate_all(&samples, dt, p.clone(), Vector6::zeros());
    let cov: Matrix9 = *clean.covariance();
    let info = cov.try_inverse().unwrap();
    let mut rng = StdRng::seed_from_u64(99);
    let runs = 500;
    let mut errs = Vec::with_capacity(runs);
    for _ in 0..runs {
        let mut pim = PreintegratedImu::new(p.clone(), Vector6::zeros()).unwrap();
        for (a, w) in &samples {
            let na = Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)) * sa;
            let ng = Vector3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)) * sg;
            pim.integrate(&(a + na), &(w + ng), dt).unwrap();
        }
        let mut e = nalgebra::SVector::<f64, 9>::zeros();
        e.fixed_rows_mut::<3>(0).copy_from(&clean.delta_r().inverse().compose(pim.delta_r()).log());
        e.fixed_rows_mut::<3>(3).copy_from(&(pim.delta_v() - clean.delta_v()));
        e.fixed_rows_mut::<3>(6).copy_from(&(pim.delta_p() - clean.delta_p()));
        errs.push(e);
    }
    let mean_mahalanobis = errs.iter().map(|e| (e.transpose() * info * e)[0]).sum::<f64>() / runs as f64;
    let mut sample_cov = Matrix9::zeros();
    for e in &errs {
        sample_cov += e * e.transpose() / runs as f64;
    }
    let ratios: Vec<f64> = (0..9).map(|k| sample_cov[(k, k)] / cov[(k, k)]).collect();
    println!(
        "Monte-Carlo ({runs} runs): mean Mahalanobis {mean_mahalanobis:.3} (expected 9), variance ratios {ratios:.3?}"
    );
    // E = 9, sd of the mean sqrt(18/500) ≈ 0.19.
    assert!((mean_mahalanobis - 9.0).abs() < 1.0, "mean squared Mahalanobis {mean_mahalanobis}");
    assert!(ratios.iter().all(|r| (0.75..1.33).contains(r)), "variance ratios {ratios:?}");
    // Correlations (e.g. velocity–position along the same axis, rotation–velocity) agree too.
    for (i, j) in [(3, 6), (4, 7), (0, 4), (1, 3)] {
        let rho_model = cov[(i, j)] / (cov[(i, i)] * cov[(j, j)]).sqrt();
        let rho_mc = sample_cov[(i, j)] / (sample_cov[(i, i)] * sample_cov[(j, j)]).sqrt();
        assert!((rho_model - rho_mc).abs() < 0.15, "correlation ({i},{j}): model {rho_model:.3} vs MC {rho_mc:.3}");
    }
}

// ------------------------------------------------------------------------------ analytic motions

/// A smooth 6-DoF motion: `R(t) = R0 Exp(φ(t))`, `p(t)` a sum of sinusoids and a parabola.
/// Body rate `ω = Jr(φ) φ̇`, specific force `f = Rᵀ (p̈ − g)` with `g = (0, 0, −G)`.
struct SmoothMotion {
    r0: SO3,
}

impl Default for SmoothMotion {
    fn default() -> Self {
        Self { r0: SO3::exp(&Vector3::new(0.2, -0.1, 0.4)) }
    }
}

impl SmoothMotion {
    fn phi(t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let phi = Vector3::new(0.3 * (0.7 * t).sin(), 0.25 * (1.1 * t + 0.3).sin(), 0.4 * t + 0.1 * (0.5 * t).sin());
        let dphi = Vector3::new(0.21 * (0.7 * t).cos(), 0.275 * (1.1 * t + 0.3).cos(), 0.4 + 0.05 * (0.5 * t).cos());
        (phi, dphi)
    }
    fn state(&self, t: f64) -> NavState {
        let (phi, _) = Self::phi(t);
        let p = Vector3::new(2.0 * (0.5 * t).sin(), 1.5 * (0.3 * t).cos(), 0.2 * t * t + 0.1 * (0.9 * t).sin());
        let v = Vector3::new((0.5 * t).cos(), -0.45 * (0.3 * t).sin(), 0.4 * t + 0.09 * (0.9 * t).cos());
        NavState::new(SE3::new(self.r0.compose(&SO3::exp(&phi)), p), v)
    }
    fn acceleration(t: f64) -> Vector3<f64> {
        Vector3::new(-0.5 * (0.5 * t).sin(), -0.135 * (0.3 * t).cos(), 0.4 - 0.081 * (0.9 * t).sin())
    }
    /// `(specific force, body rate)` at `t`.
    fn imu(&self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (phi, dphi) = Self::phi(t);
        let w = SO3::right_jacobian(&phi) * dphi;
        let r = self.state(t).pose.rotation;
        let f = r.inverse().act(&(Self::acceleration(t) - Vector3::new(0.0, 0.0, -G)));
        (f, w)
    }
}

fn end_state_error(pred: &NavState, truth: &NavState) -> (f64, f64, f64) {
    (
        pred.pose.rotation.inverse().compose(&truth.pose.rotation).log().norm(),
        (pred.pose.translation - truth.pose.translation).norm(),
        (pred.velocity - truth.velocity).norm(),
    )
}

#[test]
fn smooth_motion_derivatives_are_consistent() {
    // The analytic body rate and acceleration of the test motion against finite differences.
    let m = SmoothMotion::default();
    let h = 1e-5;
    for k in 0..30 {
        let t = 0.1 + 0.1 * k as f64;
        let (a, b) = (m.state(t - h), m.state(t + h));
        let w_fd = a.pose.rotation.inverse().compose(&b.pose.rotation).log() / (2.0 * h);
        let v_fd = (b.pose.translation - a.pose.translation) / (2.0 * h);
        let a_fd = (b.velocity - a.velocity) / (2.0 * h);
        let s = m.state(t);
        assert!((w_fd - m.imu(t).1).norm() < 1e-8);
        assert!((v_fd - s.velocity).norm() < 1e-8);
        assert!((a_fd - SmoothMotion::acceleration(t)).norm() < 1e-8);
    }
}

#[test]
fn spinning_thrusting_body_is_reproduced_exactly() {
    // Constant body rate about a tilted axis and a constant thrust along it: a body that spins
    // and flies a parabola (6-DoF). The zero-order-hold scheme is exact for it, so the end
    // state after 4 s at 200 Hz matches the analytic one to rounding.
    let w = Vector3::new(0.3, -0.2, 0.5);
    let f = w.normalize() * 12.0;
    let r0 = SO3::exp(&Vector3::new(0.4, 0.3, -0.2));
    let (p0, v0) = (Vector3::new(1.0, 2.0, 3.0), Vector3::new(0.5, -1.0, 2.0));
    let g = Vector3::new(0.0, 0.0, -G);
    let (dt, n) = (0.005, 800);
    let t = dt * n as f64;
    let mut pim = PreintegratedImu::new(params(), Vector6::zeros()).unwrap();
    for _ in 0..n {
        pim.integrate(&f, &w, dt).unwrap();
    }
    let acc_world = r0.act(&f) + g;
    let truth = NavState::new(
        SE3::new(r0.compose(&SO3::exp(&(w * t))), p0 + v0 * t + acc_world * (0.5 * t * t)),
        v0 + acc_world * t,
    );
    let pred = pim.predict(&NavState::new(SE3::new(r0, p0), v0), &Vector6::zeros());
    let (er, ep, ev) = end_state_error(&pred, &truth);
    println!(
        "spinning thrusting body, 4 s at 200 Hz: rotation {er:.2e} rad, position {ep:.2e} m, velocity {ev:.2e} m/s"
    );
    assert!(er < 1e-6 && ep < 1e-5 && ev < 1e-5);
}

#[test]
fn smooth_motion_preintegration_converges_to_the_analytic_end_state() {
    // Generic smooth 6-DoF motion over 3 s, exact gyro / accelerometer from the derivatives,
    // sampled at the start of each interval and held (as GTSAM). The scheme is first order in
    // Δt: the end-state error halves when the rate doubles, and the Richardson extrapolation of
    // the 200/400/800 Hz runs (which cancels the O(Δt) and O(Δt²) terms) reproduces the end state
    // to 1e-6 rad / 1e-5 m, which only a correctly implemented scheme does.
    let m = SmoothMotion::default();
    let duration = 3.0;
    let (si, sj) = (m.state(0.0), m.state(duration));
    let run = |rate: f64| {
        let dt = 1.0 / rate;
        let n = (duration * rate).round() as usize;
        let mut pim = PreintegratedImu::new(params(), Vector6::zeros()).unwrap();
        for k in 0..n {
            let (a, w) = m.imu(k as f64 * dt);
            pim.integrate(&a, &w, dt).unwrap();
        }
        pim.predict(&si, &Vector6::zeros())
    };
    let (s200, s400, s800) = (run(200.0), run(400.0), run(800.0));
    let (e200, e400, e800) = (end_state_error(&s200, &sj), end_state_error(&s400, &sj), end_state_error(&s800, &sj));
    for (rate, e) in [(200, e200), (400, e400), (800, e800)] {
        println!(
            "smooth motion 3 s at {rate} Hz: rotation {:.3e} rad, position {:.3e} m, velocity {:.3e} m/s",
            e.0, e.1, e.2
        );
    }
    for (a, b) in [(e200, e400), (e400, e800)] {
        for (x, y) in [(a.0, b.0), (a.1, b.1), (a.2, b.2)] {
            let ratio = x / y;
            assert!((1.8..2.2).contains(&ratio), "first-order convergence expected, error ratio {ratio:.3}");
        }
    }
    // Two-level Richardson extrapolation (removes the Δt and Δt² terms) in the tangent space at
    // the 800 Hz rotation: x = (8 x800 − 6 x400 + x200) / 3.
    let d = |s: &NavState| s800.pose.rotation.inverse().compose(&s.pose.rotation).log();
    let r = s800.pose.rotation.compose(&SO3::exp(&((d(&s200) - d(&s400) * 6.0) / 3.0)));
    let p = (s800.pose.translation * 8.0 - s400.pose.translation * 6.0 + s200.pose.translation) / 3.0;
    let v = (s800.velocity * 8.0 - s400.velocity * 6.0 + s200.velocity) / 3.0;
    let (er, ep, ev) = end_state_error(&NavState::new(SE3::new(r, p), v), &sj);
    println!("Richardson 200/400/800 Hz: rotation {er:.2e} rad, position {ep:.2e} m, velocity {ev:.2e} m/s");
    assert!(er < 1e-6 && ep < 1e-5 && ev < 1e-5);
}

// ------------------------------------------------------------------------------ graph

#[test]
fn small_graph_recovers_a_known_bias() {
    let m = SmoothMotion::default();
    let (dt, per_frame, frames) = (0.005, 200, 9);
    let p = params();
    let true_bias = Vector6::new(0.12, -0.08, 0.05, 0.01, -0.006, 0.008);
    // Truth states: the noise-free, unbiased measurements integrated by the same discrete
    // scheme (so only the bias and the first-order bias correction separate truth from model).
    let mut truth = vec![m.state(0.0)];
    let mut factors = FactorGraph::new();
    let mut values = Values::new();
    let (x, v, b) =
        (|i: usize| Key::symbol('x', i as u64), |i| Key::symbol('v', i as u64), |i| Key::symbol('b', i as u64));
    let mut dead_reckoning = truth[0];
    values.insert(x(0), truth[0].pose).unwrap();
    values.insert(v(0), vec_var(truth[0].velocity.as_slice())).unwrap();
    values.insert(b(0), vec_var(&[0.0; 6])).unwrap();
    for i in 1..frames {
        let mut clean = PreintegratedImu::new(p.clone(), Vector6::zeros()).unwrap();
        let mut biased = PreintegratedImu::new(p.clone(), Vector6::zeros()).unwrap();
        for k in 0..per_frame {
            let t = ((i - 1) * per_frame + k) as f64 * dt;
            let (a, w) = m.imu(t);
            clean.integrate(&a, &w, dt).unwrap();
            let ba = true_bias.fixed_rows::<3>(0).into_owned();
            let bg = true_bias.fixed_rows::<3>(3).into_owned();
            biased.integrate(&(a + ba), &(w + bg), dt).unwrap();
        }
        truth.push(clean.predict(&truth[i - 1], &Vector6::zeros()));
        dead_reckoning = biased.predict(&dead_reckoning, &Vector6::zeros());
        values.insert(x(i), dead_reckoning.pose).unwrap();
        values.insert(v(i), vec_var(dead_reckoning.velocity.as_slice())).unwrap();
        values.insert(b(i), vec_var(&[0.0; 6])).unwrap();
        factors.add(ImuFactor::new(x(i - 1), v(i - 1), x(i), v(i), b(i - 1), biased).unwrap());
        factors.add(ImuBiasRandomWalk::new(b(i - 1), b(i), 1e-4, 1e-5, per_frame as f64 * dt).unwrap());
    }
    let drift = (dead_reckoning.pose.translation - truth[frames - 1].pose.translation).norm();
    factors.add(PriorSE3::new(x(0), truth[0].pose, NoiseModel::isotropic(6, 1e-3).unwrap()));
    for i in (0..frames).step_by(2) {
        factors.add(
            PositionPriorSE3::new(x(i), truth[i].pose.translation, NoiseModel::isotropic(3, 0.01).unwrap()).unwrap(),
        );
    }
    let mut opt = Optimizer::new(&factors, &values, &[], SolverOptions::default()).unwrap();
    let summary = opt.run().unwrap().clone();
    let result = opt.values();
    let est = Vector6::from_column_slice(result.get::<VectorVariable>(b(0)).unwrap().0.as_slice());
    let err = est - true_bias;
    let pos_err = (0..frames)
        .map(|i| (result.get::<SE3>(x(i)).unwrap().translation - truth[i].pose.translation).norm())
        .fold(0.0f64, f64::max);
    println!(
        "graph: dead-reckoning drift {drift:.3} m; LM {:?} in {} iterations, cost {:.3e} -> {:.3e}; bias error {:.2?}, max position error {pos_err:.2e} m",
        summary.termination,
        summary.iterations,
        summary.initial_cost,
        summary.final_cost,
        err.as_slice().iter().map(|x| format!("{x:.1e}")).collect::<Vec<_>>()
    );
    assert!(summary.converged);
    assert!(drift > 1.0, "the bias must matter: dead-reckoning drift {drift}");
    assert!(err.fixed_rows::<3>(0).norm() < 2e-3, "accelerometer bias error {:?}", err.fixed_rows::<3>(0));
    assert!(err.fixed_rows::<3>(3).norm() < 2e-4, "gyroscope bias error {:?}", err.fixed_rows::<3>(3));
    assert!(pos_err < 1e-2);
}
