//! `rigcal inspect` on the real recordings, point clouds and trajectories; bad input exits 2.

use std::path::PathBuf;
use std::process::Command;

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data").join(rel)
}

fn inspect(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rigcal")).arg("inspect").args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn mcap_topics_counts_and_rates() {
    let f = data("mcap/evo/nav2_turtlebot.mcap");
    let (code, out, err) = inspect(&[f.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("Messages:          8197"), "{out}");
    for (topic, count) in [("/odom", 2639), ("/tf", 5422), ("/tf_static", 1), ("/amcl_pose", 135)] {
        assert!(out.contains(&format!("Topic: {topic} |")) && out.contains(&format!("Count: {count} |")), "{out}");
    }
    let (code, json, _) = inspect(&[f.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["kind"], "bag");
}

#[test]
fn ros1_bag_topics_and_counts() {
    let f = data("trajectories/evo/ROS_example.bag");
    let (code, out, err) = inspect(&[f.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("Storage id:        ros1"), "{out}");
    // shared/data/README.md: groundtruth x12765, ORB-SLAM x8362, S-PTAM x5439.
    for (topic, count) in [("groundtruth", 12765), ("ORB-SLAM", 8362), ("S-PTAM", 5439)] {
        assert!(out.contains(&format!("Topic: {topic} | Type: geometry_msgs/PoseStamped | Count: {count} |")), "{out}");
    }
}

#[test]
fn sqlite_bag_point_cloud_and_trajectory() {
    let (code, out, err) = inspect(&[data("trajectories/evo/tf_example").to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("sqlite3") && out.contains("Count: 517"), "{out}");

    let (code, out, err) = inspect(&[data("pointclouds/pcl/office1.pcd").to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("307200") && out.contains("640 x 480") && out.contains("rgb"), "{out}");

    let (code, out, err) = inspect(&[data("trajectories/evo/KITTI_00_gt.txt").to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["format"], "kitti");
    assert_eq!(v["poses"], 4541);

    // Repeated stamps are reported, not fatal, for inspection.
    let (code, out, err) = inspect(&[data("trajectories/evo/fr2_desk_groundtruth.txt").to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("Warning:") && out.contains("10863"), "{out}");
}

#[test]
fn unreadable_input_exits_2_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, b"\x89MCAP0\r\nnot really").unwrap();
    let (code, _, err) = inspect(&[bad.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bad.mcap"), "{err}");
    let bad_bag = dir.path().join("bad.bag");
    std::fs::write(&bad_bag, b"#ROSBAG V2.0\n\x05\x00").unwrap();
    let (code, _, err) = inspect(&[bad_bag.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bad.bag: byte 13"), "{err}");
    let (code, _, err) = inspect(&[dir.path().join("missing.tum").to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("missing.tum"), "{err}");
}

/// A record string that declares ~4 GiB inside a 45-byte file (found by the `mcap` fuzz
/// target): with the address space capped at 1 GB, `inspect` must still end with a clear
/// error naming the record and field, not abort on a failed allocation.
#[test]
fn hostile_mcap_length_is_refused_without_allocating_it() {
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/mcap/oom-mcap-string-length.mcap");
    let out = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 1000000 && exec \"$0\" inspect \"$1\"")
        .arg(env!("CARGO_BIN_EXE_rigcal"))
        .arg(&file)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("oom-mcap-string-length.mcap: byte 45"), "{err}");
    assert!(err.contains("`library` declares 4294967280 bytes"), "{err}");
}
