//! Reading MCAP files (the ROS 2 default storage since Iron) through the `mcap` crate.
//!
//! # Format
//!
//! An MCAP file is `magic · records · magic` with the 8-byte magic `89 4D 43 41 50 30 0D 0A`.
//! Every record is `opcode (u8) · length (u64 LE) · body`. The data section holds a Header
//! (profile `ros2`), Schema (ROS type name, e.g. `nav_msgs/msg/Odometry`), Channel (topic,
//! message encoding `cdr`) and Message records (channel id, sequence, log time and publish
//! time in ns since the epoch, payload), usually grouped into Chunk records (optionally zstd or
//! lz4 compressed, with a CRC of the uncompressed records), each followed by MessageIndex
//! records. The optional summary section at the end repeats schemas and channels and adds
//! Statistics (message counts per channel, start/end time) and one ChunkIndex per chunk (file
//! offset, time range, compression, offsets of its message indexes per channel); the Footer
//! points to it.
//!
//! # Reading strategy
//!
//! The file is memory-mapped. When the summary is present (with chunk indexes and channels),
//! reads use it: only chunks whose time range overlaps the requested range and whose message
//! indexes mention a requested channel are decompressed (CRC-checked), one at a time, and their
//! messages are yielded in log-time order; the file pages of each chunk are released
//! (`MADV_DONTNEED`) once it is decoded, so the resident memory of a read is one chunk group plus
//! the messages kept, whatever the file's size. Without a usable summary (a file whose writer did
//! not finish, or that was truncated) the whole file is scanned linearly; the bag's notes say so.
//! The scan copies the file into the reader's buffer piece by piece and releases the pages it has
//! copied every 16 MiB, so it too keeps a bounded part of the file resident.
//! Nothing here panics on malformed input: every failure is a [`ReadError`] naming the file and
//! the byte offset of the record (or chunk) concerned.

use super::mcap_records::{check_record, check_summary_section};
use super::{RawMessage, TopicInfo};
use crate::error::ReadError;
use mcap::records::ChunkIndex;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{McapError, Summary, MAGIC};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

/// The bytes of an MCAP file: memory-mapped or owned.
pub(crate) enum Bytes {
    /// A read-only memory map of the file.
    Mapped(memmap2::Mmap),
    /// Bytes held in memory (`Bag::from_bytes`).
    Owned(Vec<u8>),
}

impl Bytes {
    fn as_slice(&self) -> &[u8] {
        match self {
            Bytes::Mapped(m) => m,
            Bytes::Owned(v) => v,
        }
    }

    /// Tells the kernel that the file pages of `[offset, offset + len)` are no longer needed, so
    /// that reading a recording chunk after chunk keeps only the chunk at hand resident (without
    /// it, every page read stays in the process's resident set until the map is dropped, and the
    /// peak RSS grows to the bag's size). Owned bytes are left alone.
    fn release(&self, offset: u64, len: u64) {
        if let Bytes::Mapped(m) = self {
            let (Ok(offset), Ok(len)) = (usize::try_from(offset), usize::try_from(len)) else { return };
            if offset.checked_add(len).is_some_and(|end| end <= m.len()) {
                // SAFETY: the map is a read-only shared mapping of the file (`Mmap::map`).
                // MADV_DONTNEED drops its resident pages; a later access reads them again from
                // the file, so every slice of the map keeps seeing the same bytes. (The hazard
                // the `unsafe` guards against, discarding modified private pages, cannot occur.)
                // Failure only means the pages stay resident.
                let _ = unsafe { m.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, offset, len) };
            }
        }
    }
}

/// One MCAP channel as the bag sees it.
#[derive(Clone, Debug)]
struct ChannelInfo {
    /// Index of the channel's topic in [`McapBag::topics`].
    topic: usize,
}

/// Per-chunk facts for the inspect summary.
#[derive(Clone, Debug, Default)]
pub(crate) struct ChunkStats {
    /// Number of chunks.
    pub count: u64,
    /// Chunks per compression (`""` for none).
    pub compression: BTreeMap<String, u64>,
}

/// An opened MCAP file.
pub(crate) struct McapBag {
    path: PathBuf,
    data: Bytes,
    /// The summary, when it is usable for indexed reads.
    summary: Option<Summary>,
    channels: HashMap<u16, ChannelInfo>,
    /// Topics in order of first channel id.
    pub topics: Vec<TopicInfo>,
    /// Time of the first / last message (ns), `None` without messages.
    pub time_span: Option<(u64, u64)>,
    /// Total message count.
    pub message_count: u64,
    /// Chunk statistics.
    pub chunks: ChunkStats,
    /// Profile and library of the Header record.
    pub profile: Option<String>,
    /// Library of the Header record.
    pub library: Option<String>,
    /// Notes on how the file was read (e.g. no summary: linear scan).
    pub notes: Vec<String>,
    /// Whether counts and times come from the summary (no message decoded).
    pub from_summary: bool,
}

fn mcap_err(path: &Path, offset: u64, what: &str, e: McapError) -> ReadError {
    ReadError::at_byte(path, offset, format!("{what}: {e}"))
}

/// Largest record (or decompressed chunk) accepted: guards allocations against corrupt lengths.
fn record_limit(file_len: usize) -> usize {
    file_len.saturating_mul(100).max(64 << 20)
}

/// Reads the profile and library of the Header record that follows the magic, if well-formed.
fn read_header(d: &[u8]) -> (Option<String>, Option<String>) {
    let body = || -> Option<(String, String)> {
        let rest = d.get(MAGIC.len()..)?;
        if *rest.first()? != 0x01 {
            return None;
        }
        let len = u64::from_le_bytes(rest.get(1..9)?.try_into().ok()?) as usize;
        let body = rest.get(9..9usize.checked_add(len)?)?;
        let mut pos = 0usize;
        let mut string = || -> Option<String> {
            let n = u32::from_le_bytes(body.get(pos..pos + 4)?.try_into().ok()?) as usize;
            let s = body.get(pos + 4..(pos + 4).checked_add(n)?)?;
            pos += 4 + n;
            Some(String::from_utf8_lossy(s).into_owned())
        };
        Some((string()?, string()?))
    };
    match body() {
        Some((p, l)) => (Some(p), Some(l)),
        None => (None, None),
    }
}

/// Adds a channel's topic to `topics` (deduplicated by name) and returns its index.
fn topic_index(topics: &mut Vec<TopicInfo>, topic: &str, type_name: &str, encoding: &str) -> usize {
    if let Some(i) = topics.iter().position(|t| t.name == topic) {
        return i;
    }
    topics.push(TopicInfo {
        name: topic.to_string(),
        type_name: type_name.to_string(),
        serialization_format: encoding.to_string(),
        message_count: Some(0),
    });
    topics.len() - 1
}

impl McapBag {
    /// Opens MCAP bytes (`data` starts with the MCAP magic; the caller checked it).
    pub(crate) fn open(path: &Path, data: Bytes) -> Result<Self, ReadError> {
        let d = data.as_slice();
        if d.len() < MAGIC.len() || d.get(..MAGIC.len()) != Some(MAGIC) {
            return Err(ReadError::at_byte(path, 0, "expected the MCAP magic 89 4D 43 41 50 30 0D 0A"));
        }
        let (profile, library) = read_header(d);
        let mut bag = McapBag {
            path: path.to_path_buf(),
            data: Bytes::Owned(Vec::new()),
            summary: None,
            channels: HashMap::new(),
            topics: Vec::new(),
            time_span: None,
            message_count: 0,
            chunks: ChunkStats::default(),
            profile,
            library,
            notes: Vec::new(),
            from_summary: false,
        };
        // Lengths inside the summary records are checked first: `mcap` would reserve them.
        let summary = match check_summary_section(d) {
            Ok(()) => Some(std::panic::catch_unwind(|| Summary::read(d))),
            Err((at, e)) => {
                bag.notes
                    .push(format!("the summary is unreadable (byte {at}: {e}): messages are found by a linear scan"));
                None
            }
        };
        match summary {
            None => {}
            Some(Ok(Ok(Some(s)))) => {
                let has_messages = s.stats.as_ref().is_none_or(|st| st.message_count > 0);
                let usable = !s.channels.is_empty() && !s.chunk_indexes.is_empty() || !has_messages;
                if usable {
                    bag.adopt_summary(s);
                } else {
                    bag.notes.push(
                        "the summary has no chunk indexes or channels: messages are found by a linear scan".to_string(),
                    );
                }
            }
            Some(Ok(Ok(None))) => {
                bag.notes.push("the file has no summary section: messages are found by a linear scan".to_string())
            }
            Some(Ok(Err(e))) => {
                bag.notes.push(format!("the summary is unreadable ({e}): messages are found by a linear scan"))
            }
            Some(Err(_)) => {
                bag.notes.push("the summary is unreadable: messages are found by a linear scan".to_string())
            }
        }
        bag.data = data;
        if bag.summary.is_none() {
            bag.scan_all()?;
        }
        Ok(bag)
    }

    /// Takes topics, counts and times from a usable summary.
    fn adopt_summary(&mut self, s: Summary) {
        let mut ids: Vec<u16> = s.channels.keys().copied().collect();
        ids.sort_unstable();
        let counts = s.stats.as_ref().map(|st| &st.channel_message_counts);
        for id in ids {
            let Some(ch) = s.channels.get(&id) else { continue };
            let type_name = ch.schema.as_ref().map(|sc| sc.name.as_str()).unwrap_or("");
            let t = topic_index(&mut self.topics, &ch.topic, type_name, &ch.message_encoding);
            let n = counts.and_then(|c| c.get(&id).copied());
            if let Some(tc) = self.topics.get_mut(t) {
                tc.message_count = match (tc.message_count, n) {
                    (Some(a), Some(b)) => Some(a + b),
                    _ => None,
                };
            }
            self.channels.insert(id, ChannelInfo { topic: t });
        }
        for ci in &s.chunk_indexes {
            self.chunks.count += 1;
            *self.chunks.compression.entry(ci.compression.clone()).or_insert(0) += 1;
        }
        match &s.stats {
            Some(st) => {
                self.message_count = st.message_count;
                if st.message_count > 0 {
                    self.time_span = Some((st.message_start_time, st.message_end_time));
                }
                self.from_summary = true;
            }
            None => {
                // Without statistics: times from the chunk indexes, counts unknown.
                let start = s.chunk_indexes.iter().map(|c| c.message_start_time).min();
                let end = s.chunk_indexes.iter().map(|c| c.message_end_time).max();
                if let (Some(a), Some(b)) = (start, end) {
                    self.time_span = Some((a, b));
                }
                for t in &mut self.topics {
                    t.message_count = None;
                }
                self.notes.push("the summary has no statistics: message counts are unknown".to_string());
            }
        }
        self.summary = Some(s);
    }

    /// Linear scan of the whole file: channels, topics, counts and time span.
    fn scan_all(&mut self) -> Result<(), ReadError> {
        let mut scan = LinearScan::new(&self.data, &self.path);
        let mut span: Option<(u64, u64)> = None;
        let mut count = 0u64;
        while let Some(item) = scan.next_message()? {
            let ScannedMessage { channel_id, topic, type_name, encoding, log_time, .. } = item;
            let t = match self.channels.get(&channel_id) {
                Some(c) => c.topic,
                None => {
                    let t = topic_index(&mut self.topics, &topic, &type_name, &encoding);
                    self.channels.insert(channel_id, ChannelInfo { topic: t });
                    t
                }
            };
            if let Some(tc) = self.topics.get_mut(t) {
                tc.message_count = Some(tc.message_count.unwrap_or(0) + 1);
            }
            count += 1;
            span = Some(match span {
                None => (log_time, log_time),
                Some((a, b)) => (a.min(log_time), b.max(log_time)),
            });
        }
        self.chunks = std::mem::take(&mut scan.chunks);
        // Channels declared without messages still count as topics.
        for (id, topic, type_name, encoding) in scan.declared_channels() {
            if let std::collections::hash_map::Entry::Vacant(e) = self.channels.entry(id) {
                let t = topic_index(&mut self.topics, &topic, &type_name, &encoding);
                e.insert(ChannelInfo { topic: t });
            }
        }
        self.message_count = count;
        self.time_span = span;
        Ok(())
    }

    /// The total file size in bytes.
    pub(crate) fn size(&self) -> u64 {
        self.data.as_slice().len() as u64
    }

    /// Batches of messages of the topics `topics` (indices into [`Self::topics`]) with log times
    /// in `[start, end]` ns, in log-time order within each batch (one batch per chunk).
    pub(crate) fn batches<'a>(
        &'a self,
        topics: &BTreeSet<usize>,
        start: u64,
        end: u64,
    ) -> Box<dyn Iterator<Item = Result<Vec<RawMessage>, ReadError>> + 'a> {
        let wanted: BTreeMap<u16, usize> =
            self.channels.iter().filter(|(_, c)| topics.contains(&c.topic)).map(|(id, c)| (*id, c.topic)).collect();
        match &self.summary {
            Some(s) => {
                let mut chunks: Vec<&'a ChunkIndex> = s
                    .chunk_indexes
                    .iter()
                    .filter(|c| c.message_end_time >= start && c.message_start_time <= end)
                    .filter(|c| {
                        c.message_index_offsets.is_empty()
                            || c.message_index_offsets.keys().any(|k| wanted.contains_key(k))
                    })
                    .collect();
                chunks.sort_by_key(|c| (c.message_start_time, c.chunk_start_offset));
                Box::new(ChunkBatches { bag: self, chunks: chunks.into_iter().peekable(), wanted, start, end })
            }
            None => Box::new(LinearBatches {
                scan: LinearScan::new(&self.data, &self.path),
                wanted,
                start,
                end,
                done: false,
            }),
        }
    }

    /// [`Self::read_chunk_inner`], with a panic inside the `mcap` crate (none is known; this is
    /// a last line of defence against hostile files) turned into an error.
    fn read_chunk(
        &self,
        ci: &ChunkIndex,
        wanted: &BTreeMap<u16, usize>,
        start: u64,
        end: u64,
    ) -> Result<Vec<RawMessage>, ReadError> {
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.read_chunk_inner(ci, wanted, start, end)))
            .unwrap_or_else(|_| {
                Err(ReadError::at_byte(
                    &self.path,
                    ci.chunk_start_offset,
                    "chunk: malformed chunk (the MCAP decoder panicked)",
                ))
            })
    }

    /// Decodes one chunk and returns its messages of `wanted` channels within `[start, end]`,
    /// sorted by log time.
    fn read_chunk_inner(
        &self,
        ci: &ChunkIndex,
        wanted: &BTreeMap<u16, usize>,
        start: u64,
        end: u64,
    ) -> Result<Vec<RawMessage>, ReadError> {
        let d = self.data.as_slice();
        let off = ci.chunk_start_offset;
        let slice = off
            .checked_add(ci.chunk_length)
            .and_then(|e| usize::try_from(e).ok())
            .and_then(|e| d.get(usize::try_from(off).ok()?..e))
            .ok_or_else(|| {
                ReadError::at_byte(
                    &self.path,
                    off,
                    format!(
                        "chunk index: chunk of {} bytes at byte {off} lies outside the file ({} bytes)",
                        ci.chunk_length,
                        d.len()
                    ),
                )
            })?;
        let mut reader = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_skip_start_magic(true)
                .with_skip_end_magic(true)
                .with_validate_chunk_crcs(true)
                .with_record_length_limit(record_limit(d.len())),
        );
        let mut remaining = slice;
        let mut out = Vec::new();
        let what = format!(
            "chunk ({}, {} bytes)",
            if ci.compression.is_empty() { "uncompressed" } else { ci.compression.as_str() },
            ci.chunk_length
        );
        loop {
            let event = match reader.next_event() {
                None => break,
                Some(Err(e)) => return Err(mcap_err(&self.path, off, &what, e)),
                Some(Ok(ev)) => ev,
            };
            match event {
                LinearReadEvent::ReadRequest(n) => {
                    let n = n.max(1).min(remaining.len());
                    let (head, tail) = remaining.split_at(n);
                    reader.insert(n).copy_from_slice(head);
                    reader.notify_read(n);
                    remaining = tail;
                }
                LinearReadEvent::Record { opcode, data } => {
                    if opcode != mcap::records::op::MESSAGE {
                        continue;
                    }
                    let m = parse_message(data).ok_or_else(|| {
                        ReadError::at_byte(&self.path, off, format!("{what}: message record shorter than its header"))
                    })?;
                    if m.log_time < start || m.log_time > end {
                        continue;
                    }
                    if let Some(&topic) = wanted.get(&m.channel_id) {
                        out.push(RawMessage {
                            topic,
                            log_time: m.log_time,
                            publish_time: m.publish_time,
                            data: m.data.to_vec(),
                        });
                    }
                }
            }
        }
        out.sort_by_key(|m| m.log_time);
        Ok(out)
    }
}

/// A message record's header fields and payload.
struct MessageRecord<'a> {
    channel_id: u16,
    log_time: u64,
    publish_time: u64,
    data: &'a [u8],
}

/// Parses a Message record body: channel id (u16), sequence (u32), log time, publish time (u64).
fn parse_message(b: &[u8]) -> Option<MessageRecord<'_>> {
    let channel_id = u16::from_le_bytes(b.get(0..2)?.try_into().ok()?);
    let log_time = u64::from_le_bytes(b.get(6..14)?.try_into().ok()?);
    let publish_time = u64::from_le_bytes(b.get(14..22)?.try_into().ok()?);
    Some(MessageRecord { channel_id, log_time, publish_time, data: b.get(22..)? })
}

/// Indexed reading: one chunk per batch, or one group of chunks whose time ranges overlap
/// (their messages merged by log time).
struct ChunkBatches<'a> {
    bag: &'a McapBag,
    chunks: std::iter::Peekable<std::vec::IntoIter<&'a ChunkIndex>>,
    wanted: BTreeMap<u16, usize>,
    start: u64,
    end: u64,
}

impl Iterator for ChunkBatches<'_> {
    type Item = Result<Vec<RawMessage>, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        let group = super::chunk_groups::next_overlapping_group(&mut self.chunks, |c| {
            (c.message_start_time, c.message_end_time)
        })?;
        let mut out = Vec::new();
        for ci in group.iter() {
            let read = self.bag.read_chunk(ci, &self.wanted, self.start, self.end);
            self.bag.data.release(ci.chunk_start_offset, ci.chunk_length);
            match read {
                Ok(v) => out.extend(v),
                Err(e) => return Some(Err(e)),
            }
        }
        if group.len() > 1 {
            out.sort_by_key(|m| m.log_time);
        }
        Some(Ok(out))
    }
}

/// A message found by the linear scan.
struct ScannedMessage {
    channel_id: u16,
    topic: String,
    type_name: String,
    encoding: String,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

/// The linear scan releases the pages it has copied into the reader every this many bytes.
const RELEASE_EVERY_BYTES: usize = 16 << 20;

/// Linear scan over the whole file with the sans-io linear reader (chunk CRCs checked). Every
/// record is length-checked ([`check_record`]) before `mcap::parse_record` sees it; schemas and
/// channels are collected here and messages linked to them.
struct LinearScan<'a> {
    reader: LinearReader,
    bytes: &'a Bytes,
    data: &'a [u8],
    pos: usize,
    /// The file bytes before this offset have been copied into the reader and their pages
    /// released ([`Bytes::release`]), so a scan keeps O(1) of the file resident.
    released: usize,
    path: &'a Path,
    chunks: ChunkStats,
    /// Schema names by schema id.
    schemas: HashMap<u16, String>,
    /// Channels by id: topic, type name, message encoding.
    channels: BTreeMap<u16, (String, String, String)>,
    /// Set after the DataEnd record: what follows is the summary section.
    past_data_end: bool,
    failed: bool,
}

impl<'a> LinearScan<'a> {
    fn new(bytes: &'a Bytes, path: &'a Path) -> Self {
        let data = bytes.as_slice();
        let reader = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_validate_chunk_crcs(true)
                .with_emit_chunks(false)
                .with_record_length_limit(record_limit(data.len())),
        );
        let chunks = chunk_stats_linear(data);
        Self {
            reader,
            bytes,
            data,
            pos: 0,
            released: 0,
            path,
            chunks,
            schemas: HashMap::new(),
            channels: BTreeMap::new(),
            past_data_end: false,
            failed: false,
        }
    }

    fn declared_channels(&self) -> Vec<(u16, String, String, String)> {
        self.channels.iter().map(|(id, (t, ty, e))| (*id, t.clone(), ty.clone(), e.clone())).collect()
    }

    /// The next message; a panic inside the `mcap` crate (none is known) becomes an error.
    fn next_message(&mut self) -> Result<Option<ScannedMessage>, ReadError> {
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.next_message_inner())) {
            Ok(Err(e)) => {
                self.failed = true;
                Err(e)
            }
            Ok(r) => r,
            Err(_) => {
                self.failed = true;
                Err(ReadError::at_byte(
                    self.path,
                    self.pos as u64,
                    "linear scan: malformed record (the MCAP decoder panicked)",
                ))
            }
        }
    }

    fn next_message_inner(&mut self) -> Result<Option<ScannedMessage>, ReadError> {
        if self.failed {
            return Ok(None);
        }
        loop {
            let event = match self.reader.next_event() {
                None => return Ok(None),
                Some(Err(McapError::UnexpectedEof)) => {
                    return Err(ReadError::at_byte(
                        self.path,
                        self.pos as u64,
                        format!(
                            "linear scan: expected more bytes, the file ({} bytes) ends inside a record \
                             (truncated or unfinished recording)",
                            self.data.len()
                        ),
                    ))
                }
                Some(Err(e)) => return Err(scan_error(self.path, self.pos, e.to_string())),
                Some(Ok(ev)) => ev,
            };
            let (opcode, data) = match event {
                LinearReadEvent::ReadRequest(n) => {
                    let rest = self.data.get(self.pos..).unwrap_or(&[]);
                    let n = n.max(1).min(rest.len()).min(1 << 20);
                    let (head, _) = rest.split_at(n);
                    self.reader.insert(n).copy_from_slice(head);
                    self.reader.notify_read(n);
                    self.pos += n;
                    if self.pos - self.released >= RELEASE_EVERY_BYTES {
                        self.bytes.release(self.released as u64, (self.pos - self.released) as u64);
                        self.released = self.pos;
                    }
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            let (path, pos) = (self.path, self.pos);
            let fail = |message: String| scan_error(path, pos, message);
            // Summary records (after DataEnd) only repeat schemas and channels and are skipped;
            // a message there (a DataEnd misplaced inside the data) is an error, not lost data.
            if self.past_data_end {
                if opcode == mcap::records::op::MESSAGE {
                    return Err(fail("message record after the DataEnd record".into()));
                }
                continue;
            }
            match opcode {
                mcap::records::op::DATA_END => self.past_data_end = true,
                mcap::records::op::MESSAGE => {
                    let m = parse_message(data).ok_or_else(|| fail("message record shorter than its header".into()))?;
                    let Some((topic, type_name, encoding)) = self.channels.get(&m.channel_id).cloned() else {
                        return Err(fail(format!(
                            "message on channel {} before any Channel record declares it",
                            m.channel_id
                        )));
                    };
                    return Ok(Some(ScannedMessage {
                        channel_id: m.channel_id,
                        topic,
                        type_name,
                        encoding,
                        log_time: m.log_time,
                        publish_time: m.publish_time,
                        data: m.data.to_vec(),
                    }));
                }
                mcap::records::op::SCHEMA | mcap::records::op::CHANNEL => {
                    check_record(opcode, data).map_err(|e| fail(e.to_string()))?;
                    match mcap::parse_record(opcode, data).map_err(|e| fail(e.to_string()))? {
                        mcap::records::Record::Schema { header, .. } => {
                            if header.id == 0 {
                                return Err(fail("Schema record with the reserved id 0".into()));
                            }
                            self.schemas.insert(header.id, header.name);
                        }
                        mcap::records::Record::Channel(ch) => {
                            let type_name = match ch.schema_id {
                                0 => String::new(),
                                id => self.schemas.get(&id).cloned().ok_or_else(|| {
                                    fail(format!(
                                        "channel {} (`{}`) names schema {id}, which no Schema record declares before it",
                                        ch.id, ch.topic
                                    ))
                                })?,
                            };
                            let entry = (ch.topic, type_name, ch.message_encoding);
                            match self.channels.get(&ch.id) {
                                Some(old) if *old != entry => {
                                    return Err(fail(format!(
                                        "channel {} declared twice with different topics or types (`{}` and `{}`)",
                                        ch.id, old.0, entry.0
                                    )))
                                }
                                Some(_) => {}
                                None => {
                                    self.channels.insert(ch.id, entry);
                                }
                            }
                        }
                        _ => {}
                    }
                }
                _ => check_record(opcode, data).map_err(|e| fail(e.to_string()))?,
            }
        }
    }
}

/// An error of the linear scan at byte `pos`.
fn scan_error(path: &Path, pos: usize, message: String) -> ReadError {
    ReadError::at_byte(path, pos as u64, format!("linear scan: {message} (within the {pos} bytes read so far)"))
}

/// Counts chunk records (and their compression) by walking the top-level records; stops
/// quietly at the first malformed record (the message scan reports errors).
fn chunk_stats_linear(d: &[u8]) -> ChunkStats {
    let mut stats = ChunkStats::default();
    let mut pos = MAGIC.len();
    while let Some(&op) = d.get(pos) {
        let Some(len) = d.get(pos + 1..pos + 9).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes) else {
            break;
        };
        let Some(body_end) = usize::try_from(len).ok().and_then(|l| (pos + 9).checked_add(l)) else { break };
        if body_end > d.len() {
            break;
        }
        if op == mcap::records::op::CHUNK {
            stats.count += 1;
            // Chunk body: start(8) end(8) uncompressed_size(8) crc(4) compression(string).
            let b = pos + 9 + 28;
            let name = d
                .get(b..b + 4)
                .and_then(|x| x.try_into().ok())
                .map(u32::from_le_bytes)
                .and_then(|n| d.get(b + 4..(b + 4).checked_add(n as usize)?))
                .map(|s| String::from_utf8_lossy(s).into_owned())
                .unwrap_or_default();
            *stats.compression.entry(name).or_insert(0) += 1;
        }
        if op == mcap::records::op::FOOTER {
            break;
        }
        pos = body_end;
    }
    stats
}

/// Linear reading: batches of up to 256 messages.
struct LinearBatches<'a> {
    scan: LinearScan<'a>,
    wanted: BTreeMap<u16, usize>,
    start: u64,
    end: u64,
    done: bool,
}

impl Iterator for LinearBatches<'_> {
    type Item = Result<Vec<RawMessage>, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let mut out = Vec::new();
        while out.len() < 256 {
            match self.scan.next_message() {
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
                Ok(None) => {
                    self.done = true;
                    break;
                }
                Ok(Some(m)) => {
                    if m.log_time < self.start || m.log_time > self.end {
                        continue;
                    }
                    if let Some(&topic) = self.wanted.get(&m.channel_id) {
                        out.push(RawMessage {
                            topic,
                            log_time: m.log_time,
                            publish_time: m.publish_time,
                            data: m.data,
                        });
                    }
                }
            }
        }
        if out.is_empty() && self.done {
            return None;
        }
        Some(Ok(out))
    }
}
