//! LiDAR-inertial odometry (`rigcal_lio`) on a short simulated garage handheld recording
//! (Livox-Horizon-like, 24,000 points per frame at 10 Hz, 200 Hz IMU with noise and unknown
//! biases), generated here through the simulation API: ATE after SE(3) alignment and RPE against
//! the simulator's truth; and bad input (no IMU, empty scans, stamps going backwards) gives a
//! clear error, never a panic.

mod common;

use nalgebra::Vector3;
use rigcal_io::scan::LidarFrame;
use rigcal_io::ImuSample;
use rigcal_lio::{evaluate, LioError, LioOdometry};
use rigcal_sim::lidar::LidarConfig;
use rigcal_sim::lio_input::default_config;
use rigcal_sim::lio_input::{simulate_lio_input, SimulatedLioInput};
use rigcal_sim::scene::SceneConfig;

fn garage(duration_s: f64) -> SimulatedLioInput {
    simulate_lio_input(&default_config(SceneConfig::default(), LidarConfig::default(), duration_s, 7)).unwrap()
}

/// Runs the odometry over the whole input, feeding the IMU up to each frame's reference time.
fn run(input: &SimulatedLioInput) -> LioOdometry {
    let (state, cov, t0) = common::initial_state(input);
    let mut lio = LioOdometry::new(common::options(input), state, cov, t0).unwrap();
    let mut next = 0;
    for frame in &input.frames {
        let t_e = frame.stamp_s + lio.options().scan_period_s;
        while next < input.imu.len() && input.imu[next].stamp <= t_e + 0.01 {
            lio.push_imu(&input.imu[next]).unwrap();
            next += 1;
        }
        lio.process(frame).unwrap();
    }
    lio
}

#[test]
fn garage_handheld_ate_and_rpe() {
    let input = garage(15.0);
    let lio = run(&input);
    let traj = lio.trajectory();
    assert_eq!(traj.len(), input.truth.len());
    let errors = evaluate(&traj.poses, &input.truth, 10);
    let mean_corr =
        lio.estimates().iter().map(|e| e.correspondences as f64).sum::<f64>() / lio.estimates().len() as f64;
    println!(
        "distance {:.2} m, ATE {:.4} m ({:.3} %), max {:.4} m, RPE(1 s) {:.4} m / {:.5} rad, mean correspondences {:.0}",
        errors.distance_m,
        errors.ate_rmse_m,
        errors.ate_percent(),
        errors.ate_max_m,
        errors.rpe_translation_rmse_m,
        errors.rpe_rotation_rmse_rad,
        mean_corr
    );
    assert!(errors.distance_m > 8.0, "the walk should cover some distance");
    assert!(errors.ate_percent() < 0.5, "ATE {} % of distance", errors.ate_percent());
    assert!(errors.rpe_translation_rmse_m < 0.05, "RPE {}", errors.rpe_translation_rmse_m);
    assert!(errors.rpe_rotation_rmse_rad < 0.01, "RPE {}", errors.rpe_rotation_rmse_rad);
    // Covariances are finite and positive.
    for c in traj.covariances.as_ref().unwrap() {
        assert!(c.iter().all(|v| v.is_finite()));
        assert!((0..6).all(|i| c[(i, i)] > 0.0));
    }
}

fn small_input() -> (SimulatedLioInput, LioOdometry) {
    let input = garage(1.0);
    let (state, cov, t0) = common::initial_state(&input);
    let lio = LioOdometry::new(common::options(&input), state, cov, t0).unwrap();
    (input, lio)
}

#[test]
fn no_imu_between_frames_is_an_error() {
    let (input, mut lio) = small_input();
    let err = lio.process(&input.frames[0]).unwrap_err();
    assert!(matches!(err, LioError::NoImu { .. }), "{err}");
    // An IMU stream that stops before the frame ends.
    for s in input.imu.iter().take_while(|s| s.stamp < 0.02) {
        lio.push_imu(s).unwrap();
    }
    let err = lio.process(&input.frames[0]).unwrap_err();
    assert!(matches!(err, LioError::ImuGap { .. }), "{err}");
}

#[test]
fn empty_and_malformed_scans_are_errors() {
    let (input, mut lio) = small_input();
    for s in &input.imu {
        lio.push_imu(s).unwrap();
    }
    let empty = LidarFrame { stamp_s: 0.0, ..Default::default() };
    assert!(matches!(lio.process(&empty).unwrap_err(), LioError::EmptyScan { .. }));
    let nan = LidarFrame {
        stamp_s: 0.0,
        points: vec![Vector3::new(f32::NAN, 0.0, 0.0); 10],
        time_offsets_s: vec![0.0; 10],
        intensities: vec![0.0; 10],
        rings: vec![0; 10],
    };
    assert!(matches!(lio.process(&nan).unwrap_err(), LioError::EmptyScan { .. }));
    let mut short = input.frames[0].clone();
    short.time_offsets_s.pop();
    assert!(matches!(lio.process(&short).unwrap_err(), LioError::MalformedScan { .. }));
    // The odometry still works after the errors.
    lio.process(&input.frames[0]).unwrap();
}

#[test]
fn non_monotonic_stamps_are_errors() {
    let (input, mut lio) = small_input();
    for s in &input.imu {
        lio.push_imu(s).unwrap();
    }
    let old = ImuSample { stamp: 0.0, ..input.imu[0].clone() };
    assert!(matches!(lio.push_imu(&old).unwrap_err(), LioError::NonMonotonicImu { .. }));
    let nan = ImuSample { stamp: f64::NAN, ..input.imu[0].clone() };
    assert!(matches!(lio.push_imu(&nan).unwrap_err(), LioError::NonFinite { .. }));
    lio.process(&input.frames[0]).unwrap();
    lio.process(&input.frames[1]).unwrap();
    assert!(matches!(lio.process(&input.frames[1]).unwrap_err(), LioError::NonMonotonicScan { .. }));
    assert!(matches!(lio.process(&input.frames[0]).unwrap_err(), LioError::NonMonotonicScan { .. }));
    lio.process(&input.frames[2]).unwrap();
}
