//! Bounds-checked reading of binary point-cloud files: text header lines with their numbers and
//! byte offsets, and a cursor over the data that never reads past the end.

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

/// One header line.
pub(crate) struct HeaderLine<'a> {
    /// 1-based line number.
    pub number: usize,
    /// The line without its `\n` / `\r\n`, `None` when it is not UTF-8.
    pub text: Option<&'a str>,
    /// Byte offset just past the line end (where the next line or the data starts).
    pub end: usize,
}

/// The lines of `data` from its start, each ending at `\n` (the last one at the end of data).
pub(crate) fn header_lines(data: &[u8]) -> impl Iterator<Item = HeaderLine<'_>> {
    let mut offset = 0usize;
    let mut number = 0usize;
    std::iter::from_fn(move || {
        let rest = data.get(offset..)?;
        if rest.is_empty() {
            return None;
        }
        let (line, end) = match rest.iter().position(|&b| b == b'\n') {
            Some(n) => (rest.get(..n).unwrap_or_default(), offset + n + 1),
            None => (rest, data.len()),
        };
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        number += 1;
        let item = HeaderLine { number, text: std::str::from_utf8(line).ok(), end };
        offset = end;
        Some(item)
    })
}

/// A cursor over bytes that knows its absolute offset in the file.
pub(crate) struct Cursor<'a> {
    data: &'a [u8],
    pos: usize,
    base: usize,
}

impl<'a> Cursor<'a> {
    /// A cursor over `data`, which starts at byte `base` of the file.
    pub(crate) fn new(data: &'a [u8], base: usize) -> Self {
        Self { data, pos: 0, base }
    }

    /// Absolute offset of the next byte.
    pub(crate) fn offset(&self) -> usize {
        self.base + self.pos
    }

    /// Bytes left.
    pub(crate) fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }

    /// The next `n` bytes, `None` (and nothing consumed) when fewer are left.
    pub(crate) fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let bytes = self.data.get(self.pos..end)?;
        self.pos = end;
        Some(bytes)
    }
}
