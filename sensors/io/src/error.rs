//! The error every reader of `rigcal-io` returns: which file, where in it (line, byte
//! offset, message of a topic, or field) and what was expected.
//!
//! Readers never panic on bad input: a truncated file, a wrong magic number, a malformed CDR
//! message, a NaN where a number must be finite or a non-unit quaternion all end as a
//! [`ReadError`] whose message names the place and the expectation, e.g.
//!
//! ```text
//! data/lidar.tum:17: column 5 (qx): expected a finite number, got "nan"
//! bag.mcap: byte 1043: chunk record: expected 8 more bytes, the file ends
//! bag.mcap: /odom message 12 (nav_msgs/msg/Odometry): CDR: pose.covariance: expected 288 bytes, 40 left
//! ```

use std::fmt;
use std::path::{Path, PathBuf};

/// Where in a source a problem was found.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Location {
    /// The file as a whole (missing header, no data, …).
    File,
    /// A 1-based line of a text file.
    Line(usize),
    /// A 0-based byte offset of a binary file.
    Byte(u64),
    /// The `index`-th (0-based) message of a topic of a bag.
    Message {
        /// Topic name.
        topic: String,
        /// 0-based index of the message on that topic, in log-time order.
        index: usize,
    },
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::File => Ok(()),
            Location::Line(line) => write!(f, ":{line}"),
            Location::Byte(offset) => write!(f, ": byte {offset}"),
            Location::Message { topic, index } => write!(f, ": {topic} message {index}"),
        }
    }
}

/// A recording or file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// The content is not what the format expects.
    #[error("{}{location}: {message}", path.display())]
    Format {
        /// The file (or a name standing for the source, e.g. `<memory>`).
        path: PathBuf,
        /// Where in it.
        location: Location,
        /// What was found and what was expected.
        message: String,
    },
}

impl ReadError {
    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        ReadError::Io { path: path.as_ref().to_path_buf(), source }
    }

    /// A format error at `location` of `path`.
    pub fn format(path: impl AsRef<Path>, location: Location, message: impl Into<String>) -> Self {
        ReadError::Format { path: path.as_ref().to_path_buf(), location, message: message.into() }
    }

    /// A format error on 1-based `line` of `path`.
    pub fn at_line(path: impl AsRef<Path>, line: usize, message: impl Into<String>) -> Self {
        Self::format(path, Location::Line(line), message)
    }

    /// A format error at byte `offset` of `path`.
    pub fn at_byte(path: impl AsRef<Path>, offset: u64, message: impl Into<String>) -> Self {
        Self::format(path, Location::Byte(offset), message)
    }

    /// A format error about the file as a whole.
    pub fn in_file(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Self::format(path, Location::File, message)
    }

    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            ReadError::Io { path, .. } | ReadError::Format { path, .. } => path,
        }
    }
}

/// Reads a whole file, mapping the I/O error to [`ReadError::Io`] naming the file.
pub fn read_bytes(path: &Path) -> Result<Vec<u8>, ReadError> {
    std::fs::read(path).map_err(|e| ReadError::io(path, e))
}

/// Reads a whole UTF-8 text file; invalid UTF-8 is a [`ReadError::Format`] at the byte offset of
/// the first invalid byte.
pub fn read_text(path: &Path) -> Result<String, ReadError> {
    let bytes = read_bytes(path)?;
    String::from_utf8(bytes).map_err(|e| {
        let offset = e.utf8_error().valid_up_to() as u64;
        ReadError::at_byte(path, offset, "expected UTF-8 text")
    })
}
