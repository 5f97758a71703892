//! The rig simulator's motion, IMU and visual odometry: derivatives consistent with the poses,
//! rotation excitation, an IMU whose noise-free samples integrate back to the trajectory, noise
//! at the configured densities, VO drift of the configured order, events (losses, frozen
//! stretches, relocalizations), config errors naming the field, and determinism.

use nalgebra::{Quaternion, UnitQuaternion, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rigcal_engine::{SE3, SO3};
use rigcal_io::ImuSample;
use rigcal_sim::imu::{simulate_imu, ImuConfig};
use rigcal_sim::motion::{GroundRobotConfig, HandheldConfig, Motion, MotionConfig};
use rigcal_sim::visual_odometry::{simulate_vo, VoConfig, VoInterval, VoRelocalization};
use rigcal_sim::SimulationError;

/// An L-shaped garage loop (92 m, one concave corner).
fn garage_path() -> Vec<Vector2<f64>> {
    [(0.0, 0.0), (30.0, 0.0), (30.0, 16.0), (12.0, 16.0), (12.0, 8.0), (0.0, 8.0)]
        .iter()
        .map(|&(x, y)| Vector2::new(x, y))
        .collect()
}

fn handheld(seed: u64) -> Motion {
    Motion::new(&MotionConfig::default(), &garage_path(), 60.0, seed).unwrap()
}

fn robot() -> Motion {
    Motion::new(&MotionConfig::GroundRobot(GroundRobotConfig::default()), &garage_path(), 60.0, 3).unwrap()
}

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn rotation_angle(a: &SO3, b: &SO3) -> f64 {
    a.inverse().compose(b).log().norm()
}

/// ZYX angles `(roll, pitch, yaw)` of a rotation.
fn euler(r: &SO3) -> (f64, f64, f64) {
    r.quaternion().euler_angles()
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

fn range(values: &[f64]) -> f64 {
    values.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - values.iter().cloned().fold(f64::INFINITY, f64::min)
}

fn config_field(err: SimulationError) -> String {
    match err {
        SimulationError::Config { field, .. } => field,
        other => panic!("expected a config error, got {other}"),
    }
}

// ---------------------------------------------------------------- motion

#[test]
fn motion_derivatives_match_finite_differences() {
    for motion in [handheld(1), robot()] {
        let h = 1e-5;
        let (mut worst_v, mut worst_a, mut worst_w) = (0.0f64, 0.0f64, 0.0f64);
        let mut t = h;
        while t < 60.0 {
            let s = motion.state(t);
            let (before, after) = (motion.state(t - h), motion.state(t + h));
            let v_fd = (after.pose.translation - before.pose.translation) / (2.0 * h);
            let a_fd = (after.velocity - before.velocity) / (2.0 * h);
            let w_fd = before.pose.rotation.inverse().compose(&after.pose.rotation).log() / (2.0 * h);
            worst_v = worst_v.max((s.velocity - v_fd).norm());
            worst_a = worst_a.max((s.acceleration - a_fd).norm());
            worst_w = worst_w.max((s.angular_velocity - w_fd).norm());
            t += 0.0731;
        }
        println!("finite differences: |Δv| {worst_v:.2e} m/s, |Δa| {worst_a:.2e} m/s², |Δω| {worst_w:.2e} rad/s");
        assert!(worst_v < 1e-6, "velocity {worst_v}");
        assert!(worst_a < 1e-5, "acceleration {worst_a}");
        assert!(worst_w < 1e-6, "angular velocity {worst_w}");
    }
}

#[test]
fn motion_is_smooth_from_rest_and_through_corners() {
    for (name, motion) in [("handheld", handheld(2)), ("robot", robot())] {
        let start = motion.state(0.0);
        assert_eq!(start.velocity, Vector3::zeros());
        assert_eq!(start.acceleration, Vector3::zeros());
        assert_eq!(start.angular_velocity, Vector3::zeros());
        assert_eq!(motion.state(-1.0), start, "at rest before t = 0");
        // 1 ms steps over the whole minute: ~70 m, four rounded corners of the loop.
        let dt = 1e-3;
        let (mut jump_a, mut jump_w) = (0.0f64, 0.0f64);
        let mut previous = motion.state(-dt);
        for k in 0..=60_000 {
            let s = motion.state(k as f64 * dt);
            jump_a = jump_a.max((s.acceleration - previous.acceleration).norm());
            jump_w = jump_w.max((s.angular_velocity - previous.angular_velocity).norm());
            previous = s;
        }
        println!("{name}: largest 1 ms change of acceleration {jump_a:.4} m/s², of ω {jump_w:.5} rad/s");
        assert!(jump_a < 0.1, "{name}: acceleration jumps by {jump_a} m/s² in 1 ms");
        assert!(jump_w < 0.01, "{name}: angular velocity jumps by {jump_w} rad/s in 1 ms");
    }
}

#[test]
fn handheld_rotates_about_all_axes_and_walks_at_its_speed() {
    let motion = handheld(4);
    // A ground robot with the same speed profile has exactly the path heading as its yaw.
    let heading = Motion::new(
        &MotionConfig::GroundRobot(GroundRobotConfig { speed_mps: 1.2, ramp_s: 1.5, ..Default::default() }),
        &garage_path(),
        60.0,
        0,
    )
    .unwrap();
    let (mut roll, mut pitch, mut look) = (Vec::new(), Vec::new(), Vec::new());
    let (mut v_min, mut v_max) = (f64::INFINITY, 0.0f64);
    let mut w_rms = Vector3::zeros();
    let n = 6000;
    for k in 0..n {
        let t = k as f64 * 0.01;
        let s = motion.state(t);
        let (r, p, y) = euler(&s.pose.rotation);
        roll.push(r);
        pitch.push(p);
        look.push(wrap(y - euler(&heading.pose(t).rotation).2));
        w_rms += s.angular_velocity.component_mul(&s.angular_velocity) / n as f64;
        if t > 2.0 {
            v_min = v_min.min(s.velocity.norm());
            v_max = v_max.max(s.velocity.norm());
        }
        let height = s.pose.translation.z;
        assert!((height - 1.4).abs() < 0.05, "height {height} at {t}");
    }
    let w_rms = w_rms.map(f64::sqrt);
    let deg = |x: f64| x.to_degrees();
    println!(
        "handheld 60 s: roll range {:.1}°, pitch range {:.1}°, look-around yaw range {:.1}°, ω RMS {:.3?} rad/s, speed {v_min:.3}–{v_max:.3} m/s",
        deg(range(&roll)),
        deg(range(&pitch)),
        deg(range(&look)),
        w_rms.as_slice()
    );
    assert!(deg(range(&roll)) > 10.0 && deg(range(&pitch)) > 10.0 && deg(range(&look)) > 10.0);
    assert!(roll.iter().chain(&pitch).all(|a| a.abs() < 20f64.to_radians()), "roll / pitch stay within ±20°");
    assert!(w_rms.iter().all(|&w| w > 0.05), "rotation rate about every axis: {w_rms:?}");
    assert!(v_min > 1.0 && v_max < 1.5, "speed {v_min}–{v_max} outside 1.0–1.5 m/s");
}

#[test]
fn ground_robot_is_planar_and_follows_the_path() {
    let motion = robot();
    let path = garage_path();
    let distance_to_path = |p: Vector2<f64>| {
        (0..path.len())
            .map(|i| {
                let (a, b) = (path[i], path[(i + 1) % path.len()]);
                let u = ((p - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
                (a + (b - a) * u - p).norm()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let mut worst_offset = 0.0f64;
    for k in 0..6000 {
        let t = k as f64 * 0.01;
        let s = motion.state(t);
        let r = s.pose.rotation.matrix();
        assert!((s.pose.translation.z - 0.3).abs() < 1e-12 && s.velocity.z == 0.0 && s.acceleration.z == 0.0);
        assert!(r[(2, 0)].abs() < 1e-12 && r[(2, 1)].abs() < 1e-12, "roll = pitch = 0");
        assert!(s.angular_velocity.x == 0.0 && s.angular_velocity.y == 0.0);
        if t > 2.0 {
            assert!((s.velocity.norm() - 0.8).abs() < 1e-9, "constant speed");
            // The rig's x axis is the direction of travel.
            let forward = Vector3::new(r[(0, 0)], r[(1, 0)], 0.0);
            assert!((forward - s.velocity / 0.8).norm() < 1e-9);
        }
        worst_offset = worst_offset.max(distance_to_path(s.pose.translation.xy()));
    }
    println!("ground robot: largest distance from the waypoint polyline {worst_offset:.3} m (corner cut)");
    assert!(worst_offset < 0.4);
    let lap = motion.loop_length_m();
    assert!(lap < 92.0 && lap > 89.0, "lap {lap} m");
    assert!((motion.distance_at(60.0) - (0.8 * 59.0)).abs() < 1e-9);
}

// ---------------------------------------------------------------- IMU

/// `y' = F(t, y)` for `(q, v, p)`: `q' = ½ q ⊗ (0, ω)`, `v' = R f + g`, `p' = v`.
fn imu_rate(
    q: &Quaternion<f64>,
    v: &Vector3<f64>,
    w: &Vector3<f64>,
    f: &Vector3<f64>,
    g: &Vector3<f64>,
) -> (Quaternion<f64>, Vector3<f64>, Vector3<f64>) {
    let dq = q * Quaternion::from_parts(0.0, *w) * 0.5;
    let dv = UnitQuaternion::new_normalize(*q) * f + g;
    (dq, dv, *v)
}

/// Cubic Lagrange interpolation of the samples' `(ω, f)` at `k + x` (4 samples around).
fn interpolate(samples: &[ImuSample], k: usize, x: f64) -> (Vector3<f64>, Vector3<f64>) {
    let j0 = k.saturating_sub(1).min(samples.len() - 4);
    let x = (k - j0) as f64 + x;
    let (mut w, mut f) = (Vector3::zeros(), Vector3::zeros());
    for i in 0..4 {
        let mut l = 1.0;
        for m in 0..4 {
            if m != i {
                l *= (x - m as f64) / (i as f64 - m as f64);
            }
        }
        w += samples[j0 + i].angular_velocity * l;
        f += samples[j0 + i].linear_acceleration * l;
    }
    (w, f)
}

/// RK4 strapdown integration of the samples from the initial state; the poses at the stamps.
fn integrate_imu(samples: &[ImuSample], initial: &SE3, v0: Vector3<f64>, gravity: f64) -> Vec<(SO3, Vector3<f64>)> {
    let g = Vector3::new(0.0, 0.0, -gravity);
    let mut q = *initial.rotation.quaternion().quaternion();
    let (mut v, mut p) = (v0, initial.translation);
    let mut out = vec![(initial.rotation, p)];
    for k in 0..samples.len() - 1 {
        let dt = samples[k + 1].stamp - samples[k].stamp;
        let (w0, f0) = (samples[k].angular_velocity, samples[k].linear_acceleration);
        let (wm, fm) = interpolate(samples, k, 0.5);
        let (w1, f1) = (samples[k + 1].angular_velocity, samples[k + 1].linear_acceleration);
        let k1 = imu_rate(&q, &v, &w0, &f0, &g);
        let k2 = imu_rate(&(q + k1.0 * (0.5 * dt)), &(v + k1.1 * (0.5 * dt)), &wm, &fm, &g);
        let k3 = imu_rate(&(q + k2.0 * (0.5 * dt)), &(v + k2.1 * (0.5 * dt)), &wm, &fm, &g);
        let k4 = imu_rate(&(q + k3.0 * dt), &(v + k3.1 * dt), &w1, &f1, &g);
        q += (k1.0 + k2.0 * 2.0 + k3.0 * 2.0 + k4.0) * (dt / 6.0);
        let v_next = v + (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) * (dt / 6.0);
        p += (k1.2 + k2.2 * 2.0 + k3.2 * 2.0 + k4.2) * (dt / 6.0);
        v = v_next;
        q = q.normalize();
        out.push((SO3::from_quaternion(UnitQuaternion::new_normalize(q)), p));
    }
    out
}

#[test]
fn integrating_the_noise_free_imu_reproduces_the_trajectory() {
    for (name, motion, t0) in [("handheld", handheld(5), 0.0), ("handheld", handheld(6), 20.0), ("robot", robot(), 0.0)]
    {
        let config = ImuConfig::ideal(200.0);
        let imu = simulate_imu(&motion, &config, t0, t0 + 30.0, &mut rng(1)).unwrap();
        assert_eq!(imu.samples.len(), 6001);
        assert!(imu.gyro_bias.iter().chain(&imu.accel_bias).all(|b| *b == Vector3::zeros()));
        let start = motion.state(t0);
        let poses = integrate_imu(&imu.samples, &start.pose, start.velocity, config.gravity_mps2);
        let (mut rot, mut pos) = (0.0f64, 0.0f64);
        for (sample, (r, p)) in imu.samples.iter().zip(&poses) {
            let truth = motion.pose(sample.stamp);
            rot = rot.max(rotation_angle(&truth.rotation, r));
            pos = pos.max((truth.translation - p).norm());
        }
        println!(
            "{name} from t = {t0} s, 30 s of 200 Hz IMU (RK4, cubic sample interpolation): rotation error {:.2e}°, position error {:.2e} m",
            rot.to_degrees(),
            pos
        );
        assert!(rot.to_degrees() < 1e-4, "{name}: rotation error {}°", rot.to_degrees());
        assert!(pos < 1e-3, "{name}: position error {pos} m");
    }
}

#[test]
fn imu_reads_gravity_at_rest() {
    let motion = handheld(7);
    let imu = simulate_imu(&motion, &ImuConfig::ideal(200.0), 0.0, 0.01, &mut rng(0)).unwrap();
    let f = imu.samples[0].linear_acceleration;
    assert!((f - Vector3::new(0.0, 0.0, 9.81)).norm() < 1e-12, "{f:?}");
    assert_eq!(imu.samples[0].angular_velocity, Vector3::zeros());
    assert_eq!(imu.samples.len(), 3);
}

#[test]
fn imu_noise_and_bias_walk_match_the_densities() {
    let motion = handheld(8);
    let config = ImuConfig::default();
    let imu = simulate_imu(&motion, &config, 0.0, 60.0, &mut rng(2)).unwrap();
    let n = imu.samples.len();
    assert_eq!(n, 12_001);
    let g = Vector3::new(0.0, 0.0, -config.gravity_mps2);
    let (mut gyro, mut accel) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for (k, s) in imu.samples.iter().enumerate() {
        let truth = motion.state(s.stamp);
        let f = truth.pose.rotation.inverse().act(&(truth.acceleration - g));
        gyro.push(s.angular_velocity - truth.angular_velocity - imu.gyro_bias[k]);
        accel.push(s.linear_acceleration - f - imu.accel_bias[k]);
        let (sg, sa) = (config.gyro_sigma(), config.accel_sigma());
        assert_eq!(s.angular_velocity_covariance, Some(nalgebra::Matrix3::identity() * (sg * sg)));
        assert_eq!(s.linear_acceleration_covariance, Some(nalgebra::Matrix3::identity() * (sa * sa)));
    }
    let std_per_axis = |xs: &[Vector3<f64>]| {
        let mean = xs.iter().sum::<Vector3<f64>>() / xs.len() as f64;
        (xs.iter().map(|x| (x - mean).component_mul(&(x - mean))).sum::<Vector3<f64>>() / (xs.len() - 1) as f64)
            .map(f64::sqrt)
    };
    let increments = |b: &[Vector3<f64>]| b.windows(2).map(|w| w[1] - w[0]).collect::<Vec<_>>();
    for (what, measured, expected) in [
        ("gyro noise", std_per_axis(&gyro), config.gyro_noise_density * 200f64.sqrt()),
        ("accel noise", std_per_axis(&accel), config.accel_noise_density * 200f64.sqrt()),
        ("gyro bias step", std_per_axis(&increments(&imu.gyro_bias)), config.gyro_bias_random_walk / 200f64.sqrt()),
        ("accel bias step", std_per_axis(&increments(&imu.accel_bias)), config.accel_bias_random_walk / 200f64.sqrt()),
    ] {
        println!("{what}: σ {:.4e} {:.4e} {:.4e}, expected {expected:.4e}", measured.x, measured.y, measured.z);
        for s in measured.iter() {
            assert!((s / expected - 1.0).abs() < 0.1, "{what}: σ {s} vs {expected}");
        }
    }
}

// ---------------------------------------------------------------- VO

/// The camera on the handheld rig: looking forward (optical z along the rig's x), 10 cm ahead.
fn camera_on_rig() -> SE3 {
    let r = nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    SE3::new(SO3::from_matrix(&r), Vector3::new(0.1, 0.0, 0.05))
}

fn assert_se3_close(a: &SE3, b: &SE3, tol: f64, what: &str) {
    let d = a.between(b).log();
    assert!(d.norm() < tol, "{what}: {d:?}");
}

#[test]
fn ideal_metric_vo_reproduces_the_relative_motions() {
    let motion = handheld(9);
    let x = camera_on_rig();
    let truth = |t: f64| motion.pose(t).compose(&x);
    let vo = simulate_vo(&truth, 0.0, 30.0, &VoConfig::ideal_metric(20.0), &mut rng(3)).unwrap();
    let traj = &vo.trajectory;
    assert_eq!(traj.len(), 601);
    assert_eq!(traj.frame_id.as_deref(), Some("vo_map"));
    assert_eq!(traj.child_frame_id.as_deref(), Some("camera"));
    assert_eq!(traj.poses[0], SE3::identity(), "the first map's frame is the first camera pose");
    for k in 0..traj.len() {
        assert_eq!(traj.stamps[k], k as f64 / 20.0);
        let expected = truth(0.0).between(&truth(traj.stamps[k]));
        assert_se3_close(&traj.poses[k], &expected, 1e-9, "absolute pose in the map");
        if k > 0 {
            let rel = traj.poses[k - 1].between(&traj.poses[k]);
            assert_se3_close(&rel, &truth(traj.stamps[k - 1]).between(&truth(traj.stamps[k])), 1e-10, "relative");
        }
    }
    assert_eq!(vo.segments.len(), 1);
    let s = vo.segments[0];
    assert_eq!((s.start_s, s.end_s, s.scale, s.end_scale, s.map_index), (0.0, 30.0, 1.0, 1.0, 0));
}

/// A zero-noise monocular config.
fn ideal_monocular(scale: f64) -> VoConfig {
    VoConfig { metric: false, scale, scale_drift_per_min: 0.0, ..VoConfig::ideal_metric(20.0) }
}

#[test]
fn vo_applies_scale_and_time_offset() {
    let motion = handheld(10);
    let x = camera_on_rig();
    let truth = |t: f64| motion.pose(t).compose(&x);
    let offset = 0.037;
    let config = VoConfig { time_offset_s: offset, ..ideal_monocular(0.37) };
    let vo = simulate_vo(&truth, 1.0, 21.0, &config, &mut rng(4)).unwrap();
    let traj = &vo.trajectory;
    // Camera stamps τ_k = k/20 with τ_k + δ in [1, 21]: 0.965 → 1.0, 20.963 → 20.95.
    assert_eq!(traj.stamps[0], 1.0);
    assert_eq!(*traj.stamps.last().unwrap(), 20.95);
    for k in 1..traj.len() {
        let (a, b) = (traj.stamps[k - 1] + offset, traj.stamps[k] + offset);
        let metric = truth(a).between(&truth(b));
        let rel = traj.poses[k - 1].between(&traj.poses[k]);
        assert!(rotation_angle(&rel.rotation, &metric.rotation) < 1e-10);
        assert!((rel.translation - metric.translation * 0.37).norm() < 1e-10);
    }
    // A drifting scale: 1 %/min over 19.95 s.
    let config = VoConfig { scale_drift_per_min: 0.01, ..config };
    let vo = simulate_vo(&truth, 1.0, 21.0, &config, &mut rng(4)).unwrap();
    let s = vo.segments[0];
    assert_eq!(s.scale, 0.37);
    assert!((s.end_scale - 0.37 * 1.01f64.powf(19.95 / 60.0)).abs() < 1e-12);
    let n = vo.trajectory.len();
    let last = vo.trajectory.poses[n - 2].between(&vo.trajectory.poses[n - 1]).translation.norm();
    let metric = truth(20.9 + offset).between(&truth(20.95 + offset)).translation.norm();
    assert!((last / metric - s.end_scale).abs() < 1e-9);
}

#[test]
fn tracking_loss_leaves_a_gap_and_resumes_in_the_same_map() {
    let motion = handheld(11);
    let x = camera_on_rig();
    let truth = |t: f64| motion.pose(t).compose(&x);
    let config = VoConfig {
        tracking_losses: vec![VoInterval { start_s: 10.0, duration_s: 2.0 }],
        loss_jump_rotation_rad: 2e-3,
        loss_jump_translation_m: 1e-2,
        ..VoConfig::ideal_metric(20.0)
    };
    let vo = simulate_vo(&truth, 0.0, 30.0, &config, &mut rng(5)).unwrap();
    let stamps = &vo.trajectory.stamps;
    assert!(stamps.iter().all(|&t| !(10.0..12.0).contains(&t)));
    let i = stamps.iter().position(|&t| t >= 12.0).unwrap();
    assert_eq!((stamps[i - 1], stamps[i]), (9.95, 12.0));
    assert_eq!(vo.segments.len(), 2);
    assert_eq!((vo.segments[0].end_s, vo.segments[1].start_s), (9.95, 12.0));
    assert_eq!((vo.segments[0].map_index, vo.segments[1].map_index), (0, 0));
    // Before the loss the map is exact; after it, the pose carries the small relocalization jump.
    let p = &vo.trajectory.poses;
    assert_se3_close(&p[i - 1], &truth(0.0).between(&truth(9.95)), 1e-9, "before the loss");
    let after = truth(0.0).between(&truth(12.0));
    let err = after.between(&p[i]).log();
    let (rot, trans) = (err.fixed_rows::<3>(0).norm(), p[i].translation - after.translation);
    println!("relocalization jump after the loss: {:.2} mrad, {:.1} mm", rot * 1e3, trans.norm() * 1e3);
    assert!(rot > 1e-5 && rot < 1e-2 && trans.norm() < 0.1);
    // Relative motions within the second segment are exact again.
    let rel = p[i].between(&p[i + 1]);
    assert_se3_close(&rel, &truth(12.0).between(&truth(12.05)), 1e-10, "after the loss");
}

#[test]
fn relocalization_starts_a_new_map_with_the_new_scale_and_frozen_repeats() {
    let motion = handheld(12);
    let x = camera_on_rig();
    let truth = |t: f64| motion.pose(t).compose(&x);
    let config = VoConfig {
        relocalizations: vec![VoRelocalization { at_s: 15.02, new_scale: 0.8 }],
        frozen: vec![VoInterval { start_s: 5.0, duration_s: 1.0 }],
        ..ideal_monocular(0.37)
    };
    let vo = simulate_vo(&truth, 0.0, 30.0, &config, &mut rng(6)).unwrap();
    assert_eq!(vo.segments.len(), 2);
    let (a, b) = (vo.segments[0], vo.segments[1]);
    assert_eq!((a.map_index, a.scale, a.start_s, a.end_s), (0, 0.37, 0.0, 15.0));
    assert_eq!((b.map_index, b.scale, b.start_s, b.end_s), (1, 0.8, 15.05, 30.0));
    let traj = &vo.trajectory;
    assert_eq!(traj.len(), 601, "no frame is dropped");
    let k = traj.stamps.iter().position(|&t| t == 15.05).unwrap();
    // The new map's frame is far from the old one; its relative motions carry the new scale.
    assert!(traj.poses[k - 1].between(&traj.poses[k]).log().norm() > 0.1);
    for j in k + 1..traj.len() {
        let metric = truth(traj.stamps[j - 1]).between(&truth(traj.stamps[j]));
        let rel = traj.poses[j - 1].between(&traj.poses[j]);
        assert!(rotation_angle(&rel.rotation, &metric.rotation) < 1e-10);
        assert!((rel.translation - metric.translation * 0.8).norm() < 1e-10);
    }
    // Frozen from 5.0 to 6.0: the pose at 4.95 repeats, and resumes on the truth at 6.0.
    // (frame k is at k/20 s: 99 → 4.95 s, 100..=119 → 5.0..5.95 s, 120 → 6.0 s)
    for f in 100..120 {
        assert_eq!(traj.poses[f], traj.poses[99]);
    }
    let scaled = |p: SE3| SE3::new(p.rotation, p.translation * 0.37);
    assert_se3_close(&traj.poses[120], &scaled(truth(0.0).between(&truth(6.0))), 1e-9, "after the frozen stretch");
}

#[test]
fn vo_translation_drift_over_100_m_is_of_the_configured_order() {
    // Straight walk at 1.2 m/s for 100 m, camera looking along the motion.
    let x = camera_on_rig();
    let truth = |t: f64| SE3::new(SO3::identity(), Vector3::new(1.2 * t, 0.0, 1.4)).compose(&x);
    let duration = 100.0 / 1.2;
    let config = VoConfig { metric: true, scale: 1.0, scale_drift_per_min: 0.0, ..VoConfig::default() };
    let expected = config.expected_translation_drift_m(100.0, duration);
    let seeds = 24;
    let mut sum_sq = 0.0;
    let mut worst_step: f64 = 0.0;
    for seed in 0..seeds {
        let vo = simulate_vo(&truth, 0.0, duration, &config, &mut rng(100 + seed)).unwrap();
        let p = &vo.trajectory.poses;
        let n = p.len();
        let truth_rel = truth(0.0).between(&truth(vo.trajectory.stamps[n - 1]));
        let end = p[0].between(&p[n - 1]);
        sum_sq += (end.translation - truth_rel.translation).norm_squared();
        // Correlated errors: one step's error is tiny next to the accumulated drift.
        for k in 1..n {
            let rel = p[k - 1].between(&p[k]);
            let step_truth = truth(vo.trajectory.stamps[k - 1]).between(&truth(vo.trajectory.stamps[k]));
            worst_step = worst_step.max((rel.translation - step_truth.translation).norm());
        }
    }
    let rms = (sum_sq / seeds as f64).sqrt();
    println!(
        "VO drift after 100 m ({seeds} seeds): RMS end-point error {rms:.3} m = {:.2} % of distance (model {expected:.3} m = {:.2} %), worst single-step error {:.1} mm",
        rms,
        expected,
        worst_step * 1e3
    );
    assert!(rms / expected > 1.0 / 3.0 && rms / expected < 3.0);
    assert!(expected > 0.5 && expected < 1.0, "defaults give 0.5–1 % drift");
    assert!(worst_step < 0.05 * rms);
}

// ---------------------------------------------------------------- config errors, serde, determinism

#[test]
fn bad_settings_name_the_field() {
    let path = garage_path();
    let hh = |c: HandheldConfig| Motion::new(&MotionConfig::Handheld(c), &path, 60.0, 0).map(|_| ()).unwrap_err();
    assert_eq!(config_field(hh(HandheldConfig { speed_mps: 0.0, ..Default::default() })), "motion.speed_mps");
    assert_eq!(config_field(hh(HandheldConfig { ramp_s: 0.0, ..Default::default() })), "motion.ramp_s");
    assert_eq!(
        config_field(hh(HandheldConfig { roll_amplitude_deg: f64::NAN, ..Default::default() })),
        "motion.roll_amplitude_deg"
    );
    let robot =
        |c: GroundRobotConfig| Motion::new(&MotionConfig::GroundRobot(c), &path, 60.0, 0).map(|_| ()).unwrap_err();
    assert_eq!(config_field(robot(GroundRobotConfig { speed_mps: -1.0, ..Default::default() })), "motion.speed_mps");
    let default = MotionConfig::default();
    assert_eq!(config_field(Motion::new(&default, &path, 0.0, 0).unwrap_err()), "duration_s");
    assert_eq!(config_field(Motion::new(&default, &path[..2], 10.0, 0).unwrap_err()), "path");
    let folded = [Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0), Vector2::new(10.0, 0.01), Vector2::new(0.0, 0.01)];
    assert_eq!(config_field(Motion::new(&default, &folded, 10.0, 0).unwrap_err()), "path");
    let duplicate = [Vector2::new(0.0, 0.0), Vector2::new(10.0, 0.0), Vector2::new(10.0, 0.0), Vector2::new(0.0, 5.0)];
    assert_eq!(config_field(Motion::new(&default, &duplicate, 10.0, 0).unwrap_err()), "path");

    let motion = handheld(0);
    let imu = |c: ImuConfig, t0: f64, t1: f64| simulate_imu(&motion, &c, t0, t1, &mut rng(0)).unwrap_err();
    assert_eq!(config_field(imu(ImuConfig { rate_hz: -200.0, ..Default::default() }, 0.0, 1.0)), "imu.rate_hz");
    assert_eq!(
        config_field(imu(ImuConfig { accel_noise_density: -1.0, ..Default::default() }, 0.0, 1.0)),
        "imu.accel_noise_density"
    );
    assert_eq!(config_field(imu(ImuConfig::default(), 0.0, 61.0)), "imu.t1");
    assert_eq!(config_field(imu(ImuConfig::default(), 5.0, 5.0)), "imu.t1");

    let truth = |t: f64| motion.pose(t);
    let vo = |c: VoConfig| simulate_vo(&truth, 0.0, 30.0, &c, &mut rng(0)).unwrap_err();
    assert_eq!(config_field(vo(VoConfig { rate_hz: 0.0, ..Default::default() })), "vo.rate_hz");
    assert_eq!(config_field(vo(VoConfig { metric: true, ..Default::default() })), "vo.scale");
    assert_eq!(config_field(vo(VoConfig { metric: true, scale: 1.0, ..Default::default() })), "vo.scale_drift_per_min");
    assert_eq!(
        config_field(vo(VoConfig {
            tracking_losses: vec![VoInterval { start_s: 29.0, duration_s: 2.0 }],
            ..Default::default()
        })),
        "vo.tracking_losses[0].start_s"
    );
    assert_eq!(
        config_field(vo(VoConfig {
            tracking_losses: vec![
                VoInterval { start_s: 5.0, duration_s: 2.0 },
                VoInterval { start_s: 6.0, duration_s: 2.0 }
            ],
            ..Default::default()
        })),
        "vo.tracking_losses[1].start_s"
    );
    assert_eq!(
        config_field(vo(VoConfig { frozen: vec![VoInterval { start_s: 5.0, duration_s: 0.0 }], ..Default::default() })),
        "vo.frozen[0].duration_s"
    );
    assert_eq!(
        config_field(vo(VoConfig {
            relocalizations: vec![VoRelocalization { at_s: 40.0, new_scale: 1.0 }],
            ..Default::default()
        })),
        "vo.relocalizations[0].at_s"
    );
    assert_eq!(
        config_field(vo(VoConfig {
            relocalizations: vec![VoRelocalization { at_s: 10.0, new_scale: 0.0 }],
            ..Default::default()
        })),
        "vo.relocalizations[0].new_scale"
    );
    assert_eq!(
        config_field(vo(VoConfig {
            tracking_losses: vec![VoInterval { start_s: 0.0, duration_s: 30.0 }],
            ..Default::default()
        })),
        "vo.tracking_losses"
    );
}

#[test]
fn configs_deserialize_with_defaults_and_reject_unknown_fields() {
    let c: MotionConfig = serde_json::from_str(r#"{"kind": "handheld", "speed_mps": 1.4}"#).unwrap();
    assert_eq!(c, MotionConfig::Handheld(HandheldConfig { speed_mps: 1.4, ..Default::default() }));
    let c: MotionConfig = serde_json::from_str(r#"{"kind": "ground_robot"}"#).unwrap();
    assert_eq!(c, MotionConfig::GroundRobot(GroundRobotConfig::default()));
    assert!(serde_json::from_str::<MotionConfig>(r#"{"kind": "handheld", "sped_mps": 1.4}"#).is_err());
    assert!(serde_json::from_str::<MotionConfig>(r#"{"kind": "drone"}"#).is_err());
    let round = serde_json::to_string(&MotionConfig::default()).unwrap();
    assert_eq!(serde_json::from_str::<MotionConfig>(&round).unwrap(), MotionConfig::default());

    let i: ImuConfig = serde_json::from_str(r#"{"rate_hz": 400, "gyro_bias": [0.001, 0, 0]}"#).unwrap();
    assert_eq!(i, ImuConfig { rate_hz: 400.0, gyro_bias: Some([0.001, 0.0, 0.0]), ..Default::default() });
    assert!(serde_json::from_str::<ImuConfig>(r#"{"rate": 400}"#).is_err());

    let v: VoConfig = serde_json::from_str(
        r#"{"metric": true, "scale": 1, "scale_drift_per_min": 0, "tracking_losses": [{"start_s": 3, "duration_s": 1}],
            "relocalizations": [{"at_s": 9, "new_scale": 1}]}"#,
    )
    .unwrap();
    assert_eq!(v.tracking_losses, vec![VoInterval { start_s: 3.0, duration_s: 1.0 }]);
    assert_eq!(v.rate_hz, 20.0);
    assert!(serde_json::from_str::<VoConfig>(r#"{"tracking_losses": [{"start_s": 3, "length": 1}]}"#).is_err());
}

#[test]
fn same_seed_same_output() {
    let (a, b, c) = (handheld(42), handheld(42), handheld(43));
    for t in [0.5, 7.3, 33.3] {
        assert_eq!(a.state(t), b.state(t));
    }
    assert_ne!(a.pose(7.3), c.pose(7.3));
    let imu_a = simulate_imu(&a, &ImuConfig::default(), 0.0, 5.0, &mut rng(9)).unwrap();
    let imu_b = simulate_imu(&b, &ImuConfig::default(), 0.0, 5.0, &mut rng(9)).unwrap();
    let imu_c = simulate_imu(&a, &ImuConfig::default(), 0.0, 5.0, &mut rng(10)).unwrap();
    assert_eq!(imu_a, imu_b);
    assert_ne!(imu_a, imu_c);
    let config = VoConfig {
        tracking_losses: vec![VoInterval { start_s: 3.0, duration_s: 1.0 }],
        relocalizations: vec![VoRelocalization { at_s: 8.0, new_scale: 0.5 }],
        ..VoConfig::default()
    };
    let truth = |t: f64| a.pose(t).compose(&camera_on_rig());
    let vo_a = simulate_vo(&truth, 0.0, 12.0, &config, &mut rng(11)).unwrap();
    let vo_b = simulate_vo(&truth, 0.0, 12.0, &config, &mut rng(11)).unwrap();
    let vo_c = simulate_vo(&truth, 0.0, 12.0, &config, &mut rng(12)).unwrap();
    assert_eq!(vo_a, vo_b);
    assert_ne!(vo_a, vo_c);
    assert_eq!(vo_a.segments.iter().map(|s| s.map_index).collect::<Vec<_>>(), vec![0, 0, 1]);
}
