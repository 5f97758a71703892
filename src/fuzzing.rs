//! Entry points for fuzzing: each takes untrusted bytes, runs one reader on them and discards
//! the result. They must never panic, whatever the input; errors are the expected outcome.
//!
//! Used by the `cargo fuzz` targets in `fuzz/` and, on the seed corpora kept in
//! `fuzz/seeds/<target>/`, by the regular test suite (`tests/fuzz_seeds.rs`), so every input that
//! once crashed a reader stays a regression test.

use rigcal_io::bag::{self, Bag};
use rigcal_io::graph::g2o::{self, NonPositiveDefinite};
use rigcal_io::pointcloud;
use rigcal_io::trajectory;
use std::path::Path;

/// Longest input the text readers are given (longer inputs only slow the fuzzer down).
const MAX_TEXT: usize = 1 << 20;

fn text(data: &[u8]) -> Option<&str> {
    (data.len() <= MAX_TEXT).then(|| std::str::from_utf8(data).ok()).flatten()
}

/// The TUM trajectory reader.
pub fn tum(data: &[u8]) {
    if let Some(t) = text(data) {
        if let Ok(traj) = trajectory::parse_tum(t, Path::new("fuzz.tum")) {
            // What was read writes back and reads again.
            let again = trajectory::parse_tum(&trajectory::write_tum(&traj), Path::new("again.tum"));
            assert!(again.is_ok(), "a written TUM file does not read back: {again:?}");
        }
    }
}

/// The g2o pose-graph reader (both policies for non-positive-definite information).
pub fn g2o(data: &[u8]) {
    if let Some(t) = text(data) {
        let _ = g2o::parse(t, Path::new("fuzz.g2o"), NonPositiveDefinite::Error);
        let _ = g2o::parse(t, Path::new("fuzz.g2o"), NonPositiveDefinite::Project);
    }
}

/// The PCD reader.
pub fn pcd(data: &[u8]) {
    let _ = pointcloud::pcd::parse_pcd(data, Path::new("fuzz.pcd"));
}

/// The TOML config parser (with its checks).
pub fn config(data: &[u8]) {
    if let Some(t) = text(data) {
        let _ = crate::config::parse_config(t, Path::new("fuzz.toml"));
    }
}

/// The MCAP reader: open, then read and decode every message of every topic.
pub fn mcap(data: &[u8]) {
    let Ok(bag) = Bag::from_bytes(data.to_vec(), "fuzz.mcap") else { return };
    let Ok(messages) = bag.messages(&[], None) else { return };
    for m in messages.take(10_000) {
        let Ok(m) = m else { break };
        let _ = bag::decode(&m.topic.type_name, &m.data);
    }
    for topic in bag.topics() {
        let _ = bag.read_trajectory(&topic.name, None);
    }
}

/// The ROS 1 bag reader: open, then read and decode every message of every topic (ROS 1
/// serialization), every trajectory, point topic (with its driver's format) and the TF tree.
pub fn ros1(data: &[u8]) {
    let Ok(bag) = Bag::from_bytes(data.to_vec(), "fuzz.bag") else { return };
    let Ok(messages) = bag.messages(&[], None) else { return };
    for m in messages.take(10_000) {
        let Ok(m) = m else { break };
        let _ = bag::decode_as(bag::Serialization::Ros1, &m.topic.type_name, &m.data);
    }
    for topic in bag.topics() {
        let _ = bag.read_trajectory(&topic.name, None);
        let _ = bag.point_format(&topic.name);
        if let Ok(clouds) = bag.read_point_clouds(&topic.name, None) {
            for c in clouds.take(100) {
                if c.is_err() {
                    break;
                }
            }
        }
    }
    let _ = bag.read_tf(None);
}

/// The CDR decoders: the first byte picks the message type, the rest is the message.
pub fn cdr(data: &[u8]) {
    let Some((&which, message)) = data.split_first() else { return };
    let types = bag::decode::SUPPORTED_TYPES;
    let type_name = types[which as usize % types.len()];
    let _ = bag::decode(type_name, message);
}
