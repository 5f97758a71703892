//! LiDAR-inertial odometry on a recording (`rigcal_lio::run_lio_on_bag`): a short
//! simulated garage walk written as MCAP (PointCloud2 with per-point `time`, Imu, TF) and read
//! back, initialized from the IMU alone (no truth), the extrinsic from `/tf_static`; ATE against
//! the simulator's truth. Also a start in the middle of the walk (moving start), the corridor's
//! degenerate direction, and the errors for a missing topic, a wrong type, a cloud without a
//! time field and an IMU that does not cover the scans.

use nalgebra::Vector3;
use rigcal_io::bag::header::Header;
use rigcal_io::bag::imu::Imu;
use rigcal_io::bag::mcap_write::{default_options, BagWriter};
use rigcal_io::bag::point_cloud2::{PointCloud2, PointField};
use rigcal_io::bag::{Bag, TimeRange};
use rigcal_io::pointcloud::PointCloud;
use rigcal_io::ImuSample;
use rigcal_lio::{evaluate, run_lio_on_bag, BagLioError, BagLioRun, BagLioSettings, ImuNoise, LioError, StartMotion};
use rigcal_sim::lidar::{LidarConfig, LivoxHorizonConfig};
use rigcal_sim::lio_input::default_config;
use rigcal_sim::recording::{simulate_recording, topics};
use rigcal_sim::rig::{ImageRecording, PointFields, SimulationConfig};
use rigcal_sim::scene::{CorridorConfig, SceneConfig};
use std::path::Path;

const CLOCK: f64 = 1.7e9;

fn config(scene: SceneConfig, duration_s: f64, points: usize) -> SimulationConfig {
    let lidar = LidarConfig::LivoxHorizon(LivoxHorizonConfig { points_per_frame: points, ..Default::default() });
    let mut c = default_config(scene, lidar, duration_s, 7);
    c.record.images = ImageRecording::None;
    c.record.point_clouds_every = 1;
    c.record.clock_start_s = CLOCK;
    // The small-recording layout: x y z time only, coordinates on a 2⁻¹⁰ m grid.
    c.record.point_fields = PointFields::Xyzt;
    c.record.point_resolution_m = 0.001;
    c
}

/// The recording of `config` in memory, and the rig.
fn record(config: &SimulationConfig) -> (Bag, rigcal_sim::rig::Rig) {
    let rig = config.build().unwrap();
    let mut w = BagWriter::in_memory(default_options()).unwrap();
    simulate_recording(&rig, &mut w, Path::new("sim.mcap"), &mut |_| {}, &|| false).unwrap();
    (Bag::from_bytes(w.into_bytes().unwrap(), "sim.mcap").unwrap(), rig)
}

fn settings(config: &SimulationConfig) -> BagLioSettings {
    let c = &config.imu;
    let noise = ImuNoise {
        gravity: Vector3::new(0.0, 0.0, -c.gravity_mps2),
        gyro_noise_density: c.gyro_noise_density,
        accel_noise_density: c.accel_noise_density,
        gyro_bias_random_walk: c.gyro_bias_random_walk,
        accel_bias_random_walk: c.accel_bias_random_walk,
    };
    BagLioSettings::new(topics::LIDAR, topics::IMU, noise)
}

/// ATE (m, % of distance) of a run against the rig's truth at the run's stamps.
fn ate(run: &BagLioRun, rig: &rigcal_sim::rig::Rig) -> (f64, f64, f64) {
    let truth: Vec<_> = run.trajectory.stamps.iter().map(|t| rig.lidar_pose(t - CLOCK)).collect();
    let e = evaluate(&run.trajectory.poses, &truth, 10);
    (e.ate_rmse_m, e.ate_percent(), e.distance_m)
}

#[test]
fn garage_recording_static_and_moving_start() {
    let cfg = config(SceneConfig::default(), 12.0, 12_000);
    let (bag, rig) = record(&cfg);
    // The clouds carry x y z time, the coordinates multiples of 2⁻¹⁰ m.
    let first = bag.read_point_clouds(topics::LIDAR, None).unwrap().next().unwrap().unwrap();
    let names: Vec<&str> = first.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["time"]);
    let q = 2f64.powi(-10);
    assert!(first.points.iter().all(|p| p.iter().all(|v| (v / q - (v / q).round()).abs() < 1e-6)));
    let s = settings(&cfg);
    let mut calls = 0;
    let run = run_lio_on_bag(&bag, &s, &mut |_| calls += 1).unwrap();
    let (ate_m, ate_pct, dist) = ate(&run, &rig);
    println!(
        "garage from t = 0: {} frames, {}; ATE {ate_m:.4} m ({ate_pct:.3} % of {dist:.1} m), {:.0} matches/frame, {:.2} s",
        run.trajectory.len(),
        run.initialization.describe(),
        run.mean_correspondences,
        run.odometry_seconds
    );
    assert_eq!(calls, run.trajectory.len());
    assert_eq!(run.trajectory.len(), 120);
    assert!((run.scan_period_s - 0.1).abs() < 1e-6);
    assert_eq!(run.point_time_field, "time");
    // The extrinsic came from /tf_static.
    assert!(run.imu_lidar.between(&rig.imu_lidar).log().norm() < 1e-9);
    assert!(ate_pct < 0.5, "ATE {ate_pct} % of distance");
    println!("garage: {:?}", run.degeneracy);
    assert!(run.degeneracy.warnings(0.1).is_empty(), "{:?}", run.degeneracy.warnings(0.1));
    let covs = run.trajectory.covariances.as_ref().unwrap();
    assert!(covs.iter().all(|c| c.iter().all(|v| v.is_finite()) && (0..6).all(|i| c[(i, i)] > 0.0)));

    // Cut in the middle of the walk: the start is moving, detected, and the odometry still works.
    let mut s = settings(&cfg);
    s.time_range = Some(TimeRange::new(CLOCK + 5.0, CLOCK + 12.0));
    let run = run_lio_on_bag(&bag, &s, &mut |_| {}).unwrap();
    let (ate_m, ate_pct, dist) = ate(&run, &rig);
    println!(
        "garage from t = 5 s: {}; ATE {ate_m:.4} m ({ate_pct:.3} % of {dist:.1} m)",
        run.initialization.describe()
    );
    assert_eq!(run.initialization.start, StartMotion::Moving);
    assert!(run.warnings().iter().any(|w| w.contains("moving start")));
    assert!(ate_pct < 1.0, "moving start: ATE {ate_pct} % of distance");
}

#[test]
fn corridor_reports_its_degenerate_axis() {
    // A long corridor with closed doors and no furniture: walls, floor and ceiling only.
    let corridor = CorridorConfig { length_m: 80.0, open_door_fraction: 0.0, furniture: false, ..Default::default() };
    let cfg = config(SceneConfig::Corridor(corridor), 8.0, 12_000);
    let (bag, _rig) = record(&cfg);
    let run = run_lio_on_bag(&bag, &settings(&cfg), &mut |_| {}).unwrap();
    let d = &run.degeneracy;
    println!("corridor: {d:?}");
    for w in run.warnings() {
        println!("{w}");
    }
    assert!(d.translation_weak[0] as f64 > 0.3 * d.frames as f64, "{d:?}");
    assert!(run.warnings().iter().any(|w| w.contains("position along LiDAR x")));
}

/// A bag with clouds at 10 Hz from `t0` (fields as given) and IMU samples at 200 Hz on
/// `[imu_from, imu_to]`.
fn handmade_bag(layout: &[(&str, u8)], frames: usize, imu_span: (f64, f64)) -> Bag {
    let mut w = BagWriter::in_memory(default_options()).unwrap();
    let (fields, step) = PointField::packed(layout);
    for k in 0..frames {
        let t = CLOCK + 0.1 * k as f64;
        let n = 50;
        let mut cloud = PointCloud {
            points: (0..n).map(|i| Vector3::new(5.0, i as f64 * 0.1, 1.0)).collect(),
            width: n,
            height: 1,
            stamp: Some(t),
            frame_id: Some("lidar".into()),
            ..Default::default()
        };
        for (name, _) in layout.iter().skip(3) {
            cloud.channels.push(rigcal_io::pointcloud::Channel {
                name: name.to_string(),
                values: (0..n).map(|i| 0.1 * i as f64 / n as f64).collect(),
            });
        }
        let msg = PointCloud2::from_point_cloud(&cloud, Header::new(t, "lidar"), fields.clone(), step, false).unwrap();
        w.write(topics::LIDAR, ((t + 0.1) * 1e9) as u64, &msg).unwrap();
    }
    let mut t = CLOCK + imu_span.0;
    while t <= CLOCK + imu_span.1 {
        let s = ImuSample {
            stamp: t,
            angular_velocity: Vector3::zeros(),
            linear_acceleration: Vector3::new(0.0, 0.0, 9.81),
            orientation_xyzw: None,
            angular_velocity_covariance: None,
            linear_acceleration_covariance: None,
        };
        w.write(topics::IMU, (t * 1e9) as u64, &Imu::from_sample(&s, "imu")).unwrap();
        t += 0.005;
    }
    Bag::from_bytes(w.into_bytes().unwrap(), "handmade.mcap").unwrap()
}

fn handmade_settings() -> BagLioSettings {
    let noise = ImuNoise {
        gravity: Vector3::new(0.0, 0.0, -9.81),
        gyro_noise_density: 1.7e-4,
        accel_noise_density: 2e-3,
        gyro_bias_random_walk: 2e-5,
        accel_bias_random_walk: 3e-3,
    };
    let mut s = BagLioSettings::new(topics::LIDAR, topics::IMU, noise);
    s.imu_lidar = Some(rigcal_engine::SE3::identity());
    s
}

#[test]
fn recording_errors_name_the_problem() {
    let xyzt = [("x", 7), ("y", 7), ("z", 7), ("time", 7)];
    let bag = handmade_bag(&xyzt, 5, (0.0, 1.0));
    // Missing topic.
    let mut s = handmade_settings();
    s.scans_topic = "/velodyne_points".into();
    let e = run_lio_on_bag(&bag, &s, &mut |_| {}).unwrap_err();
    assert!(matches!(e, BagLioError::Read(_)) && e.to_string().contains("/velodyne_points"), "{e}");
    // Wrong type: the IMU topic as scans.
    let mut s = handmade_settings();
    s.scans_topic = topics::IMU.into();
    let e = run_lio_on_bag(&bag, &s, &mut |_| {}).unwrap_err();
    assert!(e.to_string().contains("sensor_msgs/msg/PointCloud2"), "{e}");
    // No time field.
    let bag_no_time = handmade_bag(&[("x", 7), ("y", 7), ("z", 7), ("intensity", 7)], 5, (0.0, 1.0));
    let e = run_lio_on_bag(&bag_no_time, &handmade_settings(), &mut |_| {}).unwrap_err();
    assert!(matches!(e, BagLioError::NoTimeField { .. }), "{e}");
    assert!(e.to_string().contains("intensity"), "{e}");
    // The IMU ends before the scans do.
    let short_imu = handmade_bag(&xyzt, 20, (0.0, 1.0));
    let e = run_lio_on_bag(&short_imu, &handmade_settings(), &mut |_| {}).unwrap_err();
    assert!(matches!(e, BagLioError::ImuCoverage { .. }), "{e}");
    assert!(e.to_string().contains("IMU ends at"), "{e}");
    // The IMU starts after the first scan.
    let late_imu = handmade_bag(&xyzt, 5, (0.3, 1.0));
    let e = run_lio_on_bag(&late_imu, &handmade_settings(), &mut |_| {}).unwrap_err();
    assert!(matches!(e, BagLioError::ImuCoverage { .. }), "{e}");
    // No TF in the bag and no extrinsic given.
    let mut s = handmade_settings();
    s.imu_lidar = None;
    let e = run_lio_on_bag(&bag, &s, &mut |_| {}).unwrap_err();
    assert!(matches!(e, BagLioError::Extrinsic { .. }), "{e}");
    // A flat wall only (50 collinear points): the odometry does not find enough matches and the
    // run reports divergence instead of returning a trajectory that follows the IMU alone.
    let long = handmade_bag(&xyzt, 30, (0.0, 3.5));
    let e = run_lio_on_bag(&long, &handmade_settings(), &mut |_| {}).unwrap_err();
    assert!(matches!(e, BagLioError::Odometry { source: LioError::Diverged { .. }, .. }), "{e}");
}
