//! The LiDAR drivers' point formats: one small message per driver, written to that driver's
//! layout into a ROS 1 bag (and, for the Livox custom message of `livox_ros_driver2`, a ROS 2
//! MCAP file), then recognised by `Bag::point_format`, read by `Bag::read_point_clouds` with the
//! per-point times as written, and named by `inspect`.
//!
//! Each layout is given with where it comes from (the driver's point type or message
//! definition). Per-point time values are chosen here; the test checks they come back unchanged
//! with the unit and reference the driver documents.

mod ros1_writer;

use rigcal_io::bag::livox::{LivoxCustomMsg, LivoxPoint};
use rigcal_io::bag::mcap_write::default_options;
use rigcal_io::bag::point_cloud2::{FLOAT32, FLOAT64, UINT16, UINT32, UINT8};
use rigcal_io::bag::{Bag, BagWriter, Header, LidarDriver, TimeReference};
use ros1_writer::{Compression, Conn, Field, Msg};

/// Header stamp of every message: 1 700 000 000.25 s.
const SEC: u32 = 1_700_000_000;
const NSEC: u32 = 250_000_000;

fn stamp_ns() -> u64 {
    u64::from(SEC) * 1_000_000_000 + u64::from(NSEC)
}

/// A one-topic ROS 1 bag holding one message.
fn bag_of(topic: &str, type_name: &str, data: Vec<u8>) -> Bag {
    let conns = [Conn::new(0, topic, type_name)];
    let bytes =
        ros1_writer::write_bag(&conns, &[(Compression::None, vec![Msg { conn: 0, time_ns: stamp_ns(), data }])], true);
    Bag::from_bytes(bytes, "driver.bag").unwrap()
}

/// Writes little-endian values at offsets of a point of `step` bytes.
struct Point(Vec<u8>);

impl Point {
    fn new(step: usize) -> Self {
        Self(vec![0; step])
    }
    fn put(&mut self, offset: usize, bytes: &[u8]) -> &mut Self {
        self.0[offset..offset + bytes.len()].copy_from_slice(bytes);
        self
    }
    fn xyz(&mut self, p: [f32; 3]) -> &mut Self {
        self.put(0, &p[0].to_le_bytes()).put(4, &p[1].to_le_bytes()).put(8, &p[2].to_le_bytes())
    }
}

/// Checks what the bag says of `topic`: the format, and the time channel's values.
fn check(
    bag: &Bag,
    topic: &str,
    driver: LidarDriver,
    field: &str,
    unit_s: f64,
    reference: TimeReference,
    times: &[f64],
) {
    let f = bag.point_format(topic).unwrap().expect("format recognised");
    assert_eq!((f.driver, f.time_field.as_str(), f.time_unit_s, f.time_reference), (driver, field, unit_s, reference));
    let clouds: Vec<_> = bag.read_point_clouds(topic, None).unwrap().map(|c| c.unwrap()).collect();
    assert_eq!(clouds.len(), 1);
    assert_eq!(clouds[0].channel(field).unwrap(), times);
    assert_eq!(clouds[0].stamp, Some(f64::from(SEC) + f64::from(NSEC) * 1e-9));
    let info = bag.info().to_string();
    assert!(info.contains(&format!("Points: {}", driver.name())), "{info}");
}

/// Ouster, `ouster_ros` point type `ouster_ros::Point` (PCL, 16-byte aligned, 48 bytes):
/// x y z (f32, then 4 bytes of padding), intensity f32 @16, t u32 @20 (ns after the scan's
/// stamp), reflectivity u16 @24, ring u16 @26, ambient u16 @28, range u32 @32.
#[test]
fn ouster_t_is_nanoseconds_after_the_stamp() {
    let fields = [
        Field("x", 0, FLOAT32, 1),
        Field("y", 4, FLOAT32, 1),
        Field("z", 8, FLOAT32, 1),
        Field("intensity", 16, FLOAT32, 1),
        Field("t", 20, UINT32, 1),
        Field("reflectivity", 24, UINT16, 1),
        Field("ring", 26, UINT16, 1),
        Field("ambient", 28, UINT16, 1),
        Field("range", 32, UINT32, 1),
    ];
    let t = [0u32, 48_828, 97_656];
    let mut data = Vec::new();
    for (k, t) in t.iter().enumerate() {
        let mut p = Point::new(48);
        p.xyz([k as f32, 1.0, 2.0]).put(20, &t.to_le_bytes()).put(26, &(k as u16).to_le_bytes());
        data.extend(p.0);
    }
    let msg = ros1_writer::point_cloud2(0, SEC, NSEC, "os_sensor", &fields, 48, &data);
    let bag = bag_of("/ouster/points", "sensor_msgs/PointCloud2", msg);
    let times: Vec<f64> = t.iter().map(|&v| f64::from(v)).collect();
    check(&bag, "/ouster/points", LidarDriver::Ouster, "t", 1e-9, TimeReference::HeaderStamp, &times);
}

/// Velodyne, `velodyne_pointcloud` `src/conversions/pointcloudXYZIRT.cc`
/// (`setPointCloud2Fields(6, x, y, z, intensity: FLOAT32, ring: UINT16, time: FLOAT32)`, packed):
/// x @0, y @4, z @8, intensity @12, ring u16 @16, time f32 @18 (s after the stamp), 22 bytes.
#[test]
fn velodyne_time_is_seconds_after_the_stamp() {
    let fields = [
        Field("x", 0, FLOAT32, 1),
        Field("y", 4, FLOAT32, 1),
        Field("z", 8, FLOAT32, 1),
        Field("intensity", 12, FLOAT32, 1),
        Field("ring", 16, UINT16, 1),
        Field("time", 18, FLOAT32, 1),
    ];
    let t = [-0.099_5f32, -0.05, 0.0];
    let mut data = Vec::new();
    for (k, t) in t.iter().enumerate() {
        let mut p = Point::new(22);
        p.xyz([1.0, k as f32, 0.5]).put(16, &(k as u16).to_le_bytes()).put(18, &t.to_le_bytes());
        data.extend(p.0);
    }
    let msg = ros1_writer::point_cloud2(0, SEC, NSEC, "velodyne", &fields, 22, &data);
    let bag = bag_of("/velodyne_points", "sensor_msgs/PointCloud2", msg);
    let times: Vec<f64> = t.iter().map(|&v| f64::from(v)).collect();
    check(&bag, "/velodyne_points", LidarDriver::Velodyne, "time", 1.0, TimeReference::HeaderStamp, &times);
}

/// Hesai, `HesaiLidar_General_ROS`
/// `src/HesaiLidar_General_SDK/src/PandarGeneralRaw/include/pandarGeneral/point_types.h`
/// (`PointXYZIT`, PCL, 16-byte aligned): x y z (f32 + padding), intensity f32 @16,
/// timestamp f64 @24 (s since the epoch), ring u16 @32; 48 bytes.
#[test]
fn hesai_timestamp_is_absolute_seconds() {
    let fields = [
        Field("x", 0, FLOAT32, 1),
        Field("y", 4, FLOAT32, 1),
        Field("z", 8, FLOAT32, 1),
        Field("intensity", 16, FLOAT32, 1),
        Field("timestamp", 24, FLOAT64, 1),
        Field("ring", 32, UINT16, 1),
    ];
    let t0 = f64::from(SEC) + 0.15;
    let t = [t0, t0 + 0.03, t0 + 0.099];
    let mut data = Vec::new();
    for (k, t) in t.iter().enumerate() {
        let mut p = Point::new(48);
        p.xyz([2.0, 0.0, k as f32]).put(24, &t.to_le_bytes()).put(32, &(k as u16).to_le_bytes());
        data.extend(p.0);
    }
    let msg = ros1_writer::point_cloud2(0, SEC, NSEC, "hesai", &fields, 48, &data);
    let bag = bag_of("/hesai/pandar", "sensor_msgs/PointCloud2", msg);
    check(&bag, "/hesai/pandar", LidarDriver::Hesai, "timestamp", 1.0, TimeReference::Epoch, &t);
}

/// RoboSense, `rslidar_sdk` `doc/howto/05_how_to_change_point_type.md` (`POINT_TYPE XYZIRT`,
/// fields added back to back with `addPointField`): x @0, y @4, z @8, intensity f32 @12,
/// ring u16 @16, timestamp f64 @18 (s since the epoch); 26 bytes.
#[test]
fn robosense_timestamp_is_absolute_seconds_after_the_ring() {
    let fields = [
        Field("x", 0, FLOAT32, 1),
        Field("y", 4, FLOAT32, 1),
        Field("z", 8, FLOAT32, 1),
        Field("intensity", 12, FLOAT32, 1),
        Field("ring", 16, UINT16, 1),
        Field("timestamp", 18, FLOAT64, 1),
    ];
    let t0 = f64::from(SEC) + 0.2;
    let t = [t0, t0 + 0.01, t0 + 0.02, t0 + 0.05];
    let mut data = Vec::new();
    for (k, t) in t.iter().enumerate() {
        let mut p = Point::new(26);
        p.xyz([0.0, 3.0, k as f32]).put(16, &(k as u16).to_le_bytes()).put(18, &t.to_le_bytes());
        data.extend(p.0);
    }
    let msg = ros1_writer::point_cloud2(0, SEC, NSEC, "rslidar", &fields, 26, &data);
    let bag = bag_of("/rslidar_points", "sensor_msgs/PointCloud2", msg);
    check(&bag, "/rslidar_points", LidarDriver::Robosense, "timestamp", 1.0, TimeReference::Epoch, &t);
}

/// Livox PointCloud2, `livox_ros_driver2` `src/lddc.cpp` (`InitPointcloud2MsgHeader`, point type
/// `LivoxPointXyzrtlt`): x @0, y @4, z @8, intensity f32 @12, tag u8 @16, line u8 @17,
/// timestamp f64 @18 (ns since the epoch); 26 bytes.
#[test]
fn livox_pointcloud2_timestamp_is_absolute_nanoseconds() {
    let fields = [
        Field("x", 0, FLOAT32, 1),
        Field("y", 4, FLOAT32, 1),
        Field("z", 8, FLOAT32, 1),
        Field("intensity", 12, FLOAT32, 1),
        Field("tag", 16, UINT8, 1),
        Field("line", 17, UINT8, 1),
        Field("timestamp", 18, FLOAT64, 1),
    ];
    let t0 = stamp_ns() as f64;
    let t = [t0, t0 + 5_000.0, t0 + 99_000_000.0];
    let mut data = Vec::new();
    for (k, t) in t.iter().enumerate() {
        let mut p = Point::new(26);
        p.xyz([k as f32, k as f32, 0.0]).put(17, &[k as u8]).put(18, &t.to_le_bytes());
        data.extend(p.0);
    }
    let msg = ros1_writer::point_cloud2(0, SEC, NSEC, "livox_frame", &fields, 26, &data);
    let bag = bag_of("/livox/lidar", "sensor_msgs/PointCloud2", msg);
    check(&bag, "/livox/lidar", LidarDriver::LivoxPointCloud2, "timestamp", 1e-9, TimeReference::Epoch, &t);
}

/// Livox PointCloud2 with per-point offsets (the layout of the custom point, `CustomPoint.msg`,
/// as a PointCloud2: x y z f32, reflectivity u8, tag u8, line u8, offset_time u32 ns after the
/// stamp), packed: 19 bytes.
#[test]
fn livox_pointcloud2_offset_time_is_nanoseconds_after_the_stamp() {
    let fields = [
        Field("x", 0, FLOAT32, 1),
        Field("y", 4, FLOAT32, 1),
        Field("z", 8, FLOAT32, 1),
        Field("reflectivity", 12, UINT8, 1),
        Field("tag", 13, UINT8, 1),
        Field("line", 14, UINT8, 1),
        Field("offset_time", 15, UINT32, 1),
    ];
    let t = [0u32, 10_000, 99_990_000];
    let mut data = Vec::new();
    for (k, t) in t.iter().enumerate() {
        let mut p = Point::new(19);
        p.xyz([1.5, -(k as f32), 0.25]).put(15, &t.to_le_bytes());
        data.extend(p.0);
    }
    let msg = ros1_writer::point_cloud2(0, SEC, NSEC, "livox_frame", &fields, 19, &data);
    let bag = bag_of("/livox/points", "sensor_msgs/PointCloud2", msg);
    let times: Vec<f64> = t.iter().map(|&v| f64::from(v)).collect();
    check(
        &bag,
        "/livox/points",
        LidarDriver::LivoxPointCloud2,
        "offset_time",
        1e-9,
        TimeReference::HeaderStamp,
        &times,
    );
}

/// The points of the custom-message tests: (offset_time, x y z, reflectivity, tag, line).
fn custom_points() -> Vec<LivoxPoint> {
    (0..4u8)
        .map(|k| LivoxPoint {
            offset_time: u32::from(k) * 25_000_000 + 7,
            x: 1.0 + f32::from(k),
            y: -0.5,
            z: 0.125 * f32::from(k),
            reflectivity: 10 * k,
            tag: 0x10,
            line: k % 4,
        })
        .collect()
}

/// Livox `CustomMsg`, `livox_ros_driver` `msg/CustomMsg.msg` and `msg/CustomPoint.msg`: Header,
/// uint64 timebase (ns), uint32 point_num, uint8 lidar_id, uint8[3] rsvd, CustomPoint[] points
/// of (uint32 offset_time, float32 x y z, uint8 reflectivity, tag, line); ROS 1 serialized
/// by hand here. The timebase is 1 ms after the header stamp, so the channel `offset_time` (ns
/// after the stamp) is the message's offset plus 1 ms.
#[test]
fn livox_custom_msg_ros1_offsets_are_after_the_stamp() {
    let points = custom_points();
    let timebase = stamp_ns() + 1_000_000;
    let mut s = ros1_writer::Ser::default();
    s.header(3, SEC, NSEC, "livox_frame").u64(timebase).u32(points.len() as u32).u8(1).u8(0).u8(0).u8(0);
    s.u32(points.len() as u32);
    for p in &points {
        s.u32(p.offset_time).f32(p.x).f32(p.y).f32(p.z).u8(p.reflectivity).u8(p.tag).u8(p.line);
    }
    let bag = bag_of("/livox/lidar", "livox_ros_driver/CustomMsg", s.0);
    let times: Vec<f64> = points.iter().map(|p| f64::from(p.offset_time) + 1e6).collect();
    check(&bag, "/livox/lidar", LidarDriver::LivoxCustomMsg, "offset_time", 1e-9, TimeReference::HeaderStamp, &times);
    let cloud = bag.read_point_clouds("/livox/lidar", None).unwrap().next().unwrap().unwrap();
    for (i, p) in points.iter().enumerate() {
        assert_eq!(cloud.points[i], nalgebra::Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z)));
        assert_eq!(cloud.channel("reflectivity").unwrap()[i], f64::from(p.reflectivity));
        assert_eq!(cloud.channel("line").unwrap()[i], f64::from(p.line));
    }
    // A point count that disagrees with point_num names the field.
    let mut s = ros1_writer::Ser::default();
    s.header(3, SEC, NSEC, "livox_frame").u64(timebase).u32(5).u8(1).u8(0).u8(0).u8(0).u32(0);
    let bad = bag_of("/livox/lidar", "livox_ros_driver/CustomMsg", s.0);
    let e = bad.read_point_clouds("/livox/lidar", None).unwrap().next().unwrap().unwrap_err().to_string();
    assert!(e.contains("/livox/lidar message 0") && e.contains("point_num: 5, but the message has 0 points"), "{e}");
}

/// Livox `CustomMsg` of `livox_ros_driver2` (`msg/CustomMsg.msg`, the same fields) in ROS 2 CDR,
/// in an MCAP file.
#[test]
fn livox_custom_msg_ros2_mcap() {
    let points = custom_points();
    let msg = LivoxCustomMsg {
        header: Header {
            stamp: rigcal_io::bag::Time { sec: SEC as i32, nanosec: NSEC },
            frame_id: "livox_frame".into(),
        },
        timebase: stamp_ns(),
        point_num: points.len() as u32,
        lidar_id: 0,
        rsvd: [0; 3],
        points: points.clone(),
    };
    let mut w = BagWriter::in_memory(default_options()).unwrap();
    w.write("/livox/lidar", stamp_ns(), &msg).unwrap();
    let bag = Bag::from_bytes(w.into_bytes().unwrap(), "driver2.mcap").unwrap();
    assert_eq!(bag.topics()[0].type_name, "livox_ros_driver2/msg/CustomMsg");
    let times: Vec<f64> = points.iter().map(|p| f64::from(p.offset_time)).collect();
    check(&bag, "/livox/lidar", LidarDriver::LivoxCustomMsg, "offset_time", 1e-9, TimeReference::HeaderStamp, &times);
}

/// A layout of no known driver (x y z and a `time` without `ring`) is not recognised.
#[test]
fn unknown_layout_is_not_recognised() {
    let fields = [
        Field("x", 0, FLOAT32, 1),
        Field("y", 4, FLOAT32, 1),
        Field("z", 8, FLOAT32, 1),
        Field("time", 12, FLOAT32, 1),
    ];
    let msg = ros1_writer::point_cloud2(0, SEC, NSEC, "lidar", &fields, 16, &[0; 32]);
    let bag = bag_of("/points", "sensor_msgs/PointCloud2", msg);
    assert_eq!(bag.point_format("/points").unwrap(), None);
    assert!(!bag.info().to_string().contains("Points:"));
}
