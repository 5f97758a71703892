//! PCD point clouds (Point Cloud Library format, v0.7, with v0.5/v0.6 header tolerance).
//!
//! Format accepted: a text header of `KEYWORD values…` lines (keywords case-insensitive; blank
//! lines and `#` comments skipped), ending with the `DATA` line, then the data:
//!
//! | keyword | values | required |
//! |---|---|---|
//! | `VERSION` | anything (`0.7`, `.5`, …) | no |
//! | `FIELDS` (`COLUMNS` in v0.5) | field names | yes |
//! | `SIZE` | bytes per value, one per field | yes |
//! | `TYPE` | `F` (SIZE 4, 8), `U` or `I` (SIZE 1, 2, 4, 8), one per field | yes |
//! | `COUNT` | values per field (≥ 1), one per field | no (all 1) |
//! | `WIDTH` | points per row | yes |
//! | `HEIGHT` | rows (1: unorganized) | no (1) |
//! | `VIEWPOINT` | `tx ty tz qw qx qy qz`, 7 finite numbers (checked, not applied) | no |
//! | `POINTS` | must equal `WIDTH · HEIGHT` | no (`WIDTH · HEIGHT`) |
//! | `DATA` | `ascii`, `binary` or `binary_compressed` | yes, last |
//!
//! Data:
//!
//! * `ascii`: one point per line, the values of all fields in order, whitespace separated
//!   (`nan` allowed); exactly `POINTS` non-blank lines. Values of `F 4` fields are rounded to
//!   f32, as a binary file would store them; integer fields are taken as written.
//! * `binary`: `POINTS` little-endian records of all fields (point-major); bytes after the last
//!   record are ignored.
//! * `binary_compressed`: `u32` compressed size, `u32` uncompressed size (little-endian), then an
//!   LZF stream that decompresses to the field-major layout (all values of field 1, then of
//!   field 2, …); the uncompressed size must be `POINTS · point size`.
//!
//! Fields: `x`, `y`, `z` (COUNT 1, any type) are required and become the positions; every other
//! field becomes a [`Channel`] with its name, a field of COUNT `k > 1` becomes channels
//! `name_0 … name_{k-1}`, and fields named `_` (PCL padding) are skipped. A 4-byte field named
//! `rgb` or `rgba` (PCL stores the packed `0xAARRGGBB` colour in a float's bytes) is read as the
//! `u32` of its bytes, as an f64 (an integer); split it with
//! [`unpack_rgb`](super::unpack_rgb). In ascii data such a value is taken as that integer when it
//! is one, else as the bits of the float written. At most [`MAX_VALUES_PER_POINT`] values per
//! point. The organized shape `WIDTH × HEIGHT` is kept.
//!
//! Errors name the header line, the data line (ascii) or the byte offset (binary) and what was
//! expected. Nothing is allocated from the header counts before the data is known to be long
//! enough for them.

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Vector3;

use super::input::{header_lines, Cursor};
use super::lzf;
use super::output::{output_fields, packed_rgb_type, OutputField};
use super::scalar::{Endian, Scalar};
use super::{Channel, PointCloud};
use crate::error::{read_bytes, ReadError};

/// Most values (sum of `COUNT`) per point that the reader accepts.
pub const MAX_VALUES_PER_POINT: usize = 65_536;

/// The `DATA` encoding of a PCD file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PcdEncoding {
    /// Text, one point per line.
    Ascii,
    /// Little-endian records, point-major.
    Binary,
    /// LZF-compressed, field-major.
    BinaryCompressed,
}

impl PcdEncoding {
    /// The `DATA` keyword value.
    pub fn name(self) -> &'static str {
        match self {
            PcdEncoding::Ascii => "ascii",
            PcdEncoding::Binary => "binary",
            PcdEncoding::BinaryCompressed => "binary_compressed",
        }
    }
}

/// One header field.
struct Field {
    name: String,
    scalar: Scalar,
    count: usize,
}

impl Field {
    fn bytes(&self) -> usize {
        self.scalar.size() * self.count
    }
}

/// Where a value goes.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Target {
    Position(usize),
    Channel(usize),
    Skip,
}

/// One value of a point: field `field`, element `element` of its COUNT.
struct Column {
    target: Target,
    scalar: Scalar,
    packed_rgb: bool,
    field: usize,
    element: usize,
    /// Offset in a point-major record.
    record_offset: usize,
    name: String,
}

/// The parsed header.
struct Header {
    fields: Vec<Field>,
    width: usize,
    height: usize,
    points: usize,
    encoding: PcdEncoding,
    /// Byte offset of the data.
    data_start: usize,
    /// Line number of the first data line.
    data_line: usize,
}

/// The values of a header line after its keyword, with the line number.
type Entry<'a> = Option<(usize, Vec<&'a str>)>;

fn parse_usize(source: &Path, line: usize, keyword: &str, token: &str, what: &str) -> Result<usize, ReadError> {
    token
        .parse::<usize>()
        .map_err(|_| ReadError::at_line(source, line, format!("{keyword}: expected {what}, got {}", shown(token))))
}

fn shown(token: &str) -> String {
    let cut: String = token.chars().take(40).collect();
    format!("{cut:?}")
}

fn single<'a>(source: &Path, line: usize, keyword: &str, values: &[&'a str]) -> Result<&'a str, ReadError> {
    match values {
        [v] => Ok(v),
        _ => Err(ReadError::at_line(source, line, format!("{keyword}: expected one value, got {}", values.len()))),
    }
}

fn parse_header(data: &[u8], source: &Path) -> Result<Header, ReadError> {
    let mut fields: Entry = None;
    let mut sizes: Entry = None;
    let mut types: Entry = None;
    let mut counts: Entry = None;
    let mut width: Option<(usize, usize)> = None;
    let mut height: Option<usize> = None;
    let mut points: Option<(usize, usize)> = None;
    for line in header_lines(data) {
        let n = line.number;
        let Some(text) = line.text else {
            return Err(ReadError::at_line(source, n, "expected a PCD header line of text (not UTF-8)"));
        };
        let text = text.trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        let mut tokens = text.split_whitespace();
        let keyword = tokens.next().unwrap_or_default().to_ascii_uppercase();
        let values: Vec<&str> = tokens.collect();
        match keyword.as_str() {
            "VERSION" => {}
            "FIELDS" | "COLUMNS" => fields = Some((n, values)),
            "SIZE" => sizes = Some((n, values)),
            "TYPE" => types = Some((n, values)),
            "COUNT" => counts = Some((n, values)),
            "WIDTH" => {
                width =
                    Some((n, parse_usize(source, n, "WIDTH", single(source, n, "WIDTH", &values)?, "a point count")?))
            }
            "HEIGHT" => {
                height = Some(parse_usize(source, n, "HEIGHT", single(source, n, "HEIGHT", &values)?, "a row count")?)
            }
            "POINTS" => {
                points =
                    Some((n, parse_usize(source, n, "POINTS", single(source, n, "POINTS", &values)?, "a point count")?))
            }
            "VIEWPOINT" => {
                let ok = values.len() == 7 && values.iter().all(|v| v.parse::<f64>().is_ok_and(f64::is_finite));
                if !ok {
                    return Err(ReadError::at_line(
                        source,
                        n,
                        format!(
                            "VIEWPOINT: expected 7 finite numbers (tx ty tz qw qx qy qz), got {:?}",
                            values.join(" ")
                        ),
                    ));
                }
            }
            "DATA" => {
                let encoding = match single(source, n, "DATA", &values)?.to_ascii_lowercase().as_str() {
                    "ascii" => PcdEncoding::Ascii,
                    "binary" => PcdEncoding::Binary,
                    "binary_compressed" => PcdEncoding::BinaryCompressed,
                    other => {
                        return Err(ReadError::at_line(
                            source,
                            n,
                            format!("DATA: expected ascii, binary or binary_compressed, got {}", shown(other)),
                        ))
                    }
                };
                let fields = build_fields(source, n, fields, sizes, types, counts)?;
                let Some((width_line, width)) = width else {
                    return Err(ReadError::at_line(source, n, "no WIDTH line before DATA: expected the point count"));
                };
                let height = height.unwrap_or(1);
                let Some(product) = width.checked_mul(height) else {
                    return Err(ReadError::at_line(source, width_line, "WIDTH × HEIGHT overflows"));
                };
                let (points_line, points) = points.unwrap_or((width_line, product));
                if points != product {
                    return Err(ReadError::at_line(
                        source,
                        points_line,
                        format!("POINTS {points}: expected WIDTH × HEIGHT = {width} × {height} = {product}"),
                    ));
                }
                return Ok(Header { fields, width, height, points, encoding, data_start: line.end, data_line: n + 1 });
            }
            other => {
                return Err(ReadError::at_line(
                    source,
                    n,
                    format!(
                        "unknown PCD header keyword {}: expected VERSION, FIELDS, SIZE, TYPE, COUNT, WIDTH, HEIGHT, \
                         VIEWPOINT, POINTS or DATA",
                        shown(other)
                    ),
                ))
            }
        }
    }
    Err(ReadError::in_file(source, "PCD header ends without a DATA line: expected DATA ascii|binary|binary_compressed"))
}

fn build_fields(
    source: &Path,
    data_line: usize,
    fields: Entry,
    sizes: Entry,
    types: Entry,
    counts: Entry,
) -> Result<Vec<Field>, ReadError> {
    let missing = |k: &str| ReadError::at_line(source, data_line, format!("no {k} line before DATA"));
    let (fields_line, names) = fields.ok_or_else(|| missing("FIELDS"))?;
    let (sizes_line, sizes) = sizes.ok_or_else(|| missing("SIZE"))?;
    let (types_line, types) = types.ok_or_else(|| missing("TYPE"))?;
    let n = names.len();
    if n == 0 {
        return Err(ReadError::at_line(source, fields_line, "FIELDS: expected at least x y z"));
    }
    let check_len = |keyword: &str, line: usize, len: usize| {
        if len == n {
            Ok(())
        } else {
            Err(ReadError::at_line(
                source,
                line,
                format!("{keyword}: expected {n} entries (one per FIELDS entry of line {fields_line}), got {len}"),
            ))
        }
    };
    check_len("SIZE", sizes_line, sizes.len())?;
    check_len("TYPE", types_line, types.len())?;
    let counts: Vec<usize> = match counts {
        Some((line, c)) => {
            check_len("COUNT", line, c.len())?;
            c.iter()
                .map(|t| match t.parse::<usize>() {
                    Ok(v) if v >= 1 => Ok(v),
                    _ => Err(ReadError::at_line(
                        source,
                        line,
                        format!("COUNT: expected an integer ≥ 1, got {}", shown(t)),
                    )),
                })
                .collect::<Result<_, _>>()?
        }
        None => vec![1; n],
    };
    let mut out: Vec<Field> = Vec::with_capacity(n);
    let mut total = 0usize;
    for (((name, size), kind), count) in names.iter().zip(&sizes).zip(&types).zip(counts) {
        let size_value = parse_usize(source, sizes_line, "SIZE", size, "a byte size")?;
        let scalar = Scalar::from_pcd(&kind.to_ascii_uppercase(), size_value).ok_or_else(|| {
            ReadError::at_line(
                source,
                types_line,
                format!(
                    "field {name}: TYPE {kind} with SIZE {size}: expected F with SIZE 4 or 8, or U or I with SIZE 1, 2, 4 or 8"
                ),
            )
        })?;
        total = total.saturating_add(count);
        if total > MAX_VALUES_PER_POINT {
            return Err(ReadError::at_line(
                source,
                fields_line,
                format!("more than {MAX_VALUES_PER_POINT} values per point (sum of COUNT): not supported"),
            ));
        }
        if *name != "_" && out.iter().any(|f| f.name == *name) {
            return Err(ReadError::at_line(source, fields_line, format!("FIELDS: field {name} appears twice")));
        }
        out.push(Field { name: (*name).to_string(), scalar, count });
    }
    for axis in ["x", "y", "z"] {
        match out.iter().find(|f| f.name == axis) {
            None => {
                return Err(ReadError::at_line(
                    source,
                    fields_line,
                    format!("FIELDS: no field {axis}: expected x, y and z (found: {})", names.join(" ")),
                ))
            }
            Some(f) if f.count != 1 => {
                return Err(ReadError::at_line(
                    source,
                    fields_line,
                    format!("field {axis}: expected COUNT 1, got {}", f.count),
                ))
            }
            Some(_) => {}
        }
    }
    Ok(out)
}

/// The columns of the fields and the channels they fill.
fn columns(fields: &[Field]) -> (Vec<Column>, Vec<Channel>) {
    let mut columns = Vec::new();
    let mut channels = Vec::new();
    let mut offset = 0usize;
    for (f, field) in fields.iter().enumerate() {
        let packed_rgb = matches!(field.name.as_str(), "rgb" | "rgba") && field.scalar.size() == 4;
        for e in 0..field.count {
            let name = if field.count == 1 { field.name.clone() } else { format!("{}_{e}", field.name) };
            let target = match field.name.as_str() {
                "x" => Target::Position(0),
                "y" => Target::Position(1),
                "z" => Target::Position(2),
                "_" => Target::Skip,
                _ => {
                    channels.push(Channel { name: name.clone(), values: Vec::new() });
                    Target::Channel(channels.len() - 1)
                }
            };
            let scalar = if packed_rgb { Scalar::U32 } else { field.scalar };
            columns.push(Column { target, scalar, packed_rgb, field: f, element: e, record_offset: offset, name });
            offset += field.scalar.size();
        }
    }
    (columns, channels)
}

/// Fills `points` and `channels` with the values `value(point, column)`.
fn fill(
    header: &Header,
    columns: &[Column],
    mut channels: Vec<Channel>,
    mut value: impl FnMut(usize, &Column) -> Result<f64, ReadError>,
) -> Result<PointCloud, ReadError> {
    let mut points = Vec::with_capacity(header.points);
    for c in &mut channels {
        c.values.reserve_exact(header.points);
    }
    for i in 0..header.points {
        let mut p = Vector3::zeros();
        for column in columns {
            let v = value(i, column)?;
            match column.target {
                Target::Position(axis) => {
                    if let Some(slot) = p.get_mut(axis) {
                        *slot = v;
                    }
                }
                Target::Channel(k) => {
                    if let Some(c) = channels.get_mut(k) {
                        c.values.push(v);
                    }
                }
                Target::Skip => {}
            }
        }
        points.push(p);
    }
    Ok(PointCloud { points, channels, width: header.width, height: header.height, stamp: None, frame_id: None })
}

fn point_size(header: &Header) -> usize {
    header.fields.iter().map(Field::bytes).sum()
}

fn parse_ascii(data: &[u8], source: &Path, header: &Header) -> Result<PointCloud, ReadError> {
    let (columns, mut channels) = columns(&header.fields);
    let body = data.get(header.data_start..).unwrap_or_default();
    // Each value takes at least two bytes (a digit and a separator): bound the reservation.
    let capacity = header.points.min(body.len() / (2 * columns.len().max(1)) + 1);
    let mut points = Vec::with_capacity(capacity);
    for c in &mut channels {
        c.values.reserve_exact(capacity);
    }
    let names: Vec<&str> = columns.iter().map(|c| c.name.as_str()).collect();
    let mut last_line = header.data_line.saturating_sub(1);
    for line in header_lines(body) {
        let n = header.data_line + line.number - 1;
        last_line = n;
        let Some(text) = line.text else {
            return Err(ReadError::at_line(source, n, "expected a line of numbers (not UTF-8)"));
        };
        let text = text.trim();
        if text.is_empty() {
            continue;
        }
        if points.len() == header.points {
            return Err(ReadError::at_line(
                source,
                n,
                format!("more data lines than POINTS = {}: expected the data to end", header.points),
            ));
        }
        let tokens: Vec<&str> = text.split_whitespace().collect();
        if tokens.len() != columns.len() {
            return Err(ReadError::at_line(
                source,
                n,
                format!("expected {} values ({}), found {}", columns.len(), names.join(" "), tokens.len()),
            ));
        }
        let mut p = Vector3::zeros();
        for (k, (column, token)) in columns.iter().zip(&tokens).enumerate() {
            let Ok(mut v) = token.parse::<f64>() else {
                return Err(ReadError::at_line(
                    source,
                    n,
                    format!("column {} ({}): expected a number, got {}", k + 1, column.name, shown(token)),
                ));
            };
            if column.packed_rgb {
                if !Scalar::all_integers_in([v], 0.0, f64::from(u32::MAX)) {
                    v = f64::from((v as f32).to_bits());
                }
            } else {
                v = column.scalar.round_text_value(v);
            }
            match column.target {
                Target::Position(axis) => {
                    if let Some(slot) = p.get_mut(axis) {
                        *slot = v;
                    }
                }
                Target::Channel(c) => {
                    if let Some(c) = channels.get_mut(c) {
                        c.values.push(v);
                    }
                }
                Target::Skip => {}
            }
        }
        points.push(p);
    }
    if points.len() != header.points {
        return Err(ReadError::at_line(
            source,
            last_line + 1,
            format!("expected {} points (POINTS), the data ends after {}", header.points, points.len()),
        ));
    }
    Ok(PointCloud { points, channels, width: header.width, height: header.height, stamp: None, frame_id: None })
}

fn parse_binary(data: &[u8], source: &Path, header: &Header) -> Result<PointCloud, ReadError> {
    let body = data.get(header.data_start..).unwrap_or_default();
    let record = point_size(header);
    let needed = header
        .points
        .checked_mul(record)
        .ok_or_else(|| ReadError::at_byte(source, header.data_start as u64, "POINTS × point size overflows"))?;
    if body.len() < needed {
        return Err(ReadError::at_byte(
            source,
            data.len() as u64,
            format!(
                "binary data: expected {} points × {record} bytes = {needed} bytes, the file ends after {} (truncated)",
                header.points,
                body.len()
            ),
        ));
    }
    let (columns, channels) = columns(&header.fields);
    fill(header, &columns, channels, |i, column| {
        let start = i * record + column.record_offset;
        let bytes = body.get(start..start + column.scalar.size()).unwrap_or_default();
        column.scalar.decode(bytes, Endian::Little).ok_or_else(|| {
            ReadError::at_byte(source, (header.data_start + start) as u64, "binary data: value beyond the data")
        })
    })
}

fn parse_compressed(data: &[u8], source: &Path, header: &Header) -> Result<PointCloud, ReadError> {
    let body = data.get(header.data_start..).unwrap_or_default();
    let start = header.data_start;
    let mut cursor = Cursor::new(body, start);
    let (Some(compressed), Some(uncompressed)) = (cursor.take(4), cursor.take(4)) else {
        return Err(ReadError::at_byte(
            source,
            start as u64,
            format!(
                "binary_compressed: expected 8 bytes of sizes (compressed, uncompressed u32), the file ends after {}",
                body.len()
            ),
        ));
    };
    let compressed = Scalar::U32.decode(compressed, Endian::Little).unwrap_or_default() as usize;
    let uncompressed = Scalar::U32.decode(uncompressed, Endian::Little).unwrap_or_default() as usize;
    let record = point_size(header);
    let expected = header.points.saturating_mul(record);
    if uncompressed != expected {
        return Err(ReadError::at_byte(
            source,
            (start + 4) as u64,
            format!(
                "binary_compressed: uncompressed size {uncompressed}: expected POINTS × point size = {} × {record} = {expected}",
                header.points
            ),
        ));
    }
    if cursor.remaining() < compressed {
        return Err(ReadError::at_byte(
            source,
            data.len() as u64,
            format!(
                "binary_compressed: expected {compressed} bytes of LZF data, the file ends after {} (truncated)",
                cursor.remaining()
            ),
        ));
    }
    if uncompressed / lzf::MAX_EXPANSION > compressed {
        return Err(ReadError::at_byte(
            source,
            start as u64,
            format!(
                "binary_compressed: {compressed} LZF bytes cannot hold {uncompressed} bytes (LZF expands at most {}×)",
                lzf::MAX_EXPANSION
            ),
        ));
    }
    let payload = cursor.take(compressed).unwrap_or_default();
    let raw = if expected == 0 {
        Vec::new()
    } else {
        lzf::decompress(payload, expected).map_err(|e| {
            ReadError::at_byte(
                source,
                (start + 8 + e.offset) as u64,
                format!("binary_compressed: LZF data: {}", e.message),
            )
        })?
    };
    let mut block_starts = Vec::with_capacity(header.fields.len());
    let mut offset = 0usize;
    for f in &header.fields {
        block_starts.push(offset);
        offset += f.bytes() * header.points;
    }
    let (columns, channels) = columns(&header.fields);
    fill(header, &columns, channels, |i, column| {
        let size = column.scalar.size();
        let count = header.fields.get(column.field).map_or(1, |f| f.count);
        let block = block_starts.get(column.field).copied().unwrap_or_default();
        let at = block + (i * count + column.element) * size;
        let bytes = raw.get(at..at + size).unwrap_or_default();
        column.scalar.decode(bytes, Endian::Little).ok_or_else(|| {
            ReadError::at_byte(source, start as u64, "binary_compressed: value beyond the decompressed data")
        })
    })
}

/// Parses PCD bytes; `source` names the file in errors.
pub fn parse_pcd(data: &[u8], source: &Path) -> Result<PointCloud, ReadError> {
    let header = parse_header(data, source)?;
    match header.encoding {
        PcdEncoding::Ascii => parse_ascii(data, source, &header),
        PcdEncoding::Binary => parse_binary(data, source, &header),
        PcdEncoding::BinaryCompressed => parse_compressed(data, source, &header),
    }
}

/// Reads a PCD file.
pub fn read_pcd(path: &Path) -> Result<PointCloud, ReadError> {
    parse_pcd(&read_bytes(path)?, path)
}

/// Writes `cloud` as PCD v0.7 in `encoding`.
///
/// Fields: `x y z`, then one field per channel (whitespace in names becomes `_`; a channel named
/// like an earlier field is left out). Types are the narrowest lossless ones: `F 4` when every
/// value is exactly an f32 (NaN included), else `F 8`, the three axes sharing one type; `rgb` /
/// `rgba` channels of integers in `u32` range are `U 4`. So reading the file back gives the same
/// values bit for bit. `WIDTH × HEIGHT` is the cloud's shape when it matches the point count,
/// else `len × 1`. `binary_compressed` falls back to `binary` when the data exceed 4 GiB.
pub fn write_pcd(cloud: &PointCloud, encoding: PcdEncoding) -> Vec<u8> {
    let fields = output_fields(cloud, packed_rgb_type);
    let n = cloud.points.len();
    let (width, height) =
        if cloud.width.checked_mul(cloud.height) == Some(n) { (cloud.width, cloud.height) } else { (n, 1) };
    let record: usize = fields.iter().map(|f| f.scalar.size()).sum();
    let encoding = if encoding == PcdEncoding::BinaryCompressed && n.saturating_mul(record) > u32::MAX as usize {
        PcdEncoding::Binary
    } else {
        encoding
    };
    let mut header = String::from("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n");
    let list = |f: &dyn Fn(&OutputField) -> String| fields.iter().map(f).collect::<Vec<_>>().join(" ");
    let _ = writeln!(header, "FIELDS {}", list(&|f| f.name.clone()));
    let _ = writeln!(header, "SIZE {}", list(&|f| f.scalar.size().to_string()));
    let _ = writeln!(header, "TYPE {}", list(&|f| f.scalar.pcd_letter().to_string()));
    let _ = writeln!(header, "COUNT {}", list(&|_| "1".to_string()));
    let _ = writeln!(
        header,
        "WIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {}",
        encoding.name()
    );
    let mut out = header.into_bytes();
    match encoding {
        PcdEncoding::Ascii => {
            for i in 0..n {
                let line: Vec<String> = fields.iter().map(|f| f.scalar.text(f.value(cloud, i))).collect();
                out.extend_from_slice(line.join(" ").as_bytes());
                out.push(b'\n');
            }
        }
        PcdEncoding::Binary => {
            out.reserve(n * record);
            for i in 0..n {
                for f in &fields {
                    f.scalar.encode(f.value(cloud, i), Endian::Little, &mut out);
                }
            }
        }
        PcdEncoding::BinaryCompressed => {
            let mut raw = Vec::with_capacity(n * record);
            for f in &fields {
                for i in 0..n {
                    f.scalar.encode(f.value(cloud, i), Endian::Little, &mut raw);
                }
            }
            let compressed = lzf::compress(&raw);
            out.extend_from_slice(&(compressed.len() as u32).to_le_bytes());
            out.extend_from_slice(&(raw.len() as u32).to_le_bytes());
            out.extend_from_slice(&compressed);
        }
    }
    out
}
