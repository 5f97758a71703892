//! ROS recordings: MCAP files and sqlite3 (`.db3`, with the `db3` cargo feature) bags with
//! CDR-serialized messages (ROS 2), and ROS 1 `.bag` files (format 2.0, see [`ros1_read`]).
//!
//! # Opening
//!
//! [`Bag::open`] takes an `.mcap` file, a `.db3` file, a ROS 1 `.bag` file or a rosbag2
//! directory (its `metadata.yaml` names the storage file; without one, the single `.mcap` /
//! `.db3` in it is used); the kind is told by the file's first bytes. [`Bag::from_bytes`] opens
//! MCAP or ROS 1 bag bytes held in memory (tests, fuzzing). Every read below works the same on
//! all of them: ROS 1 messages ([`ros1_decode`]) decode to the same types as CDR ones.
//!
//! # Reading
//!
//! * [`Bag::messages`]: raw serialized messages of some topics in a log-time range;
//! * typed reads (in [`reads`]): [`Bag::read_trajectory`] (PoseStamped,
//!   PoseWithCovarianceStamped, Odometry), [`Bag::read_tf_trajectory`] (frame chains through
//!   `/tf` and `/tf_static`), [`Bag::read_imu`], [`Bag::read_point_clouds`] (PointCloud2 or
//!   Livox CustomMsg, streaming; [`Bag::point_format`] tells the driver and its per-point time
//!   convention, see [`point_formats`]),
//!   [`Bag::read_camera_info`], [`Bag::read_images`] (raw and compressed, streaming);
//! * [`inspect()`] / [`Bag::info`]: a `ros2 bag info`-like [`BagInfo`], from the MCAP summary
//!   or the ROS 1 bag's index when there is one (nothing decoded).
//!
//! Every read takes an optional [`TimeRange`] `[start, end]` in seconds, on one of two clocks
//! ([`Clock`]): **header stamps** ([`TimeRange::new`], what the typed reads return; filtered
//! after decoding, so all chunks of the topic are read) or **log times** ([`TimeRange::log`],
//! the receive times stored by the recorder; whole MCAP or ROS 1 chunks outside it are skipped). The two
//! differ by the transport latency, or entirely for bags recorded in simulation (sim-time
//! stamps, wall-clock log times). [`Bag::messages`] only takes log ranges. Messages are
//! returned in log-time order (merged across chunks that overlap in time).
//!
//! # Errors
//!
//! Nothing here panics on malformed input. Errors are [`ReadError`]s naming the file, then the
//! byte offset (container problems) or `topic message N` (N = 0-based index among the messages
//! of that topic read by the call), the message type, the field path and the expectation, e.g.
//! `bag.mcap: /odom message 12: CDR nav_msgs/msg/Odometry: pose.covariance: expected 288 bytes, 40 left`.
//!
//! # Conventions
//!
//! Poses are `T_parent_child` (`header.frame_id` → `child_frame_id`), trajectories
//! `T_world_body`; covariances are converted to rigcal's `[ω; v]` right-perturbation order (see
//! [`pose`]). Stamps are seconds (`f64`).

pub mod camera_info;
pub mod cdr;
pub mod cdr_write;
mod chunk_groups;
pub mod decode;
pub mod header;
pub mod image;
pub mod imu;
pub mod inspect;
pub mod livox;
pub mod mcap_read;
mod mcap_records;
pub mod mcap_write;
pub mod point_cloud2;
pub mod point_formats;
pub mod pose;
pub mod reads;
pub mod ros1_decode;
pub mod ros1_read;
mod ros1_records;
#[cfg(feature = "db3")]
pub mod sqlite;
#[cfg(not(feature = "db3"))]
#[path = "sqlite_off.rs"]
pub mod sqlite;
pub mod tf;
pub mod tf_tree;

pub use camera_info::{CameraInfo, RegionOfInterest};
pub use cdr::{CdrMessage, DecodeError};
pub use decode::{decode, decode_as, RosMessage, Serialization};
pub use header::{Header, Time};
pub use image::{CompressedImage, Image, ImageMessage};
pub use inspect::{inspect, BagInfo, TopicSummary};
pub use livox::{LivoxCustomMsg, LivoxPoint};
pub use mcap_write::BagWriter;
pub use point_cloud2::{PointCloud2, PointField};
pub use point_formats::{LidarDriver, PointFormat, TimeReference};
pub use reads::Decoded;
pub use tf_tree::{DisconnectedFrames, TfBuffer, TfError};

use crate::error::{Location, ReadError};
use mcap_read::{Bytes, McapBag};
use ros1_read::Ros1Bag;
use sqlite::SqliteBag;
use std::collections::{BTreeSet, VecDeque};
use std::path::{Path, PathBuf};

/// A topic of a bag.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct TopicInfo {
    /// Topic name (`/odom`).
    pub name: String,
    /// Message type as stored (`nav_msgs/msg/Odometry`).
    pub type_name: String,
    /// Serialization format / MCAP message encoding (`cdr`; `ros1` for ROS 1 bags).
    pub serialization_format: String,
    /// Number of messages, when known.
    pub message_count: Option<u64>,
}

/// Which storage a bag uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StorageKind {
    /// An MCAP file.
    Mcap,
    /// A rosbag2 sqlite3 database.
    Sqlite3,
    /// A ROS 1 bag (format 2.0).
    Ros1,
}

impl std::fmt::Display for StorageKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StorageKind::Mcap => "mcap",
            StorageKind::Sqlite3 => "sqlite3",
            StorageKind::Ros1 => "ros1",
        })
    }
}

/// Which clock a [`TimeRange`] is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Clock {
    /// The `header.stamp` of the messages: what the typed reads return as stamps. Filtering on it
    /// needs the messages decoded, so every chunk holding the topic is read.
    Header,
    /// The log (receive) time of the bag (MCAP `log_time`, sqlite `timestamp`, ROS 1 record
    /// `time`): lets whole MCAP or ROS 1 chunks outside the range be skipped. It can differ from header stamps by the transport
    /// latency, or completely (bags recorded with simulated time stamp messages with sim time
    /// but log them with wall-clock time).
    Log,
}

/// A time range `[start, end]` in seconds (inclusive) on a [`Clock`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimeRange {
    /// First time included (s); `-inf` for no lower bound.
    pub start: f64,
    /// Last time included (s); `+inf` for no upper bound.
    pub end: f64,
    /// The clock the bounds are on.
    pub clock: Clock,
}

impl TimeRange {
    /// The range `[start, end]` of header stamps ([`Clock::Header`]).
    pub fn new(start: f64, end: f64) -> Self {
        Self { start, end, clock: Clock::Header }
    }

    /// The range `[start, end]` of log times ([`Clock::Log`]).
    pub fn log(start: f64, end: f64) -> Self {
        Self { start, end, clock: Clock::Log }
    }

    fn check(self, path: &Path) -> Result<(), ReadError> {
        if self.start.is_nan() || self.end.is_nan() || self.start > self.end {
            return Err(ReadError::in_file(
                path,
                format!("time range [{}, {}]: expected start <= end, both numbers", self.start, self.end),
            ));
        }
        Ok(())
    }

    /// The range in nanoseconds (`start` rounded up, `end` down; resolution ~0.3 µs for epoch
    /// times, saturating at 0 and `u64::MAX`), checked: no NaN, `start ≤ end`.
    fn to_ns(self, path: &Path) -> Result<(u64, u64), ReadError> {
        self.check(path)?;
        // `as` saturates (negative → 0, too large → u64::MAX).
        let a = (self.start * 1e9).ceil().max(0.0) as u64;
        let b = (self.end * 1e9).floor().max(0.0) as u64;
        Ok((a, b))
    }

    /// The range in signed nanoseconds (header stamps may be negative), checked.
    fn to_signed_ns(self, path: &Path) -> Result<(i64, i64), ReadError> {
        self.check(path)?;
        Ok(((self.start * 1e9).ceil() as i64, (self.end * 1e9).floor() as i64))
    }
}

/// The log-time range (for [`Bag::messages`]) and header-stamp range (filtered after decoding)
/// of an optional range.
pub(crate) type SplitRange = (Option<TimeRange>, Option<(i64, i64)>);

/// Splits `range` by clock: a log range is passed to the storage, a header range returned in ns.
pub(crate) fn split_range(range: Option<TimeRange>, path: &Path) -> Result<SplitRange, ReadError> {
    match range {
        None => Ok((None, None)),
        Some(r) if r.clock == Clock::Log => Ok((Some(r), None)),
        Some(r) => Ok((None, Some(r.to_signed_ns(path)?))),
    }
}

impl From<(f64, f64)> for TimeRange {
    /// A header-stamp range.
    fn from((start, end): (f64, f64)) -> Self {
        Self::new(start, end)
    }
}

/// A serialized message as stored, before decoding.
#[derive(Clone, Debug)]
pub(crate) struct RawMessage {
    /// Index into the bag's topics.
    pub topic: usize,
    /// Log (receive) time, ns.
    pub log_time: u64,
    /// Publish time, ns (the log time for sqlite3 and ROS 1 bags).
    pub publish_time: u64,
    /// Serialized message (CDR with encapsulation header, or ROS 1 serialized).
    pub data: Vec<u8>,
}

/// A message of a bag, still serialized.
#[derive(Clone, Debug)]
pub struct BagMessage<'a> {
    /// Its topic.
    pub topic: &'a TopicInfo,
    /// 0-based index among the messages of this topic returned by this read.
    pub index: usize,
    /// Log (receive) time in ns since the epoch.
    pub log_time_ns: u64,
    /// Publish time in ns (equal to the log time for sqlite3 and ROS 1 bags).
    pub publish_time_ns: u64,
    /// The serialized message (CDR, with the 4-byte encapsulation header; ROS 1 serialized for
    /// topics whose `serialization_format` is `ros1`).
    pub data: Vec<u8>,
}

impl BagMessage<'_> {
    /// Log time in seconds.
    pub fn log_time(&self) -> f64 {
        self.log_time_ns as f64 * 1e-9
    }
}

enum Storage {
    Mcap(Box<McapBag>),
    Sqlite(Box<SqliteBag>),
    Ros1(Box<Ros1Bag>),
}

/// An opened recording (MCAP, sqlite3 or ROS 1 bag).
pub struct Bag {
    path: PathBuf,
    storage: Storage,
    /// Notes from opening (e.g. no MCAP summary: linear scan).
    notes: Vec<String>,
}

/// The magic of a ROS 1 bag.
const ROSBAG1_MAGIC: &[u8] = b"#ROSBAG V";
/// The magic of a SQLite 3 database.
const SQLITE_MAGIC: &[u8] = b"SQLite format 3\0";

/// Reads the storage file named by a rosbag2 directory's `metadata.yaml`.
fn storage_file_of_dir(dir: &Path) -> Result<PathBuf, ReadError> {
    #[derive(serde::Deserialize)]
    struct Metadata {
        rosbag2_bagfile_information: Info,
    }
    #[derive(serde::Deserialize)]
    struct Info {
        #[serde(default)]
        relative_file_paths: Vec<String>,
    }
    let meta = dir.join("metadata.yaml");
    if meta.is_file() {
        let text = crate::error::read_text(&meta)?;
        let parsed: Metadata = serde_yaml_ng::from_str(&text).map_err(|e| {
            ReadError::in_file(&meta, format!("expected rosbag2 metadata (rosbag2_bagfile_information): {e}"))
        })?;
        let files = parsed.rosbag2_bagfile_information.relative_file_paths;
        return match files.as_slice() {
            [one] => Ok(dir.join(one)),
            [] => Err(ReadError::in_file(&meta, "relative_file_paths is empty: expected one storage file")),
            many => Err(ReadError::in_file(
                &meta,
                format!("split bags are not supported yet: relative_file_paths lists {} files", many.len()),
            )),
        };
    }
    let entries = std::fs::read_dir(dir).map_err(|e| ReadError::io(dir, e))?;
    let mut found: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("mcap") | Some("db3")))
        .collect();
    found.sort();
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(ReadError::in_file(dir, "expected a rosbag2 directory: no metadata.yaml and no .mcap or .db3 file")),
        n => Err(ReadError::in_file(dir, format!("no metadata.yaml and {n} .mcap/.db3 files: open one of them"))),
    }
}

impl Bag {
    /// Opens an `.mcap` file, a `.db3` file, a ROS 1 `.bag` file or a rosbag2 directory. The
    /// MCAP file is memory-mapped; its summary (when present) is read, otherwise it is scanned
    /// once. A ROS 1 bag is read through a file handle; its index is read (or, without one, the
    /// file scanned once).
    pub fn open(path: impl AsRef<Path>) -> Result<Bag, ReadError> {
        let path = path.as_ref();
        let file = if path.is_dir() { storage_file_of_dir(path)? } else { path.to_path_buf() };
        let f = std::fs::File::open(&file).map_err(|e| ReadError::io(&file, e))?;
        let mut head = [0u8; 16];
        let n = {
            use std::io::Read;
            let mut g = &f;
            let mut n = 0;
            while n < head.len() {
                match g.read(&mut head[n..]) {
                    Ok(0) => break,
                    Ok(k) => n += k,
                    Err(e) => return Err(ReadError::io(&file, e)),
                }
            }
            n
        };
        let head = &head[..n];
        if head.starts_with(SQLITE_MAGIC) {
            let bag = SqliteBag::open(&file)?;
            return Ok(Bag { path: file, storage: Storage::Sqlite(Box::new(bag)), notes: Vec::new() });
        }
        if head.starts_with(ROSBAG1_MAGIC) {
            let bag = Ros1Bag::open(&file)?;
            let notes = bag.notes.clone();
            return Ok(Bag { path: file, storage: Storage::Ros1(Box::new(bag)), notes });
        }
        if !head.starts_with(mcap::MAGIC) {
            return Err(ReadError::at_byte(
                &file,
                0,
                format!(
                    "expected the MCAP magic 89 4D 43 41 50 30 0D 0A, \"SQLite format 3\" or \"#ROSBAG V2.0\", got {:02X?}",
                    &head[..head.len().min(8)]
                ),
            ));
        }
        // SAFETY: the file is opened read-only and mapped read-only; like every reader of a
        // memory map we rely on no other process truncating or rewriting the file while the bag is
        // open (recordings are immutable once written). All accesses are bounds-checked slices.
        let map = unsafe { memmap2::Mmap::map(&f) }.map_err(|e| ReadError::io(&file, e))?;
        let bag = McapBag::open(&file, Bytes::Mapped(map))?;
        let notes = bag.notes.clone();
        Ok(Bag { path: file, storage: Storage::Mcap(Box::new(bag)), notes })
    }

    /// Opens MCAP or ROS 1 bag bytes held in memory; `name` stands for the file in errors.
    pub fn from_bytes(bytes: Vec<u8>, name: impl AsRef<Path>) -> Result<Bag, ReadError> {
        let name = name.as_ref();
        if bytes.starts_with(ROSBAG1_MAGIC) {
            let bag = Ros1Bag::from_bytes(name, bytes)?;
            let notes = bag.notes.clone();
            return Ok(Bag { path: name.to_path_buf(), storage: Storage::Ros1(Box::new(bag)), notes });
        }
        if bytes.starts_with(SQLITE_MAGIC) {
            return Err(ReadError::in_file(name, "sqlite3 bags can only be read from a file: use Bag::open"));
        }
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(ReadError::at_byte(
                name,
                0,
                "expected the MCAP magic 89 4D 43 41 50 30 0D 0A or the ROS 1 bag magic \"#ROSBAG V2.0\"",
            ));
        }
        let bag = McapBag::open(name, Bytes::Owned(bytes))?;
        let notes = bag.notes.clone();
        Ok(Bag { path: name.to_path_buf(), storage: Storage::Mcap(Box::new(bag)), notes })
    }

    /// The storage file (for a directory bag, the `.mcap` / `.db3` inside it).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Which storage the bag uses.
    pub fn storage_kind(&self) -> StorageKind {
        match self.storage {
            Storage::Mcap(_) => StorageKind::Mcap,
            Storage::Sqlite(_) => StorageKind::Sqlite3,
            Storage::Ros1(_) => StorageKind::Ros1,
        }
    }

    /// Notes on how the bag is read (e.g. an MCAP file without summary, or a ROS 1 bag without
    /// index, is scanned linearly).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// The topics, in storage order.
    pub fn topics(&self) -> &[TopicInfo] {
        match &self.storage {
            Storage::Mcap(b) => &b.topics,
            Storage::Sqlite(b) => &b.topics,
            Storage::Ros1(b) => &b.topics,
        }
    }

    /// The topic called `name`.
    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics().iter().find(|t| t.name == name)
    }

    /// Total number of messages.
    pub fn message_count(&self) -> u64 {
        match &self.storage {
            Storage::Mcap(b) => b.message_count,
            Storage::Sqlite(b) => b.message_count,
            Storage::Ros1(b) => b.message_count,
        }
    }

    /// Log times (ns) of the first and last message, `None` for an empty bag.
    pub fn time_span_ns(&self) -> Option<(u64, u64)> {
        match &self.storage {
            Storage::Mcap(b) => b.time_span,
            Storage::Sqlite(b) => b.time_span,
            Storage::Ros1(b) => b.time_span,
        }
    }

    /// Index of topic `name`, or an error listing the topics that exist.
    fn topic_index(&self, name: &str) -> Result<usize, ReadError> {
        self.topics().iter().position(|t| t.name == name).ok_or_else(|| {
            let names: Vec<&str> = self.topics().iter().map(|t| t.name.as_str()).collect();
            ReadError::in_file(&self.path, format!("no topic {name}; the bag has: {}", names.join(", ")))
        })
    }

    /// The serialized messages of `topics` (all topics when empty) with log times in `range`
    /// (which must be on [`Clock::Log`]), in log-time order. For MCAP files with a summary and
    /// for ROS 1 bags only the chunks holding them are read.
    pub fn messages(&self, topics: &[&str], range: Option<TimeRange>) -> Result<Messages<'_>, ReadError> {
        let set: BTreeSet<usize> = if topics.is_empty() {
            (0..self.topics().len()).collect()
        } else {
            topics.iter().map(|t| self.topic_index(t)).collect::<Result<_, _>>()?
        };
        let (start, end) = match range {
            Some(r) if r.clock == Clock::Log => r.to_ns(&self.path)?,
            Some(_) => {
                return Err(self.file_error(
                    "raw messages are filtered on log time: use TimeRange::log (header stamps need decoding: use a typed read)",
                ))
            }
            None => (0, u64::MAX),
        };
        let batches = match &self.storage {
            Storage::Mcap(b) => b.batches(&set, start, end),
            Storage::Sqlite(b) => b.batches(&set, start, end),
            Storage::Ros1(b) => b.batches(&set, start, end),
        };
        Ok(Messages { bag: self, batches, buffer: VecDeque::new(), counts: vec![0; self.topics().len()], done: false })
    }

    /// An error at message `index` of `topic`.
    pub(crate) fn message_error(&self, topic: &str, index: usize, message: impl Into<String>) -> ReadError {
        ReadError::format(&self.path, Location::Message { topic: topic.to_string(), index }, message)
    }

    /// An error about the bag as a whole.
    pub(crate) fn file_error(&self, message: impl Into<String>) -> ReadError {
        ReadError::in_file(&self.path, message)
    }
}

/// Iterator over the serialized messages of a read (see [`Bag::messages`]).
pub struct Messages<'a> {
    bag: &'a Bag,
    batches: Box<dyn Iterator<Item = Result<Vec<RawMessage>, ReadError>> + 'a>,
    buffer: VecDeque<RawMessage>,
    counts: Vec<usize>,
    done: bool,
}

impl<'a> Iterator for Messages<'a> {
    type Item = Result<BagMessage<'a>, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(m) = self.buffer.pop_front() {
                let topic = self.bag.topics().get(m.topic)?;
                let count = self.counts.get_mut(m.topic)?;
                let index = *count;
                *count += 1;
                return Some(Ok(BagMessage {
                    topic,
                    index,
                    log_time_ns: m.log_time,
                    publish_time_ns: m.publish_time,
                    data: m.data,
                }));
            }
            if self.done {
                return None;
            }
            match self.batches.next() {
                None => {
                    self.done = true;
                    return None;
                }
                Some(Err(e)) => {
                    self.done = true;
                    return Some(Err(e));
                }
                Some(Ok(batch)) => self.buffer.extend(batch),
            }
        }
    }
}
