//! A `ros2 bag info`-like summary of a bag: [`BagInfo`], printed by its `Display` and
//! serializable to JSON.
//!
//! For an MCAP file with a summary section everything comes from the summary (Statistics and
//! ChunkIndex records): no chunk is decompressed, no message decoded. Without a summary the
//! file is scanned once when it is opened. For ROS 1 bags they come from the index (connection
//! and chunk info records), or a scan when the bag has none. For sqlite3 bags the counts come
//! from SQL aggregates. Times are log (receive) times; the rate of a topic is its message count over
//! the bag's duration.

use super::point_formats::PointFormat;
use super::{Bag, Storage, StorageKind};
use crate::error::ReadError;
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

/// One topic of a [`BagInfo`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TopicSummary {
    /// Topic name.
    pub name: String,
    /// Message type as stored.
    pub type_name: String,
    /// Serialization format (`cdr`).
    pub serialization_format: String,
    /// Message count, when known.
    pub message_count: Option<u64>,
    /// Mean rate (count / bag duration) in Hz, when defined.
    pub rate_hz: Option<f64>,
    /// The LiDAR driver's point format, for a point topic whose layout is recognised.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point_format: Option<PointFormat>,
}

/// What `ros2 bag info` shows, and a little more.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct BagInfo {
    /// The storage file.
    pub path: String,
    /// `mcap`, `sqlite3` or `ros1`.
    pub storage: StorageKind,
    /// Size of the storage file in bytes.
    pub size_bytes: u64,
    /// Total message count.
    pub message_count: u64,
    /// First log time (ns since the epoch).
    pub start_ns: Option<u64>,
    /// Last log time (ns since the epoch).
    pub end_ns: Option<u64>,
    /// First log time in seconds.
    pub start_s: Option<f64>,
    /// Last log time in seconds.
    pub end_s: Option<f64>,
    /// First log time, ISO-8601 UTC.
    pub start_iso: Option<String>,
    /// Last log time, ISO-8601 UTC.
    pub end_iso: Option<String>,
    /// `end - start` in seconds (0 for an empty bag).
    pub duration_s: f64,
    /// The topics.
    pub topics: Vec<TopicSummary>,
    /// Number of MCAP or ROS 1 chunks (`None` for sqlite3).
    pub chunk_count: Option<u64>,
    /// Chunks per compression (`none` for uncompressed chunks).
    pub compression: BTreeMap<String, u64>,
    /// MCAP header profile (`ros2`).
    pub profile: Option<String>,
    /// MCAP header library (writer).
    pub library: Option<String>,
    /// Whether the counts came from the MCAP summary or the ROS 1 index without decoding
    /// messages.
    pub from_summary: bool,
    /// Notes on how the bag was read.
    pub notes: Vec<String>,
}

/// Opens `path` (as [`Bag::open`]) and summarizes it.
pub fn inspect(path: impl AsRef<Path>) -> Result<BagInfo, ReadError> {
    Ok(Bag::open(path)?.info())
}

/// `ns` since the epoch as ISO-8601 UTC with nanoseconds, e.g. `2024-05-03T12:59:24.111822142Z`.
pub fn iso8601(ns: u64) -> String {
    let secs = ns / 1_000_000_000;
    let frac = ns % 1_000_000_000;
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{frac:09}Z", rem / 3600, rem / 60 % 60, rem % 60)
}

fn human_size(b: u64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{b} B")
    } else {
        format!("{v:.1} {}", units[u])
    }
}

impl Bag {
    /// The summary of this bag (cheap: from the MCAP summary / SQL aggregates / the ROS 1 index
    /// / the scan done when opening, and the first message of each point topic).
    pub fn info(&self) -> BagInfo {
        let span = self.time_span_ns();
        let duration_s = span.map(|(a, b)| b.saturating_sub(a) as f64 * 1e-9).unwrap_or(0.0);
        let topics = self
            .topics()
            .iter()
            .map(|t| TopicSummary {
                name: t.name.clone(),
                type_name: t.type_name.clone(),
                serialization_format: t.serialization_format.clone(),
                message_count: t.message_count,
                rate_hz: t.message_count.filter(|_| duration_s > 0.0).map(|n| n as f64 / duration_s),
                // A message that does not decode shows no format here; reading the topic reports it.
                point_format: self.point_format(&t.name).ok().flatten(),
            })
            .collect();
        let (size_bytes, chunk_count, compression, profile, library, from_summary) = match &self.storage {
            Storage::Mcap(b) => {
                let comp = b
                    .chunks
                    .compression
                    .iter()
                    .map(|(k, v)| (if k.is_empty() { "none".to_string() } else { k.clone() }, *v))
                    .collect();
                (b.size(), Some(b.chunks.count), comp, b.profile.clone(), b.library.clone(), b.from_summary)
            }
            Storage::Sqlite(b) => (b.size, None, BTreeMap::new(), None, None, false),
            Storage::Ros1(b) => {
                (b.size(), Some(b.chunk_stats.count), b.chunk_stats.compression.clone(), None, None, b.from_index)
            }
        };
        BagInfo {
            path: self.path().display().to_string(),
            storage: self.storage_kind(),
            size_bytes,
            message_count: self.message_count(),
            start_ns: span.map(|s| s.0),
            end_ns: span.map(|s| s.1),
            start_s: span.map(|s| s.0 as f64 * 1e-9),
            end_s: span.map(|s| s.1 as f64 * 1e-9),
            start_iso: span.map(|s| iso8601(s.0)),
            end_iso: span.map(|s| iso8601(s.1)),
            duration_s,
            topics,
            chunk_count,
            compression,
            profile,
            library,
            from_summary,
            notes: self.notes().to_vec(),
        }
    }
}

impl fmt::Display for BagInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let pad = "                   ";
        writeln!(f, "Files:             {}", self.path)?;
        writeln!(f, "Bag size:          {} ({} bytes)", human_size(self.size_bytes), self.size_bytes)?;
        let mut storage = self.storage.to_string();
        if let Some(p) = &self.profile {
            storage.push_str(&format!(", profile {p}"));
        }
        if let Some(n) = self.chunk_count {
            let comp: Vec<String> = self.compression.iter().map(|(k, v)| format!("{k} x{v}")).collect();
            storage.push_str(&format!(", {n} chunks"));
            if !comp.is_empty() {
                storage.push_str(&format!(" ({})", comp.join(", ")));
            }
        }
        match (self.storage, self.from_summary) {
            (StorageKind::Mcap, true) => storage.push_str(", counts from the summary"),
            (StorageKind::Ros1, true) => storage.push_str(", counts from the index"),
            (StorageKind::Mcap | StorageKind::Ros1, false) => storage.push_str(", counts from a linear scan"),
            (StorageKind::Sqlite3, _) => {}
        }
        writeln!(f, "Storage id:        {storage}")?;
        writeln!(f, "Duration:          {:.9} s", self.duration_s)?;
        match (self.start_ns, &self.start_iso, self.end_ns, &self.end_iso) {
            (Some(a), Some(ai), Some(b), Some(bi)) => {
                writeln!(f, "Start:             {ai} ({}.{:09})", a / 1_000_000_000, a % 1_000_000_000)?;
                writeln!(f, "End:               {bi} ({}.{:09})", b / 1_000_000_000, b % 1_000_000_000)?;
            }
            _ => {
                writeln!(f, "Start:             -")?;
                writeln!(f, "End:               -")?;
            }
        }
        writeln!(f, "Messages:          {}", self.message_count)?;
        for (i, t) in self.topics.iter().enumerate() {
            let head = if i == 0 { "Topic information: " } else { pad };
            let count = t.message_count.map(|n| n.to_string()).unwrap_or_else(|| "?".to_string());
            let rate = t.rate_hz.map(|r| format!("{r:.2} Hz")).unwrap_or_else(|| "-".to_string());
            let points = t.point_format.as_ref().map(|p| format!(" | Points: {p}")).unwrap_or_default();
            writeln!(
                f,
                "{head}Topic: {} | Type: {} | Count: {count} | Serialization Format: {} | Rate: {rate}{points}",
                t.name, t.type_name, t.serialization_format
            )?;
        }
        if self.topics.is_empty() {
            writeln!(f, "Topic information: (none)")?;
        }
        for (i, n) in self.notes.iter().enumerate() {
            writeln!(f, "{}{n}", if i == 0 { "Notes:             " } else { pad })?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn iso() {
        assert_eq!(super::iso8601(0), "1970-01-01T00:00:00.000000000Z");
        assert_eq!(super::iso8601(1_714_741_164_111_822_142), "2024-05-03T12:59:24.111822142Z");
        assert_eq!(super::iso8601(951_782_400_000_000_000), "2000-02-29T00:00:00.000000000Z");
    }
}
