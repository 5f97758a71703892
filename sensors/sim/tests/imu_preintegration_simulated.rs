//! IMU preintegration (`rigcal_factors::imu_preintegration`) on the rig simulator's IMU: the
//! noise-free simulated IMU, preintegrated over 1 s windows, reproduces the simulated motion's
//! relative states to first order in the sample period (the error falls 4× from 200 to 800 Hz),
//! also with a constant bias given to the preintegration; the IMU factor's whitened residual at
//! the true states falls with it. On vigorous handheld walking the 200 Hz zero-order-hold error
//! (about 1.6 mrad and 1 cm per second) is larger than the ADIS16448 noise the factor is
//! weighted with; the gentle ground robot's is far below it.

use nalgebra::{Vector2, Vector3, Vector6};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rigcal_engine::{Factor, Key, VectorVariable};
use rigcal_factors::{ImuFactor, ImuParams, NavState, PreintegratedImu};
use rigcal_sim::imu::{simulate_imu, ImuConfig};
use rigcal_sim::motion::{GroundRobotConfig, Motion, MotionConfig};

/// An L-shaped garage loop (92 m), as the simulator's own tests.
fn garage_path() -> Vec<Vector2<f64>> {
    [(0.0, 0.0), (30.0, 0.0), (30.0, 16.0), (12.0, 16.0), (12.0, 8.0), (0.0, 8.0)]
        .iter()
        .map(|&(x, y)| Vector2::new(x, y))
        .collect()
}

fn motions() -> Vec<(&'static str, Motion)> {
    vec![
        ("handheld", Motion::new(&MotionConfig::default(), &garage_path(), 40.0, 7).unwrap()),
        (
            "robot",
            Motion::new(&MotionConfig::GroundRobot(GroundRobotConfig::default()), &garage_path(), 40.0, 3).unwrap(),
        ),
    ]
}

/// Worst rotation (rad), position (m) and velocity (m/s) error of 1 s window predictions over
/// `[2, 32]` s at `rate` Hz, with the simulator's constant biases `bias` (`[b_a; b_g]`) given to
/// the preintegration; and the mean squared whitened IMU-factor residual at the true states under
/// the default (ADIS16448) noise densities.
fn window_errors(motion: &Motion, rate: f64, bias: Vector6<f64>) -> (f64, f64, f64, f64) {
    let defaults = ImuConfig::default();
    let config = ImuConfig {
        accel_bias: Some([bias[0], bias[1], bias[2]]),
        gyro_bias: Some([bias[3], bias[4], bias[5]]),
        ..ImuConfig::ideal(rate)
    };
    let imu = simulate_imu(motion, &config, 2.0, 32.0, &mut ChaCha8Rng::seed_from_u64(0)).unwrap();
    let params = ImuParams::z_up(config.gravity_mps2, defaults.accel_noise_density, defaults.gyro_noise_density, 1e-4);
    let per_window = rate.round() as usize;
    let (mut er, mut ep, mut ev, mut chi2, mut windows) = (0.0f64, 0.0f64, 0.0f64, 0.0, 0);
    let mut start = 0;
    while start + per_window < imu.samples.len() {
        let mut pim = PreintegratedImu::new(params.clone(), bias).unwrap();
        for k in start..start + per_window {
            let s = &imu.samples[k];
            let dt = imu.samples[k + 1].stamp - s.stamp;
            pim.integrate(&s.linear_acceleration, &s.angular_velocity, dt).unwrap();
        }
        let (a, b) = (motion.state(imu.samples[start].stamp), motion.state(imu.samples[start + per_window].stamp));
        let (si, sj) = (NavState::new(a.pose, a.velocity), NavState::new(b.pose, b.velocity));
        let pred = pim.predict(&si, &bias);
        er = er.max(pred.pose.rotation.inverse().compose(&sj.pose.rotation).log().norm());
        ep = ep.max((pred.pose.translation - sj.pose.translation).norm());
        ev = ev.max((pred.velocity - sj.velocity).norm());
        let f = ImuFactor::new(Key(0), Key(1), Key(2), Key(3), Key(4), pim).unwrap();
        let v = |x: &Vector3<f64>| VectorVariable::from_slice(x.as_slice());
        let (vi, vj, vb) = (v(&si.velocity), v(&sj.velocity), VectorVariable::from_slice(bias.as_slice()));
        let mut r = [0.0; 9];
        f.evaluate(&[&si.pose, &vi, &sj.pose, &vj, &vb], &mut r, None).unwrap();
        f.noise_model().whiten(&mut r);
        chi2 += r.iter().map(|x| x * x).sum::<f64>();
        windows += 1;
        start += per_window;
    }
    (er, ep, ev, chi2 / windows as f64)
}

#[test]
fn noise_free_simulated_imu_reproduces_relative_states_over_1s_windows() {
    let bias = Vector6::new(0.08, -0.05, 0.12, 0.004, -0.003, 0.006);
    for (name, motion) in motions() {
        for b in [Vector6::zeros(), bias] {
            let (r200, p200, v200, chi2) = window_errors(&motion, 200.0, b);
            let (r800, p800, v800, chi2_800) = window_errors(&motion, 800.0, b);
            println!(
                "{name}, bias {:?}: worst 1 s window error at 200 Hz: rotation {r200:.2e} rad, position {p200:.2e} m, \
                 velocity {v200:.2e} m/s; at 800 Hz: {r800:.2e} rad, {p800:.2e} m, {v800:.2e} m/s; \
                 mean whitened residual² at the true states {chi2:.3e} (200 Hz), {chi2_800:.3e} (800 Hz); noise alone: 9",
                b.as_slice()
            );
            // Millimetre-to-centimetre agreement at 200 Hz over 1 s of walking...
            assert!(r200 < 3e-3 && p200 < 2e-2 && v200 < 3e-2, "{name}: 200 Hz window errors too large");
            // ...which is the O(Δt) discretization error of the zero-order hold (GTSAM's scheme):
            // it shrinks ~4× from 200 to 800 Hz (a wrong model, or a wrong bias handling, would
            // leave an error that does not shrink).
            for (x, y) in [(r200, r800), (p200, p800), (v200, v800)] {
                let ratio = x / y;
                assert!((3.0..5.0).contains(&ratio), "{name}: error ratio 200/800 Hz {ratio:.2}, expected ~4");
            }
            // The whitened residual at the true states is that error squared: ~16× smaller at
            // 800 Hz, or already below the noise level.
            assert!(chi2_800 < 1.0 || chi2 / chi2_800 > 8.0, "{name}: χ² {chi2} at 200 Hz, {chi2_800} at 800 Hz");
        }
    }
}
