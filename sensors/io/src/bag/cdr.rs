//! Decoding of ROS 2 CDR (OMG XCDR1 "plain CDR") message payloads, and of ROS 1 payloads
//! through the same reader in its ROS 1 mode ([`CdrReader::ros1`], layout in
//! [`super::ros1_decode`]).
//!
//! # Layout
//!
//! A serialized ROS 2 message starts with a 4-byte encapsulation header: `00 01` for
//! little-endian CDR (`CDR_LE`, what every ROS 2 middleware writes) or `00 00` for big-endian
//! (`CDR_BE`), followed by two option bytes (ignored). The body follows, with every primitive of
//! size `n` (1, 2, 4 or 8 bytes) aligned to a multiple of `n` counted from the first byte
//! *after* the header. Then:
//!
//! * `bool` is one byte (0 or 1), `char`/`byte`/`uint8` one byte;
//! * `string` is a `uint32` length that counts the terminating NUL, the UTF-8 bytes and the NUL;
//! * `sequence<T>` (unbounded or bounded) is a `uint32` element count followed by the elements;
//! * fixed arrays `T[N]` are the `N` elements with no count;
//! * nested messages are their fields in order, with no padding of their own beyond the
//!   alignment of each primitive.
//!
//! # Safety against hostile input
//!
//! [`CdrReader`] never panics and never allocates more than the input can hold: a sequence count
//! is checked against the bytes left (times the smallest element size) *before* any allocation,
//! strings must be valid UTF-8 and NUL-terminated, and every failure is a [`DecodeError`] naming
//! the field path (`pose.covariance`, `transforms[2].header.frame_id`, …) and what was expected.

use std::fmt;

/// A message could not be decoded or converted: the field path and what went wrong.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DecodeError {
    /// Dotted path of the field, e.g. `pose.covariance` or `fields[1].name`; empty for the whole
    /// message (encapsulation header).
    pub field: String,
    /// What was found and what was expected.
    pub message: String,
}

impl DecodeError {
    /// An error about `field`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self { field: field.into(), message: message.into() }
    }
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.field, self.message)
        }
    }
}

impl std::error::Error for DecodeError {}

/// Result of CDR decoding.
pub type DecodeResult<T> = Result<T, DecodeError>;

/// Encapsulation identifier of big-endian plain CDR.
pub const CDR_BE: [u8; 2] = [0x00, 0x00];
/// Encapsulation identifier of little-endian plain CDR.
pub const CDR_LE: [u8; 2] = [0x00, 0x01];

/// A cursor over the body of one CDR message.
///
/// Field names are given leaf by leaf; [`CdrReader::enter`] / [`CdrReader::leave`] maintain the
/// dotted prefix of nested structures so that errors name the full path.
#[derive(Debug)]
pub struct CdrReader<'a> {
    body: &'a [u8],
    pos: usize,
    big_endian: bool,
    /// ROS 1 serialization: no encapsulation header, no alignment, strings without NUL.
    ros1: bool,
    prefix: String,
}

/// A point in the field-path prefix to return to with [`CdrReader::leave`].
#[derive(Clone, Copy, Debug)]
pub struct PathMark(usize);

impl<'a> CdrReader<'a> {
    /// Reads the 4-byte encapsulation header of `bytes` and positions the cursor on the body.
    ///
    /// Accepts `CDR_LE` and `CDR_BE`; anything else (parameter lists, XCDR2, truncation) is an
    /// error.
    pub fn new(bytes: &'a [u8]) -> DecodeResult<Self> {
        let Some((header, body)) = bytes.split_first_chunk::<4>() else {
            return Err(DecodeError::new(
                "",
                format!("expected a 4-byte CDR encapsulation header, the message has {} bytes", bytes.len()),
            ));
        };
        let id = [header[0], header[1]];
        let big_endian = match id {
            CDR_LE => false,
            CDR_BE => true,
            other => {
                return Err(DecodeError::new(
                    "",
                    format!(
                        "unsupported CDR encapsulation {:02x} {:02x}: expected 00 01 (CDR_LE) or 00 00 (CDR_BE)",
                        other[0], other[1]
                    ),
                ))
            }
        };
        Ok(Self { body, pos: 0, big_endian, ros1: false, prefix: String::new() })
    }

    /// A reader of a ROS 1 serialized message (see [`super::ros1_decode`]): little-endian, no
    /// header, no alignment, strings as `uint32` length and bytes without NUL. The message
    /// types read the same fields in the same order; [`Self::is_ros1`] tells them where ROS 1
    /// differs (the `seq` of a Header, the unsigned `sec` of a stamp, upper-case field names of
    /// CameraInfo).
    pub fn ros1(bytes: &'a [u8]) -> Self {
        Self { body: bytes, pos: 0, big_endian: false, ros1: true, prefix: String::new() }
    }

    /// Whether this reads a ROS 1 serialized message.
    pub fn is_ros1(&self) -> bool {
        self.ros1
    }

    /// Whether the body is big-endian.
    pub fn is_big_endian(&self) -> bool {
        self.big_endian
    }

    /// Bytes of the body not yet read.
    pub fn remaining(&self) -> usize {
        self.body.len().saturating_sub(self.pos)
    }

    /// Current position in the body (bytes after the encapsulation header).
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Appends `.name` to the field-path prefix; returns the mark to [`leave`](Self::leave) it.
    pub fn enter(&mut self, name: &str) -> PathMark {
        let mark = PathMark(self.prefix.len());
        if !self.prefix.is_empty() && !name.starts_with('[') {
            self.prefix.push('.');
        }
        self.prefix.push_str(name);
        mark
    }

    /// Restores the field-path prefix to `mark`.
    pub fn leave(&mut self, mark: PathMark) {
        self.prefix.truncate(mark.0);
    }

    /// The full path of `leaf` under the current prefix.
    pub fn path(&self, leaf: &str) -> String {
        match (self.prefix.is_empty(), leaf.is_empty()) {
            (true, _) => leaf.to_string(),
            (false, true) => self.prefix.clone(),
            (false, false) if leaf.starts_with('[') => format!("{}{leaf}", self.prefix),
            (false, false) => format!("{}.{leaf}", self.prefix),
        }
    }

    /// An error about `leaf` under the current prefix.
    pub fn error(&self, leaf: &str, message: impl Into<String>) -> DecodeError {
        DecodeError::new(self.path(leaf), message)
    }

    fn align(&mut self, n: usize, leaf: &str) -> DecodeResult<()> {
        if self.ros1 {
            return Ok(());
        }
        let rem = self.pos % n;
        if rem != 0 {
            let pad = n - rem;
            if self.remaining() < pad {
                return Err(self.error(
                    leaf,
                    format!("expected {pad} padding bytes before a {n}-byte value, {} left", self.remaining()),
                ));
            }
            self.pos += pad;
        }
        Ok(())
    }

    /// Takes `n` raw bytes (no alignment).
    pub fn take(&mut self, n: usize, leaf: &str) -> DecodeResult<&'a [u8]> {
        let left = self.remaining();
        let end = self.pos.checked_add(n).filter(|&e| e <= self.body.len());
        match end.and_then(|e| self.body.get(self.pos..e)) {
            Some(s) => {
                self.pos += n;
                Ok(s)
            }
            None => Err(self.error(leaf, format!("expected {n} bytes, {left} left"))),
        }
    }

    fn fixed<const N: usize>(&mut self, leaf: &str) -> DecodeResult<[u8; N]> {
        self.align(N, leaf)?;
        let s = self.take(N, leaf)?;
        let mut out = [0u8; N];
        out.copy_from_slice(s);
        if self.big_endian {
            out.reverse();
        }
        Ok(out)
    }

    /// Reads a `uint8` / `byte` / `char`.
    pub fn u8(&mut self, leaf: &str) -> DecodeResult<u8> {
        Ok(self.fixed::<1>(leaf)?[0])
    }

    /// Reads an `int8`.
    pub fn i8(&mut self, leaf: &str) -> DecodeResult<i8> {
        Ok(i8::from_le_bytes(self.fixed::<1>(leaf)?))
    }

    /// Reads a `bool` (one byte, 0 or 1).
    pub fn bool(&mut self, leaf: &str) -> DecodeResult<bool> {
        match self.u8(leaf)? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(self.error(leaf, format!("expected a bool (0 or 1), got {v}"))),
        }
    }

    /// Reads a `uint16`.
    pub fn u16(&mut self, leaf: &str) -> DecodeResult<u16> {
        Ok(u16::from_le_bytes(self.fixed::<2>(leaf)?))
    }

    /// Reads an `int16`.
    pub fn i16(&mut self, leaf: &str) -> DecodeResult<i16> {
        Ok(i16::from_le_bytes(self.fixed::<2>(leaf)?))
    }

    /// Reads a `uint32`.
    pub fn u32(&mut self, leaf: &str) -> DecodeResult<u32> {
        Ok(u32::from_le_bytes(self.fixed::<4>(leaf)?))
    }

    /// Reads an `int32`.
    pub fn i32(&mut self, leaf: &str) -> DecodeResult<i32> {
        Ok(i32::from_le_bytes(self.fixed::<4>(leaf)?))
    }

    /// Reads a `uint64`.
    pub fn u64(&mut self, leaf: &str) -> DecodeResult<u64> {
        Ok(u64::from_le_bytes(self.fixed::<8>(leaf)?))
    }

    /// Reads an `int64`.
    pub fn i64(&mut self, leaf: &str) -> DecodeResult<i64> {
        Ok(i64::from_le_bytes(self.fixed::<8>(leaf)?))
    }

    /// Reads a `float32`.
    pub fn f32(&mut self, leaf: &str) -> DecodeResult<f32> {
        Ok(f32::from_le_bytes(self.fixed::<4>(leaf)?))
    }

    /// Reads a `float64`.
    pub fn f64(&mut self, leaf: &str) -> DecodeResult<f64> {
        Ok(f64::from_le_bytes(self.fixed::<8>(leaf)?))
    }

    /// Reads a fixed array `float64[N]`.
    pub fn f64_array<const N: usize>(&mut self, leaf: &str) -> DecodeResult<[f64; N]> {
        self.align(8, leaf)?;
        if self.remaining() < 8 * N {
            return Err(self.error(leaf, format!("expected {} bytes, {} left", 8 * N, self.remaining())));
        }
        let mut out = [0.0; N];
        for v in out.iter_mut() {
            *v = self.f64(leaf)?;
        }
        Ok(out)
    }

    /// Reads a sequence count and checks that `count * min_element_size` bytes are left, so that
    /// the caller can allocate `count` elements safely.
    pub fn seq_len(&mut self, leaf: &str, min_element_size: usize) -> DecodeResult<usize> {
        let n = self.u32(leaf)? as usize;
        let need = n.checked_mul(min_element_size.max(1));
        let left = self.remaining();
        match need {
            Some(need) if need <= left => Ok(n),
            _ => Err(self.error(
                leaf,
                format!(
                    "sequence of {n} elements needs at least {} bytes, {left} left",
                    n.saturating_mul(min_element_size.max(1))
                ),
            )),
        }
    }

    /// Reads a `string` (CDR: length with NUL, UTF-8 bytes, NUL; ROS 1: length, UTF-8 bytes).
    pub fn string(&mut self, leaf: &str) -> DecodeResult<String> {
        let n = self.u32(leaf)? as usize;
        if self.ros1 {
            let left = self.remaining();
            if n > left {
                return Err(self.error(leaf, format!("string of {n} bytes, {left} left")));
            }
            let bytes = self.take(n, leaf)?;
            return match std::str::from_utf8(bytes) {
                Ok(s) => Ok(s.to_string()),
                Err(e) => Err(self.error(leaf, format!("expected UTF-8, invalid byte at {}", e.valid_up_to()))),
            };
        }
        if n == 0 {
            return Err(self.error(leaf, "expected a string length of at least 1 (the NUL terminator), got 0"));
        }
        let left = self.remaining();
        if n > left {
            return Err(self.error(leaf, format!("string of {n} bytes, {left} left")));
        }
        let bytes = self.take(n, leaf)?;
        let (last, text) = match bytes.split_last() {
            Some(x) => x,
            None => return Err(self.error(leaf, "empty string")),
        };
        if *last != 0 {
            return Err(self.error(leaf, format!("expected the string to end with NUL, got byte {last:#04x}")));
        }
        match std::str::from_utf8(text) {
            Ok(s) => Ok(s.to_string()),
            Err(e) => Err(self.error(leaf, format!("expected UTF-8, invalid byte at {}", e.valid_up_to()))),
        }
    }

    /// Reads a `sequence<uint8>` as bytes.
    pub fn byte_seq(&mut self, leaf: &str) -> DecodeResult<Vec<u8>> {
        let n = self.seq_len(leaf, 1)?;
        Ok(self.take(n, leaf)?.to_vec())
    }

    /// Reads a `sequence<float64>`.
    pub fn f64_seq(&mut self, leaf: &str) -> DecodeResult<Vec<f64>> {
        let n = self.seq_len(leaf, 8)?;
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            out.push(self.f64(leaf)?);
        }
        Ok(out)
    }
}

/// A ROS 2 message type with a CDR encoding: decoded by [`CdrMessage::read`], encoded by
/// [`CdrMessage::write`].
pub trait CdrMessage: Sized {
    /// Full ROS 2 type name, `pkg/msg/Type`.
    const TYPE_NAME: &'static str;

    /// Reads the fields from `r` (the encapsulation header already consumed).
    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self>;

    /// Writes the fields to `w` (after the encapsulation header).
    fn write(&self, w: &mut super::cdr_write::CdrWriter);

    /// Decodes a whole serialized message (encapsulation header included).
    fn from_cdr(bytes: &[u8]) -> DecodeResult<Self> {
        let mut r = CdrReader::new(bytes)?;
        Self::read(&mut r)
    }

    /// Decodes a whole ROS 1 serialized message (see [`super::ros1_decode`]).
    fn from_ros1(bytes: &[u8]) -> DecodeResult<Self> {
        let mut r = CdrReader::ros1(bytes);
        Self::read(&mut r)
    }

    /// Encodes the message with its encapsulation header, little-endian unless `big_endian`.
    fn to_cdr(&self, big_endian: bool) -> Vec<u8> {
        let mut w = super::cdr_write::CdrWriter::new(big_endian);
        self.write(&mut w);
        w.finish()
    }
}

/// Reads a nested structure `name` with `f`, so that errors inside it carry `name.` in their path.
pub fn nested<T>(
    r: &mut CdrReader<'_>,
    name: &str,
    f: impl FnOnce(&mut CdrReader<'_>) -> DecodeResult<T>,
) -> DecodeResult<T> {
    let mark = r.enter(name);
    let out = f(r)?;
    r.leave(mark);
    Ok(out)
}

/// Reads a `sequence<T>` of nested structures named `name`, each at least `min_size` bytes, with
/// `f`; errors carry `name[i].` in their path.
pub fn nested_seq<T>(
    r: &mut CdrReader<'_>,
    name: &str,
    min_size: usize,
    mut f: impl FnMut(&mut CdrReader<'_>) -> DecodeResult<T>,
) -> DecodeResult<Vec<T>> {
    let n = r.seq_len(name, min_size)?;
    let mut out = Vec::with_capacity(n);
    let outer = r.enter(name);
    for i in 0..n {
        let mark = r.enter(&format!("[{i}]"));
        out.push(f(r)?);
        r.leave(mark);
    }
    r.leave(outer);
    Ok(out)
}

/// Normalizes a type name to `pkg/Type`: both `sensor_msgs/msg/Imu` and `sensor_msgs/Imu`
/// become `sensor_msgs/Imu`. ROS 1's `tf/tfMessage`, the same layout as `tf2_msgs/TFMessage`,
/// becomes `tf2_msgs/TFMessage`.
pub fn normalize_type_name(name: &str) -> String {
    let name = name.trim();
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        ["tf", "tfMessage"] | ["tf", "msg", "tfMessage"] => "tf2_msgs/TFMessage".to_string(),
        [pkg, "msg", ty] => format!("{pkg}/{ty}"),
        _ => name.to_string(),
    }
}

/// Whether two type names denote the same type (`pkg/msg/Type` == `pkg/Type`).
pub fn same_type(a: &str, b: &str) -> bool {
    normalize_type_name(a) == normalize_type_name(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_alignment() {
        // LE header, u8 then u32 (3 padding bytes) then f64 (aligned at 8).
        let mut b = vec![0, 1, 0, 0, 7, 0, 0, 0, 1, 0, 0, 0];
        b.extend_from_slice(&2.5f64.to_le_bytes());
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.u32("b").unwrap(), 1);
        assert_eq!(r.f64("c").unwrap(), 2.5);
        assert!(r.u8("d").is_err());
    }

    #[test]
    fn absurd_sequence_is_rejected() {
        let b = vec![0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff, 1, 2];
        let mut r = CdrReader::new(&b).unwrap();
        let m = r.enter("data");
        let e = r.byte_seq("").unwrap_err();
        r.leave(m);
        assert!(e.to_string().starts_with("data: sequence of 4294967295"), "{e}");
    }

    #[test]
    fn type_names() {
        assert!(same_type("sensor_msgs/msg/Imu", "sensor_msgs/Imu"));
        assert!(!same_type("sensor_msgs/msg/Imu", "sensor_msgs/Image"));
    }
}
