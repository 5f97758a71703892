//! LZF (Marc Lehmann's liblzf format), as used by PCD `DATA binary_compressed`.
//!
//! A stream of runs, each starting with a control byte `c`:
//!
//! * `c < 32`: a literal run, the next `c + 1` bytes are copied to the output;
//! * `c ≥ 32`: a back reference, `len = c >> 5` (if `len == 7`, the next byte is added), then one
//!   byte `low`; `len + 2` bytes are copied from `((c & 31) << 8 | low) + 1` bytes back in the
//!   output (the copy may overlap the bytes it produces).
//!
//! The decoder here is written for untrusted input: every read is bounds-checked, the output
//! never grows past the size the caller expects, and errors carry the input offset. (The `lzf`
//! crate was not used: it is deprecated and allocates the full claimed output size up front.)
//! The compressor is a greedy single-probe hash matcher in the spirit of liblzf; its output
//! decodes with any LZF decoder (PCL's included).

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

/// A corrupt LZF stream.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct LzfError {
    /// Offset in the compressed input where the problem was found.
    pub offset: usize,
    /// What was wrong.
    pub message: String,
}

/// Largest output a single input byte can stand for (a 3-byte back reference yields 264 bytes).
pub(crate) const MAX_EXPANSION: usize = 88;

/// Decompresses `input`, which must yield exactly `expected` bytes.
///
/// The caller bounds `expected` (e.g. by `MAX_EXPANSION · input.len()`): it is the capacity
/// reserved for the output.
pub(crate) fn decompress(input: &[u8], expected: usize) -> Result<Vec<u8>, LzfError> {
    let err = |offset: usize, message: String| LzfError { offset, message };
    let mut out: Vec<u8> = Vec::with_capacity(expected.min(input.len().saturating_mul(MAX_EXPANSION)));
    let mut i = 0usize;
    while let Some(&ctrl) = input.get(i) {
        let run_start = i;
        i += 1;
        let ctrl = usize::from(ctrl);
        if ctrl < 32 {
            let len = ctrl + 1;
            let literal = input
                .get(i..i + len)
                .ok_or_else(|| err(run_start, format!("literal run of {len} bytes, only {} left", input.len() - i)))?;
            if out.len() + len > expected {
                return Err(err(run_start, format!("output exceeds the expected {expected} bytes")));
            }
            out.extend_from_slice(literal);
            i += len;
        } else {
            let mut len = ctrl >> 5;
            if len == 7 {
                let extra = *input.get(i).ok_or_else(|| err(run_start, "back reference cut short".into()))?;
                len += usize::from(extra);
                i += 1;
            }
            let low = *input.get(i).ok_or_else(|| err(run_start, "back reference cut short".into()))?;
            i += 1;
            let back = ((ctrl & 0x1f) << 8) + usize::from(low) + 1;
            let len = len + 2;
            if back > out.len() {
                return Err(err(
                    run_start,
                    format!("back reference {back} bytes back, only {} decoded so far", out.len()),
                ));
            }
            if out.len() + len > expected {
                return Err(err(run_start, format!("output exceeds the expected {expected} bytes")));
            }
            let start = out.len() - back;
            for k in start..start + len {
                let byte = out.get(k).copied().unwrap_or_default();
                out.push(byte);
            }
        }
    }
    if out.len() != expected {
        return Err(err(input.len(), format!("decompressed to {} bytes, expected {expected}", out.len())));
    }
    Ok(out)
}

/// Appends `literals` as literal runs of at most 32 bytes.
fn flush_literals(out: &mut Vec<u8>, literals: &[u8]) {
    for chunk in literals.chunks(32) {
        out.push((chunk.len() - 1) as u8);
        out.extend_from_slice(chunk);
    }
}

/// Compresses `input` to an LZF stream.
pub(crate) fn compress(input: &[u8]) -> Vec<u8> {
    const HASH_BITS: u32 = 14;
    const MAX_OFFSET: usize = 1 << 13;
    const MAX_LEN: usize = 264;
    let mut table = vec![usize::MAX; 1 << HASH_BITS];
    let mut out = Vec::with_capacity(input.len() + input.len() / 32 + 1);
    let mut literal_start = 0usize;
    let mut i = 0usize;
    while let Some(&[a, b, c]) = input.get(i..i + 3) {
        let head: &[u8] = &[a, b, c];
        let key = u32::from(a) << 16 | u32::from(b) << 8 | u32::from(c);
        let h = (key.wrapping_mul(2_654_435_761) >> (32 - HASH_BITS)) as usize;
        let candidate = table.get(h).copied().unwrap_or(usize::MAX);
        if let Some(slot) = table.get_mut(h) {
            *slot = i;
        }
        let usable = candidate < i && i - candidate <= MAX_OFFSET && input.get(candidate..candidate + 3) == Some(head);
        if !usable {
            i += 1;
            continue;
        }
        let max_len = (input.len() - i).min(MAX_LEN);
        let mut len = 3;
        while len < max_len && input.get(candidate + len) == input.get(i + len) {
            len += 1;
        }
        flush_literals(&mut out, input.get(literal_start..i).unwrap_or_default());
        let offset = i - candidate - 1;
        let field = len - 2;
        if field < 7 {
            out.push(((field << 5) | (offset >> 8)) as u8);
        } else {
            out.push(((7 << 5) | (offset >> 8)) as u8);
            out.push((field - 7) as u8);
        }
        out.push((offset & 0xff) as u8);
        i += len;
        literal_start = i;
    }
    flush_literals(&mut out, input.get(literal_start..).unwrap_or_default());
    out
}

#[cfg(test)]
#[allow(clippy::indexing_slicing, clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let mut data = Vec::new();
        let mut s = 12345u32;
        for k in 0..20000u32 {
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
            data.push(if k % 7 < 4 { (k % 13) as u8 } else { (s >> 24) as u8 });
        }
        data.extend(std::iter::repeat_n(9u8, 1000));
        for len in [0, 1, 2, 3, 4, 31, 32, 33, 300, data.len()] {
            let input = &data[..len];
            let c = compress(input);
            assert_eq!(decompress(&c, len).unwrap(), input, "len {len}");
        }
        assert!(compress(&data).len() < data.len());
    }

    #[test]
    fn corrupt() {
        assert!(decompress(&[5, 1, 2], 6).is_err()); // literal cut short
        assert!(decompress(&[0x20, 0x00], 3).is_err()); // reference before start
        assert!(decompress(&[0, 1], 2).is_err()); // too short output
        assert!(decompress(&[1, 1, 2], 1).is_err()); // too long output
        assert!(decompress(&[0, 7, 0xe0], 300).is_err()); // cut in a long reference
    }
}
