//! The LIO's sliding-window smoother (`rigcal_lio::smoother`) on simulated garage
//! handheld recordings (Livox-Horizon-like, 24,000 points per frame at 10 Hz, 200 Hz IMU with
//! noise and unknown biases):
//!
//! * filter + smoother: ATE within the 0.5 % goal and no worse than the filter alone on the
//!   same input (stated margin below), per-pose covariances from the smoother;
//! * consistency of the marginalization: after a short run with a small window, the newest
//!   state and its marginal covariance match a full batch solve over the same factors (the
//!   smoother's own IMU, bias, registration factors and first-frame prior, nothing
//!   marginalized) to the tolerances stated in the test;
//! * bad smoother options are errors.
//!
//! The smoother adds no new factor type (it uses `ImuFactor`, `ImuBiasRandomWalk`,
//! `IcpPointToPlaneFactor`, `VariablePrior` and the engine's `MarginalPrior`, whose Jacobians
//! are checked in their own tests).

mod common;

use rigcal_engine::{Optimizer, SolverOptions, SE3};
use rigcal_lio::smoother::{pose_key, velocity_key};
use rigcal_lio::{evaluate, LioError, LioOdometry, SmootherOptions};
use rigcal_sim::lidar::LidarConfig;
use rigcal_sim::lio_input::default_config;
use rigcal_sim::lio_input::{simulate_lio_input, SimulatedLioInput};
use rigcal_sim::scene::SceneConfig;

fn garage(duration_s: f64) -> SimulatedLioInput {
    simulate_lio_input(&default_config(SceneConfig::default(), LidarConfig::default(), duration_s, 7)).unwrap()
}

/// Runs the odometry with `smoother` over the whole input.
fn run(input: &SimulatedLioInput, smoother: Option<SmootherOptions>) -> LioOdometry {
    let (state, cov, t0) = common::initial_state(input);
    let mut options = common::options(input);
    options.smoother = smoother;
    let mut lio = LioOdometry::new(options, state, cov, t0).unwrap();
    let mut next = 0;
    for frame in &input.frames {
        let t_e = frame.stamp_s + lio.options().scan_period_s;
        while next < input.imu.len() && input.imu[next].stamp <= t_e + 0.01 {
            lio.push_imu(&input.imu[next]).unwrap();
            next += 1;
        }
        lio.process(frame).unwrap();
    }
    lio.finish().unwrap();
    lio
}

#[test]
fn smoother_ate_within_goal_and_not_worse_than_filter() {
    let input = garage(10.0);
    let filter = run(&input, None);
    let smoothed = run(&input, Some(SmootherOptions { window: 5, ..Default::default() }));
    let ef = evaluate(&filter.trajectory().poses, &input.truth, 10);
    let traj = smoothed.trajectory();
    assert_eq!(traj.len(), input.truth.len());
    let es = evaluate(&traj.poses, &input.truth, 10);
    println!(
        "distance {:.2} m; filter ATE {:.4} m ({:.4} %), RPE {:.4} m / {:.5} rad; \
         smoother ATE {:.4} m ({:.4} %), RPE {:.4} m / {:.5} rad",
        ef.distance_m,
        ef.ate_rmse_m,
        ef.ate_percent(),
        ef.rpe_translation_rmse_m,
        ef.rpe_rotation_rmse_rad,
        es.ate_rmse_m,
        es.ate_percent(),
        es.rpe_translation_rmse_m,
        es.rpe_rotation_rmse_rad
    );
    assert!(es.distance_m > 5.0, "the walk should cover some distance");
    assert!(es.ate_percent() < 0.5, "smoother ATE {} % of distance", es.ate_percent());
    // No worse than the filter (measured 1.6 mm vs 3.4 mm, RPE 2.4 mm vs 4.9 mm).
    assert!(es.ate_rmse_m <= ef.ate_rmse_m, "smoother ATE {} m vs filter {} m", es.ate_rmse_m, ef.ate_rmse_m);
    assert!(
        es.rpe_translation_rmse_m <= ef.rpe_translation_rmse_m,
        "RPE {} vs {}",
        es.rpe_translation_rmse_m,
        ef.rpe_translation_rmse_m
    );
    assert!(es.rpe_translation_rmse_m < 0.05 && es.rpe_rotation_rmse_rad < 0.01);
    let s = smoothed.smoother().unwrap();
    assert_eq!(s.marginalized(), input.frames.len() - 5);
    // Every pose has the smoother's covariance: finite, positive, and the position σ within
    // a plausible band (the simulated point noise is a few cm over thousands of points).
    for c in traj.covariances.as_ref().unwrap() {
        assert!(c.iter().all(|v| v.is_finite()));
        assert!((0..6).all(|i| c[(i, i)] > 0.0));
        assert!(c[(3, 3)].sqrt() < 0.05, "position σ {} m", c[(3, 3)].sqrt());
    }
}

#[test]
fn sliding_window_matches_full_batch() {
    let input = garage(2.5);
    let window = 4;
    let lio = run(&input, Some(SmootherOptions { window, keep_history: true, ..Default::default() }));
    let smoother = lio.smoother().unwrap();
    assert!(smoother.marginalized() >= 15, "marginalized {}", smoother.marginalized());
    assert!(smoother.marginal_prior().is_some());
    let (graph, values) = smoother.batch_problem().unwrap().unwrap();
    let options = SolverOptions { max_iterations: 50, function_tolerance: 1e-12, ..Default::default() };
    let mut opt = Optimizer::new(&graph, &values, &[], options).unwrap();
    opt.run().unwrap();
    let batch = opt.values();
    let (last, state) = *smoother.window_states().last().unwrap();
    let bp = batch.get::<SE3>(pose_key(last)).unwrap();
    let dp = (bp.translation - state.position).norm();
    let dr = bp.rotation.inverse().compose(&state.rotation).log().norm();
    let bv = batch.get::<rigcal_engine::VectorVariable>(velocity_key(last)).unwrap();
    let dv = ((bv.0[0] - state.velocity.x).powi(2)
        + (bv.0[1] - state.velocity.y).powi(2)
        + (bv.0[2] - state.velocity.z).powi(2))
    .sqrt();
    // The newest pose's marginal covariance, batch vs window.
    let batch_cov = opt.marginal_covariance(&[pose_key(last)]).unwrap().matrix;
    let window_cov = smoother.window_covariances().unwrap();
    let (_, wc) = window_cov.last().unwrap();
    // Window covariance in the filter's error state [δθ; δp]; compare the diagonal's σ in the
    // rotation block (same convention) and the position σ norm (δp = R ρ keeps norms).
    let sig = |v: f64| v.sqrt();
    let rot_rel = (0..3).map(|i| (sig(wc[(i, i)]) / sig(batch_cov[(i, i)]) - 1.0).abs()).fold(0.0, f64::max);
    let pos_w: f64 = (3..6).map(|i| wc[(i, i)]).sum::<f64>().sqrt();
    let pos_b: f64 = (3..6).map(|i| batch_cov[(i, i)]).sum::<f64>().sqrt();
    println!(
        "newest frame {last}: |Δp| {dp:.2e} m, |Δθ| {dr:.2e} rad, |Δv| {dv:.2e} m/s; σ rotation rel. diff \
         {rot_rel:.3}, σ position {pos_w:.3e} vs {pos_b:.3e} m"
    );
    // Measured: 6.5e-6 m, 5.4e-7 rad, 2.0e-5 m/s, σ equal to 3 digits (linearization error of
    // the fixed marginal priors only). Tolerances 15× those.
    assert!(dp < 1e-4, "position differs by {dp} m");
    assert!(dr < 1e-5, "rotation differs by {dr} rad");
    assert!(dv < 3e-4, "velocity differs by {dv} m/s");
    assert!(rot_rel < 0.01, "rotation σ differs by {rot_rel}");
    assert!((pos_w / pos_b - 1.0).abs() < 0.01, "position σ {pos_w} vs {pos_b}");
}

#[test]
fn bad_smoother_options_are_errors() {
    let input = garage(0.5);
    let (state, cov, t0) = common::initial_state(&input);
    for bad in [
        SmootherOptions { window: 1, ..Default::default() },
        SmootherOptions { max_associations: 0, ..Default::default() },
        SmootherOptions { max_solver_iterations: 0, ..Default::default() },
        SmootherOptions { integration_sigma: f64::NAN, ..Default::default() },
    ] {
        let mut options = common::options(&input);
        options.smoother = Some(bad);
        let err = LioOdometry::new(options, state, cov, t0).unwrap_err();
        assert!(matches!(err, LioError::InvalidOption { .. }), "{err}");
    }
}
