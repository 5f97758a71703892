//! The LiDAR-inertial odometry on a recording whose clouds are in a LiDAR driver's layout, with
//! no time field or unit configured: a short simulated garage walk whose clouds are rewritten to
//! the Ouster layout (`t`: uint32 ns after the header stamp, see
//! `rigcal_io::bag::point_formats`). The run must take `t` in nanoseconds from the recognised
//! format and track as well as on the original recording (seconds in `time`).

use nalgebra::Vector3;
use rigcal_io::bag::mcap_write::{default_options, BagWriter};
use rigcal_io::bag::point_cloud2::{PointCloud2, PointField, FLOAT32, UINT16, UINT32};
use rigcal_io::bag::{Bag, CdrMessage, Header, LidarDriver, RosMessage};
use rigcal_io::pointcloud::Channel;
use rigcal_lio::{evaluate, run_lio_on_bag, BagLioRun, BagLioSettings, ImuNoise};
use rigcal_sim::lidar::{LidarConfig, LivoxHorizonConfig};
use rigcal_sim::lio_input::default_config;
use rigcal_sim::recording::{simulate_recording, topics};
use rigcal_sim::rig::{ImageRecording, PointFields, Rig, SimulationConfig};
use rigcal_sim::scene::SceneConfig;
use std::path::Path;

const CLOCK: f64 = 1.7e9;

fn config() -> SimulationConfig {
    let lidar = LidarConfig::LivoxHorizon(LivoxHorizonConfig { points_per_frame: 8_000, ..Default::default() });
    let mut c = default_config(SceneConfig::default(), lidar, 6.0, 7);
    c.record.images = ImageRecording::None;
    c.record.point_clouds_every = 1;
    c.record.clock_start_s = CLOCK;
    c.record.point_fields = PointFields::Xyzt;
    c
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

fn ate_percent(run: &BagLioRun, rig: &Rig) -> f64 {
    let truth: Vec<_> = run.trajectory.stamps.iter().map(|t| rig.lidar_pose(t - CLOCK)).collect();
    evaluate(&run.trajectory.poses, &truth, 10).ate_percent()
}

/// The recording with every cloud rewritten to the Ouster layout: x y z, intensity (f32) at 16,
/// `t` (u32, ns after the stamp) at 20, reflectivity and ring (u16) at 24 and 26; 48 bytes. The
/// header stamp moves to the cloud's earliest point so that every `t` is ≥ 0.
fn as_ouster(bag: &Bag) -> Bag {
    let fields = vec![
        PointField::new("x", 0, FLOAT32),
        PointField::new("y", 4, FLOAT32),
        PointField::new("z", 8, FLOAT32),
        PointField::new("intensity", 16, FLOAT32),
        PointField::new("t", 20, UINT32),
        PointField::new("reflectivity", 24, UINT16),
        PointField::new("ring", 26, UINT16),
    ];
    let mut w = BagWriter::in_memory(default_options()).unwrap();
    for m in bag.messages(&[], None).unwrap() {
        let m = m.unwrap();
        if m.topic.name != topics::LIDAR {
            w.write_raw(&m.topic.name, &m.topic.type_name, m.log_time_ns, &m.data).unwrap();
            continue;
        }
        let RosMessage::PointCloud2(pc) = rigcal_io::bag::decode(&m.topic.type_name, &m.data).unwrap() else {
            panic!("a PointCloud2")
        };
        let mut cloud = pc.to_point_cloud().unwrap();
        let time = cloud.channel("time").unwrap().to_vec();
        let min = time.iter().copied().fold(f64::INFINITY, f64::min);
        let stamp_ns = pc.header.stamp.nanos() + (min * 1e9).round() as i64;
        let t: Vec<f64> = time.iter().map(|s| ((s - min) * 1e9).round()).collect();
        let n = cloud.len();
        cloud.channels = vec![
            Channel { name: "t".into(), values: t },
            Channel { name: "intensity".into(), values: vec![0.0; n] },
            Channel { name: "reflectivity".into(), values: vec![0.0; n] },
            Channel { name: "ring".into(), values: vec![0.0; n] },
        ];
        let header = Header { stamp: rigcal_io::bag::Time::from_nanos(stamp_ns), frame_id: pc.header.frame_id.clone() };
        let ouster = PointCloud2::from_point_cloud(&cloud, header, fields.clone(), 48, false).unwrap();
        w.write_raw(&m.topic.name, &m.topic.type_name, m.log_time_ns, &ouster.to_cdr(false)).unwrap();
    }
    Bag::from_bytes(w.into_bytes().unwrap(), "ouster.mcap").unwrap()
}

#[test]
fn ouster_layout_needs_no_time_configuration() {
    let cfg = config();
    let rig = cfg.build().unwrap();
    let mut w = BagWriter::in_memory(default_options()).unwrap();
    simulate_recording(&rig, &mut w, Path::new("sim.mcap"), &mut |_| {}, &|| false).unwrap();
    let original = Bag::from_bytes(w.into_bytes().unwrap(), "sim.mcap").unwrap();
    let ouster = as_ouster(&original);
    let format = ouster.point_format(topics::LIDAR).unwrap().expect("Ouster layout recognised");
    assert_eq!(format.driver, LidarDriver::Ouster);

    let s = settings(&cfg);
    assert!(s.point_time_field.is_none() && s.point_time_unit_s.is_none());
    let base = run_lio_on_bag(&original, &s, &mut |_| {}).unwrap();
    let run = run_lio_on_bag(&ouster, &s, &mut |_| {}).unwrap();
    assert_eq!(run.point_time_field, "t");
    assert_eq!(run.point_time_unit_s, 1e-9);
    assert_eq!(run.point_format.as_ref().map(|f| f.driver), Some(LidarDriver::Ouster));
    assert_eq!(run.trajectory.len(), base.trajectory.len());
    let (a, b) = (ate_percent(&base, &rig), ate_percent(&run, &rig));
    println!("ATE: original {a:.3} %, Ouster layout {b:.3} %");
    assert!(b < 0.5 && b < 2.0 * a.max(0.05), "ATE {b} % (original {a} %)");
}
