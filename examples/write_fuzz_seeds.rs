//! Regenerates the typed seeds of the `cdr` and `mcap` fuzz targets (`fuzz/seeds/`): a few real
//! messages of the TurtleBot bag (Odometry, TFMessage, PoseWithCovarianceStamped) and synthetic
//! ones of every other supported type (Imu, PointCloud2, CameraInfo, Image, CompressedImage,
//! PoseStamped), each prefixed by its index in `SUPPORTED_TYPES` as the `cdr` target expects;
//! and two small MCAP files holding them (zstd chunks and uncompressed).
//!
//! `cargo run --release --example write_fuzz_seeds` (from the repository root).

use nalgebra::Vector3;
use rigcal::io::bag::decode::SUPPORTED_TYPES;
use rigcal::io::bag::mcap_write::default_options;
use rigcal::io::bag::point_cloud2::{FLOAT32, FLOAT64, UINT8};
use rigcal::io::bag::pose::{Pose, PoseStamped};
use rigcal::io::bag::{
    Bag, BagWriter, CameraInfo, CdrMessage, CompressedImage, Header, Image, PointCloud2, PointField,
};
use rigcal::io::imu::ImuSample;
use rigcal::io::pointcloud::{Channel, PointCloud};
use rigcal_engine::{SE3, SO3};
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cdr_dir = root.join("fuzz/seeds/cdr");
    let mcap_dir = root.join("fuzz/seeds/mcap");
    std::fs::create_dir_all(&cdr_dir)?;
    let mut seeds: Vec<(String, Vec<u8>)> = Vec::new();
    let type_index = |name: &str| SUPPORTED_TYPES.iter().position(|t| *t == name);

    // Real messages: the first two of each topic of the TurtleBot bag.
    let bag = Bag::open(root.join("../shared/data/mcap/evo/nav2_turtlebot.mcap"))?;
    for topic in bag.topics() {
        let Some(index) = type_index(&topic.type_name) else { continue };
        for m in bag.messages(&[topic.name.as_str()], None)?.take(2) {
            let m = m?;
            let mut bytes = vec![index as u8];
            bytes.extend_from_slice(&m.data);
            seeds.push((format!("turtlebot{}_{}", topic.name.replace('/', "_"), m.index), bytes));
        }
    }

    // Synthetic messages of the other types, both endiannesses.
    let t0 = 1_700_000_000.25;
    let imu = rigcal::io::bag::imu::Imu::from_sample(
        &ImuSample {
            stamp: t0,
            angular_velocity: Vector3::new(0.1, -0.2, 0.3),
            linear_acceleration: Vector3::new(0.0, 0.1, 9.81),
            orientation_xyzw: None,
            angular_velocity_covariance: Some(nalgebra::Matrix3::identity() * 1e-4),
            linear_acceleration_covariance: None,
        },
        "imu_link",
    );
    let (fields, step) = PointField::packed(&[
        ("x", FLOAT32),
        ("y", FLOAT32),
        ("z", FLOAT32),
        ("reflectivity", UINT8),
        ("timestamp", FLOAT64),
    ]);
    let cloud = PointCloud {
        points: (0..6).map(|k| Vector3::new(k as f64, 0.5, -1.0)).collect(),
        channels: vec![
            Channel { name: "reflectivity".into(), values: (0..6).map(|k| (k * 10) as f64).collect() },
            Channel { name: "timestamp".into(), values: (0..6).map(|k| t0 * 1e9 + k as f64 * 1e5).collect() },
        ],
        width: 6,
        height: 1,
        ..PointCloud::default()
    };
    let cloud_msg = PointCloud2::from_point_cloud(&cloud, Header::new(t0, "livox"), fields, step, false)?;
    let mut info = CameraInfo { header: Header::new(t0, "cam"), height: 480, width: 640, ..CameraInfo::default() };
    info.distortion_model = "plumb_bob".into();
    info.d = vec![-0.1, 0.01, 0.001, -0.002, 0.0];
    info.k = [500.0, 0.0, 320.0, 0.0, 505.0, 240.0, 0.0, 0.0, 1.0];
    let image = Image {
        header: Header::new(t0, "cam"),
        height: 2,
        width: 3,
        encoding: "rgb8".into(),
        is_bigendian: false,
        step: 9,
        data: (0..18).collect(),
    };
    let compressed =
        CompressedImage { header: Header::new(t0, "cam"), format: "jpeg".into(), data: vec![0xff, 0xd8, 1, 2, 3] };
    let pose = PoseStamped {
        header: Header::new(t0, "map"),
        pose: Pose::from_se3(&SE3::new(SO3::exp(&Vector3::new(0.0, 0.0, 0.3)), Vector3::new(1.0, 2.0, 0.5))),
    };
    let mut synthetic = |name: &str, type_name: &str, le: Vec<u8>, be: Vec<u8>| {
        if let Some(index) = type_index(type_name) {
            for (suffix, bytes) in [("le", le), ("be", be)] {
                let mut b = vec![index as u8];
                b.extend_from_slice(&bytes);
                seeds.push((format!("{name}_{suffix}"), b));
            }
        }
    };
    synthetic("imu", rigcal::io::bag::imu::Imu::TYPE_NAME, imu.to_cdr(false), imu.to_cdr(true));
    synthetic("livox_cloud", PointCloud2::TYPE_NAME, cloud_msg.to_cdr(false), cloud_msg.to_cdr(true));
    synthetic("camera_info", CameraInfo::TYPE_NAME, info.to_cdr(false), info.to_cdr(true));
    synthetic("image", Image::TYPE_NAME, image.to_cdr(false), image.to_cdr(true));
    synthetic("compressed_image", CompressedImage::TYPE_NAME, compressed.to_cdr(false), compressed.to_cdr(true));
    synthetic("pose_stamped", PoseStamped::TYPE_NAME, pose.to_cdr(false), pose.to_cdr(true));
    for (name, bytes) in &seeds {
        std::fs::write(cdr_dir.join(format!("{name}.bin")), bytes)?;
    }

    // Two small bags with the typed messages.
    for (file, options) in
        [("typed_zstd.mcap", default_options()), ("typed_plain.mcap", default_options().compression(None))]
    {
        let mut w = BagWriter::in_memory(options)?;
        for k in 0..3u64 {
            let ns = (t0 * 1e9) as u64 + k * 10_000_000;
            w.write("/imu", ns, &imu)?;
            w.write("/livox/lidar", ns, &cloud_msg)?;
            w.write("/pose", ns, &pose)?;
        }
        w.write("/cam/camera_info", (t0 * 1e9) as u64, &info)?;
        w.write("/cam/image_raw", (t0 * 1e9) as u64, &image)?;
        w.write("/cam/image_raw/compressed", (t0 * 1e9) as u64, &compressed)?;
        std::fs::write(mcap_dir.join(file), w.into_bytes()?)?;
    }
    println!("wrote {} CDR seeds and 2 MCAP seeds", seeds.len());
    Ok(())
}
