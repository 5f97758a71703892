//! Reading ROS 2 bags in the sqlite3 storage (`.db3`, the default before ROS 2 Iron) through
//! `rusqlite` (SQLite bundled, so nothing is needed on the system).
//!
//! # Format
//!
//! ```text
//! topics   (id INTEGER PRIMARY KEY, name TEXT, type TEXT, serialization_format TEXT, …)
//! messages (id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB)
//! ```
//!
//! `timestamp` is the receive (log) time in ns since the epoch; `data` one serialized message
//! (CDR for `serialization_format = cdr`). The file is opened read-only and `immutable` (no lock,
//! no journal), so bags on read-only media work. Messages are fetched in batches of 512 ordered
//! by `(timestamp, id)` with keyset pagination, filtered by topic and time in SQL.

use super::{RawMessage, TopicInfo};
use crate::error::ReadError;
use rusqlite::{Connection, OpenFlags};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Rows fetched per query.
const BATCH: i64 = 512;

/// An opened `.db3` file.
pub(crate) struct SqliteBag {
    path: PathBuf,
    conn: Connection,
    /// sqlite topic id of each topic (same order as `topics`).
    ids: Vec<i64>,
    /// Topics in id order, with counts.
    pub topics: Vec<TopicInfo>,
    /// First / last timestamp (ns).
    pub time_span: Option<(u64, u64)>,
    /// Number of messages.
    pub message_count: u64,
    /// File size in bytes.
    pub size: u64,
}

fn sql_err(path: &Path, what: &str, e: rusqlite::Error) -> ReadError {
    ReadError::in_file(path, format!("sqlite3: {what}: {e}"))
}

/// `file:` URI of `path` (percent-encoding everything but unreserved characters and `/`).
fn uri(path: &Path) -> String {
    let s = path.to_string_lossy();
    let mut out = String::from("file:");
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || b"/-_.~".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out.push_str("?mode=ro&immutable=1");
    out
}

fn to_ns(path: &Path, what: &str, t: i64) -> Result<u64, ReadError> {
    u64::try_from(t).map_err(|_| ReadError::in_file(path, format!("sqlite3: {what}: negative timestamp {t}")))
}

impl SqliteBag {
    /// Opens `path` read-only and reads the topics and per-topic counts.
    pub(crate) fn open(path: &Path) -> Result<Self, ReadError> {
        let size = std::fs::metadata(path).map_err(|e| ReadError::io(path, e))?.len();
        let flags = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_URI | OpenFlags::SQLITE_OPEN_NO_MUTEX;
        let conn = Connection::open_with_flags(uri(path), flags).map_err(|e| sql_err(path, "open", e))?;
        let mut stmt = conn
            .prepare("SELECT id, name, type, serialization_format FROM topics ORDER BY id")
            .map_err(|e| sql_err(path, "topics table (expected columns id, name, type, serialization_format)", e))?;
        let rows = stmt
            .query_map([], |r| {
                Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?, r.get::<_, String>(3)?))
            })
            .map_err(|e| sql_err(path, "topics table", e))?;
        let mut ids = Vec::new();
        let mut topics = Vec::new();
        for row in rows {
            let (id, name, type_name, fmt) = row.map_err(|e| sql_err(path, "topics table", e))?;
            ids.push(id);
            topics.push(TopicInfo { name, type_name, serialization_format: fmt, message_count: Some(0) });
        }
        drop(stmt);
        let mut stmt = conn
            .prepare("SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id")
            .map_err(|e| sql_err(path, "messages table (expected columns id, topic_id, timestamp, data)", e))?;
        let rows = stmt
            .query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?, r.get::<_, i64>(2)?, r.get::<_, i64>(3)?)))
            .map_err(|e| sql_err(path, "messages table", e))?;
        let mut span: Option<(u64, u64)> = None;
        let mut total = 0u64;
        for row in rows {
            let (tid, n, t0, t1) = row.map_err(|e| sql_err(path, "messages table", e))?;
            let n = u64::try_from(n).unwrap_or(0);
            let (t0, t1) = (to_ns(path, "messages.timestamp", t0)?, to_ns(path, "messages.timestamp", t1)?);
            match ids.iter().position(|&i| i == tid) {
                Some(k) => {
                    if let Some(t) = topics.get_mut(k) {
                        t.message_count = Some(n);
                    }
                }
                None => {
                    return Err(ReadError::in_file(
                        path,
                        format!("sqlite3: {n} messages have topic_id {tid}, which is not in the topics table"),
                    ))
                }
            }
            total += n;
            span = Some(match span {
                None => (t0, t1),
                Some((a, b)) => (a.min(t0), b.max(t1)),
            });
        }
        drop(stmt);
        Ok(Self { path: path.to_path_buf(), conn, ids, topics, time_span: span, message_count: total, size })
    }

    /// Batches of up to 512 messages of `topics` (indices into [`Self::topics`]) with timestamps
    /// in `[start, end]` ns, in `(timestamp, id)` order.
    pub(crate) fn batches<'a>(
        &'a self,
        topics: &BTreeSet<usize>,
        start: u64,
        end: u64,
    ) -> Box<dyn Iterator<Item = Result<Vec<RawMessage>, ReadError>> + 'a> {
        let sel: Vec<(i64, usize)> = topics.iter().filter_map(|&t| self.ids.get(t).map(|&id| (id, t))).collect();
        let clamp = |t: u64| i64::try_from(t).unwrap_or(i64::MAX);
        Box::new(SqliteBatches { bag: self, sel, start: clamp(start), end: clamp(end), after: None, done: false })
    }
}

struct SqliteBatches<'a> {
    bag: &'a SqliteBag,
    sel: Vec<(i64, usize)>,
    start: i64,
    end: i64,
    /// `(timestamp, id)` of the last row returned.
    after: Option<(i64, i64)>,
    done: bool,
}

impl SqliteBatches<'_> {
    fn fetch(&mut self) -> Result<Vec<RawMessage>, ReadError> {
        let path = &self.bag.path;
        let list: Vec<String> = self.sel.iter().map(|(id, _)| id.to_string()).collect();
        let sql = format!(
            "SELECT topic_id, timestamp, data, id FROM messages WHERE topic_id IN ({}) \
             AND timestamp >= ?1 AND timestamp <= ?2 AND (timestamp > ?3 OR (timestamp = ?3 AND id > ?4)) \
             ORDER BY timestamp, id LIMIT ?5",
            list.join(",")
        );
        let (t_after, id_after) = self.after.unwrap_or((i64::MIN, i64::MIN));
        let mut stmt = self.bag.conn.prepare_cached(&sql).map_err(|e| sql_err(path, "messages query", e))?;
        let rows = stmt
            .query_map(rusqlite::params![self.start, self.end, t_after, id_after, BATCH], |r| {
                Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?, r.get::<_, Vec<u8>>(2)?, r.get::<_, i64>(3)?))
            })
            .map_err(|e| sql_err(path, "messages query", e))?;
        let mut out = Vec::new();
        for row in rows {
            let (tid, ts, data, id) = row.map_err(|e| sql_err(path, "messages row", e))?;
            self.after = Some((ts, id));
            let log_time = to_ns(path, &format!("messages row id {id}"), ts)?;
            let Some(&(_, topic)) = self.sel.iter().find(|(i, _)| *i == tid) else { continue };
            out.push(RawMessage { topic, log_time, publish_time: log_time, data });
        }
        Ok(out)
    }
}

impl Iterator for SqliteBatches<'_> {
    type Item = Result<Vec<RawMessage>, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done || self.sel.is_empty() {
            return None;
        }
        match self.fetch() {
            Ok(v) if v.is_empty() => {
                self.done = true;
                None
            }
            Ok(v) => Some(Ok(v)),
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}
