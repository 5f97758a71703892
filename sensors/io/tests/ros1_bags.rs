//! ROS 1 bags: the real recordings of `shared/data/trajectories/evo` (`ROS_example.bag`,
//! uncompressed chunks; `tf_example.bag`, lz4 chunks), damaged copies of them, and bags written
//! by the test's own writer (`ros1_writer`) with uncompressed, bz2 and lz4 chunks.
//!
//! Expected counts and durations are those of `shared/data/README.md`; `tf_example.bag` has a
//! ROS 2 twin (`tf_example/tf_example.db3`, same content) that the `db3` feature compares it to.

mod ros1_writer;

use rigcal_io::bag::point_cloud2::{FLOAT32, UINT16, UINT8};
use rigcal_io::bag::pose::{
    Odometry, Pose, PoseWithCovariance, PoseWithCovarianceStamped, Quaternion, TwistWithCovariance,
};
use rigcal_io::bag::tf::{Transform, TransformStamped};
use rigcal_io::bag::{
    inspect, Bag, CameraInfo, CompressedImage, Header, Image, RegionOfInterest, RosMessage, StorageKind, Time,
    TimeRange,
};
use ros1_writer::{Compression, Conn, Field, ImuRow, Msg};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data")
}

fn evo(name: &str) -> PathBuf {
    data_dir().join("trajectories/evo").join(name)
}

/// `(topic, type, count)` of the topics with messages, sorted.
fn counts(bag: &Bag) -> Vec<(String, String, u64)> {
    let mut v: Vec<_> =
        bag.topics().iter().map(|t| (t.name.clone(), t.type_name.clone(), t.message_count.unwrap_or(0))).collect();
    v.sort();
    v
}

fn owned(rows: &[(&str, &str, u64)]) -> Vec<(String, String, u64)> {
    let mut v: Vec<_> = rows.iter().map(|(a, b, n)| (a.to_string(), b.to_string(), *n)).collect();
    v.sort();
    v
}

/// The bytes of `bytes` with the bag header's `index_pos` set to 0 (an unfinished recording),
/// so the reader scans the chunks instead of using the index.
fn without_index(bytes: &[u8]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    let key = b"index_pos=";
    let at = b.windows(key.len()).position(|w| w == key).expect("bag header has index_pos") + key.len();
    b[at..at + 8].copy_from_slice(&0u64.to_le_bytes());
    b
}

// ---------------------------------------------------------------------------------------------
// Real bags
// ---------------------------------------------------------------------------------------------

#[test]
fn ros_example_topics_counts_and_duration() {
    let bag = Bag::open(evo("ROS_example.bag")).unwrap();
    assert_eq!(bag.storage_kind(), StorageKind::Ros1);
    let pose = "geometry_msgs/PoseStamped";
    assert_eq!(counts(&bag), owned(&[("groundtruth", pose, 12765), ("ORB-SLAM", pose, 8362), ("S-PTAM", pose, 5439)]));
    assert_eq!(bag.message_count(), 12765 + 8362 + 5439);
    assert!(bag.topics().iter().all(|t| t.serialization_format == "ros1"));
    let info = bag.info();
    // README: 889 s.
    assert!((info.duration_s - 889.0).abs() < 1.0, "{info}");
    assert!(info.from_summary, "counts come from the index: {info}");
    assert_eq!(info.compression.get("none"), info.chunk_count.as_ref(), "{info}");
    let text = info.to_string();
    assert!(text.contains("Storage id:        ros1") && text.contains("counts from the index"), "{text}");
    assert!(text.contains("Topic: groundtruth | Type: geometry_msgs/PoseStamped | Count: 12765"), "{text}");
}

#[test]
fn ros_example_trajectories_are_continuous_and_match_their_log_times() {
    let bag = Bag::open(evo("ROS_example.bag")).unwrap();
    for (topic, n) in [("groundtruth", 12765), ("ORB-SLAM", 8362), ("S-PTAM", 5439)] {
        let traj = bag.read_trajectory(topic, None).unwrap();
        assert_eq!(traj.len(), n, "{topic}");
        let logs: Vec<u64> = bag.messages(&[topic], None).unwrap().map(|m| m.unwrap().log_time_ns).collect();
        // The poses were recorded with their header stamps as record times: the two clocks of
        // the bag (message header, record header) agree message by message.
        assert_eq!(logs.len(), n);
        for (i, (s, l)) in traj.stamps.iter().zip(&logs).enumerate() {
            assert!((s - *l as f64 * 1e-9).abs() < 1e-6, "{topic} message {i}: stamp {s}, log time {l}");
        }
        // Every trajectory lies in the bag's time span; the ground truth spans all of it.
        let (start, end) = bag.time_span_ns().unwrap();
        assert!(logs[0] >= start && logs[n - 1] <= end, "{topic}");
        if topic == "groundtruth" {
            assert_eq!((logs[0], logs[n - 1]), (start, end));
        }
        // Continuity: the largest step between consecutive poses is a small part of the path.
        let path: f64 = traj.poses.windows(2).map(|w| (w[1].translation - w[0].translation).norm()).sum();
        let step = traj.poses.windows(2).map(|w| (w[1].translation - w[0].translation).norm()).fold(0.0, f64::max);
        assert!(path > 0.0 && step < 0.01 * path, "{topic}: step {step} of path {path}");
        assert!(logs.windows(2).all(|w| w[0] <= w[1]), "{topic}");
    }
}

#[test]
fn ros_example_index_and_linear_scan_agree() {
    let bytes = std::fs::read(evo("ROS_example.bag")).unwrap();
    let indexed = Bag::from_bytes(bytes.clone(), "ROS_example.bag").unwrap();
    let scanned = Bag::from_bytes(without_index(&bytes), "unindexed.bag").unwrap();
    assert!(
        scanned.notes().iter().any(|n| n.contains("no index") && n.contains("linear scan")),
        "{:?}",
        scanned.notes()
    );
    assert!(!scanned.info().from_summary);
    assert_eq!(counts(&indexed), counts(&scanned));
    assert_eq!(indexed.time_span_ns(), scanned.time_span_ns());
    for topic in ["groundtruth", "S-PTAM"] {
        let a = indexed.read_trajectory(topic, None).unwrap();
        let b = scanned.read_trajectory(topic, None).unwrap();
        assert_eq!(a.stamps, b.stamps, "{topic}");
        assert_eq!(a.poses, b.poses, "{topic}");
    }
}

#[test]
fn ros_example_log_range_reads_only_its_messages() {
    let bag = Bag::open(evo("ROS_example.bag")).unwrap();
    let all: Vec<u64> = bag.messages(&["ORB-SLAM"], None).unwrap().map(|m| m.unwrap().log_time_ns).collect();
    let (a, b) = (all[1000], all[2000]);
    let range = TimeRange::log(a as f64 * 1e-9, b as f64 * 1e-9);
    let part: Vec<u64> = bag.messages(&["ORB-SLAM"], Some(range)).unwrap().map(|m| m.unwrap().log_time_ns).collect();
    let (lo, hi) = range_ns(range);
    let expected: Vec<u64> = all.iter().copied().filter(|t| *t >= lo && *t <= hi).collect();
    assert_eq!(part, expected);
    assert!(part.len() >= 1000 && part.len() < all.len() / 2, "{}", part.len());
}

/// The ns bounds of a log range as the reader rounds them (start up, end down).
fn range_ns(r: TimeRange) -> (u64, u64) {
    ((r.start * 1e9).ceil() as u64, (r.end * 1e9).floor() as u64)
}

#[test]
fn tf_example_topics_and_tf_chain() {
    let bag = Bag::open(evo("tf_example.bag")).unwrap();
    let tf = "tf2_msgs/TFMessage";
    assert_eq!(counts(&bag), owned(&[("/tf", tf, 517), ("/tf_static", tf, 1)]));
    let info = bag.info();
    assert!((info.duration_s - 51.7).abs() < 0.05, "{info}");
    assert_eq!(info.compression.get("lz4"), info.chunk_count.as_ref(), "{info}");
    let buf = bag.read_tf(None).unwrap();
    let edges = buf.edges();
    assert!(edges.iter().any(|(p, c, dynamic, _)| p == "odom" && c == "base_footprint" && *dynamic), "{edges:?}");
    assert!(edges.iter().any(|(p, c, dynamic, _)| p == "base_footprint" && c == "base_link" && !*dynamic), "{edges:?}");
    let direct = bag.read_tf_trajectory("odom", "base_footprint", None).unwrap();
    let chained = bag.read_tf_trajectory("odom", "base_link", None).unwrap();
    assert_eq!(direct.len(), chained.len());
    assert!(direct.len() > 400, "{}", direct.len());
    let fixed = buf.lookup("base_footprint", "base_link", 0).unwrap().unwrap();
    for (a, b) in direct.poses.iter().zip(&chained.poses) {
        let c = a.compose(&fixed);
        assert!((c.translation - b.translation).norm() < 1e-12);
    }
    // Every message decodes generically too.
    let n = bag
        .read_decoded("/tf", None)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| matches!(m, RosMessage::TfMessage(_)))
        .count();
    assert_eq!(n, 517);
}

/// The ROS 1 bag and its rosbag2 twin hold the same messages: same log times, same decoded
/// transforms.
#[test]
#[cfg(feature = "db3")]
fn tf_example_bag_equals_its_ros2_twin() {
    let ros1 = Bag::open(evo("tf_example.bag")).unwrap();
    let ros2 = Bag::open(evo("tf_example")).unwrap();
    assert_eq!(ros1.time_span_ns(), ros2.time_span_ns());
    for topic in ["/tf", "/tf_static"] {
        let a: Vec<u64> = ros1.messages(&[topic], None).unwrap().map(|m| m.unwrap().log_time_ns).collect();
        let b: Vec<u64> = ros2.messages(&[topic], None).unwrap().map(|m| m.unwrap().log_time_ns).collect();
        assert_eq!(a, b, "{topic}");
        let a: Vec<RosMessage> = ros1.read_decoded(topic, None).unwrap().map(|m| m.unwrap()).collect();
        let b: Vec<RosMessage> = ros2.read_decoded(topic, None).unwrap().map(|m| m.unwrap()).collect();
        assert_eq!(a, b, "{topic}");
    }
}

#[test]
fn inspect_reads_ros1_bags() {
    let info = inspect(evo("tf_example.bag")).unwrap();
    assert_eq!(info.storage, StorageKind::Ros1);
    assert_eq!(info.message_count, 518);
    let json = serde_json::to_value(&info).unwrap();
    assert_eq!(json["storage"], "ros1");
}

// ---------------------------------------------------------------------------------------------
// Damaged copies
// ---------------------------------------------------------------------------------------------

/// Opens `bytes` as a file `name` in a temporary folder and reads every topic; the first error
/// (or `None`). Panics fail the test.
fn open_and_read(dir: &Path, name: &str, bytes: &[u8]) -> Option<String> {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    let r = catch_unwind(AssertUnwindSafe(|| -> Result<(), String> {
        let bag = Bag::open(&path).map_err(|e| e.to_string())?;
        for m in bag.messages(&[], None).map_err(|e| e.to_string())? {
            m.map_err(|e| e.to_string())?;
        }
        for t in bag.topics() {
            let _ = bag
                .read_decoded(&t.name, None)
                .map_err(|e| e.to_string())?
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }));
    match r {
        Ok(r) => r.err(),
        Err(_) => panic!("{name}: the reader panicked"),
    }
}

/// The offset of the first record after the bag header record (which follows the 13-byte magic).
fn first_chunk(bytes: &[u8]) -> usize {
    let u32_at = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
    let header_len = u32_at(13);
    13 + 4 + header_len + 4 + u32_at(13 + 4 + header_len)
}

#[test]
fn truncated_bags_give_errors_naming_file_and_place() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["tf_example.bag", "ROS_example.bag"] {
        let bytes = std::fs::read(evo(name)).unwrap();
        let n = bytes.len();
        let first = first_chunk(&bytes);
        for cut in [5, 13, 100, first + 2, first + 40, first + 5000, n / 2, n - 10] {
            let file = format!("cut{cut}_{name}");
            let e = open_and_read(dir.path(), &file, &bytes[..cut]).unwrap_or_else(|| panic!("{file}: no error"));
            assert!(e.contains(&file), "{e}");
            let why = ["ends first", "truncated", "#ROSBAG V2.0"];
            assert!(why.iter().any(|w| e.contains(w)), "{e}");
            if cut >= 13 {
                assert!(e.contains(": byte "), "{e}");
            }
        }
    }
}

#[test]
fn bag_cut_at_its_index_is_read_by_a_scan() {
    let bytes = std::fs::read(evo("tf_example.bag")).unwrap();
    let key = b"index_pos=";
    let at = bytes.windows(key.len()).position(|w| w == key).unwrap() + key.len();
    let index_pos = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
    let whole = Bag::from_bytes(bytes.clone(), "whole.bag").unwrap();
    let cut = Bag::from_bytes(bytes[..index_pos].to_vec(), "cut.bag").unwrap();
    assert!(cut.notes().iter().any(|n| n.contains("truncated?")), "{:?}", cut.notes());
    assert_eq!(counts(&whole), counts(&cut));
    let a: Vec<RosMessage> = whole.read_decoded("/tf", None).unwrap().map(|m| m.unwrap()).collect();
    let b: Vec<RosMessage> = cut.read_decoded("/tf", None).unwrap().map(|m| m.unwrap()).collect();
    assert_eq!(a, b);
}

/// Replaces the first occurrence of `from` after `start` by `to` (same length).
fn patch(bytes: &[u8], start: usize, from: &[u8], to: &[u8]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    let at = start + b[start..].windows(from.len()).position(|w| w == from).expect("pattern present");
    b[at..at + to.len()].copy_from_slice(to);
    b
}

#[test]
fn damaged_chunk_headers_and_magic_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(evo("tf_example.bag")).unwrap();
    let first = first_chunk(&bytes);
    let at_first = format!("byte {first}");
    // The compression name of the first chunk.
    let e = open_and_read(dir.path(), "compression.bag", &patch(&bytes, first, b"compression=lz4", b"compression=lz5"))
        .unwrap();
    assert!(
        e.contains("compression.bag: ") && e.contains(&at_first) && e.contains("\"lz5\"; expected none, bz2 or lz4"),
        "{e}"
    );
    // Its uncompressed size (a bit flipped in the lowest byte of `size`).
    let at = first + bytes[first..].windows(5).position(|w| w == b"size=").unwrap() + 5;
    let mut b = bytes.clone();
    b[at] ^= 0x01;
    let e = open_and_read(dir.path(), "size.bag", &b).unwrap();
    assert!(
        e.contains("size.bag: ")
            && e.contains(&at_first)
            && e.contains("lz4 chunk")
            && e.contains("its `size` field says"),
        "{e}"
    );
    // Its header length (far beyond the file).
    let mut b = bytes.clone();
    b[first + 3] = 0x7f;
    let e = open_and_read(dir.path(), "header_len.bag", &b).unwrap();
    assert!(e.contains("header_len.bag: ") && e.contains(&at_first) && e.contains("ends first"), "{e}");
    // The op of the first chunk turned into a bag header.
    let e = open_and_read(dir.path(), "op.bag", &patch(&bytes, first, b"op=\x05", b"op=\x03")).unwrap();
    assert!(e.contains("op.bag: ") && e.contains(&at_first) && e.contains("bag header record"), "{e}");
    // Flipped bytes inside the compressed data: an error or garbage that fails to decode, never a panic.
    for k in [60, 200, 1000] {
        let mut b = bytes.clone();
        b[first + k] ^= 0xff;
        if let Some(e) = open_and_read(dir.path(), &format!("data{k}.bag"), &b) {
            assert!(e.contains(&format!("data{k}.bag")), "{e}");
        }
    }
    // Wrong magic / version.
    let e = open_and_read(dir.path(), "v12.bag", &patch(&bytes, 0, b"V2.0", b"V1.2")).unwrap();
    assert!(e.contains("v12.bag: byte 0") && e.contains("only format 2.0 is supported"), "{e}");
    let e = open_and_read(dir.path(), "magic.bag", &patch(&bytes, 0, b"#ROSBAG", b"#ROSBAD")).unwrap();
    assert!(e.contains("magic.bag: byte 0") && e.contains("#ROSBAG V2.0"), "{e}");
}

#[test]
fn truncated_message_names_topic_index_and_field() {
    // A PoseStamped cut inside its orientation, in an otherwise valid bag.
    let mut s = ros1_writer::Ser::default();
    s.header(0, 100, 0, "map").f64s(&[1.0, 2.0, 3.0, 0.0, 0.0]);
    let good = {
        let mut g = ros1_writer::Ser::default();
        g.header(0, 99, 0, "map").f64s(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        g.0
    };
    let conns = [Conn::new(0, "/pose", "geometry_msgs/PoseStamped")];
    let msgs = vec![Msg { conn: 0, time_ns: 1, data: good }, Msg { conn: 0, time_ns: 2, data: s.0 }];
    let bag = Bag::from_bytes(ros1_writer::write_bag(&conns, &[(Compression::None, msgs)], true), "pose.bag").unwrap();
    let e = bag.read_trajectory("/pose", None).unwrap_err().to_string();
    assert_eq!(
        e,
        "pose.bag: /pose message 1: ROS 1 geometry_msgs/PoseStamped: pose.orientation.z: expected 8 bytes, 0 left"
    );
}

// ---------------------------------------------------------------------------------------------
// Bags written here: Imu and PointCloud2, every compression, indexed or not
// ---------------------------------------------------------------------------------------------

/// The Imu messages: stamps 0.2 s apart, covariances `c · I`.
fn imu_rows() -> Vec<ImuRow> {
    (0..12)
        .map(|i| {
            let k = f64::from(i);
            let c = 1e-4 * (1.0 + k);
            ImuRow {
                sec: 1_700_000_000 + i / 5,
                nsec: (i % 5) * 200_000_000 + 17,
                q: [0.0, 0.0, 0.0, 1.0],
                gyro: [0.01 * k, -0.02, 0.3],
                acc: [0.1, 9.81 - 0.001 * k, -0.2 * k],
                cov: [c, 0.0, 0.0, 0.0, c, 0.0, 0.0, 0.0, c],
            }
        })
        .collect()
}

/// The cloud of message `i`: 5 points of x y z (float32), intensity (float32), ring (uint16),
/// tag (uint8) and one byte of padding: 20 bytes per point.
fn cloud_points(i: u32) -> Vec<([f32; 3], f32, u16, u8)> {
    (0..5)
        .map(|k| ([k as f32 * 0.5 + i as f32, -1.25 * k as f32, 0.125], 10.0 + k as f32, k as u16 * 3, (k + i) as u8))
        .collect()
}

fn cloud_bytes(points: &[([f32; 3], f32, u16, u8)]) -> Vec<u8> {
    let mut d = Vec::new();
    for (p, inten, ring, tag) in points {
        for v in p {
            d.extend(v.to_le_bytes());
        }
        d.extend(inten.to_le_bytes());
        d.extend(ring.to_le_bytes());
        d.push(*tag);
        d.push(0);
    }
    d
}

fn fields() -> Vec<Field<'static>> {
    vec![
        Field("x", 0, FLOAT32, 1),
        Field("y", 4, FLOAT32, 1),
        Field("z", 8, FLOAT32, 1),
        Field("intensity", 12, FLOAT32, 1),
        Field("ring", 16, UINT16, 1),
        Field("tag", 18, UINT8, 1),
    ]
}

/// A bag with an Imu and a PointCloud2 topic over three chunks (none, bz2, lz4).
fn written_bag(index: bool) -> Vec<u8> {
    let conns = [Conn::new(3, "/imu/data", "sensor_msgs/Imu"), Conn::new(8, "/points", "sensor_msgs/PointCloud2")];
    let mut all = Vec::new();
    for (i, row) in imu_rows().iter().enumerate() {
        let (sec, nsec) = (row.sec, row.nsec);
        let t = u64::from(sec) * 1_000_000_000 + u64::from(nsec);
        all.push(Msg { conn: 3, time_ns: t + 1000, data: ros1_writer::imu(i as u32, "imu", row) });
        if i % 4 == 0 {
            let k = i as u32 / 4;
            let data = cloud_bytes(&cloud_points(k));
            all.push(Msg {
                conn: 8,
                time_ns: t + 2000,
                data: ros1_writer::point_cloud2(k, sec, nsec, "lidar", &fields(), 20, &data),
            });
        }
    }
    let third = all.len() / 3;
    let chunks = vec![
        (Compression::None, all[..third].to_vec()),
        (Compression::Bz2, all[third..2 * third].to_vec()),
        (Compression::Lz4, all[2 * third..].to_vec()),
    ];
    ros1_writer::write_bag(&conns, &chunks, index)
}

fn check_written(bag: &Bag) {
    assert_eq!(counts(bag), owned(&[("/imu/data", "sensor_msgs/Imu", 12), ("/points", "sensor_msgs/PointCloud2", 3)]));
    let samples = bag.read_imu("/imu/data", None).unwrap();
    let rows = imu_rows();
    assert_eq!(samples.len(), rows.len());
    let decoded: Vec<RosMessage> = bag.read_decoded("/imu/data", None).unwrap().map(|m| m.unwrap()).collect();
    for ((s, row), m) in samples.iter().zip(&rows).zip(&decoded) {
        let ImuRow { sec, nsec, gyro: g, acc: a, .. } = row;
        let c = &row.cov[0];
        let RosMessage::Imu(m) = m else { panic!("{m:?}") };
        assert_eq!((m.header.stamp.sec as u32, m.header.stamp.nanosec), (*sec, *nsec));
        assert_eq!(m.header.frame_id, "imu");
        assert_eq!(m.angular_velocity, *g);
        assert_eq!(m.linear_acceleration, *a);
        assert_eq!(m.angular_velocity_covariance[4], *c);
        assert_eq!(s.angular_velocity.as_slice(), g);
        assert_eq!(s.linear_acceleration.as_slice(), a);
        assert_eq!(s.stamp, f64::from(*sec) + f64::from(*nsec) * 1e-9);
        assert_eq!(s.linear_acceleration_covariance.unwrap()[(2, 2)], *c);
        assert_eq!(s.orientation_xyzw, Some([0.0, 0.0, 0.0, 1.0]));
    }
    let clouds: Vec<_> = bag.read_point_clouds("/points", None).unwrap().map(|c| c.unwrap()).collect();
    assert_eq!(clouds.len(), 3);
    for (k, cloud) in clouds.iter().enumerate() {
        let pts = cloud_points(k as u32);
        assert_eq!(cloud.frame_id.as_deref(), Some("lidar"));
        assert_eq!(cloud.len(), pts.len());
        for (i, (p, inten, ring, tag)) in pts.iter().enumerate() {
            assert_eq!(cloud.points[i], nalgebra::Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])));
            let ch = |n: &str| cloud.channels.iter().find(|c| c.name == n).unwrap().values[i];
            assert_eq!(ch("intensity"), f64::from(*inten));
            assert_eq!(ch("ring"), f64::from(*ring));
            assert_eq!(ch("tag"), f64::from(*tag));
        }
    }
    let raw: Vec<RosMessage> = bag.read_decoded("/points", None).unwrap().map(|m| m.unwrap()).collect();
    let RosMessage::PointCloud2(pc) = &raw[2] else { panic!() };
    assert_eq!(pc.data, cloud_bytes(&cloud_points(2)));
    assert_eq!((pc.point_step, pc.row_step, pc.width, pc.height), (20, 100, 5, 1));
}

#[test]
fn written_bag_reads_back_exactly_with_every_compression() {
    let bytes = written_bag(true);
    let bag = Bag::from_bytes(bytes.clone(), "written.bag").unwrap();
    assert!(bag.notes().is_empty(), "{:?}", bag.notes());
    let info = bag.info();
    assert_eq!(info.chunk_count, Some(3));
    for c in ["none", "bz2", "lz4"] {
        assert_eq!(info.compression.get(c), Some(&1), "{info}");
    }
    check_written(&bag);
    // The same through a file.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("written.bag");
    std::fs::write(&path, &bytes).unwrap();
    check_written(&Bag::open(&path).unwrap());
    // Header-stamp range: the clouds of the first second only.
    let first: Vec<_> = Bag::open(&path)
        .unwrap()
        .read_point_clouds("/points", Some(TimeRange::new(1_700_000_000.0, 1_700_000_000.999)))
        .unwrap()
        .map(|c| c.unwrap())
        .collect();
    assert_eq!(first.len(), 2);
}

#[test]
fn written_bag_without_index_is_scanned() {
    let bag = Bag::from_bytes(written_bag(false), "unfinished.bag").unwrap();
    assert!(bag.notes().iter().any(|n| n.contains("linear scan")), "{:?}", bag.notes());
    check_written(&bag);
}

#[test]
fn written_bag_truncated_everywhere_never_panics() {
    let bytes = written_bag(true);
    for cut in (0..bytes.len()).step_by(97) {
        let r = catch_unwind(AssertUnwindSafe(|| match Bag::from_bytes(bytes[..cut].to_vec(), "cut.bag") {
            Err(e) => assert!(e.to_string().starts_with("cut.bag"), "{e}"),
            Ok(bag) => {
                for m in bag.messages(&[], None).unwrap() {
                    if m.is_err() {
                        break;
                    }
                }
            }
        }));
        assert!(r.is_ok(), "panic at cut {cut}");
    }
}

// ---------------------------------------------------------------------------------------------
// Every other supported type, serialized by hand to its ROS 1 `.msg` field order
// ---------------------------------------------------------------------------------------------

/// `Header` with seq, 1 700 000 001.5 s, `frame`.
fn header_of(frame: &str) -> Header {
    Header { stamp: Time { sec: 1_700_000_001, nanosec: 500_000_000 }, frame_id: frame.into() }
}

fn ser_header(s: &mut ros1_writer::Ser, frame: &str) {
    s.header(42, 1_700_000_001, 500_000_000, frame);
}

/// `geometry_msgs/Pose`: position x y z, orientation x y z w.
fn ser_pose(s: &mut ros1_writer::Ser, p: &Pose) {
    let q = p.orientation;
    s.f64s(&p.position).f64s(&[q.x, q.y, q.z, q.w]);
}

fn sample_pose() -> Pose {
    Pose { position: [1.0, -2.0, 0.5], orientation: Quaternion { x: 0.0, y: 0.0, z: 0.6, w: 0.8 } }
}

fn covariance(scale: f64) -> [f64; 36] {
    std::array::from_fn(|i| if i % 7 == 0 { scale * (1.0 + i as f64) } else { 0.0 })
}

#[test]
fn every_supported_type_decodes_from_ros1() {
    use rigcal_io::bag::ros1_decode::decode_ros1;
    let pose = sample_pose();

    // geometry_msgs/PoseWithCovarianceStamped: Header; PoseWithCovariance (Pose, float64[36]).
    let mut s = ros1_writer::Ser::default();
    ser_header(&mut s, "map");
    ser_pose(&mut s, &pose);
    s.f64s(&covariance(0.01));
    let expected = PoseWithCovarianceStamped {
        header: header_of("map"),
        pose: PoseWithCovariance { pose, covariance: covariance(0.01) },
    };
    assert_eq!(
        decode_ros1("geometry_msgs/PoseWithCovarianceStamped", &s.0).unwrap(),
        RosMessage::PoseWithCovarianceStamped(expected)
    );

    // nav_msgs/Odometry: Header; string child_frame_id; PoseWithCovariance; TwistWithCovariance
    // (Twist (linear, angular), float64[36]).
    let mut s = ros1_writer::Ser::default();
    ser_header(&mut s, "odom");
    s.string("base_link");
    ser_pose(&mut s, &pose);
    s.f64s(&covariance(0.02)).f64s(&[0.5, 0.0, 0.0, 0.0, 0.0, 0.1]).f64s(&covariance(0.03));
    let expected = Odometry {
        header: header_of("odom"),
        child_frame_id: "base_link".into(),
        pose: PoseWithCovariance { pose, covariance: covariance(0.02) },
        twist: TwistWithCovariance { linear: [0.5, 0.0, 0.0], angular: [0.0, 0.0, 0.1], covariance: covariance(0.03) },
    };
    assert_eq!(decode_ros1("nav_msgs/Odometry", &s.0).unwrap(), RosMessage::Odometry(expected));

    // geometry_msgs/TransformStamped: Header; string child_frame_id; Transform (translation,
    // rotation).
    let mut s = ros1_writer::Ser::default();
    ser_header(&mut s, "base_link");
    s.string("lidar");
    ser_pose(&mut s, &pose);
    let expected = TransformStamped {
        header: header_of("base_link"),
        child_frame_id: "lidar".into(),
        transform: Transform { translation: pose.position, rotation: pose.orientation },
    };
    assert_eq!(decode_ros1("geometry_msgs/TransformStamped", &s.0).unwrap(), RosMessage::TransformStamped(expected));

    // sensor_msgs/Image: Header; uint32 height, width; string encoding; uint8 is_bigendian;
    // uint32 step; uint8[] data.
    let pixels: Vec<u8> = (0..24).collect();
    let mut s = ros1_writer::Ser::default();
    ser_header(&mut s, "cam");
    s.u32(2).u32(4).string("rgb8").u8(0).u32(12).bytes(&pixels);
    let expected = Image {
        header: header_of("cam"),
        height: 2,
        width: 4,
        encoding: "rgb8".into(),
        is_bigendian: false,
        step: 12,
        data: pixels.clone(),
    };
    assert_eq!(decode_ros1("sensor_msgs/Image", &s.0).unwrap(), RosMessage::Image(expected));

    // sensor_msgs/CompressedImage: Header; string format; uint8[] data.
    let mut s = ros1_writer::Ser::default();
    ser_header(&mut s, "cam");
    s.string("jpeg").bytes(&pixels[..5]);
    let expected = CompressedImage { header: header_of("cam"), format: "jpeg".into(), data: pixels[..5].to_vec() };
    assert_eq!(decode_ros1("sensor_msgs/CompressedImage", &s.0).unwrap(), RosMessage::CompressedImage(expected));

    // sensor_msgs/CameraInfo: Header; uint32 height, width; string distortion_model;
    // float64[] D; float64[9] K; float64[9] R; float64[12] P; uint32 binning_x, binning_y;
    // RegionOfInterest (uint32 x_offset, y_offset, height, width; bool do_rectify).
    let k = [500.0, 0.0, 320.0, 0.0, 505.0, 240.0, 0.0, 0.0, 1.0];
    let r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let p = [500.0, 0.0, 320.0, 0.0, 0.0, 505.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    let d = [-0.1, 0.01, 0.001, -0.002, 0.0];
    let mut s = ros1_writer::Ser::default();
    ser_header(&mut s, "cam_optical");
    s.u32(480).u32(640).string("plumb_bob").u32(5).f64s(&d).f64s(&k).f64s(&r).f64s(&p);
    s.u32(1).u32(2).u32(10).u32(20).u32(100).u32(200).u8(1);
    let expected = CameraInfo {
        header: header_of("cam_optical"),
        height: 480,
        width: 640,
        distortion_model: "plumb_bob".into(),
        d: d.to_vec(),
        k,
        r,
        p,
        binning_x: 1,
        binning_y: 2,
        roi: RegionOfInterest { x_offset: 10, y_offset: 20, height: 100, width: 200, do_rectify: true },
    };
    assert_eq!(decode_ros1("sensor_msgs/CameraInfo", &s.0).unwrap(), RosMessage::CameraInfo(expected.clone()));

    // The typed reads take them from a bag: camera info and images.
    let conns = [Conn::new(0, "/cam/info", "sensor_msgs/CameraInfo"), Conn::new(1, "/cam/image", "sensor_msgs/Image")];
    let mut img = ros1_writer::Ser::default();
    ser_header(&mut img, "cam");
    img.u32(2).u32(4).string("rgb8").u8(0).u32(12).bytes(&pixels);
    let msgs = vec![Msg { conn: 0, time_ns: 5, data: s.0.clone() }, Msg { conn: 1, time_ns: 6, data: img.0 }];
    let bag = Bag::from_bytes(ros1_writer::write_bag(&conns, &[(Compression::Lz4, msgs)], true), "cam.bag").unwrap();
    assert_eq!(bag.read_camera_info("/cam/info", None).unwrap(), vec![expected]);
    let images: Vec<_> = bag.read_images("/cam/image", None).unwrap().map(|m| m.unwrap()).collect();
    assert_eq!(images.len(), 1);
    assert_eq!(images[0].header().frame_id, "cam");
    // A CameraInfo cut inside K names the ROS 1 field.
    let cut = &s.0[..s.0.len() - 8 * 30];
    let e = decode_ros1("sensor_msgs/CameraInfo", cut).unwrap_err();
    assert_eq!(e.field, "K", "{e}");
}

/// Reads touch only the chunks that hold the requested topic (and time): with every bz2 chunk
/// of point clouds damaged (its bzip2 stream magic overwritten), the poses in their own
/// uncompressed chunk still read whole, a log range before the clouds too, while reading the
/// clouds reports the damage at the first cloud chunk.
#[test]
fn reads_decompress_only_the_chunks_they_need() {
    let conns =
        [Conn::new(0, "/pose", "geometry_msgs/PoseStamped"), Conn::new(1, "/points", "sensor_msgs/PointCloud2")];
    let t0 = 1_700_000_000_000_000_000u64;
    let poses: Vec<Msg> = (0..20u32)
        .map(|k| {
            let mut s = ros1_writer::Ser::default();
            s.header(k, 1_700_000_000, k * 10_000_000, "odom").f64s(&[f64::from(k), 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
            Msg { conn: 0, time_ns: t0 + u64::from(k) * 10_000_000, data: s.0 }
        })
        .collect();
    let mut chunks = vec![(Compression::None, poses)];
    for c in 0..5u32 {
        let clouds = (0..3u32)
            .map(|k| {
                let i = c * 3 + k;
                let data = cloud_bytes(&cloud_points(i));
                let (sec, nsec) = (1_700_000_001 + i / 10, (i % 10) * 100_000_000);
                let msg = ros1_writer::point_cloud2(i, sec, nsec, "lidar", &fields(), 20, &data);
                Msg { conn: 1, time_ns: u64::from(sec) * 1_000_000_000 + u64::from(nsec), data: msg }
            })
            .collect();
        chunks.push((Compression::Bz2, clouds));
    }
    let mut bytes = ros1_writer::write_bag(&conns, &chunks, true);
    let good = Bag::from_bytes(bytes.clone(), "good.bag").unwrap();
    let clouds: Vec<_> = good.read_point_clouds("/points", None).unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(clouds.len(), 15);
    let mut damaged = 0;
    let mut at = 0;
    while let Some(k) = bytes[at..].windows(3).position(|w| w == b"BZh") {
        bytes[at + k] = b'X';
        at += k + 3;
        damaged += 1;
    }
    assert_eq!(damaged, 5);
    let bag = Bag::from_bytes(bytes, "damaged.bag").unwrap();
    let traj = bag.read_trajectory("/pose", None).unwrap();
    assert_eq!(traj.len(), 20);
    assert_eq!(traj.poses[19].translation.x, 19.0);
    let early = TimeRange::log(1_700_000_000.0, 1_700_000_000.5);
    let early: Vec<_> = bag.messages(&[], Some(early)).unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(early.len(), 20);
    let e = bag.read_point_clouds("/points", None).unwrap().next().unwrap().unwrap_err().to_string();
    assert!(e.starts_with("damaged.bag: byte ") && e.contains("bz2 chunk") && e.contains("cannot decompress"), "{e}");
}
