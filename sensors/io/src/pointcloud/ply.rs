//! PLY point clouds (Stanford polygon format): ascii, binary little- and big-endian.
//!
//! Format accepted: the magic line `ply`, a header, `end_header`, then the data:
//!
//! ```text
//! ply
//! format ascii 1.0 | binary_little_endian 1.0 | binary_big_endian 1.0
//! comment … / obj_info …                       (skipped)
//! element vertex N
//! property float x                              (scalar property: TYPE NAME)
//! property list uchar int vertex_indices        (list property: COUNT_TYPE ITEM_TYPE NAME)
//! element face M …
//! end_header
//! ```
//!
//! Types: `char`/`int8`, `uchar`/`uint8`, `short`/`int16`, `ushort`/`uint16`, `int`/`int32`,
//! `uint`/`uint32`, `float`/`float32`, `double`/`float64` (and `int64`/`uint64`); list counts
//! must be integer types. Elements come in header order; every element is read (so a truncated
//! face list is an error) but only `vertex` is kept: its scalar properties `x`, `y`, `z`
//! (required) are the positions in metres, every other scalar property becomes a [`Channel`]
//! with its name (e.g. `red green blue` uchar stay 0–255 integers, `intensity`, `nx`), and list
//! properties of vertices are skipped. In ascii data values are whitespace-separated tokens
//! (line breaks are not significant; `nan`/`inf` accepted; `float` values are rounded to f32 as
//! a binary file would store them, integer values are taken as written); bytes after the last
//! element are ignored. The cloud is unorganized (`width = N`, `height = 1`).
//!
//! Errors name the header line, the data line (ascii) or byte offset (binary), the element,
//! its index and the property. Nothing is allocated from the header counts beyond what the
//! remaining data can hold.

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Vector3;

use super::input::{header_lines, Cursor};
use super::output::{output_fields, packed_rgb_type};
use super::scalar::{Endian, Scalar};
use super::{Channel, PointCloud};
use crate::error::{read_bytes, ReadError};

/// The data encoding of a PLY file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyEncoding {
    /// Whitespace-separated text.
    Ascii,
    /// Binary, least significant byte first.
    BinaryLittleEndian,
    /// Binary, most significant byte first.
    BinaryBigEndian,
}

impl PlyEncoding {
    /// The `format` keyword value.
    pub fn name(self) -> &'static str {
        match self {
            PlyEncoding::Ascii => "ascii",
            PlyEncoding::BinaryLittleEndian => "binary_little_endian",
            PlyEncoding::BinaryBigEndian => "binary_big_endian",
        }
    }
}

/// A property of an element.
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

struct Property {
    name: String,
    kind: Kind,
}

struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

struct Header {
    encoding: PlyEncoding,
    elements: Vec<Element>,
    data_start: usize,
    data_line: usize,
}

fn shown(token: &str) -> String {
    let cut: String = token.chars().take(40).collect();
    format!("{cut:?}")
}

fn scalar_type(source: &Path, line: usize, name: &str) -> Result<Scalar, ReadError> {
    Scalar::from_ply(name).ok_or_else(|| {
        ReadError::at_line(
            source,
            line,
            format!(
                "property type {}: expected char, uchar, short, ushort, int, uint, float, double (or int8 … float64)",
                shown(name)
            ),
        )
    })
}

fn parse_header(data: &[u8], source: &Path) -> Result<Header, ReadError> {
    let mut lines = header_lines(data);
    match lines.next() {
        Some(l) if l.text.map(str::trim) == Some("ply") => {}
        _ => {
            let start: String = String::from_utf8_lossy(data.get(..16).unwrap_or(data)).into_owned();
            return Err(ReadError::at_byte(
                source,
                0,
                format!("expected the PLY magic line \"ply\", got {}", shown(&start)),
            ));
        }
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let n = line.number;
        let Some(text) = line.text else {
            return Err(ReadError::at_line(source, n, "expected a PLY header line of text (not UTF-8)"));
        };
        let tokens: Vec<&str> = text.split_whitespace().collect();
        match tokens.as_slice() {
            [] => {}
            ["comment", ..] | ["obj_info", ..] => {}
            ["format", kind, _version] => {
                encoding = Some(match *kind {
                    "ascii" => PlyEncoding::Ascii,
                    "binary_little_endian" => PlyEncoding::BinaryLittleEndian,
                    "binary_big_endian" => PlyEncoding::BinaryBigEndian,
                    other => {
                        return Err(ReadError::at_line(
                            source,
                            n,
                            format!(
                                "format {}: expected ascii, binary_little_endian or binary_big_endian",
                                shown(other)
                            ),
                        ))
                    }
                });
            }
            ["element", name, count] => {
                let count = count.parse::<usize>().map_err(|_| {
                    ReadError::at_line(
                        source,
                        n,
                        format!("element {name}: expected an element count, got {}", shown(count)),
                    )
                })?;
                elements.push(Element { name: (*name).to_string(), count, properties: Vec::new() });
            }
            ["property", rest @ ..] => {
                let Some(element) = elements.last_mut() else {
                    return Err(ReadError::at_line(
                        source,
                        n,
                        "property before any element: expected an element line first",
                    ));
                };
                let (name, kind) =
                    match rest {
                        ["list", count, item, name] => {
                            let count = scalar_type(source, n, count)?;
                            if !count.is_integer() {
                                return Err(ReadError::at_line(
                                    source,
                                    n,
                                    format!("list {name}: expected an integer count type"),
                                ));
                            }
                            (name, Kind::List { count, item: scalar_type(source, n, item)? })
                        }
                        [kind, name] => (name, Kind::Scalar(scalar_type(source, n, kind)?)),
                        _ => return Err(ReadError::at_line(
                            source,
                            n,
                            "property: expected \"property TYPE NAME\" or \"property list COUNT_TYPE ITEM_TYPE NAME\"",
                        )),
                    };
                if element.properties.iter().any(|p| p.name == **name) {
                    return Err(ReadError::at_line(
                        source,
                        n,
                        format!("element {}: property {name} appears twice", element.name),
                    ));
                }
                element.properties.push(Property { name: (*name).to_string(), kind });
            }
            ["end_header"] => {
                let Some(encoding) = encoding else {
                    return Err(ReadError::at_line(source, n, "no format line before end_header"));
                };
                let Some(vertex) = elements.iter().find(|e| e.name == "vertex") else {
                    return Err(ReadError::at_line(source, n, "no element vertex: expected \"element vertex N\""));
                };
                for axis in ["x", "y", "z"] {
                    if !vertex.properties.iter().any(|p| p.name == axis && matches!(p.kind, Kind::Scalar(_))) {
                        return Err(ReadError::at_line(
                            source,
                            n,
                            format!("element vertex: no scalar property {axis}: expected x, y and z"),
                        ));
                    }
                }
                return Ok(Header { encoding, elements, data_start: line.end, data_line: n + 1 });
            }
            [keyword, ..] => {
                return Err(ReadError::at_line(
                    source,
                    n,
                    format!(
                    "unknown PLY header line {}: expected format, element, property, comment, obj_info or end_header",
                    shown(keyword)
                ),
                ))
            }
        }
    }
    Err(ReadError::in_file(source, "PLY header ends without end_header"))
}

/// Where a vertex property goes.
#[derive(Clone, Copy)]
enum Target {
    Position(usize),
    Channel(usize),
    Skip,
}

/// The vertex targets and the channels they fill.
fn vertex_targets(element: &Element) -> (Vec<Target>, Vec<Channel>) {
    let mut channels = Vec::new();
    let targets = element
        .properties
        .iter()
        .map(|p| match (&p.kind, p.name.as_str()) {
            (Kind::List { .. }, _) => Target::Skip,
            (Kind::Scalar(_), "x") => Target::Position(0),
            (Kind::Scalar(_), "y") => Target::Position(1),
            (Kind::Scalar(_), "z") => Target::Position(2),
            (Kind::Scalar(_), name) => {
                channels.push(Channel { name: name.to_string(), values: Vec::new() });
                Target::Channel(channels.len() - 1)
            }
        })
        .collect();
    (targets, channels)
}

/// Collects the vertices.
struct Vertices {
    targets: Vec<Target>,
    points: Vec<Vector3<f64>>,
    channels: Vec<Channel>,
    current: Vector3<f64>,
}

impl Vertices {
    fn new(element: &Element, capacity: usize) -> Self {
        let (targets, mut channels) = vertex_targets(element);
        for c in &mut channels {
            c.values.reserve_exact(capacity);
        }
        Self { targets, points: Vec::with_capacity(capacity), channels, current: Vector3::zeros() }
    }

    fn set(&mut self, property: usize, v: f64) {
        match self.targets.get(property) {
            Some(Target::Position(a)) => {
                if let Some(slot) = self.current.get_mut(*a) {
                    *slot = v;
                }
            }
            Some(Target::Channel(k)) => {
                if let Some(c) = self.channels.get_mut(*k) {
                    c.values.push(v);
                }
            }
            _ => {}
        }
    }

    fn end_vertex(&mut self) {
        self.points.push(self.current);
    }

    fn cloud(self) -> PointCloud {
        let n = self.points.len();
        PointCloud { points: self.points, channels: self.channels, width: n, height: 1, stamp: None, frame_id: None }
    }
}

/// A list count as a length, if it is a non-negative integer.
fn list_length(v: f64) -> Option<usize> {
    (v.fract() == 0.0 && v >= 0.0 && v <= u32::MAX as f64).then_some(v as usize)
}

fn parse_binary(data: &[u8], source: &Path, header: &Header, endian: Endian) -> Result<PointCloud, ReadError> {
    let body = data.get(header.data_start..).unwrap_or_default();
    let mut cursor = Cursor::new(body, header.data_start);
    let mut vertices = None;
    for element in &header.elements {
        if element.properties.is_empty() {
            continue;
        }
        let is_vertex = element.name == "vertex" && vertices.is_none();
        let mut sink = if is_vertex {
            let min_size: usize = element
                .properties
                .iter()
                .map(|p| match p.kind {
                    Kind::Scalar(s) => s.size(),
                    Kind::List { count, .. } => count.size(),
                })
                .sum();
            Some(Vertices::new(element, element.count.min(cursor.remaining() / min_size.max(1))))
        } else {
            None
        };
        for index in 0..element.count {
            for (k, property) in element.properties.iter().enumerate() {
                let truncated = |cursor: &Cursor, bytes: usize| {
                    ReadError::at_byte(
                        source,
                        cursor.offset() as u64,
                        format!(
                            "element {} {index} of {}, property {}: expected {bytes} bytes, {} left (truncated)",
                            element.name,
                            element.count,
                            property.name,
                            cursor.remaining()
                        ),
                    )
                };
                match property.kind {
                    Kind::Scalar(s) => {
                        let bytes = cursor.take(s.size()).ok_or_else(|| truncated(&cursor, s.size()))?;
                        let v = s.decode(bytes, endian).unwrap_or(f64::NAN);
                        if let Some(sink) = &mut sink {
                            sink.set(k, v);
                        }
                    }
                    Kind::List { count, item } => {
                        let at = cursor.offset();
                        let bytes = cursor.take(count.size()).ok_or_else(|| truncated(&cursor, count.size()))?;
                        let raw = count.decode(bytes, endian).unwrap_or(-1.0);
                        let len = list_length(raw).ok_or_else(|| {
                            ReadError::at_byte(
                                source,
                                at as u64,
                                format!(
                                    "element {} {index}, list {}: expected a count ≥ 0, got {raw}",
                                    element.name, property.name
                                ),
                            )
                        })?;
                        let size = len.saturating_mul(item.size());
                        cursor.take(size).ok_or_else(|| truncated(&cursor, size))?;
                    }
                }
            }
            if let Some(sink) = &mut sink {
                sink.end_vertex();
            }
        }
        if let Some(sink) = sink {
            vertices = Some(sink);
        }
    }
    Ok(vertices.map(Vertices::cloud).unwrap_or_default())
}

/// Whitespace-separated tokens with their line numbers.
struct Tokens<'a> {
    body: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Tokens<'a> {
    /// The next token and its line; `Ok(None)` at the end; an error for non-UTF-8 tokens.
    fn next(&mut self, source: &Path) -> Result<Option<(&'a str, usize)>, ReadError> {
        while let Some(&b) = self.body.get(self.pos) {
            if !b.is_ascii_whitespace() {
                break;
            }
            if b == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        let start = self.pos;
        while self.body.get(self.pos).is_some_and(|b| !b.is_ascii_whitespace()) {
            self.pos += 1;
        }
        if start == self.pos {
            return Ok(None);
        }
        let bytes = self.body.get(start..self.pos).unwrap_or_default();
        match std::str::from_utf8(bytes) {
            Ok(t) => Ok(Some((t, self.line))),
            Err(_) => Err(ReadError::at_line(source, self.line, "expected a number (not UTF-8)")),
        }
    }
}

fn parse_ascii(data: &[u8], source: &Path, header: &Header) -> Result<PointCloud, ReadError> {
    let body = data.get(header.data_start..).unwrap_or_default();
    let mut tokens = Tokens { body, pos: 0, line: header.data_line };
    let mut vertices = None;
    for element in &header.elements {
        if element.properties.is_empty() {
            continue;
        }
        let is_vertex = element.name == "vertex" && vertices.is_none();
        let capacity = element.count.min(body.len() / (2 * element.properties.len()) + 1);
        let mut sink = is_vertex.then(|| Vertices::new(element, capacity));
        for index in 0..element.count {
            for (k, property) in element.properties.iter().enumerate() {
                let mut value = |what: &str| -> Result<(f64, usize), ReadError> {
                    let place =
                        format!("element {} {index} of {}, property {}", element.name, element.count, property.name);
                    match tokens.next(source)? {
                        None => Err(ReadError::at_line(
                            source,
                            tokens.line,
                            format!("{place}: expected {what}, the file ends"),
                        )),
                        Some((t, line)) => t.parse::<f64>().map(|v| (v, line)).map_err(|_| {
                            ReadError::at_line(source, line, format!("{place}: expected {what}, got {}", shown(t)))
                        }),
                    }
                };
                match property.kind {
                    Kind::Scalar(scalar) => {
                        let (v, _) = value("a number")?;
                        let v = scalar.round_text_value(v);
                        if let Some(sink) = &mut sink {
                            sink.set(k, v);
                        }
                    }
                    Kind::List { .. } => {
                        let (raw, line) = value("a list count")?;
                        let len = list_length(raw).ok_or_else(|| {
                            ReadError::at_line(
                                source,
                                line,
                                format!(
                                    "element {} {index}, list {}: expected a count ≥ 0, got {raw}",
                                    element.name, property.name
                                ),
                            )
                        })?;
                        for _ in 0..len {
                            value("a list item")?;
                        }
                    }
                }
            }
            if let Some(sink) = &mut sink {
                sink.end_vertex();
            }
        }
        if let Some(sink) = sink {
            vertices = Some(sink);
        }
    }
    Ok(vertices.map(Vertices::cloud).unwrap_or_default())
}

/// Parses PLY bytes; `source` names the file in errors.
pub fn parse_ply(data: &[u8], source: &Path) -> Result<PointCloud, ReadError> {
    let header = parse_header(data, source)?;
    match header.encoding {
        PlyEncoding::Ascii => parse_ascii(data, source, &header),
        PlyEncoding::BinaryLittleEndian => parse_binary(data, source, &header, Endian::Little),
        PlyEncoding::BinaryBigEndian => parse_binary(data, source, &header, Endian::Big),
    }
}

/// Reads a PLY file.
pub fn read_ply(path: &Path) -> Result<PointCloud, ReadError> {
    parse_ply(&read_bytes(path)?, path)
}

/// Writes `cloud` as PLY: ascii, or binary little-endian when `binary`. See [`write_ply_with`].
pub fn write_ply(cloud: &PointCloud, binary: bool) -> Vec<u8> {
    write_ply_with(cloud, if binary { PlyEncoding::BinaryLittleEndian } else { PlyEncoding::Ascii })
}

/// Writes `cloud` as PLY in `encoding`: one `vertex` element with `x y z` and one property per
/// channel (whitespace in names becomes `_`; a channel named like an earlier property is left
/// out). Types are the narrowest lossless ones: `float` when every value is exactly an f32
/// (NaN included), else `double`, the axes sharing one type; `red green blue alpha` channels of
/// integers 0–255 are `uchar` (what viewers expect for colours), `rgb`/`rgba` of integers in
/// `u32` range are `uint`. Reading the file back gives the same values bit for bit; the
/// organized shape is not kept (PLY has none).
pub fn write_ply_with(cloud: &PointCloud, encoding: PlyEncoding) -> Vec<u8> {
    let fields = output_fields(cloud, |name, values| {
        let colour = matches!(name, "red" | "green" | "blue" | "alpha")
            && Scalar::all_integers_in(values.iter().copied(), 0.0, 255.0);
        if colour {
            Some(Scalar::U8)
        } else {
            packed_rgb_type(name, values)
        }
    });
    let n = cloud.points.len();
    let mut header = format!("ply\nformat {} 1.0\ncomment written by rigcal\nelement vertex {n}\n", encoding.name());
    for f in &fields {
        let _ = writeln!(header, "property {} {}", f.scalar.ply_name(), f.name);
    }
    header.push_str("end_header\n");
    let mut out = header.into_bytes();
    let endian = match encoding {
        PlyEncoding::Ascii => {
            for i in 0..n {
                let line: Vec<String> = fields.iter().map(|f| f.scalar.text(f.value(cloud, i))).collect();
                out.extend_from_slice(line.join(" ").as_bytes());
                out.push(b'\n');
            }
            return out;
        }
        PlyEncoding::BinaryLittleEndian => Endian::Little,
        PlyEncoding::BinaryBigEndian => Endian::Big,
    };
    for i in 0..n {
        for f in &fields {
            f.scalar.encode(f.value(cloud, i), endian, &mut out);
        }
    }
    out
}
