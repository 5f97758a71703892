//! Bag readers on the real recordings of `shared/data` (MCAP and sqlite3) and on synthetic MCAP
//! files written with `BagWriter`, plus corruption tests: every damaged input must give an
//! `Err` with a meaningful message, and nothing may panic.

use nalgebra::{Matrix6, Vector3};
use rigcal_engine::lie::{SE3, SO3};
use rigcal_io::bag::cdr_write::CdrWriter;
use rigcal_io::bag::mcap_write::default_options;
use rigcal_io::bag::point_cloud2::{FLOAT32, FLOAT64, UINT16, UINT32, UINT8};
use rigcal_io::bag::pose::{Odometry, Pose, PoseStamped, PoseWithCovariance, Quaternion};
use rigcal_io::bag::{
    decode, inspect, Bag, BagWriter, CameraInfo, CdrMessage, CompressedImage, Header, Image, ImageMessage, PointCloud2,
    PointField, RosMessage, StorageKind, TimeRange,
};
use rigcal_io::imu::ImuSample;
use rigcal_io::pointcloud::{Channel, PointCloud};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

fn data_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data"))
}

fn turtlebot() -> PathBuf {
    data_dir().join("mcap/evo/nav2_turtlebot.mcap")
}

/// `(topic, type, count)` rows.
type Counts = Vec<(String, String, u64)>;

fn counts(info: &rigcal_io::bag::BagInfo) -> Counts {
    let mut v: Vec<(String, String, u64)> = info
        .topics
        .iter()
        .filter(|t| t.message_count.unwrap_or(0) > 0)
        .map(|t| (t.name.clone(), t.type_name.clone(), t.message_count.unwrap_or(0)))
        .collect();
    v.sort();
    v
}

fn owned(v: &[(&str, &str, u64)]) -> Vec<(String, String, u64)> {
    let mut v: Vec<(String, String, u64)> = v.iter().map(|(a, b, c)| (a.to_string(), b.to_string(), *c)).collect();
    v.sort();
    v
}

// ---------------------------------------------------------------------------------------------
// Real files: inspect
// ---------------------------------------------------------------------------------------------

#[test]
fn inspect_turtlebot_from_summary() {
    let info = inspect(turtlebot()).unwrap();
    assert_eq!(info.storage, StorageKind::Mcap);
    assert!(info.from_summary, "{info}");
    assert_eq!(info.message_count, 8197);
    assert_eq!(info.size_bytes, 505_395);
    assert_eq!(
        counts(&info),
        owned(&[
            ("/odom", "nav_msgs/msg/Odometry", 2639),
            ("/tf", "tf2_msgs/msg/TFMessage", 5422),
            ("/tf_static", "tf2_msgs/msg/TFMessage", 1),
            ("/amcl_pose", "geometry_msgs/msg/PoseWithCovarianceStamped", 135),
        ])
    );
    assert!((info.duration_s - 97.4).abs() < 0.1, "{}", info.duration_s);
    assert!(info.chunk_count.unwrap_or(0) > 0);
    assert!(info.compression.contains_key("zstd"), "{:?}", info.compression);
    let odom = info.topics.iter().find(|t| t.name == "/odom").unwrap();
    let rate = odom.rate_hz.unwrap();
    assert!((rate - 2639.0 / info.duration_s).abs() < 1e-9);
    let text = info.to_string();
    for part in [
        "Files:",
        "nav2_turtlebot.mcap",
        "Storage id:        mcap",
        "Messages:          8197",
        "Topic: /odom | Type: nav_msgs/msg/Odometry | Count: 2639",
        "Z (",
    ] {
        assert!(text.contains(part), "missing {part:?} in\n{text}");
    }
    let json = serde_json::to_value(&info).unwrap();
    assert_eq!(json["message_count"], 8197);
    assert_eq!(json["storage"], "mcap");
    assert!(json["start_iso"].as_str().unwrap().ends_with('Z'));
}

#[test]
fn inspect_rosbag2_test_bags() {
    let d = data_dir().join("mcap/rosbag2");
    let cases: Vec<(PathBuf, u64, Counts)> = vec![
        (
            d.join("cdr_test"),
            7,
            owned(&[("/array_topic", "test_msgs/msg/Arrays", 4), ("/test_topic", "test_msgs/msg/BasicTypes", 3)]),
        ),
        (
            d.join("talker"),
            20,
            owned(&[("/topic", "std_msgs/msg/String", 10), ("/rosout", "rcl_interfaces/msg/Log", 10)]),
        ),
        (
            d.join("convert_b"),
            75,
            owned(&[("c_strings", "test_msgs/msg/Strings", 50), ("a_empty", "test_msgs/msg/Empty", 25)]),
        ),
        (d.join("test_bag_for_seek"), 5, owned(&[("topic1", "test_msgs/BasicTypes", 5)])),
    ];
    for (path, total, topics) in cases {
        let info = inspect(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(info.message_count, total, "{info}");
        assert_eq!(counts(&info), topics, "{info}");
    }
    let info = inspect(d.join("only_topics.mcap")).unwrap();
    assert_eq!(info.message_count, 7, "{info}");
    assert_eq!(info.topics.iter().filter_map(|t| t.message_count).sum::<u64>(), 7, "{info}");
    assert!(info.topics.iter().any(|t| t.name == "/parameter_events" && t.message_count == Some(7)), "{info}");
}

#[test]
#[cfg(feature = "db3")]
fn inspect_sqlite_tf_example() {
    let dir = data_dir().join("trajectories/evo/tf_example");
    for path in [dir.clone(), dir.join("tf_example.db3")] {
        let info = inspect(&path).unwrap();
        assert_eq!(info.storage, StorageKind::Sqlite3);
        assert_eq!(info.message_count, 518);
        assert_eq!(
            counts(&info),
            owned(&[("/tf", "tf2_msgs/msg/TFMessage", 517), ("/tf_static", "tf2_msgs/msg/TFMessage", 1)])
        );
        assert_eq!(info.start_ns, Some(1_714_741_164_111_822_142));
        assert!((info.duration_s - 51.684723334).abs() < 1e-6);
        assert_eq!(info.start_iso.as_deref(), Some("2024-05-03T12:59:24.111822142Z"));
        assert!(info.to_string().contains("Storage id:        sqlite3"));
    }
}

// ---------------------------------------------------------------------------------------------
// Real files: typed reads
// ---------------------------------------------------------------------------------------------

fn rot_angle(a: &SE3, b: &SE3) -> f64 {
    a.rotation.inverse().compose(&b.rotation).log().norm()
}

#[test]
fn turtlebot_odometry_matches_tf() {
    let bag = Bag::open(turtlebot()).unwrap();
    let odom = bag.read_trajectory("/odom", None).unwrap();
    assert_eq!(odom.len(), 2639);
    let (parent, child) = (odom.frame_id.clone().unwrap(), odom.child_frame_id.clone().unwrap());
    // The bag's odometry is odom -> base_link (base_footprint hangs statically below base_link).
    assert_eq!((parent.as_str(), child.as_str()), ("odom", "base_link"));
    let tf = bag.read_tf_trajectory(&parent, &child, None).unwrap();
    assert!(tf.len() > 1000, "{}", tf.len());
    // Match by stamp (ns) and compare.
    let mut matched = 0;
    let mut j = 0;
    for (t, p) in odom.stamps.iter().zip(&odom.poses) {
        while j < tf.len() && tf.stamps[j] < t - 1e-7 {
            j += 1;
        }
        if j < tf.len() && (tf.stamps[j] - t).abs() < 1e-7 {
            let q = &tf.poses[j];
            assert!(
                (p.translation - q.translation).norm() < 1e-6,
                "at {t}: {:?} vs {:?}",
                p.translation,
                q.translation
            );
            assert!(rot_angle(p, q) < 1e-6, "at {t}");
            matched += 1;
        }
    }
    assert!(matched as f64 > 0.9 * odom.len() as f64, "only {matched} of {} odometry stamps found in /tf", odom.len());
    // map -> base_footprint: amcl's map -> odom (dynamic, slow), odom -> base_link (dynamic,
    // fast) and base_link -> base_footprint (static). Evaluated at the fast link's stamps.
    let buf = bag.read_tf(None).unwrap();
    let chain = buf.chain("map", "base_footprint").unwrap();
    let names: Vec<(String, String, bool)> =
        chain.iter().map(|l| (l.parent.clone(), l.child.clone(), l.dynamic)).collect();
    assert_eq!(
        names,
        vec![
            ("map".to_string(), "odom".to_string(), true),
            ("odom".to_string(), "base_link".to_string(), true),
            ("base_link".to_string(), "base_footprint".to_string(), false)
        ]
    );
    let map_fp = bag.read_tf_trajectory("map", "base_footprint", None).unwrap();
    assert!(map_fp.len() > 1000, "{}", map_fp.len());
    assert!(map_fp.stamps.windows(2).all(|w| w[0] < w[1]));
    let fp = buf.lookup("base_link", "base_footprint", 0).unwrap().unwrap();
    for (t, x) in map_fp.stamps.iter().zip(&map_fp.poses).step_by(97) {
        let k = tf.stamps.iter().position(|s| (s - t).abs() < 1e-7).unwrap();
        let m_o = buf.lookup("map", "odom", (t * 1e9).round() as i64).unwrap().unwrap();
        let want = m_o.compose(&tf.poses[k]).compose(&fp);
        assert!((want.translation - x.translation).norm() < 1e-9 && rot_angle(&want, x) < 1e-9);
    }
    // Sim-time bag: header stamps (~929 s) are not log times (wall clock).
    let (l0, _) = bag.time_span_ns().unwrap();
    assert!(l0 as f64 * 1e-9 > 1e9 && odom.stamps[0] < 1e4);
}

#[test]
fn turtlebot_amcl_covariance_is_symmetric_psd() {
    let bag = Bag::open(turtlebot()).unwrap();
    let amcl = bag.read_trajectory("/amcl_pose", None).unwrap();
    assert_eq!(amcl.len(), 135);
    assert_eq!(amcl.frame_id.as_deref(), Some("map"));
    let covs = amcl.covariances.as_ref().expect("amcl publishes covariances");
    for (k, c) in covs.iter().enumerate() {
        assert!((c - c.transpose()).amax() < 1e-15, "{k}");
        let eig = c.symmetric_eigen().eigenvalues;
        assert!(eig.min() > -1e-12 * eig.max().abs().max(1.0), "{k}: {eig:?}");
        // amcl: planar, so the yaw variance (ROS rz) is the rigcal ω_z variance (rotation about z
        // keeps the z axis): entry (2, 2).
        assert!(c[(2, 2)] > 0.0);
    }
    // Odometry covariances of the turtlebot are converted too.
    let odom = bag.read_trajectory("/odom", None).unwrap();
    if let Some(c) = &odom.covariances {
        assert_eq!(c.len(), odom.len());
    }
}

#[test]
fn topic_selection_and_time_range() {
    let bag = Bag::open(turtlebot()).unwrap();
    let all: Vec<u64> = bag.messages(&["/odom"], None).unwrap().map(|m| m.unwrap().log_time_ns).collect();
    assert_eq!(all.len(), 2639);
    assert!(all.windows(2).all(|w| w[0] <= w[1]));
    let both = bag.messages(&["/odom", "/amcl_pose"], None).unwrap().count();
    assert_eq!(both, 2639 + 135);
    assert_eq!(bag.messages(&[], None).unwrap().count(), 8197);
    // Log-time range: messages and typed reads agree, chunks outside are skipped.
    let (t0, _) = bag.time_span_ns().unwrap();
    let a = t0 as f64 * 1e-9 + 10.25;
    let b = a + 20.0;
    let expected = all.iter().filter(|&&t| t as f64 * 1e-9 >= a && t as f64 * 1e-9 <= b).count();
    let log = Some(TimeRange::log(a, b));
    let got = bag.messages(&["/odom"], log).unwrap().count();
    assert!(got > 0 && got < all.len());
    assert!((got as i64 - expected as i64).abs() <= 1, "{got} vs {expected}");
    assert_eq!(bag.read_trajectory("/odom", log).unwrap().len(), got);
    let full_tf = bag.read_tf_trajectory("odom", "base_link", None).unwrap();
    let tf_log = bag.read_tf_trajectory("odom", "base_link", log).unwrap();
    assert!(!tf_log.is_empty() && tf_log.len() < full_tf.len());
    // Header-stamp range (sim time here): exactly the stamps inside.
    let full = bag.read_trajectory("/odom", None).unwrap();
    let (h0, h1) = (full.stamps[0] + 10.01, full.stamps[0] + 30.01);
    let header = Some(TimeRange::new(h0, h1));
    let part = bag.read_trajectory("/odom", header).unwrap();
    let want = full.stamps.iter().filter(|&&t| t >= h0 && t <= h1).count();
    assert_eq!(part.len(), want);
    assert!(want > 100 && want < full.len());
    let tf_part = bag.read_tf_trajectory("odom", "base_link", header).unwrap();
    assert_eq!(tf_part.len(), full_tf.stamps.iter().filter(|&&t| t >= h0 && t <= h1).count());
    assert!(tf_part.stamps.iter().all(|&t| t >= h0 && t <= h1));
    // Raw messages need a log range.
    assert!(bag.messages(&["/odom"], header).err().unwrap().to_string().contains("TimeRange::log"));
    // Errors: missing topic, wrong type, crossed range.
    let e = bag.read_trajectory("/nope", None).unwrap_err().to_string();
    assert!(e.contains("no topic /nope") && e.contains("/odom") && e.contains("/amcl_pose"), "{e}");
    let e = bag.read_imu("/odom", None).unwrap_err().to_string();
    assert!(e.contains("/odom has type nav_msgs/msg/Odometry") && e.contains("sensor_msgs/msg/Imu"), "{e}");
    let e = bag.read_trajectory("/tf", None).unwrap_err().to_string();
    assert!(e.contains("geometry_msgs/msg/PoseStamped") && e.contains("nav_msgs/msg/Odometry"), "{e}");
    assert!(bag.messages(&["/odom"], Some(TimeRange::log(b, a))).is_err());
    assert!(bag.read_trajectory("/odom", Some(TimeRange::new(f64::NAN, a))).is_err());
    let e = bag.read_tf_trajectory("odom", "no_such_frame", None).unwrap_err().to_string();
    assert!(e.contains("no_such_frame") && e.contains("base_footprint"), "{e}");
}

#[test]
#[cfg(feature = "db3")]
fn sqlite_tf_chain_with_static_link() {
    let bag = Bag::open(data_dir().join("trajectories/evo/tf_example")).unwrap();
    let tf = bag.read_tf(None).unwrap();
    let edges = tf.edges();
    assert!(edges.iter().any(|(p, c, dynamic, _)| p == "odom" && c == "base_footprint" && *dynamic), "{edges:?}");
    assert!(edges.iter().any(|(p, c, dynamic, _)| p == "base_footprint" && c == "base_link" && !*dynamic), "{edges:?}");
    let direct = bag.read_tf_trajectory("odom", "base_footprint", None).unwrap();
    let chained = bag.read_tf_trajectory("odom", "base_link", None).unwrap();
    assert_eq!(direct.len(), chained.len());
    assert!(direct.len() > 400);
    let fixed = tf.lookup("base_footprint", "base_link", 0).unwrap().unwrap();
    for (a, b) in direct.poses.iter().zip(&chained.poses) {
        let c = a.compose(&fixed);
        assert!((c.translation - b.translation).norm() < 1e-12 && rot_angle(&c, b) < 1e-12);
    }
    // Inverse chain.
    let inv = bag.read_tf_trajectory("base_link", "odom", None).unwrap();
    let x = inv.poses[7].compose(&chained.poses[7]);
    assert!(x.translation.norm() < 1e-9 && x.rotation.log().norm() < 1e-9);
    let e = bag.read_tf_trajectory("odom", "map", None).unwrap_err().to_string();
    assert!(e.contains("\"map\""), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Synthetic bags: round trips of the types no real bag has
// ---------------------------------------------------------------------------------------------

const T0: f64 = 1_700_000_000.0;

fn ns(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

fn livox_cloud(n: usize, t: f64) -> PointCloud {
    let mut c =
        PointCloud { width: n, height: 1, stamp: Some(t), frame_id: Some("livox".into()), ..PointCloud::default() };
    for i in 0..n {
        c.points.push(Vector3::new(i as f64 * 0.5, -(i as f64), 0.25 * i as f64));
    }
    let ch = |name: &str, f: &dyn Fn(usize) -> f64| Channel { name: name.into(), values: (0..n).map(f).collect() };
    c.channels = vec![
        ch("reflectivity", &|i| (i * 7 % 256) as f64),
        ch("tag", &|i| (i % 4) as f64),
        ch("line", &|i| (i % 6) as f64),
        ch("timestamp", &|i| ns(t) as f64 + i as f64 * 1000.0),
    ];
    c
}

/// Writes one bag with every supported type and returns its bytes.
fn synthetic_bag() -> Vec<u8> {
    let mut w = BagWriter::in_memory(default_options()).unwrap();
    for k in 0..20 {
        let t = T0 + k as f64 * 0.01;
        let s = ImuSample {
            stamp: t,
            angular_velocity: Vector3::new(0.1, -0.2, 0.3 + k as f64),
            linear_acceleration: Vector3::new(0.0, 0.1, 9.81),
            orientation_xyzw: if k % 2 == 0 { Some([0.0, 0.0, 0.0, 1.0]) } else { None },
            angular_velocity_covariance: Some(nalgebra::Matrix3::identity() * 1e-4),
            linear_acceleration_covariance: None,
        };
        w.write("/imu", ns(t), &rigcal_io::bag::imu::Imu::from_sample(&s, "imu_link")).unwrap();
    }
    // Livox-like: x y z float32, reflectivity u8, tag u8, line u8, timestamp float64 (packed, 26 B).
    let (fields, step) = PointField::packed(&[
        ("x", FLOAT32),
        ("y", FLOAT32),
        ("z", FLOAT32),
        ("reflectivity", UINT8),
        ("tag", UINT8),
        ("line", UINT8),
        ("timestamp", FLOAT64),
    ]);
    assert_eq!(step, 23);
    for k in 0..3 {
        let t = T0 + k as f64 * 0.1;
        let c = livox_cloud(10 + k, t);
        let m = PointCloud2::from_point_cloud(&c, Header::new(t, "livox"), fields.clone(), step, false).unwrap();
        w.write("/livox/lidar", ns(t), &m).unwrap();
    }
    // Ouster-like, organized 4x8, big-endian, padding: x y z float32 @0,4,8, (pad) t uint32 @16,
    // reflectivity uint16 @20, ring uint16 @22 (wait: ring u8 in some drivers), point_step 32.
    let (h, wd) = (4usize, 8usize);
    let mut c = PointCloud { width: wd, height: h, ..PointCloud::default() };
    let mut tt = Vec::new();
    let mut ring = Vec::new();
    for r in 0..h {
        for col in 0..wd {
            let nan = (r + col) % 5 == 0;
            c.points.push(if nan {
                Vector3::new(f64::NAN, f64::NAN, f64::NAN)
            } else {
                Vector3::new(col as f64, r as f64, 1.5)
            });
            tt.push((col * 1000) as f64);
            ring.push(r as f64);
        }
    }
    c.channels = vec![Channel { name: "t".into(), values: tt }, Channel { name: "ring".into(), values: ring }];
    let fields = vec![
        PointField::new("x", 0, FLOAT32),
        PointField::new("y", 4, FLOAT32),
        PointField::new("z", 8, FLOAT32),
        PointField::new("t", 16, UINT32),
        PointField::new("ring", 20, UINT16),
    ];
    let m = PointCloud2::from_point_cloud(&c, Header::new(T0, "os_sensor"), fields, 32, true).unwrap();
    assert!(!m.is_dense);
    w.write("/ouster/points", ns(T0), &m).unwrap();
    // Camera info, raw and compressed images.
    let mut info =
        CameraInfo { header: Header::new(T0, "cam_optical"), height: 480, width: 640, ..CameraInfo::default() };
    info.distortion_model = "plumb_bob".into();
    info.d = vec![-0.1, 0.01, 0.001, -0.002, 0.0];
    info.k = [500.0, 0.0, 320.0, 0.0, 505.0, 240.0, 0.0, 0.0, 1.0];
    info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    info.p = [500.0, 0.0, 320.0, 0.0, 0.0, 505.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    info.roi.do_rectify = true;
    w.write("/cam/camera_info", ns(T0), &info).unwrap();
    let img = Image {
        header: Header::new(T0, "cam_optical"),
        height: 2,
        width: 3,
        encoding: "rgb8".into(),
        is_bigendian: false,
        step: 9,
        data: (0..18).collect(),
    };
    w.write("/cam/image_raw", ns(T0), &img).unwrap();
    let cimg = CompressedImage {
        header: Header::new(T0 + 0.5, "cam_optical"),
        format: "jpeg".into(),
        data: vec![0xff, 0xd8, 1, 2, 3],
    };
    w.write("/cam/image_raw/compressed", ns(T0 + 0.5), &cimg).unwrap();
    // A PoseStamped trajectory.
    for k in 0..5 {
        let t = T0 + k as f64;
        let pose = SE3::new(SO3::exp(&Vector3::new(0.0, 0.0, 0.1 * k as f64)), Vector3::new(k as f64, 0.0, 0.0));
        w.write("/pose", ns(t), &PoseStamped { header: Header::new(t, "map"), pose: Pose::from_se3(&pose) }).unwrap();
    }
    w.into_bytes().unwrap()
}

#[test]
fn synthetic_round_trips() {
    let bag = Bag::from_bytes(synthetic_bag(), "synthetic.mcap").unwrap();
    assert!(bag.notes().is_empty(), "{:?}", bag.notes());
    let info = bag.info();
    assert!(info.from_summary);
    assert_eq!(info.message_count, 20 + 3 + 1 + 1 + 1 + 1 + 5);

    let imu = bag.read_imu("/imu", None).unwrap();
    assert_eq!(imu.len(), 20);
    assert!((imu[3].stamp - (T0 + 0.03)).abs() < 1e-6);
    assert_eq!(imu[3].angular_velocity, Vector3::new(0.1, -0.2, 3.3));
    assert_eq!(imu[2].orientation_xyzw, Some([0.0, 0.0, 0.0, 1.0]));
    assert_eq!(imu[3].orientation_xyzw, None);
    assert!(imu[0].linear_acceleration_covariance.is_none());
    assert_eq!(imu[0].angular_velocity_covariance, Some(nalgebra::Matrix3::identity() * 1e-4));

    let clouds: Vec<PointCloud> = bag.read_point_clouds("/livox/lidar", None).unwrap().map(|c| c.unwrap()).collect();
    assert_eq!(clouds.len(), 3);
    for (k, c) in clouds.iter().enumerate() {
        let want = livox_cloud(10 + k, T0 + k as f64 * 0.1);
        assert_eq!(c.len(), want.len());
        assert_eq!(c.frame_id.as_deref(), Some("livox"));
        for (a, b) in c.points.iter().zip(&want.points) {
            assert!((a - b).norm() < 1e-6);
        }
        for name in ["reflectivity", "tag", "line", "timestamp"] {
            assert_eq!(c.channel(name).unwrap(), want.channel(name).unwrap(), "{name}");
        }
        let (tname, times) = c.point_times().unwrap();
        assert_eq!(tname, "timestamp");
        // float64 ns since the epoch: 256 ns resolution.
        assert!((times[1] - times[0] - 1000.0).abs() <= 256.0);
    }

    let ouster: Vec<PointCloud> = bag.read_point_clouds("/ouster/points", None).unwrap().map(|c| c.unwrap()).collect();
    let o = &ouster[0];
    assert_eq!((o.width, o.height, o.len()), (8, 4, 32));
    assert!(!o.is_dense());
    assert!(o.points[0].x.is_nan());
    assert_eq!(o.points[9], Vector3::new(1.0, 1.0, 1.5));
    assert_eq!(o.channel("t").unwrap()[9], 1000.0);
    assert_eq!(o.channel("ring").unwrap()[9], 1.0);
    assert_eq!(o.point_times().unwrap().0, "t");
    assert_eq!(o.finite_points().count(), 32 - (0..32).filter(|i| (i / 8 + i % 8) % 5 == 0).count());

    let infos = bag.read_camera_info("/cam/camera_info", None).unwrap();
    assert_eq!(infos.len(), 1);
    assert_eq!(infos[0].k[0], 500.0);
    assert_eq!(infos[0].d.len(), 5);
    assert_eq!(infos[0].distortion_model, "plumb_bob");
    assert!(infos[0].roi.do_rectify);
    assert_eq!(infos[0].header.frame_id, "cam_optical");

    let imgs: Vec<ImageMessage> = bag.read_images("/cam/image_raw", None).unwrap().map(|i| i.unwrap()).collect();
    match &imgs[0] {
        ImageMessage::Raw(i) => {
            assert_eq!((i.width, i.height, i.step, i.encoding.as_str()), (3, 2, 9, "rgb8"));
            assert_eq!(i.data, (0..18).collect::<Vec<u8>>());
        }
        other => panic!("{other:?}"),
    }
    let imgs: Vec<ImageMessage> =
        bag.read_images("/cam/image_raw/compressed", None).unwrap().map(|i| i.unwrap()).collect();
    assert!(matches!(&imgs[0], ImageMessage::Compressed(c) if c.format == "jpeg" && c.data.len() == 5));
    assert!((imgs[0].stamp() - (T0 + 0.5)).abs() < 1e-6);

    let traj = bag.read_trajectory("/pose", None).unwrap();
    assert_eq!(traj.len(), 5);
    assert!(traj.covariances.is_none());
    assert!((traj.poses[3].rotation.log().z - 0.3).abs() < 1e-12);

    // Generic decode of every message.
    for m in bag.messages(&[], None).unwrap() {
        let m = m.unwrap();
        decode(&m.topic.type_name, &m.data).unwrap();
    }
    // Short type names are accepted.
    let m = bag.messages(&["/imu"], None).unwrap().next().unwrap().unwrap();
    assert!(matches!(decode("sensor_msgs/Imu", &m.data).unwrap(), RosMessage::Imu(_)));
}

#[test]
fn big_endian_cdr_and_pointcloud_round_trip() {
    // A whole message in big-endian CDR (the encapsulation says so) with a little-endian cloud.
    let c = livox_cloud(5, T0);
    let (fields, step) = PointField::packed(&[("x", FLOAT32), ("y", FLOAT32), ("z", FLOAT32), ("timestamp", FLOAT64)]);
    for (cdr_be, cloud_be) in [(true, false), (false, true), (true, true)] {
        let m = PointCloud2::from_point_cloud(&c, Header::new(T0, "l"), fields.clone(), step, cloud_be).unwrap();
        let bytes = m.to_cdr(cdr_be);
        assert_eq!(bytes[1], if cdr_be { 0 } else { 1 });
        let back = PointCloud2::from_cdr(&bytes).unwrap();
        assert_eq!(back, m);
        let pc = back.to_point_cloud().unwrap();
        assert_eq!(pc.channel("timestamp").unwrap(), c.channel("timestamp").unwrap());
    }
}

#[test]
fn covariance_round_trip_through_odometry() {
    // A rigcal covariance written as a ROS Odometry message reads back identical.
    let r = SO3::exp(&Vector3::new(0.2, -0.4, 0.9));
    let pose = SE3::new(r, Vector3::new(1.0, 2.0, 3.0));
    let mut sigma = Matrix6::<f64>::identity();
    for i in 0..6 {
        sigma[(i, i)] = 0.01 * (i + 1) as f64;
    }
    sigma[(0, 4)] = 0.002;
    sigma[(4, 0)] = 0.002;
    let mut w = BagWriter::in_memory(default_options()).unwrap();
    for k in 0..3 {
        let t = T0 + k as f64;
        let odom = Odometry {
            header: Header::new(t, "odom"),
            child_frame_id: "base_link".into(),
            pose: PoseWithCovariance {
                pose: Pose::from_se3(&pose),
                covariance: rigcal_io::bag::pose::rigcal_pose_covariance_to_ros(&sigma, &r),
            },
            ..Odometry::default()
        };
        w.write("/odom", ns(t), &odom).unwrap();
    }
    let bag = Bag::from_bytes(w.into_bytes().unwrap(), "odom.mcap").unwrap();
    let traj = bag.read_trajectory("/odom", None).unwrap();
    assert_eq!(traj.child_frame_id.as_deref(), Some("base_link"));
    let c = &traj.covariances.as_ref().unwrap()[1];
    assert!((c - sigma).amax() < 1e-15);
}

#[test]
fn mcap_without_summary_is_scanned_linearly() {
    let opts = default_options()
        .emit_summary_records(false)
        .emit_chunk_indexes(false)
        .emit_statistics(false)
        .emit_summary_offsets(false);
    let mut w = BagWriter::in_memory(opts).unwrap();
    for k in 0..10 {
        let t = T0 + k as f64;
        w.write("/pose", ns(t), &PoseStamped { header: Header::new(t, "map"), pose: Pose::default() }).unwrap();
    }
    let bag = Bag::from_bytes(w.into_bytes().unwrap(), "nosummary.mcap").unwrap();
    assert!(bag.notes().iter().any(|n| n.contains("linear scan")), "{:?}", bag.notes());
    let info = bag.info();
    assert!(!info.from_summary);
    assert_eq!(info.message_count, 10);
    assert!(info.to_string().contains("linear scan"));
    assert_eq!(bag.read_trajectory("/pose", Some(TimeRange::new(T0 + 2.5, T0 + 6.5))).unwrap().len(), 4);
    assert_eq!(bag.read_trajectory("/pose", Some(TimeRange::log(T0 + 2.5, T0 + 6.5))).unwrap().len(), 4);
}

/// A summary Channel record whose topic declares more bytes than the record holds is not
/// handed to the `mcap` crate (which would reserve them): the summary is set aside with a note
/// and the messages are found by the linear scan.
#[test]
fn overlong_string_in_summary_falls_back_to_linear_scan() {
    let mut w = BagWriter::in_memory(default_options()).unwrap();
    for k in 0..10 {
        let t = T0 + k as f64;
        w.write("/pose", ns(t), &PoseStamped { header: Header::new(t, "map"), pose: Pose::default() }).unwrap();
    }
    let mut bytes = w.into_bytes().unwrap();
    let footer = bytes.len() - 8 - 29;
    let summary_start = u64::from_le_bytes(bytes[footer + 9..footer + 17].try_into().unwrap()) as usize;
    let mut pos = summary_start;
    let channel = loop {
        assert!(pos < footer, "no Channel record in the summary");
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        if bytes[pos] == 0x04 {
            break pos;
        }
        pos += 9 + len;
    };
    // Channel body: id (2), schema id (2), topic length (4).
    bytes[channel + 13..channel + 17].copy_from_slice(&u32::MAX.to_le_bytes());
    let bag = Bag::from_bytes(bytes, "overlong.mcap").unwrap();
    let note = bag.notes().iter().find(|n| n.contains("summary is unreadable")).cloned().unwrap_or_default();
    assert!(note.contains("Channel record: `topic` declares 4294967295 bytes"), "{:?}", bag.notes());
    assert!(note.contains(&format!("byte {channel}")), "{note}");
    assert_eq!(bag.read_trajectory("/pose", None).unwrap().len(), 10);
}

// ---------------------------------------------------------------------------------------------
// Corruption: errors, never panics
// ---------------------------------------------------------------------------------------------

/// Runs `f` under `catch_unwind`; panics are collected by name.
fn no_panic<T>(name: &str, panicked: &mut Vec<String>, f: impl FnOnce() -> T) -> Option<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(v) => Some(v),
        Err(_) => {
            panicked.push(name.to_string());
            None
        }
    }
}

/// Opens and reads everything; returns the first error message, or None when all succeeded.
fn read_everything(bytes: Vec<u8>, name: &str) -> Option<String> {
    let bag = match Bag::from_bytes(bytes, name) {
        Ok(b) => b,
        Err(e) => return Some(e.to_string()),
    };
    for m in bag.messages(&[], None).ok()? {
        if let Err(e) = m {
            return Some(e.to_string());
        }
    }
    if let Err(e) = bag.read_trajectory("/odom", None) {
        return Some(e.to_string());
    }
    None
}

#[test]
fn truncated_real_mcap_fails_cleanly() {
    let full = std::fs::read(turtlebot()).unwrap();
    let mut panicked = Vec::new();
    assert_eq!(read_everything(full.clone(), "full.mcap"), None);
    let cuts: Vec<usize> =
        (0..50).map(|k| k * (full.len() - 1) / 49).chain([1, 7, 8, 9, full.len() - 8, full.len() - 1]).collect();
    for cut in cuts {
        let name = format!("cut{cut}.mcap");
        let r = no_panic(&name, &mut panicked, || read_everything(full[..cut].to_vec(), &name));
        if let Some(r) = r {
            let e = r.unwrap_or_else(|| panic!("truncation at {cut} of {} bytes was not detected", full.len()));
            assert!(e.starts_with(&name), "{e}");
            assert!(
                e.contains("MCAP magic") || e.contains("the file (") && e.contains("ends inside a record"),
                "cut {cut}: {e}"
            );
        }
    }
    assert!(panicked.is_empty(), "panicked: {panicked:?}");
}

#[test]
fn wrong_magic_and_flipped_chunk_bytes() {
    let full = std::fs::read(turtlebot()).unwrap();
    let mut bad = full.clone();
    bad[1] = b'X';
    let e = Bag::from_bytes(bad, "magic.mcap").err().unwrap().to_string();
    assert!(e.contains("magic.mcap: byte 0") && e.contains("MCAP magic"), "{e}");
    let e = Bag::open(data_dir().join("README.md")).err().unwrap().to_string();
    assert!(e.contains("expected the MCAP magic"), "{e}");

    // Find the first chunk record (opcode 0x06) after the header record and flip bytes in it.
    let mut pos = 8usize;
    let chunk = loop {
        let op = full[pos];
        let len = u64::from_le_bytes(full[pos + 1..pos + 9].try_into().unwrap()) as usize;
        if op == 0x06 {
            break (pos, len);
        }
        pos += 9 + len;
    };
    let mut panicked = Vec::new();
    for (k, frac) in [0.3, 0.5, 0.7, 0.95].iter().enumerate() {
        let mut bad = full.clone();
        let at = chunk.0 + 9 + 60 + ((chunk.1 - 70) as f64 * frac) as usize;
        for b in &mut bad[at..at + 4] {
            *b ^= 0x5a;
        }
        let name = format!("flip{k}.mcap");
        let r = no_panic(&name, &mut panicked, || read_everything(bad, &name));
        if let Some(r) = r {
            let e = r.unwrap_or_else(|| panic!("flipped bytes at {at} not detected"));
            assert!(e.contains(&format!("byte {}: chunk (zstd", chunk.0)), "{e}");
        }
    }
    assert!(panicked.is_empty(), "panicked: {panicked:?}");
}

fn odom_bytes(t: f64) -> Vec<u8> {
    Odometry { header: Header::new(t, "odom"), child_frame_id: "base".into(), ..Odometry::default() }.to_cdr(false)
}

/// A bag with /odom messages: good, then `bad`, then good.
fn bag_with_bad_odom(bad: &[u8]) -> Bag {
    let mut w = BagWriter::in_memory(default_options()).unwrap();
    w.write_raw("/odom", "nav_msgs/msg/Odometry", ns(T0), &odom_bytes(T0)).unwrap();
    w.write_raw("/odom", "nav_msgs/msg/Odometry", ns(T0 + 1.0), bad).unwrap();
    w.write_raw("/odom", "nav_msgs/msg/Odometry", ns(T0 + 2.0), &odom_bytes(T0 + 2.0)).unwrap();
    Bag::from_bytes(w.into_bytes().unwrap(), "bad.mcap").unwrap()
}

#[test]
fn bad_cdr_messages_are_reported_with_field_paths() {
    let good = odom_bytes(T0 + 1.0);
    let mut cases: Vec<(&str, Vec<u8>, Vec<&str>)> = Vec::new();
    // Truncated inside the pose covariance (header 4 + stamp 8 + "odom" 9 + pad + "base" 9 + pose 56).
    cases.push((
        "truncated",
        good[..good.len() - 400].to_vec(),
        vec!["/odom message 1", "CDR nav_msgs/msg/Odometry", "pose.covariance", "expected 288 bytes"],
    ));
    cases.push(("empty", Vec::new(), vec!["/odom message 1", "encapsulation header"]));
    cases.push((
        "xcdr2",
        {
            let mut b = good.clone();
            b[1] = 0x07;
            b
        },
        vec!["unsupported CDR encapsulation"],
    ));
    // Absurd string length for frame_id.
    cases.push((
        "absurd",
        {
            let mut b = good.clone();
            b[12..16].copy_from_slice(&0xffff_fff0u32.to_le_bytes());
            b
        },
        vec!["header.frame_id", "string of 4294967280 bytes"],
    ));
    // Invalid UTF-8 and a missing NUL in frame_id.
    cases.push((
        "utf8",
        {
            let mut b = good.clone();
            b[16] = 0xff;
            b
        },
        vec!["header.frame_id", "UTF-8"],
    ));
    cases.push((
        "nul",
        {
            let mut b = good.clone();
            b[20] = b'x';
            b
        },
        vec!["header.frame_id", "NUL"],
    ));
    // NaN in the position, and a zero quaternion.
    let nan = Odometry {
        header: Header::new(T0 + 1.0, "odom"),
        child_frame_id: "base".into(),
        pose: PoseWithCovariance {
            pose: Pose { position: [0.0, f64::NAN, 0.0], orientation: Quaternion::default() },
            covariance: [0.0; 36],
        },
        ..Odometry::default()
    };
    cases.push(("nan", nan.to_cdr(false), vec!["/odom message 1", "pose.pose.position", "finite"]));
    let mut zq = nan.clone();
    zq.pose.pose.position = [0.0; 3];
    zq.pose.pose.orientation = Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 0.0 };
    cases.push(("zero quaternion", zq.to_cdr(false), vec!["pose.pose.orientation", "unit quaternion"]));
    let mut nq = zq.clone();
    nq.pose.pose.orientation = Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 2.0 };
    cases.push(("non-unit quaternion", nq.to_cdr(false), vec!["pose.pose.orientation", "norm 2"]));
    // Duplicate stamp.
    cases.push(("duplicate stamp", odom_bytes(T0), vec!["/odom message 1", "not after", "message 0"]));
    let mut panicked = Vec::new();
    for (name, bytes, parts) in cases {
        let r =
            no_panic(name, &mut panicked, || bag_with_bad_odom(&bytes).read_trajectory("/odom", None).map(|t| t.len()));
        if let Some(r) = r {
            let e = r.err().unwrap_or_else(|| panic!("{name}: no error")).to_string();
            assert!(e.starts_with("bad.mcap: /odom message 1: "), "{name}: {e}");
            for p in parts {
                assert!(e.contains(p), "{name}: {p:?} not in {e}");
            }
        }
    }
    assert!(panicked.is_empty(), "panicked: {panicked:?}");
}

#[test]
fn bad_point_cloud_and_image_layouts() {
    let c = livox_cloud(4, T0);
    let (fields, step) = PointField::packed(&[("x", FLOAT32), ("y", FLOAT32), ("z", FLOAT32)]);
    let good = PointCloud2::from_point_cloud(&c, Header::new(T0, "l"), fields, step, false).unwrap();
    let mut short = good.clone();
    short.data.pop();
    let e = PointCloud2::from_cdr(&short.to_cdr(false)).unwrap_err().to_string();
    assert!(e.contains("data: expected row_step · height = 48 · 1 = 48 bytes, got 47"), "{e}");
    let mut over = good.clone();
    over.fields[2].offset = 10;
    let e = PointCloud2::from_cdr(&over.to_cdr(false)).unwrap_err().to_string();
    assert!(e.contains("fields[2] (z)") && e.contains("exceeds point_step 12"), "{e}");
    let mut dt = good.clone();
    dt.fields[0].datatype = 9;
    assert!(PointCloud2::from_cdr(&dt.to_cdr(false)).unwrap_err().to_string().contains("datatype 9"));
    let mut noz = good.clone();
    noz.fields.pop();
    let e = PointCloud2::from_cdr(&noz.to_cdr(false)).unwrap().to_point_cloud().unwrap_err().to_string();
    assert!(e.contains("expected fields x, y and z"), "{e}");
    // Absurd field count.
    let mut w = CdrWriter::new(false);
    Header::new(T0, "l").write(&mut w);
    w.u32(1);
    w.u32(1_000_000);
    w.u32(u32::MAX);
    let e = PointCloud2::from_cdr(&w.finish()).unwrap_err().to_string();
    assert!(e.starts_with("fields: sequence of 4294967295 elements"), "{e}");
    let img = Image { height: 2, width: 3, step: 9, data: vec![0; 17], encoding: "rgb8".into(), ..Image::default() };
    let e = Image::from_cdr(&img.to_cdr(false)).unwrap_err().to_string();
    assert!(e.contains("data: expected step·height = 9·2 = 18 bytes, got 17"), "{e}");
}

/// A tiny deterministic PRNG (xorshift64*).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
}

#[test]
fn random_mutations_never_panic() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let base = synthetic_bag();
    let mut panicked = Vec::new();
    // Container mutations (uncompressed chunks so that CDR payloads get hit too).
    let mut w = BagWriter::in_memory(default_options().compression(None)).unwrap();
    let raw = Bag::from_bytes(base.clone(), "base.mcap").unwrap();
    for m in raw.messages(&[], None).unwrap() {
        let m = m.unwrap();
        w.write_raw(&m.topic.name, &m.topic.type_name, m.log_time_ns, &m.data).unwrap();
    }
    let plain = w.into_bytes().unwrap();
    for round in 0..300 {
        let src = if round % 2 == 0 { &base } else { &plain };
        let mut b = src.clone();
        for _ in 0..(1 + rng.next() % 8) {
            let i = (rng.next() % b.len() as u64) as usize;
            b[i] = rng.next() as u8;
        }
        let name = format!("mutation{round}.mcap");
        no_panic(&name, &mut panicked, || {
            if let Ok(bag) = Bag::from_bytes(b, &name) {
                let _ = bag.info();
                let _ = bag.read_imu("/imu", None);
                let _ = bag.read_trajectory("/pose", None);
                let _ = bag.read_camera_info("/cam/camera_info", None);
                if let Ok(it) = bag.read_point_clouds("/ouster/points", None) {
                    let _ = it.collect::<Vec<_>>();
                }
                if let Ok(it) = bag.read_images("/cam/image_raw", None) {
                    let _ = it.collect::<Vec<_>>();
                }
            }
        });
    }
    // Message mutations through the generic decoder.
    for m in raw.messages(&[], None).unwrap() {
        let m = m.unwrap();
        for round in 0..40 {
            let mut b = m.data.clone();
            if round % 3 == 0 {
                b.truncate((rng.next() % (b.len() as u64 + 1)) as usize);
            } else {
                for _ in 0..(1 + rng.next() % 4) {
                    let i = (rng.next() % b.len() as u64) as usize;
                    b[i] = rng.next() as u8;
                }
            }
            let name = format!("{} mutation {round}", m.topic.name);
            no_panic(&name, &mut panicked, || {
                if let Ok(RosMessage::PointCloud2(pc)) = decode(&m.topic.type_name, &b) {
                    let _ = pc.to_point_cloud();
                }
            });
        }
    }
    assert!(panicked.is_empty(), "panicked: {panicked:?}");
}

#[test]
#[cfg(feature = "db3")]
fn damaged_sqlite_bags_fail_cleanly() {
    let full = std::fs::read(data_dir().join("trajectories/evo/tf_example/tf_example.db3")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut panicked = Vec::new();
    let mut errors = 0;
    for (k, cut) in [100usize, 4096, 20_000, 50_000, 90_000].into_iter().enumerate() {
        let path = dir.path().join(format!("cut{k}.db3"));
        std::fs::write(&path, &full[..cut]).unwrap();
        let r = no_panic(&format!("cut {cut}"), &mut panicked, || {
            let bag = Bag::open(&path)?;
            bag.read_tf_trajectory("odom", "base_link", None).map(|t| t.len())
        });
        if let Some(Err(e)) = r {
            let e = e.to_string();
            assert!(e.contains(&format!("cut{k}.db3")), "{e}");
            errors += 1;
        }
    }
    // Flipped bytes in the page holding the messages.
    let mut bad = full.clone();
    for b in &mut bad[60_000..60_064] {
        *b ^= 0xa5;
    }
    let path = dir.path().join("flip.db3");
    std::fs::write(&path, &bad).unwrap();
    no_panic("flip", &mut panicked, || {
        if let Ok(bag) = Bag::open(&path) {
            let _ = bag.read_tf_trajectory("odom", "base_link", None);
        }
    });
    assert!(panicked.is_empty(), "panicked: {panicked:?}");
    assert!(errors >= 3, "only {errors} truncated sqlite files gave errors");
}

#[test]
#[cfg(not(feature = "db3"))]
fn sqlite_bags_need_the_db3_feature() {
    let path = data_dir().join("trajectories/evo/tf_example/tf_example.db3");
    let e = Bag::open(&path).err().expect("a .db3 bag opens only with the db3 feature").to_string();
    assert!(e.contains("tf_example.db3") && e.contains("`db3` cargo feature"), "{e}");
}
