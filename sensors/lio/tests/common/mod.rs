//! The odometry's options and known start for a simulated recording
//! ([`rigcal_sim::lio_input::SimulatedLioInput`]): the rig's extrinsic, IMU noise, gravity and
//! scan period, the true state at `t = 0` with zero biases and a covariance from the
//! simulator's bias spreads. Shared by the LIO tests and `examples/lio_benchmark.rs`.

#![allow(dead_code)]

use nalgebra::Vector3;
use rigcal_lio::imu_propagation::{block, ImuNoise, LioState, Matrix15};
use rigcal_lio::LioOptions;
use rigcal_sim::lio_input::SimulatedLioInput;

/// LIO options for the rig of `input`: its extrinsic, IMU noise, gravity and scan period.
pub fn options(input: &SimulatedLioInput) -> LioOptions {
    let c = &input.rig.config.imu;
    let noise = ImuNoise {
        gravity: Vector3::new(0.0, 0.0, -c.gravity_mps2),
        gyro_noise_density: c.gyro_noise_density,
        accel_noise_density: c.accel_noise_density,
        gyro_bias_random_walk: c.gyro_bias_random_walk,
        accel_bias_random_walk: c.accel_bias_random_walk,
    };
    let mut o = LioOptions::new(input.rig.imu_lidar, noise);
    o.scan_period_s = input.rig.lidar.frame_period_s();
    o
}

/// The known initial state of `input` (true pose and velocity at `t = 0`, zero biases), its
/// covariance and time.
pub fn initial_state(input: &SimulatedLioInput) -> (LioState, Matrix15, f64) {
    let s = input.rig.motion.state(0.0);
    let state = LioState {
        rotation: s.pose.rotation,
        position: s.pose.translation,
        velocity: s.velocity,
        bias_acc: Vector3::zeros(),
        bias_gyro: Vector3::zeros(),
    };
    let c = &input.rig.config.imu;
    let mut p = Matrix15::zeros();
    for i in 0..3 {
        p[(block::ROT + i, block::ROT + i)] = 1e-8;
        p[(block::POS + i, block::POS + i)] = 1e-8;
        p[(block::VEL + i, block::VEL + i)] = 1e-6;
        p[(block::BA + i, block::BA + i)] = c.accel_bias_std.powi(2).max(1e-8);
        p[(block::BG + i, block::BG + i)] = c.gyro_bias_std.powi(2).max(1e-10);
    }
    (state, p, 0.0)
}
