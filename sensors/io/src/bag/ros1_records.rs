//! The record layer of ROS 1 bags (format 2.0): record framing, header fields, the typed
//! records and chunk decompression.
//!
//! # Format
//!
//! A bag is the 13-byte magic `#ROSBAG V2.0\n` followed by records. Every record is
//!
//! ```text
//! header_len: u32 · header: header_len bytes · data_len: u32 · data: data_len bytes
//! ```
//!
//! (all integers little-endian). The header is a sequence of fields, each
//! `field_len: u32 · name · '=' · value` (`field_len` counts name, `=` and value); the field
//! `op` (one byte) gives the record's kind:
//!
//! | op | record | header fields | data |
//! |---|---|---|---|
//! | 0x03 | bag header | `index_pos: u64`, `conn_count: u32`, `chunk_count: u32` | padding (spaces) to 4096 bytes |
//! | 0x05 | chunk | `compression` (`none`, `bz2`, `lz4`), `size: u32` (uncompressed) | the (compressed) connection and message data records |
//! | 0x07 | connection | `conn: u32`, `topic` | a header-like field list: `topic`, `type`, `md5sum`, `message_definition` (optionally `callerid`, `latching`) |
//! | 0x02 | message data | `conn: u32`, `time` (u32 sec, u32 nsec) | the ROS 1 serialized message |
//! | 0x04 | index data | `ver: u32` (1), `conn: u32`, `count: u32` | `count` × (time: 8 bytes, offset in the chunk: u32) |
//! | 0x06 | chunk info | `ver: u32` (1), `chunk_pos: u64`, `start_time`, `end_time`, `count: u32` | `count` × (conn: u32, message count: u32) |
//!
//! The file is the bag header, then chunks each followed by index data records (one per
//! connection in the chunk), then, at `index_pos`, the index section: every connection record
//! once and one chunk info per chunk. A bag whose recording did not finish has `index_pos` 0
//! and no index section. `lz4` chunks are LZ4 frames (the `roslz4` library writes the standard
//! frame format), `bz2` chunks bzip2 streams.
//!
//! Nothing here panics on malformed input: every length is checked against what is left before
//! anything is allocated, and failures are messages for the reader to place in the file.

use std::io::Read;

/// The magic (and version line) of a ROS 1 bag of format 2.0.
pub(crate) const MAGIC_V2: &[u8; 13] = b"#ROSBAG V2.0\n";

/// Record kinds (`op` header field).
pub(crate) mod op {
    /// A message.
    pub const MESSAGE_DATA: u8 = 0x02;
    /// The bag header (first record).
    pub const BAG_HEADER: u8 = 0x03;
    /// Index of the messages of one connection in one chunk.
    pub const INDEX_DATA: u8 = 0x04;
    /// A chunk of connection and message records.
    pub const CHUNK: u8 = 0x05;
    /// Where a chunk is, its time range and message counts.
    pub const CHUNK_INFO: u8 = 0x06;
    /// A connection (topic, type, definition).
    pub const CONNECTION: u8 = 0x07;
}

/// The name of a record kind, for errors.
pub(crate) fn op_name(op: u8) -> &'static str {
    match op {
        op::MESSAGE_DATA => "message data",
        op::BAG_HEADER => "bag header",
        op::INDEX_DATA => "index data",
        op::CHUNK => "chunk",
        op::CHUNK_INFO => "chunk info",
        op::CONNECTION => "connection",
        _ => "unknown",
    }
}

/// Result of the record layer: the error is the message, placed in the file by the caller.
pub(crate) type RecordResult<T> = Result<T, String>;

/// The little-endian `u32` at `b[at..at + 4]`.
pub(crate) fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at.checked_add(4)?)?.try_into().ok()?))
}

/// The fields of a record header (or of a connection record's data), in order.
#[derive(Debug)]
pub(crate) struct Fields<'a> {
    pairs: Vec<(&'a [u8], &'a [u8])>,
}

impl<'a> Fields<'a> {
    /// Parses `field_len · name=value` fields filling `b` exactly.
    pub(crate) fn parse(b: &'a [u8]) -> RecordResult<Self> {
        let mut pairs = Vec::new();
        let mut pos = 0usize;
        while pos < b.len() {
            let Some(len) = u32_at(b, pos) else {
                return Err(format!(
                    "header field at header byte {pos}: expected a 4-byte length, {} bytes left",
                    b.len() - pos
                ));
            };
            let start = pos + 4;
            let field = start.checked_add(len as usize).and_then(|end| b.get(start..end)).ok_or_else(|| {
                format!("header field at header byte {pos}: length {len}, only {} bytes left", b.len() - start)
            })?;
            let eq = field.iter().position(|&c| c == b'=').ok_or_else(|| {
                format!(
                    "header field at header byte {pos} ({:?}): expected name=value",
                    String::from_utf8_lossy(&field[..field.len().min(32)])
                )
            })?;
            pairs.push((&field[..eq], &field[eq + 1..]));
            pos = start + len as usize;
        }
        Ok(Self { pairs })
    }

    /// The value of the first field called `name`.
    pub(crate) fn get(&self, name: &str) -> Option<&'a [u8]> {
        self.pairs.iter().find(|(n, _)| *n == name.as_bytes()).map(|(_, v)| *v)
    }

    fn require(&self, name: &str, what: &str) -> RecordResult<&'a [u8]> {
        self.get(name).ok_or_else(|| format!("{what} record: no `{name}` header field"))
    }

    fn fixed<const N: usize>(&self, name: &str, what: &str) -> RecordResult<[u8; N]> {
        let v = self.require(name, what)?;
        v.try_into().map_err(|_| format!("{what} record: field `{name}` has {} bytes, expected {N}", v.len()))
    }

    /// The `op` field.
    pub(crate) fn op(&self) -> RecordResult<u8> {
        let v = self.get("op").ok_or("record header without an `op` field")?;
        match v {
            [op] => Ok(*op),
            _ => Err(format!("record header: field `op` has {} bytes, expected 1", v.len())),
        }
    }

    /// A `u32` field.
    pub(crate) fn u32(&self, name: &str, what: &str) -> RecordResult<u32> {
        Ok(u32::from_le_bytes(self.fixed::<4>(name, what)?))
    }

    /// A `u64` field.
    pub(crate) fn u64(&self, name: &str, what: &str) -> RecordResult<u64> {
        Ok(u64::from_le_bytes(self.fixed::<8>(name, what)?))
    }

    /// A `time` field (u32 sec, u32 nsec) in ns since the epoch.
    pub(crate) fn time(&self, name: &str, what: &str) -> RecordResult<u64> {
        Ok(time_ns(self.fixed::<8>(name, what)?))
    }

    /// A text field (UTF-8; invalid bytes replaced).
    pub(crate) fn text(&self, name: &str, what: &str) -> RecordResult<String> {
        Ok(String::from_utf8_lossy(self.require(name, what)?).into_owned())
    }
}

/// A ROS 1 `time` (u32 sec, u32 nsec, little-endian) in ns.
pub(crate) fn time_ns(b: [u8; 8]) -> u64 {
    let sec = u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    let nsec = u64::from(u32::from_le_bytes([b[4], b[5], b[6], b[7]]));
    sec * 1_000_000_000 + nsec
}

/// One record inside a byte buffer (a decompressed chunk).
pub(crate) struct Record<'a> {
    /// Offset of the record in the buffer.
    pub offset: usize,
    /// Its header fields.
    pub header: Fields<'a>,
    /// Its `op`.
    pub op: u8,
    /// Its data.
    pub data: &'a [u8],
}

/// The records of a buffer, one after the other, until it ends.
pub(crate) struct Records<'a> {
    buf: &'a [u8],
    pos: usize,
    failed: bool,
}

impl<'a> Records<'a> {
    /// The records of `buf`.
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0, failed: false }
    }

    fn parse_next(&mut self) -> RecordResult<Record<'a>> {
        let at = self.pos;
        let left = self.buf.len() - at;
        let head_len = u32_at(self.buf, at)
            .ok_or_else(|| format!("record at byte {at}: expected a 4-byte header length, {left} bytes left"))?
            as usize;
        let head = (at + 4)
            .checked_add(head_len)
            .and_then(|e| self.buf.get(at + 4..e))
            .ok_or_else(|| format!("record at byte {at}: header of {head_len} bytes, {} left", left - 4))?;
        let data_at = at + 4 + head_len;
        let data_len = u32_at(self.buf, data_at)
            .ok_or_else(|| format!("record at byte {at}: expected a 4-byte data length after the header"))?
            as usize;
        let data = (data_at + 4).checked_add(data_len).and_then(|e| self.buf.get(data_at + 4..e)).ok_or_else(|| {
            format!("record at byte {at}: data of {data_len} bytes, {} left", self.buf.len() - data_at - 4)
        })?;
        let header = Fields::parse(head).map_err(|e| format!("record at byte {at}: {e}"))?;
        let op = header.op().map_err(|e| format!("record at byte {at}: {e}"))?;
        self.pos = data_at + 4 + data_len;
        Ok(Record { offset: at, header, op, data })
    }
}

impl<'a> Iterator for Records<'a> {
    type Item = RecordResult<Record<'a>>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.pos >= self.buf.len() {
            return None;
        }
        let r = self.parse_next();
        self.failed = r.is_err();
        Some(r)
    }
}

/// The bag header record.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BagHeader {
    /// Offset of the index section (0: none was written).
    pub index_pos: u64,
    /// Number of connections in the index.
    pub conn_count: u32,
    /// Number of chunks.
    pub chunk_count: u32,
}

impl BagHeader {
    /// From the header fields of an `op = 0x03` record.
    pub(crate) fn parse(h: &Fields<'_>) -> RecordResult<Self> {
        let what = "bag header";
        Ok(Self {
            index_pos: h.u64("index_pos", what)?,
            conn_count: h.u32("conn_count", what)?,
            chunk_count: h.u32("chunk_count", what)?,
        })
    }
}

/// A chunk's compression.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Compression {
    /// Stored as is.
    None,
    /// bzip2.
    Bz2,
    /// LZ4 frame.
    Lz4,
}

impl Compression {
    /// The name in the `compression` field.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Compression::None => "none",
            Compression::Bz2 => "bz2",
            Compression::Lz4 => "lz4",
        }
    }
}

/// A chunk record's header.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ChunkHeader {
    /// How the data is compressed.
    pub compression: Compression,
    /// Uncompressed size in bytes.
    pub size: u32,
}

impl ChunkHeader {
    /// From the header fields of an `op = 0x05` record.
    pub(crate) fn parse(h: &Fields<'_>) -> RecordResult<Self> {
        let what = "chunk";
        let compression = match h.require("compression", what)? {
            b"none" => Compression::None,
            b"bz2" => Compression::Bz2,
            b"lz4" => Compression::Lz4,
            other => {
                return Err(format!(
                    "chunk record: compression {:?}; expected none, bz2 or lz4",
                    String::from_utf8_lossy(other)
                ))
            }
        };
        Ok(Self { compression, size: h.u32("size", what)? })
    }
}

/// Largest uncompressed chunk accepted: 256 MiB, or 1000 times the compressed size (guards the
/// allocation against a corrupt `size`; ROS 1 recorders write chunks of about 768 KiB, larger
/// only around a single larger message).
fn chunk_limit(compressed: usize) -> usize {
    compressed.saturating_mul(1000).max(256 << 20)
}

/// Decompresses the data of a chunk to its `size` bytes.
pub(crate) fn decompress(header: ChunkHeader, data: Vec<u8>) -> RecordResult<Vec<u8>> {
    let size = header.size as usize;
    let name = header.compression.name();
    if header.compression == Compression::None {
        if data.len() != size {
            return Err(format!("uncompressed chunk of {} bytes, its `size` field says {size}", data.len()));
        }
        return Ok(data);
    }
    if size > chunk_limit(data.len()) {
        return Err(format!(
            "{name} chunk of {} bytes claims {size} bytes uncompressed: beyond the {} bytes accepted",
            data.len(),
            chunk_limit(data.len())
        ));
    }
    // Read at most size + 1 bytes, growing the buffer as the decoder produces them: a wrong
    // `size` costs what the stream really holds, and a longer stream is detected.
    let mut out = Vec::new();
    let limit = size as u64 + 1;
    let read = match header.compression {
        Compression::Bz2 => bzip2::read::BzDecoder::new(data.as_slice()).take(limit).read_to_end(&mut out),
        Compression::Lz4 => match lz4::Decoder::new(data.as_slice()) {
            Ok(d) => d.take(limit).read_to_end(&mut out),
            Err(e) => Err(e),
        },
        Compression::None => Ok(0),
    };
    if let Err(e) = read {
        return Err(format!("{name} chunk of {} bytes: cannot decompress ({e})", data.len()));
    }
    if out.len() != size {
        return Err(format!(
            "{name} chunk of {} bytes decompresses to {}{} bytes, its `size` field says {size}",
            data.len(),
            if out.len() > size { "more than " } else { "" },
            out.len().min(size)
        ));
    }
    Ok(out)
}

/// A connection: a topic with its message type.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Connection {
    /// Connection id (`conn`).
    pub id: u32,
    /// Topic name.
    pub topic: String,
    /// Message type (`pkg/Type`).
    pub type_name: String,
    /// MD5 of the message definition.
    pub md5sum: String,
}

impl Connection {
    /// From a connection record (`op = 0x07`): its header and data.
    pub(crate) fn parse(h: &Fields<'_>, data: &[u8]) -> RecordResult<Self> {
        let what = "connection";
        let id = h.u32("conn", what)?;
        let topic = h.text("topic", what)?;
        let d = Fields::parse(data).map_err(|e| format!("connection {id} ({topic}) data: {e}"))?;
        let what_data = format!("connection {id} ({topic}) data of the");
        Ok(Self { id, topic, type_name: d.text("type", &what_data)?, md5sum: d.text("md5sum", &what_data)? })
    }
}

/// A chunk info record: where a chunk is and which connections it holds.
#[derive(Clone, Debug)]
pub(crate) struct ChunkInfo {
    /// Offset of the chunk record in the file.
    pub chunk_pos: u64,
    /// Time of its earliest message (ns).
    pub start: u64,
    /// Time of its latest message (ns).
    pub end: u64,
    /// Message count per connection id.
    pub counts: Vec<(u32, u32)>,
}

impl ChunkInfo {
    /// From a chunk info record (`op = 0x06`): its header and data.
    pub(crate) fn parse(h: &Fields<'_>, data: &[u8]) -> RecordResult<Self> {
        let what = "chunk info";
        let ver = h.u32("ver", what)?;
        if ver != 1 {
            return Err(format!("chunk info record version {ver}; expected 1"));
        }
        let count = h.u32("count", what)? as usize;
        if count.checked_mul(8) != Some(data.len()) {
            return Err(format!(
                "chunk info record: {count} connections need {} data bytes, it has {}",
                8 * count,
                data.len()
            ));
        }
        let counts = (0..count)
            .map(|i| Some((u32_at(data, 8 * i)?, u32_at(data, 8 * i + 4)?)))
            .collect::<Option<Vec<_>>>()
            .ok_or("chunk info record: data shorter than its count")?;
        Ok(Self {
            chunk_pos: h.u64("chunk_pos", what)?,
            start: h.time("start_time", what)?,
            end: h.time("end_time", what)?,
            counts,
        })
    }
}

/// The header fields of a message data record (`op = 0x02`): connection id and time (ns).
pub(crate) fn message_data(h: &Fields<'_>) -> RecordResult<(u32, u64)> {
    let what = "message data";
    Ok((h.u32("conn", what)?, h.time("time", what)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(name: &str, value: &[u8]) -> Vec<u8> {
        let mut b = ((name.len() + 1 + value.len()) as u32).to_le_bytes().to_vec();
        b.extend_from_slice(name.as_bytes());
        b.push(b'=');
        b.extend_from_slice(value);
        b
    }

    #[test]
    fn fields_and_records() {
        let mut head = field("op", &[op::MESSAGE_DATA]);
        head.extend(field("conn", &3u32.to_le_bytes()));
        let mut t = 5u32.to_le_bytes().to_vec();
        t.extend_from_slice(&7u32.to_le_bytes());
        head.extend(field("time", &t));
        let mut rec = (head.len() as u32).to_le_bytes().to_vec();
        rec.extend(&head);
        rec.extend(2u32.to_le_bytes());
        rec.extend([9, 9]);
        let r: Vec<_> = Records::new(&rec).collect::<Result<_, _>>().unwrap();
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].op, op::MESSAGE_DATA);
        assert_eq!(message_data(&r[0].header).unwrap(), (3, 5_000_000_007));
        assert_eq!(r[0].data, &[9, 9]);
        // Cut anywhere, the buffer gives an error, not a panic.
        for cut in 1..rec.len() {
            assert!(Records::new(&rec[..cut]).any(|r| r.is_err()), "cut {cut}");
        }
    }

    #[test]
    fn decompression_checks_the_size() {
        let e = decompress(ChunkHeader { compression: Compression::None, size: 3 }, vec![1, 2]).unwrap_err();
        assert!(e.contains("size"), "{e}");
        let e = decompress(ChunkHeader { compression: Compression::Bz2, size: 3 }, vec![1, 2, 3]).unwrap_err();
        assert!(e.contains("cannot decompress"), "{e}");
        let e = decompress(ChunkHeader { compression: Compression::Lz4, size: u32::MAX }, vec![1]).unwrap_err();
        assert!(e.contains("beyond"), "{e}");
    }
}
