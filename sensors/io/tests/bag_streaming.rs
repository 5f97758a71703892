//! Indexed MCAP reads touch only the chunks that hold the requested topic: in a recording whose
//! chunks are mostly point clouds, reading the pose topic must not decompress the point-cloud
//! chunks. Shown by damaging every chunk without a pose: the pose read still succeeds (and gets
//! every pose), while a read of the point clouds reports the damage.

use rigcal_engine::lie::SE3;
use rigcal_io::bag::mcap_write::default_options;
use rigcal_io::bag::pose::{Pose, PoseStamped};
use rigcal_io::bag::{Bag, BagWriter, Header};

const POSES: usize = 50;
const CLOUDS: usize = 120;

fn ns(t: f64) -> u64 {
    (t * 1e9).round() as u64
}

/// 50 poses at 50 Hz during the first second, then 12 s of 16 KiB point-cloud payloads at 10 Hz
/// (pseudo-random bytes: as incompressible as real point data), in 64 KiB chunks.
fn recording() -> Vec<u8> {
    let mut w = BagWriter::in_memory(default_options().chunk_size(Some(64 * 1024))).unwrap();
    for k in 0..POSES {
        let t = 100.0 + k as f64 * 0.02;
        let pose = SE3::exp(&nalgebra::Vector6::new(0.01 * k as f64, 0.0, 0.02, 0.1 * k as f64, 0.0, 0.0));
        let msg = PoseStamped { header: Header::new(t, "odom"), pose: Pose::from_se3(&pose) };
        w.write("/pose", ns(t), &msg).unwrap();
    }
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for k in 0..CLOUDS {
        let t = 101.0 + k as f64 * 0.1;
        let payload: Vec<u8> = (0..16 * 1024)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state as u8
            })
            .collect();
        w.write_raw("/points", "sensor_msgs/msg/PointCloud2", ns(t), &payload).unwrap();
    }
    w.into_bytes().unwrap()
}

#[test]
fn reading_one_topic_does_not_decompress_the_chunks_of_others() {
    let bytes = recording();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("the writer emits a summary");
    let pose_channel = summary.channels.values().find(|c| c.topic == "/pose").unwrap().id;
    let others: Vec<_> =
        summary.chunk_indexes.iter().filter(|c| !c.message_index_offsets.contains_key(&pose_channel)).collect();
    assert!(
        others.len() >= 10 && others.len() * 4 >= summary.chunk_indexes.len() * 3,
        "{} of {} chunks without poses: not the layout this test needs",
        others.len(),
        summary.chunk_indexes.len()
    );

    // Undamaged: everything reads.
    let bag = Bag::from_bytes(bytes.clone(), "intact.mcap").unwrap();
    assert_eq!(bag.read_trajectory("/pose", None).unwrap().len(), POSES);
    assert_eq!(bag.messages(&["/points"], None).unwrap().filter(|m| m.is_ok()).count(), CLOUDS);

    // Damage the middle of every chunk without a pose.
    let mut damaged = bytes;
    for c in &others {
        let at = (c.chunk_start_offset + c.chunk_length / 2) as usize;
        for b in &mut damaged[at..at + 8] {
            *b ^= 0xa5;
        }
    }
    let bag = Bag::from_bytes(damaged, "damaged.mcap").unwrap();
    let poses = bag.read_trajectory("/pose", None).expect("the pose read must not touch the point-cloud chunks");
    assert_eq!(poses.len(), POSES);
    assert!((poses.stamps[POSES - 1] - (100.0 + (POSES - 1) as f64 * 0.02)).abs() < 1e-9);
    // The damage is real: reading the point clouds finds it.
    let e = bag
        .messages(&["/points"], None)
        .unwrap()
        .find_map(|m| m.err())
        .expect("the damaged point-cloud chunks must fail to read")
        .to_string();
    assert!(e.contains("damaged.mcap") && e.contains("chunk"), "{e}");
}
