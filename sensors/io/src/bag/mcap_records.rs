//! Length checks of MCAP record bodies before the `mcap` crate parses them.
//!
//! MCAP records carry strings (`u32` byte length + UTF-8), byte arrays (`u32` or `u64` length)
//! and maps (`u32` byte length of the entries). The `mcap` crate (0.26, through `binrw`)
//! reserves a string's *declared* length before reading it, so a corrupt or hostile file that
//! declares a 4 GiB string inside a 40-byte record makes it allocate 4 GiB. [`check_record`]
//! walks a record body by its layout (MCAP specification, "Records") and refuses any length
//! prefix that reaches past the end of the record; the readers in `mcap_read.rs` call it on
//! every record before handing it to `mcap::parse_record` or `mcap::Summary::read`.
//!
//! Layouts checked (fixed-size fields are only skipped):
//!
//! | opcode | record | variable-length fields |
//! |---|---|---|
//! | 0x01 | Header | profile, library |
//! | 0x03 | Schema | name, encoding, data (u32) |
//! | 0x04 | Channel | topic, message encoding, metadata (string map) |
//! | 0x06 | Chunk | compression, records (u64) |
//! | 0x07 | MessageIndex | records (u32 byte length) |
//! | 0x08 | ChunkIndex | message index offsets (map), compression |
//! | 0x09 | Attachment | name, media type, data (u64) |
//! | 0x0A | AttachmentIndex | name, media type |
//! | 0x0B | Statistics | channel message counts (map) |
//! | 0x0C | Metadata | name, metadata (string map) |
//! | 0x0D | MetadataIndex | name |
//!
//! Footer, Message, SummaryOffset, DataEnd and unknown opcodes have no length prefixes inside.

use mcap::records::op;

/// A length inside an MCAP record (or the summary section) that does not fit.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub(crate) enum RecordError {
    /// A fixed-size field runs past the end of the record.
    #[error("{record} record: field `{field}` needs {needed} bytes but only {remaining} remain in the record")]
    Truncated {
        /// The record's name.
        record: &'static str,
        /// The field.
        field: &'static str,
        /// The field's size.
        needed: usize,
        /// Bytes left in the record.
        remaining: usize,
    },
    /// A declared length reaches past the end of the record.
    #[error("{record} record: `{field}` declares {declared} bytes but only {remaining} remain in the record")]
    Overlong {
        /// The record's name.
        record: &'static str,
        /// The field.
        field: &'static str,
        /// The declared length.
        declared: u64,
        /// Bytes left in the record.
        remaining: usize,
    },
    /// A length prefix shorter than its size (cannot happen after the size check).
    #[error("{field}: short")]
    Short {
        /// The field.
        field: &'static str,
    },
    /// The Footer's `summary_start` is not inside the records.
    #[error("Footer: summary_start {summary_start} lies outside the file's records (footer at byte {footer_at})")]
    SummaryStartOutside {
        /// The Footer's `summary_start`.
        summary_start: u64,
        /// Byte offset of the Footer.
        footer_at: usize,
    },
    /// A summary record without its 8-byte length.
    #[error("summary record: expected an 8-byte record length")]
    NoRecordLength,
    /// A summary record whose length reaches past the Footer.
    #[error("summary record (opcode {opcode:#04x}): length {len} reaches past the footer at byte {footer_at}")]
    PastFooter {
        /// The record's opcode.
        opcode: u8,
        /// Its declared length.
        len: u64,
        /// Byte offset of the Footer.
        footer_at: usize,
    },
}

/// A cursor over one record body that checks every declared length against what remains.
struct Body<'a> {
    bytes: &'a [u8],
    pos: usize,
    record: &'static str,
}

impl<'a> Body<'a> {
    fn remaining(&self) -> usize {
        self.bytes.len().saturating_sub(self.pos)
    }

    /// Skips a fixed-size field of `n` bytes.
    fn fixed(&mut self, n: usize, field: &'static str) -> Result<(), RecordError> {
        if n > self.remaining() {
            return Err(RecordError::Truncated { record: self.record, field, needed: n, remaining: self.remaining() });
        }
        self.pos += n;
        Ok(())
    }

    fn read_u32(&mut self, field: &'static str) -> Result<u64, RecordError> {
        let at = self.pos;
        self.fixed(4, field)?;
        let b: [u8; 4] = self.bytes[at..at + 4].try_into().map_err(|_| RecordError::Short { field })?;
        Ok(u64::from(u32::from_le_bytes(b)))
    }

    fn read_u64(&mut self, field: &'static str) -> Result<u64, RecordError> {
        let at = self.pos;
        self.fixed(8, field)?;
        let b: [u8; 8] = self.bytes[at..at + 8].try_into().map_err(|_| RecordError::Short { field })?;
        Ok(u64::from_le_bytes(b))
    }

    /// Skips `len` declared bytes of the field `field`.
    fn declared(&mut self, len: u64, field: &'static str) -> Result<(), RecordError> {
        if len > self.remaining() as u64 {
            return Err(RecordError::Overlong {
                record: self.record,
                field,
                declared: len,
                remaining: self.remaining(),
            });
        }
        self.pos += len as usize;
        Ok(())
    }

    /// A string or byte array with a `u32` length.
    fn string(&mut self, field: &'static str) -> Result<(), RecordError> {
        let n = self.read_u32(field)?;
        self.declared(n, field)
    }

    /// A byte array with a `u64` length.
    fn bytes_u64(&mut self, field: &'static str) -> Result<(), RecordError> {
        let n = self.read_u64(field)?;
        self.declared(n, field)
    }

    /// A map or array of fixed-size entries with a `u32` byte length.
    fn fixed_map(&mut self, field: &'static str) -> Result<(), RecordError> {
        let n = self.read_u32(field)?;
        self.declared(n, field)
    }

    /// A map of strings to strings with a `u32` byte length; every key and value checked.
    fn string_map(&mut self, field: &'static str) -> Result<(), RecordError> {
        let n = self.read_u32(field)?;
        let start = self.pos;
        self.declared(n, field)?;
        let mut inner = Body { bytes: &self.bytes[start..self.pos], pos: 0, record: self.record };
        while inner.remaining() > 0 {
            inner.string(field)?;
            inner.string(field)?;
        }
        Ok(())
    }
}

/// Checks that every length prefix inside the body of a record with opcode `opcode` stays
/// within the body; the error names the record and field.
pub(crate) fn check_record(opcode: u8, body: &[u8]) -> Result<(), RecordError> {
    let b = &mut Body { bytes: body, pos: 0, record: "" };
    match opcode {
        op::HEADER => {
            b.record = "Header";
            b.string("profile")?;
            b.string("library")
        }
        op::SCHEMA => {
            b.record = "Schema";
            b.fixed(2, "id")?;
            b.string("name")?;
            b.string("encoding")?;
            b.string("data")
        }
        op::CHANNEL => {
            b.record = "Channel";
            b.fixed(4, "id, schema_id")?;
            b.string("topic")?;
            b.string("message_encoding")?;
            b.string_map("metadata")
        }
        op::CHUNK => {
            b.record = "Chunk";
            b.fixed(28, "message times, uncompressed size and CRC")?;
            b.string("compression")?;
            b.bytes_u64("records")
        }
        op::MESSAGE_INDEX => {
            b.record = "MessageIndex";
            b.fixed(2, "channel_id")?;
            b.fixed_map("records")
        }
        op::CHUNK_INDEX => {
            b.record = "ChunkIndex";
            b.fixed(32, "message times, chunk offset and length")?;
            b.fixed_map("message_index_offsets")?;
            b.fixed(8, "message_index_length")?;
            b.string("compression")?;
            b.fixed(16, "compressed and uncompressed size")
        }
        op::ATTACHMENT => {
            b.record = "Attachment";
            b.fixed(16, "log_time, create_time")?;
            b.string("name")?;
            b.string("media_type")?;
            b.bytes_u64("data")?;
            b.fixed(4, "crc")
        }
        op::ATTACHMENT_INDEX => {
            b.record = "AttachmentIndex";
            b.fixed(40, "offset, length, times, data size")?;
            b.string("name")?;
            b.string("media_type")
        }
        op::STATISTICS => {
            b.record = "Statistics";
            b.fixed(8 + 2 + 4 * 4 + 16, "counts and message times")?;
            b.fixed_map("channel_message_counts")
        }
        op::METADATA => {
            b.record = "Metadata";
            b.string("name")?;
            b.string_map("metadata")
        }
        op::METADATA_INDEX => {
            b.record = "MetadataIndex";
            b.fixed(16, "offset, length")?;
            b.string("name")
        }
        _ => Ok(()),
    }
}

/// Checks every record of the summary section of the MCAP file `d` (from the Footer's
/// `summary_start` to the Footer) with [`check_record`], so that `mcap::Summary::read` only
/// parses records whose lengths are consistent. Files without a footer or summary pass: the
/// caller then finds no summary and scans linearly. The error gives the byte offset.
pub(crate) fn check_summary_section(d: &[u8]) -> Result<(), (u64, RecordError)> {
    const MAGIC_LEN: usize = 8;
    const FOOTER_LEN: usize = 1 + 8 + 20;
    let Some(footer_at) = d.len().checked_sub(MAGIC_LEN + FOOTER_LEN) else { return Ok(()) };
    let footer = &d[footer_at..footer_at + FOOTER_LEN];
    if footer[0] != op::FOOTER {
        return Ok(());
    }
    let summary_start = u64::from_le_bytes(footer[9..17].try_into().unwrap_or([0; 8]));
    if summary_start == 0 {
        return Ok(());
    }
    let Some(mut pos) = usize::try_from(summary_start).ok().filter(|&s| s >= MAGIC_LEN && s <= footer_at) else {
        return Err((footer_at as u64, RecordError::SummaryStartOutside { summary_start, footer_at }));
    };
    while pos < footer_at {
        let opcode = d[pos];
        let Some(len) = d.get(pos + 1..pos + 9).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes) else {
            return Err((pos as u64, RecordError::NoRecordLength));
        };
        let end = usize::try_from(len).ok().and_then(|l| (pos + 9).checked_add(l)).filter(|&e| e <= footer_at);
        let Some(end) = end else {
            return Err((pos as u64, RecordError::PastFooter { opcode, len, footer_at }));
        };
        check_record(opcode, &d[pos + 9..end]).map_err(|e| (pos as u64, e))?;
        pos = end;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    #[test]
    fn well_formed_channel_passes_and_overlong_topic_is_refused() {
        let mut body = vec![1, 0, 1, 0];
        body.extend(string("/odom"));
        body.extend(string("cdr"));
        let mut map = string("k");
        map.extend(string("v"));
        body.extend((map.len() as u32).to_le_bytes());
        body.extend(map);
        assert_eq!(check_record(op::CHANNEL, &body), Ok(()));

        let mut bad = body.clone();
        bad[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        let e = check_record(op::CHANNEL, &bad).unwrap_err().to_string();
        assert!(e.contains("Channel record: `topic` declares 4294967295 bytes"), "{e}");

        // A metadata value whose length reaches past the map.
        let n = body.len();
        let mut bad = body.clone();
        bad[n - 5..n - 1].copy_from_slice(&1000u32.to_le_bytes());
        let e = check_record(op::CHANNEL, &bad).unwrap_err().to_string();
        assert!(e.contains("`metadata`"), "{e}");
    }

    #[test]
    fn truncated_fixed_fields_are_refused_and_unknown_opcodes_pass() {
        let e = check_record(op::CHUNK_INDEX, &[0; 10]).unwrap_err().to_string();
        assert!(e.starts_with("ChunkIndex record: field"), "{e}");
        assert_eq!(check_record(0x80, &[0xff; 3]), Ok(()));
        assert_eq!(check_record(op::MESSAGE, &[]), Ok(()));
    }
}
