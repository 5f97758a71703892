//! Reading ROS 1 bags (format 2.0, the format of every ROS 1 distribution; the records are
//! described in [`super::ros1_records`], the message serialization in [`super::ros1_decode`]).
//!
//! # Reading strategy
//!
//! The file is read through a file handle, never loaded whole. Opening reads the bag header,
//! then the index section at `index_pos` (connections and one chunk info per chunk: time range
//! and message counts per connection) and the header of every chunk record (compression and
//! size); topics, counts and times come from there, no chunk is decompressed. A read then
//! decompresses only the chunks whose time range overlaps the requested one and that hold a
//! requested connection, one at a time (chunks whose time ranges overlap as one group, their
//! messages merged by time), so its memory is one chunk group plus the messages it keeps.
//!
//! A bag without a usable index (`index_pos` 0 for a recording that did not finish, an index
//! past the end of a truncated file, a damaged index) is scanned once when opened: every chunk
//! is decompressed in turn to collect connections, counts and times; the bag's notes say so.
//! A scan that meets the end of the file inside a record fails, naming the record's offset.
//!
//! Log times are the record times of the messages (receive times of the recorder); ROS 1 has no
//! separate publish time, so it equals the log time. Several connections on one topic (several
//! publishers) are one topic of the bag.

use super::mcap_read::ChunkStats;
use super::ros1_records::{
    decompress, message_data, op, op_name, BagHeader, ChunkHeader, ChunkInfo, Connection, Fields, Records, MAGIC_V2,
};
use super::{RawMessage, TopicInfo};
use crate::error::ReadError;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where the bytes of a bag are.
pub(crate) enum Source {
    /// A file, opened anew by each read.
    File,
    /// Bytes held in memory (`Bag::from_bytes`).
    Memory(Arc<Vec<u8>>),
}

/// Shared in-memory bytes as a `Cursor` buffer.
struct Shared(Arc<Vec<u8>>);

impl AsRef<[u8]> for Shared {
    fn as_ref(&self) -> &[u8] {
        self.0.as_slice()
    }
}

/// A seekable byte source.
trait ReadSeek: Read + Seek {}
impl<T: Read + Seek> ReadSeek for T {}

/// One chunk as the bag sees it.
#[derive(Clone, Debug)]
struct ChunkEntry {
    /// Offset of the chunk record.
    pos: u64,
    /// Time range of its messages (ns).
    start: u64,
    end: u64,
    /// Connection ids with messages in it.
    conns: BTreeSet<u32>,
}

/// A record read from the file: offset, header bytes, data offset and length.
struct FileRecord {
    offset: u64,
    header: Vec<u8>,
    data_offset: u64,
    data_len: u32,
}

/// An opened ROS 1 bag.
pub(crate) struct Ros1Bag {
    path: PathBuf,
    source: Source,
    file_len: u64,
    /// Topic index of each connection id.
    conns: HashMap<u32, usize>,
    chunks: Vec<ChunkEntry>,
    /// Topics in order of first connection id.
    pub topics: Vec<TopicInfo>,
    /// Time of the first / last message (ns).
    pub time_span: Option<(u64, u64)>,
    /// Total message count.
    pub message_count: u64,
    /// Chunk count and compressions.
    pub chunk_stats: ChunkStats,
    /// Notes on how the bag was read.
    pub notes: Vec<String>,
    /// Whether topics and counts came from the index (nothing decompressed).
    pub from_index: bool,
}

/// The serialization format of every ROS 1 topic.
pub(crate) const ROS1_FORMAT: &str = "ros1";

impl Ros1Bag {
    /// Opens the file `path` (its first bytes were checked to be `#ROSBAG V`).
    pub(crate) fn open(path: &Path) -> Result<Self, ReadError> {
        let file_len = std::fs::metadata(path).map_err(|e| ReadError::io(path, e))?.len();
        Self::new(path, Source::File, file_len)
    }

    /// Opens bytes held in memory; `name` stands for the file in errors.
    pub(crate) fn from_bytes(name: &Path, bytes: Vec<u8>) -> Result<Self, ReadError> {
        let len = bytes.len() as u64;
        Self::new(name, Source::Memory(Arc::new(bytes)), len)
    }

    fn new(path: &Path, source: Source, file_len: u64) -> Result<Self, ReadError> {
        let mut bag = Ros1Bag {
            path: path.to_path_buf(),
            source,
            file_len,
            conns: HashMap::new(),
            chunks: Vec::new(),
            topics: Vec::new(),
            time_span: None,
            message_count: 0,
            chunk_stats: ChunkStats::default(),
            notes: Vec::new(),
            from_index: false,
        };
        let mut r = bag.reader()?;
        let mut magic = [0u8; 13];
        let n = read_up_to(&mut r, &mut magic).map_err(|e| ReadError::io(path, e))?;
        if magic[..n] != MAGIC_V2[..n] || n < MAGIC_V2.len() {
            let line: Vec<u8> = magic[..n].iter().copied().take_while(|&c| c != b'\n').collect();
            return Err(ReadError::at_byte(
                path,
                0,
                format!(
                    "expected the ROS bag magic \"#ROSBAG V2.0\\n\", got {:?}{}",
                    String::from_utf8_lossy(&line),
                    if line.starts_with(b"#ROSBAG V") { ": only format 2.0 is supported" } else { "" }
                ),
            ));
        }
        let at = MAGIC_V2.len() as u64;
        let head = bag.read_record(&mut r, at)?;
        let fields = Fields::parse(&head.header).map_err(|e| bag.at(at, format!("bag header record: {e}")))?;
        if fields.op().map_err(|e| bag.at(at, e))? != op::BAG_HEADER {
            return Err(bag.at(at, "expected the bag header record (op 0x03) after the magic"));
        }
        let header = BagHeader::parse(&fields).map_err(|e| bag.at(at, e))?;
        let first_record = head.data_offset + u64::from(head.data_len);
        if header.index_pos == 0 {
            bag.notes.push(
                "the bag has no index (index_pos 0: the recording did not finish): messages are found by a linear scan"
                    .to_string(),
            );
        } else if header.index_pos >= file_len || header.index_pos < first_record {
            bag.notes.push(format!(
                "the index position {} is outside the file's records ({first_record}..{file_len}; truncated?): \
                 messages are found by a linear scan",
                header.index_pos
            ));
        } else {
            match bag.read_index(&mut r, header) {
                Ok(()) => {
                    bag.from_index = true;
                    return Ok(bag);
                }
                Err(e) => {
                    bag.notes.push(format!("the index is unreadable ({e}): messages are found by a linear scan"));
                    bag.reset();
                }
            }
        }
        bag.scan(&mut r, first_record)?;
        Ok(bag)
    }

    /// A fresh reader over the bytes.
    fn reader(&self) -> Result<Box<dyn ReadSeek>, ReadError> {
        match &self.source {
            Source::File => {
                let f = std::fs::File::open(&self.path).map_err(|e| ReadError::io(&self.path, e))?;
                Ok(Box::new(std::io::BufReader::with_capacity(64 << 10, f)))
            }
            Source::Memory(b) => Ok(Box::new(std::io::Cursor::new(Shared(Arc::clone(b))))),
        }
    }

    fn at(&self, offset: u64, message: impl Into<String>) -> ReadError {
        ReadError::at_byte(&self.path, offset, message)
    }

    fn reset(&mut self) {
        self.conns.clear();
        self.chunks.clear();
        self.topics.clear();
        self.time_span = None;
        self.message_count = 0;
        self.chunk_stats = ChunkStats::default();
    }

    /// Reads the header of the record at `offset`, checking that the record fits in the file.
    fn read_record(&self, r: &mut dyn ReadSeek, offset: u64) -> Result<FileRecord, ReadError> {
        let io = |e: std::io::Error| ReadError::io(&self.path, e);
        let truncated = |what: &str, need: u64| {
            self.at(
                offset,
                format!(
                    "record: expected {what} of {need} bytes, the file ({} bytes) ends first \
                     (truncated or unfinished recording)",
                    self.file_len
                ),
            )
        };
        let left = self.file_len.saturating_sub(offset);
        if left < 4 {
            return Err(truncated("a header length", 4));
        }
        r.seek(SeekFrom::Start(offset)).map_err(io)?;
        let mut len = [0u8; 4];
        r.read_exact(&mut len).map_err(io)?;
        let head_len = u64::from(u32::from_le_bytes(len));
        if head_len + 8 > left {
            return Err(truncated("a header and data length", head_len + 4));
        }
        let mut header = vec![0u8; head_len as usize];
        r.read_exact(&mut header).map_err(io)?;
        r.read_exact(&mut len).map_err(io)?;
        let data_len = u32::from_le_bytes(len);
        let data_offset = offset + 8 + head_len;
        if data_offset + u64::from(data_len) > self.file_len {
            let what = Fields::parse(&header).ok().and_then(|f| f.op().ok()).map(op_name).unwrap_or("record");
            return Err(truncated(&format!("{what} data"), u64::from(data_len)));
        }
        Ok(FileRecord { offset, header, data_offset, data_len })
    }

    /// Reads the data of `rec` (the reader is positioned after its data length).
    fn read_data(&self, r: &mut dyn ReadSeek, rec: &FileRecord) -> Result<Vec<u8>, ReadError> {
        r.seek(SeekFrom::Start(rec.data_offset)).map_err(|e| ReadError::io(&self.path, e))?;
        let mut data = vec![0u8; rec.data_len as usize];
        r.read_exact(&mut data).map_err(|e| ReadError::io(&self.path, e))?;
        Ok(data)
    }

    /// Adds connection `c` (a topic, deduplicated by name).
    fn add_connection(&mut self, c: Connection) -> Result<(), String> {
        if let Some(&t) = self.conns.get(&c.id) {
            let old = self.topics.get(t).map(|t| (t.name.as_str(), t.type_name.as_str()));
            if old != Some((c.topic.as_str(), c.type_name.as_str())) {
                return Err(format!("connection {} declared twice with different topics or types", c.id));
            }
            return Ok(());
        }
        let t = match self.topics.iter().position(|t| t.name == c.topic) {
            Some(t) => {
                let known = self.topics.get(t).map(|t| t.type_name.as_str()).unwrap_or("");
                if known != c.type_name {
                    return Err(format!(
                        "topic {} has connections of two types, {known} and {} (connection {})",
                        c.topic, c.type_name, c.id
                    ));
                }
                t
            }
            None => {
                self.topics.push(TopicInfo {
                    name: c.topic.clone(),
                    type_name: c.type_name.clone(),
                    serialization_format: ROS1_FORMAT.to_string(),
                    message_count: Some(0),
                });
                self.topics.len() - 1
            }
        };
        self.conns.insert(c.id, t);
        Ok(())
    }

    /// Counts `n` messages of connection `conn` between `start` and `end`.
    fn count(&mut self, conn: u32, n: u64, start: u64, end: u64) -> Result<(), String> {
        let t = *self
            .conns
            .get(&conn)
            .ok_or_else(|| format!("messages of connection {conn}, which no connection record declares"))?;
        if let Some(tc) = self.topics.get_mut(t) {
            tc.message_count = Some(tc.message_count.unwrap_or(0) + n);
        }
        self.message_count += n;
        if n > 0 {
            self.time_span = Some(match self.time_span {
                None => (start, end),
                Some((a, b)) => (a.min(start), b.max(end)),
            });
        }
        Ok(())
    }

    /// Reads the index section: connections, chunk infos and each chunk's header.
    fn read_index(&mut self, r: &mut dyn ReadSeek, header: BagHeader) -> Result<(), String> {
        let mut pos = header.index_pos;
        let mut infos = Vec::new();
        let mut conns = 0u32;
        while pos < self.file_len {
            let rec = self.read_record(r, pos).map_err(|e| e.to_string())?;
            let fields = Fields::parse(&rec.header).map_err(|e| format!("byte {pos}: {e}"))?;
            let data = self.read_data(r, &rec).map_err(|e| e.to_string())?;
            match fields.op().map_err(|e| format!("byte {pos}: {e}"))? {
                op::CONNECTION => {
                    let c = Connection::parse(&fields, &data).map_err(|e| format!("byte {pos}: {e}"))?;
                    self.add_connection(c).map_err(|e| format!("byte {pos}: {e}"))?;
                    conns += 1;
                }
                op::CHUNK_INFO => infos.push(ChunkInfo::parse(&fields, &data).map_err(|e| format!("byte {pos}: {e}"))?),
                other => {
                    return Err(format!(
                        "byte {pos}: {} record (op {other:#04x}) in the index section; expected connections and chunk infos",
                        op_name(other)
                    ))
                }
            }
            pos = rec.data_offset + u64::from(rec.data_len);
        }
        if conns != header.conn_count || infos.len() as u64 != u64::from(header.chunk_count) {
            return Err(format!(
                "the bag header announces {} connections and {} chunks, the index has {conns} and {}",
                header.conn_count,
                header.chunk_count,
                infos.len()
            ));
        }
        for info in infos {
            let rec = self.read_record(r, info.chunk_pos).map_err(|e| e.to_string())?;
            let at = info.chunk_pos;
            let fields = Fields::parse(&rec.header).map_err(|e| format!("chunk at byte {at}: {e}"))?;
            if fields.op().map_err(|e| format!("byte {at}: {e}"))? != op::CHUNK {
                return Err(format!("a chunk info points to byte {at}, which is not a chunk record"));
            }
            let ch = ChunkHeader::parse(&fields).map_err(|e| format!("byte {at}: {e}"))?;
            self.chunk_stats.count += 1;
            *self.chunk_stats.compression.entry(ch.compression.name().to_string()).or_insert(0) += 1;
            for &(conn, n) in &info.counts {
                self.count(conn, u64::from(n), info.start, info.end)
                    .map_err(|e| format!("chunk info of byte {at}: {e}"))?;
            }
            self.chunks.push(ChunkEntry {
                pos: at,
                start: info.start,
                end: info.end,
                conns: info.counts.iter().filter(|c| c.1 > 0).map(|c| c.0).collect(),
            });
        }
        Ok(())
    }

    /// Reads and decompresses the chunk record at `pos`.
    fn read_chunk(&self, r: &mut dyn ReadSeek, pos: u64) -> Result<Vec<u8>, ReadError> {
        let rec = self.read_record(r, pos)?;
        self.chunk_of(r, &rec)
    }

    /// The decompressed data of the chunk record `rec`.
    fn chunk_of(&self, r: &mut dyn ReadSeek, rec: &FileRecord) -> Result<Vec<u8>, ReadError> {
        let pos = rec.offset;
        let fields = Fields::parse(&rec.header).map_err(|e| self.at(pos, format!("chunk record: {e}")))?;
        if fields.op().map_err(|e| self.at(pos, e))? != op::CHUNK {
            return Err(self.at(pos, "expected a chunk record"));
        }
        let header = ChunkHeader::parse(&fields).map_err(|e| self.at(pos, e))?;
        let data = self.read_data(r, rec)?;
        decompress(header, data).map_err(|e| self.at(pos, e))
    }

    /// Scans every record from `pos` to the end of the file.
    fn scan(&mut self, r: &mut dyn ReadSeek, mut pos: u64) -> Result<(), ReadError> {
        while pos < self.file_len {
            let rec = self.read_record(r, pos)?;
            let fields = Fields::parse(&rec.header).map_err(|e| self.at(pos, format!("record: {e}")))?;
            let kind = fields.op().map_err(|e| self.at(pos, e))?;
            match kind {
                op::CHUNK => {
                    let compression = ChunkHeader::parse(&fields).map_err(|e| self.at(pos, e))?.compression;
                    let buf = self.chunk_of(r, &rec)?;
                    self.chunk_stats.count += 1;
                    *self.chunk_stats.compression.entry(compression.name().to_string()).or_insert(0) += 1;
                    let mut entry = ChunkEntry { pos, start: u64::MAX, end: 0, conns: BTreeSet::new() };
                    let path = self.path.clone();
                    for inner in Records::new(&buf) {
                        let inner = inner.map_err(|e| ReadError::at_byte(&path, pos, format!("chunk: {e}")))?;
                        let fail = |e: String| {
                            ReadError::at_byte(&path, pos, format!("chunk: record at byte {}: {e}", inner.offset))
                        };
                        match inner.op {
                            op::CONNECTION => {
                                let c = Connection::parse(&inner.header, inner.data).map_err(fail)?;
                                self.add_connection(c).map_err(fail)?;
                            }
                            op::MESSAGE_DATA => {
                                let (conn, t) = message_data(&inner.header).map_err(fail)?;
                                self.count(conn, 1, t, t).map_err(fail)?;
                                entry.start = entry.start.min(t);
                                entry.end = entry.end.max(t);
                                entry.conns.insert(conn);
                            }
                            other => return Err(fail(format!("{} record (op {other:#04x}) inside a chunk", op_name(other)))),
                        }
                    }
                    if !entry.conns.is_empty() {
                        self.chunks.push(entry);
                    }
                }
                op::CONNECTION => {
                    let data = self.read_data(r, &rec)?;
                    let c = Connection::parse(&fields, &data).map_err(|e| self.at(pos, e))?;
                    if let Err(e) = self.add_connection(c) {
                        return Err(self.at(pos, e));
                    }
                }
                op::INDEX_DATA | op::CHUNK_INFO => {}
                other => {
                    return Err(self.at(
                        pos,
                        format!(
                            "{} record (op {other:#04x}) between the chunks; expected chunk, index data, connection or chunk info records",
                            op_name(other)
                        ),
                    ))
                }
            }
            pos = rec.data_offset + u64::from(rec.data_len);
        }
        Ok(())
    }

    /// The file size in bytes.
    pub(crate) fn size(&self) -> u64 {
        self.file_len
    }

    /// Batches of messages of `topics` (indices into [`Self::topics`]) with log times in
    /// `[start, end]` ns, in log-time order within each batch (one batch per chunk group).
    pub(crate) fn batches<'a>(
        &'a self,
        topics: &BTreeSet<usize>,
        start: u64,
        end: u64,
    ) -> Box<dyn Iterator<Item = Result<Vec<RawMessage>, ReadError>> + 'a> {
        let wanted: BTreeMap<u32, usize> =
            self.conns.iter().filter(|(_, t)| topics.contains(t)).map(|(c, t)| (*c, *t)).collect();
        let mut chunks: Vec<&'a ChunkEntry> = self
            .chunks
            .iter()
            .filter(|c| c.end >= start && c.start <= end && c.conns.iter().any(|k| wanted.contains_key(k)))
            .collect();
        chunks.sort_by_key(|c| (c.start, c.pos));
        Box::new(ChunkBatches { bag: self, reader: None, chunks: chunks.into_iter().peekable(), wanted, start, end })
    }

    /// The wanted messages of the chunk at `pos`.
    fn chunk_messages(
        &self,
        r: &mut dyn ReadSeek,
        pos: u64,
        wanted: &BTreeMap<u32, usize>,
        start: u64,
        end: u64,
    ) -> Result<Vec<RawMessage>, ReadError> {
        let buf = self.read_chunk(r, pos)?;
        let mut out = Vec::new();
        for rec in Records::new(&buf) {
            let rec = rec.map_err(|e| self.at(pos, format!("chunk: {e}")))?;
            let fail = |e: String| self.at(pos, format!("chunk: record at byte {}: {e}", rec.offset));
            match rec.op {
                op::MESSAGE_DATA => {
                    let (conn, t) = message_data(&rec.header).map_err(fail)?;
                    if t < start || t > end {
                        continue;
                    }
                    if let Some(&topic) = wanted.get(&conn) {
                        out.push(RawMessage { topic, log_time: t, publish_time: t, data: rec.data.to_vec() });
                    }
                }
                op::CONNECTION => {}
                other => return Err(fail(format!("{} record (op {other:#04x}) inside a chunk", op_name(other)))),
            }
        }
        out.sort_by_key(|m| m.log_time);
        Ok(out)
    }
}

/// Reads into `buf` until it is full or the source ends; the number of bytes read.
fn read_up_to(r: &mut dyn Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Indexed reading: one chunk per batch, or one group of chunks whose time ranges overlap.
struct ChunkBatches<'a> {
    bag: &'a Ros1Bag,
    reader: Option<Box<dyn ReadSeek>>,
    chunks: std::iter::Peekable<std::vec::IntoIter<&'a ChunkEntry>>,
    wanted: BTreeMap<u32, usize>,
    start: u64,
    end: u64,
}

impl Iterator for ChunkBatches<'_> {
    type Item = Result<Vec<RawMessage>, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        let group = super::chunk_groups::next_overlapping_group(&mut self.chunks, |c| (c.start, c.end))?;
        let reader = match &mut self.reader {
            Some(r) => r,
            None => match self.bag.reader() {
                Ok(r) => self.reader.insert(r),
                Err(e) => {
                    self.chunks = Vec::new().into_iter().peekable();
                    return Some(Err(e));
                }
            },
        };
        let mut out = Vec::new();
        for c in &group {
            match self.bag.chunk_messages(reader.as_mut(), c.pos, &self.wanted, self.start, self.end) {
                Ok(v) => out.extend(v),
                Err(e) => {
                    self.chunks = Vec::new().into_iter().peekable();
                    return Some(Err(e));
                }
            }
        }
        if group.len() > 1 {
            out.sort_by_key(|m| m.log_time);
        }
        Some(Ok(out))
    }
}
