//! Writing ROS 2 MCAP files: [`BagWriter`], a thin layer over `mcap::Writer` that registers one
//! schema (`ros2msg` encoding, named by the ROS type) and one channel (`cdr` encoding) per topic
//! and writes [`CdrMessage`]s at given log times. Used by the tests and the rig simulator.
//!
//! The files have the `ros2` profile, zstd-compressed chunks, message indexes, chunk indexes
//! and statistics by default (what `ros2 bag record -s mcap` writes), so the readers take the
//! indexed path. The schema data is left empty (the readers only use the type name; tools that
//! decode by schema text, such as Foxglove, need the message definitions instead).

use super::cdr::CdrMessage;
use crate::error::ReadError;
use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

/// Writes a ROS 2 MCAP file.
pub struct BagWriter<W: Write + Seek> {
    writer: mcap::Writer<W>,
    /// topic → (channel id, type name)
    channels: BTreeMap<String, (u16, String)>,
    sequence: u32,
    name: PathBuf,
}

fn werr(name: &Path, e: mcap::McapError) -> ReadError {
    ReadError::in_file(name, format!("writing MCAP: {e}"))
}

/// The default options: `ros2` profile, zstd chunks, all indexes and statistics.
pub fn default_options() -> mcap::WriteOptions {
    mcap::WriteOptions::new().profile("ros2").compression(Some(mcap::Compression::Zstd))
}

impl BagWriter<std::io::BufWriter<std::fs::File>> {
    /// Creates the file `path` with [`default_options`].
    pub fn create(path: impl AsRef<Path>) -> Result<Self, ReadError> {
        let path = path.as_ref();
        let f = std::fs::File::create(path).map_err(|e| ReadError::io(path, e))?;
        Self::with_options(std::io::BufWriter::new(f), default_options(), path)
    }
}

impl BagWriter<std::io::Cursor<Vec<u8>>> {
    /// A writer into memory with `options` (e.g. [`default_options`]).
    pub fn in_memory(options: mcap::WriteOptions) -> Result<Self, ReadError> {
        Self::with_options(std::io::Cursor::new(Vec::new()), options, Path::new("<memory>"))
    }

    /// Finishes the file and returns its bytes.
    pub fn into_bytes(self) -> Result<Vec<u8>, ReadError> {
        Ok(self.finish()?.into_inner())
    }
}

impl<W: Write + Seek> BagWriter<W> {
    /// A writer into `w` with `options`; `name` stands for the output in errors.
    pub fn with_options(w: W, options: mcap::WriteOptions, name: &Path) -> Result<Self, ReadError> {
        let writer = options.create(w).map_err(|e| werr(name, e))?;
        Ok(Self { writer, channels: BTreeMap::new(), sequence: 0, name: name.to_path_buf() })
    }

    /// Registers `topic` with ROS type `type_name` (`pkg/msg/Type`); a no-op when it exists
    /// with that type, an error when it exists with another.
    pub fn add_topic(&mut self, topic: &str, type_name: &str) -> Result<u16, ReadError> {
        if let Some((id, t)) = self.channels.get(topic) {
            if t == type_name {
                return Ok(*id);
            }
            return Err(ReadError::in_file(&self.name, format!("topic {topic} already has type {t}, not {type_name}")));
        }
        let schema = self.writer.add_schema(type_name, "ros2msg", &[]).map_err(|e| werr(&self.name, e))?;
        let id = self.writer.add_channel(schema, topic, "cdr", &BTreeMap::new()).map_err(|e| werr(&self.name, e))?;
        self.channels.insert(topic.to_string(), (id, type_name.to_string()));
        Ok(id)
    }

    /// Writes already-serialized `data` on `topic` (registered as `type_name` if new) at
    /// `log_time_ns` (also used as the publish time).
    pub fn write_raw(&mut self, topic: &str, type_name: &str, log_time_ns: u64, data: &[u8]) -> Result<(), ReadError> {
        let channel_id = self.add_topic(topic, type_name)?;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.writer.write_to_known_channel(&header, data).map_err(|e| werr(&self.name, e))
    }

    /// Serializes `msg` (little-endian CDR) and writes it on `topic` at `log_time_ns`.
    pub fn write<M: CdrMessage>(&mut self, topic: &str, log_time_ns: u64, msg: &M) -> Result<(), ReadError> {
        self.write_raw(topic, M::TYPE_NAME, log_time_ns, &msg.to_cdr(false))
    }

    /// Writes the summary and returns the underlying writer.
    pub fn finish(mut self) -> Result<W, ReadError> {
        self.writer.finish().map_err(|e| werr(&self.name, e))?;
        Ok(self.writer.into_inner())
    }
}
