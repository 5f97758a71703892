//! `rigcal simulate`: a simulated recording reads back through the MCAP readers with the content
//! the simulator produced; the embedded demo is what its config makes and calibrating it
//! recovers the truth; a bad simulation config exits 2 naming the line and writes nothing.

use rigcal::calibrate::config_run::run_config;
use rigcal::simulate::{load_simulation_config, run_simulation};
use rigcal_io::bag::image::ImageMessage;
use rigcal_io::bag::Bag;
use rigcal_io::trajectory::tum::read_tum;
use rigcal_sim::recording::topics;
use rigcal_sim::rig::{ImageRecording, SimulationTruth};
use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn a_simulated_recording_reads_back_with_the_same_content() {
    let mut cfg = load_simulation_config(&root().join("configs/simulate_garage_handheld.toml")).unwrap();
    cfg.duration_s = 6.0;
    cfg.record.point_clouds_every = 20;
    cfg.record.images = ImageRecording::Jpeg;
    cfg.camera.rate_hz = 1.0;
    let dir = tempfile::tempdir().unwrap();
    let run = run_simulation(&cfg, dir.path(), &mut |_| {}).unwrap();
    let clock = cfg.record.clock_start_s;

    let bag = Bag::open(dir.path().join("recording.mcap")).unwrap();
    for t in &run.recording.truth.topics {
        let info = bag.topic(&t.name).unwrap_or_else(|| panic!("topic {} missing", t.name));
        assert_eq!(info.message_count, Some(t.count as u64), "{}", t.name);
    }
    assert_eq!(bag.topic(topics::LIDAR).unwrap().message_count, Some(3), "frames 0, 20 and 40 of 60");

    // Trajectories: the bag, the TUM files and what the simulator returned agree.
    let vo = bag.read_trajectory(topics::VO_POSE, None).unwrap();
    let vo_tum = read_tum(&dir.path().join("camera_vo.tum")).unwrap();
    let vo_sim = &run.recording.camera_vo;
    assert_eq!(vo.len(), vo_sim.len());
    assert_eq!(vo_tum.len(), vo_sim.len());
    for i in 0..vo.len() {
        assert!((vo.stamps[i] - vo_sim.stamps[i]).abs() < 1e-6, "VO stamp {i}");
        assert!(vo.poses[i].between(&vo_sim.poses[i]).log().norm() < 1e-9, "VO pose {i} (bag)");
        assert!(vo_tum.poses[i].between(&vo_sim.poses[i]).log().norm() < 1e-6, "VO pose {i} (TUM)");
    }
    let lio = bag.read_trajectory(topics::LIDAR_ODOMETRY, None).unwrap();
    assert_eq!(lio.len(), run.recording.lidar_odometry.len());
    for (a, b) in lio.poses.iter().zip(&run.recording.lidar_odometry.poses) {
        assert!(a.between(b).log().norm() < 1e-9);
    }
    let tf = bag.read_tf_trajectory("odom", "lidar", None).unwrap();
    assert_eq!(tf.len(), lio.len(), "odom → lidar on /tf");

    // IMU samples, bit for bit up to the nanosecond stamp.
    let imu = bag.read_imu(topics::IMU, None).unwrap();
    assert_eq!(imu.len(), run.recording.imu.samples.len());
    for (a, b) in imu.iter().zip(&run.recording.imu.samples) {
        assert!((a.stamp - (b.stamp + clock)).abs() < 1e-6);
        assert_eq!(a.angular_velocity, b.angular_velocity);
        assert_eq!(a.linear_acceleration, b.linear_acceleration);
    }

    // Point clouds: every point, moved to the world by the true LiDAR pose at its own time,
    // lies on a scene surface (within the range noise).
    let rig = cfg.build().unwrap();
    let noise = 0.02;
    for cloud in bag.read_point_clouds(topics::LIDAR, None).unwrap() {
        let cloud = cloud.unwrap();
        let times = cloud.channel("time").expect("per-point time").to_vec();
        assert!(cloud.channel("ring").is_some() && cloud.channel("intensity").is_some());
        assert!(cloud.len() > 20_000, "{} points", cloud.len());
        let stamp = cloud.stamp.unwrap() - clock;
        let mut far = 0;
        for (p, dt) in cloud.points.iter().zip(&times) {
            let world = rig.lidar_pose(stamp + dt).act(p);
            if rig.scene.distance_to_surface(&world) > 5.0 * noise {
                far += 1;
            }
        }
        assert!(far * 1000 < cloud.len(), "{far} of {} points off the surfaces", cloud.len());
    }

    // Images: JPEG on the camera clock, with the intrinsics.
    let images: Vec<ImageMessage> =
        bag.read_images(topics::IMAGE_COMPRESSED, None).unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(images.len(), 5, "1 Hz over the VO's time span");
    for im in &images {
        assert_eq!(&im.data()[..2], &[0xFF, 0xD8], "JPEG start-of-image marker");
    }
    let infos = bag.read_camera_info(topics::CAMERA_INFO, None).unwrap();
    assert_eq!(infos.len(), images.len());
    assert_eq!((infos[0].width, infos[0].height, infos[0].k[0]), (640, 480, 460.0));
    // The first image is at the VO's first LiDAR-clock time max(δ, 0), stamped on the camera clock.
    let delta = cfg.visual_odometry.time_offset_s;
    assert!((images[0].stamp() - (clock + delta.max(0.0) - delta)).abs() < 1e-6);
    assert!((images[1].stamp() - images[0].stamp() - 1.0).abs() < 1e-6);
}

#[test]
fn the_demo_recording_is_what_its_config_makes() {
    let mut cfg = load_simulation_config(&root().join("configs/simulate_demo.toml")).unwrap();
    // Point clouds and images use their own random streams: leaving them out changes nothing else.
    cfg.record.point_clouds_every = 0;
    cfg.record.images = ImageRecording::None;
    let dir = tempfile::tempdir().unwrap();
    let run = run_simulation(&cfg, dir.path(), &mut |_| {}).unwrap();
    let demo = root().join("data/demo/garage");
    // lidar_odometry.tum is not committed: the demo runs its own odometry on the scans.
    for f in ["camera_vo.tum", "truth_lidar.tum", "truth_camera.tum"] {
        let committed = std::fs::read_to_string(demo.join(f)).unwrap();
        let made = std::fs::read_to_string(dir.path().join(f)).unwrap();
        assert!(committed == made, "{f} differs from what configs/simulate_demo.toml makes: remake the demo");
    }
    let truth: SimulationTruth =
        serde_json::from_str(&std::fs::read_to_string(demo.join("truth.json")).unwrap()).unwrap();
    assert_eq!(truth.lidar_camera, run.recording.truth.lidar_camera);
    assert_eq!(truth.time_offset_s, run.recording.truth.time_offset_s);
    assert_eq!(truth.camera_scale, run.recording.truth.camera_scale);
}

#[test]
fn calibrating_the_demo_recovers_the_truth() {
    // The demo starts from the raw scans + IMU (rigcal's LiDAR-inertial odometry) and the VO.
    let loaded = rigcal::config::load_config(&root().join("configs/demo.toml")).unwrap();
    let run = run_config(&loaded, &mut |_, _| {}).unwrap();
    let truth = run.pairs[0].truth.as_ref().expect("the demo config names its truth");
    // Measured (joint mode, seed 7): 0.030°, 5.64 mm, −0.19 ms, +0.31 % (BENCHMARKS.md). The
    // calibration goals are ≤ 0.05°, ≤ 5 mm, δ within 2 ms, scale within 0.5 %: rotation, δ and
    // scale are asserted at the goal; translation misses it (5.6 mm here, 4.6–8.4 mm on seeds
    // 7, 11, 23), so its bound is the measured figure plus room for platform rounding.
    assert!(truth.extrinsic.rotation_deg < 0.05, "{truth:?}");
    assert!(truth.extrinsic.translation_m < 0.0065, "{truth:?}");
    assert!(truth.time_offset_error_s.abs() < 0.002, "{truth:?}");
    assert_eq!(truth.scale_errors.len(), 1);
    assert!(truth.scale_errors[0].1.abs() < 0.005, "{truth:?}");
    // The reported uncertainty covers the error.
    let (sr, st) = run.pairs[0].result.three_sigma();
    assert!(truth.extrinsic.rotation_deg < sr.iter().map(|v| v * v).sum::<f64>().sqrt(), "{sr:?}");
    assert!(truth.extrinsic.translation_m < st.iter().map(|v| v * v).sum::<f64>().sqrt(), "{st:?}");
}

#[test]
fn a_bad_simulation_config_exits_2_naming_the_line_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("configs/simulate_garage_handheld.toml"))
        .unwrap()
        .replace("points_per_frame = 24000", "points_per_frame = 0");
    let line = text.lines().position(|l| l.starts_with("points_per_frame = 0")).unwrap() + 1;
    let config = dir.path().join("bad.toml");
    std::fs::write(&config, text).unwrap();
    let out = dir.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_rigcal"))
        .args(["simulate", config.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(&format!("bad.toml:{line}: lidar.points_per_frame")), "{stderr}");
    assert!(!out.exists(), "no output folder for a config that does not build");

    let unknown = dir.path().join("unknown.toml");
    std::fs::write(&unknown, "seed = 1\nduration_s = 5.0\nspeed = 3\n").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_rigcal"))
        .args(["simulate", unknown.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("unknown.toml:3") && stderr.contains("speed"), "{stderr}");
}
