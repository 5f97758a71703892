//! Encoding of ROS 2 CDR (XCDR1 plain CDR) payloads: the inverse of [`super::cdr`].
//!
//! [`CdrWriter`] writes the 4-byte encapsulation header (`00 01` little-endian or `00 00`
//! big-endian, options `00 00`) and then aligns every primitive of size `n` to a multiple of `n`
//! counted from the end of that header, exactly as the ROS 2 middlewares do. Strings are written
//! with their NUL terminator counted in the length; sequences with a `uint32` count. It is used
//! by the tests and by the rig simulator to produce bags that the readers (and ROS 2 tools) read.

/// Builds one CDR message.
#[derive(Clone, Debug)]
pub struct CdrWriter {
    buf: Vec<u8>,
    big_endian: bool,
}

impl CdrWriter {
    /// A new message, little-endian (`CDR_LE`) unless `big_endian`.
    pub fn new(big_endian: bool) -> Self {
        let id = if big_endian { super::cdr::CDR_BE } else { super::cdr::CDR_LE };
        Self { buf: vec![id[0], id[1], 0, 0], big_endian }
    }

    /// Whether the body is big-endian.
    pub fn is_big_endian(&self) -> bool {
        self.big_endian
    }

    /// The encoded message (header included).
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let rem = pos % n;
        if rem != 0 {
            self.buf.resize(self.buf.len() + n - rem, 0);
        }
    }

    fn put<const N: usize>(&mut self, mut le: [u8; N]) {
        self.align(N);
        if self.big_endian {
            le.reverse();
        }
        self.buf.extend_from_slice(&le);
    }

    /// Writes a `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// Writes an `int8`.
    pub fn i8(&mut self, v: i8) {
        self.put(v.to_le_bytes());
    }

    /// Writes a `bool`.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// Writes a `uint16`.
    pub fn u16(&mut self, v: u16) {
        self.put(v.to_le_bytes());
    }

    /// Writes an `int16`.
    pub fn i16(&mut self, v: i16) {
        self.put(v.to_le_bytes());
    }

    /// Writes a `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.put(v.to_le_bytes());
    }

    /// Writes an `int32`.
    pub fn i32(&mut self, v: i32) {
        self.put(v.to_le_bytes());
    }

    /// Writes a `uint64`.
    pub fn u64(&mut self, v: u64) {
        self.put(v.to_le_bytes());
    }

    /// Writes an `int64`.
    pub fn i64(&mut self, v: i64) {
        self.put(v.to_le_bytes());
    }

    /// Writes a `float32`.
    pub fn f32(&mut self, v: f32) {
        self.put(v.to_le_bytes());
    }

    /// Writes a `float64`.
    pub fn f64(&mut self, v: f64) {
        self.put(v.to_le_bytes());
    }

    /// Writes a fixed array `float64[N]` (no count).
    pub fn f64_array(&mut self, v: &[f64]) {
        for x in v {
            self.f64(*x);
        }
    }

    /// Writes a sequence count. Panics-free: counts above `u32::MAX` are clamped (a message that
    /// large cannot be represented in CDR anyway).
    pub fn seq_len(&mut self, n: usize) {
        self.u32(u32::try_from(n).unwrap_or(u32::MAX));
    }

    /// Writes a `string` (length including NUL, bytes, NUL).
    pub fn string(&mut self, s: &str) {
        self.seq_len(s.len() + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// Writes a `sequence<uint8>`.
    pub fn byte_seq(&mut self, data: &[u8]) {
        self.seq_len(data.len());
        self.buf.extend_from_slice(data);
    }

    /// Writes a `sequence<float64>`.
    pub fn f64_seq(&mut self, data: &[f64]) {
        self.seq_len(data.len());
        self.f64_array(data);
    }

    /// Appends raw bytes (no alignment), e.g. to build deliberately malformed test messages.
    pub fn raw(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }
}

#[cfg(test)]
mod tests {
    use super::super::cdr::CdrReader;
    use super::*;

    #[test]
    fn round_trip_both_endians() {
        for be in [false, true] {
            let mut w = CdrWriter::new(be);
            w.u8(3);
            w.f64(-1.25);
            w.string("odom");
            w.u16(513);
            w.f64_seq(&[1.0, 2.0]);
            let bytes = w.finish();
            let mut r = CdrReader::new(&bytes).unwrap();
            assert_eq!(r.is_big_endian(), be);
            assert_eq!(r.u8("a").unwrap(), 3);
            assert_eq!(r.f64("b").unwrap(), -1.25);
            assert_eq!(r.string("c").unwrap(), "odom");
            assert_eq!(r.u16("d").unwrap(), 513);
            assert_eq!(r.f64_seq("e").unwrap(), vec![1.0, 2.0]);
            assert_eq!(r.remaining(), 0);
        }
    }
}
