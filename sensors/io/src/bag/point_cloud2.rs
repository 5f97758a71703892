//! `sensor_msgs/msg/PointCloud2` with any field layout, and its conversion to and from
//! [`PointCloud`].
//!
//! # CDR layout
//!
//! ```text
//! PointField  { string name; uint32 offset; uint8 datatype; uint32 count }
//! PointCloud2 { Header header; uint32 height; uint32 width; sequence<PointField> fields;
//!               bool is_bigendian; uint32 point_step; uint32 row_step;
//!               sequence<uint8> data; bool is_dense }
//! ```
//!
//! `data` is `height` rows of `row_step` bytes; point `(row, col)` starts at
//! `row · row_step + col · point_step` and field `f` of it at `+ f.offset`, holding `f.count`
//! values of `f.datatype` ([`INT8`] … [`FLOAT64`]) in the byte order given by `is_bigendian`.
//! Decoding checks `data.len() == row_step · height`, `row_step ≥ width · point_step`, every
//! `offset + count · size ≤ point_step`, known datatypes and unique field names.
//!
//! # Conversion to [`PointCloud`]
//!
//! Fields `x`, `y`, `z` (any numeric datatype, metres, frame `header.frame_id`) are required
//! and become the positions; every other field becomes a [`Channel`] of `f64` values in the
//! field's own units (a field with `count > 1` becomes channels `name_0`, `name_1`, …). Per-point
//! time fields keep their driver's name and units, e.g. Livox `timestamp` (float64, ns) /
//! `offset_time` (uint32, ns), Ouster `t` (uint32, ns since the scan stamp), Velodyne `time`
//! (float32, s since the scan stamp); see [`crate::pointcloud::TIME_FIELD_NAMES`], and
//! [`super::point_formats`] for telling the driver and its time convention from the fields. A PCL-style
//! packed colour (`rgb` / `rgba` stored as FLOAT32) is reinterpreted as its `uint32` bit
//! pattern. NaN points are kept (organized clouds keep their `width × height` shape); the stamp
//! and frame come from the header.

use super::cdr::{nested_seq, CdrMessage, CdrReader, DecodeError, DecodeResult};
use super::cdr_write::CdrWriter;
use super::header::Header;
use crate::pointcloud::{Channel, PointCloud};
use nalgebra::Vector3;

/// `PointField` datatype: signed 8-bit integer.
pub const INT8: u8 = 1;
/// `PointField` datatype: unsigned 8-bit integer.
pub const UINT8: u8 = 2;
/// `PointField` datatype: signed 16-bit integer.
pub const INT16: u8 = 3;
/// `PointField` datatype: unsigned 16-bit integer.
pub const UINT16: u8 = 4;
/// `PointField` datatype: signed 32-bit integer.
pub const INT32: u8 = 5;
/// `PointField` datatype: unsigned 32-bit integer.
pub const UINT32: u8 = 6;
/// `PointField` datatype: 32-bit float.
pub const FLOAT32: u8 = 7;
/// `PointField` datatype: 64-bit float.
pub const FLOAT64: u8 = 8;

/// Size in bytes of a `PointField` datatype, `None` for an unknown one.
pub fn datatype_size(datatype: u8) -> Option<usize> {
    match datatype {
        INT8 | UINT8 => Some(1),
        INT16 | UINT16 => Some(2),
        INT32 | UINT32 | FLOAT32 => Some(4),
        FLOAT64 => Some(8),
        _ => None,
    }
}

/// `sensor_msgs/msg/PointField`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PointField {
    /// Field name (`x`, `intensity`, `t`, …).
    pub name: String,
    /// Byte offset within a point.
    pub offset: u32,
    /// Datatype, [`INT8`] … [`FLOAT64`].
    pub datatype: u8,
    /// Number of values.
    pub count: u32,
}

impl PointField {
    /// A single-valued field.
    pub fn new(name: impl Into<String>, offset: u32, datatype: u8) -> Self {
        Self { name: name.into(), offset, datatype, count: 1 }
    }

    /// Fields laid out back to back (no padding) in the given order; returns them and the
    /// resulting `point_step`. Unknown datatypes count as one byte.
    pub fn packed(layout: &[(&str, u8)]) -> (Vec<PointField>, u32) {
        let mut offset = 0u32;
        let mut fields = Vec::with_capacity(layout.len());
        for (name, datatype) in layout {
            fields.push(PointField::new(*name, offset, *datatype));
            offset += datatype_size(*datatype).unwrap_or(1) as u32;
        }
        (fields, offset)
    }
}

/// `sensor_msgs/msg/PointCloud2`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud2 {
    /// Stamp and sensor frame.
    pub header: Header,
    /// Rows (1 for an unorganized cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// Field layout.
    pub fields: Vec<PointField>,
    /// Byte order of the values in `data`.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// `row_step · height` bytes.
    pub data: Vec<u8>,
    /// Whether the cloud has no invalid (NaN) points.
    pub is_dense: bool,
}

/// Reads one value of `datatype` from `b` (exactly its size), as `f64`.
fn read_value(b: &[u8], datatype: u8, big_endian: bool, packed_colour: bool) -> Option<f64> {
    macro_rules! num {
        ($t:ty, $n:expr) => {{
            let a: [u8; $n] = b.try_into().ok()?;
            if big_endian {
                <$t>::from_be_bytes(a)
            } else {
                <$t>::from_le_bytes(a)
            }
        }};
    }
    Some(match datatype {
        INT8 => f64::from(num!(i8, 1)),
        UINT8 => f64::from(num!(u8, 1)),
        INT16 => f64::from(num!(i16, 2)),
        UINT16 => f64::from(num!(u16, 2)),
        INT32 => f64::from(num!(i32, 4)),
        UINT32 => f64::from(num!(u32, 4)),
        FLOAT32 if packed_colour => f64::from(num!(u32, 4)),
        FLOAT32 => f64::from(num!(f32, 4)),
        FLOAT64 => num!(f64, 8),
        _ => return None,
    })
}

/// Writes `v` as `datatype` (integers rounded and saturated) into `out` (exactly its size).
fn write_value(out: &mut [u8], v: f64, datatype: u8, big_endian: bool, packed_colour: bool) {
    macro_rules! put {
        ($x:expr) => {{
            let x = $x;
            let bytes = if big_endian { x.to_be_bytes() } else { x.to_le_bytes() };
            if out.len() == bytes.len() {
                out.copy_from_slice(&bytes);
            }
        }};
    }
    match datatype {
        INT8 => put!(v.round() as i8),
        UINT8 => put!(v.round() as u8),
        INT16 => put!(v.round() as i16),
        UINT16 => put!(v.round() as u16),
        INT32 => put!(v.round() as i32),
        UINT32 => put!(v.round() as u32),
        FLOAT32 if packed_colour => put!(v.round() as u32),
        FLOAT32 => put!(v as f32),
        FLOAT64 => put!(v),
        _ => {}
    }
}

fn is_packed_colour(f: &PointField) -> bool {
    f.datatype == FLOAT32 && (f.name == "rgb" || f.name == "rgba")
}

impl PointCloud2 {
    /// Number of points, `width · height`.
    pub fn len(&self) -> usize {
        (u64::from(self.width) * u64::from(self.height)) as usize
    }

    /// Whether the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.width == 0 || self.height == 0
    }

    /// The field called `name`.
    pub fn field(&self, name: &str) -> Option<&PointField> {
        self.fields.iter().find(|f| f.name == name)
    }

    /// Checks the layout (see the module doc); errors name the field.
    pub fn validate(&self) -> Result<(), DecodeError> {
        for (i, f) in self.fields.iter().enumerate() {
            let path = format!("fields[{i}] ({})", f.name);
            let Some(size) = datatype_size(f.datatype) else {
                return Err(DecodeError::new(
                    path,
                    format!(
                        "datatype {}: expected 1..=8 (INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64)",
                        f.datatype
                    ),
                ));
            };
            let end = u64::from(f.offset) + u64::from(f.count) * size as u64;
            if f.count > 0 && end > u64::from(self.point_step) {
                return Err(DecodeError::new(
                    path,
                    format!(
                        "offset {} + {} x {size} bytes = {end} exceeds point_step {}",
                        f.offset, f.count, self.point_step
                    ),
                ));
            }
            if !f.name.is_empty() && self.fields.iter().take(i).any(|g| g.name == f.name) {
                return Err(DecodeError::new(path, "duplicate field name"));
            }
        }
        let min_row = u64::from(self.width) * u64::from(self.point_step);
        if self.height > 0 && u64::from(self.row_step) < min_row {
            return Err(DecodeError::new(
                "row_step",
                format!(
                    "expected at least width · point_step = {} · {} = {min_row}, got {}",
                    self.width, self.point_step, self.row_step
                ),
            ));
        }
        let expected = u64::from(self.row_step) * u64::from(self.height);
        if expected != self.data.len() as u64 {
            return Err(DecodeError::new(
                "data",
                format!(
                    "expected row_step · height = {} · {} = {expected} bytes, got {}",
                    self.row_step,
                    self.height,
                    self.data.len()
                ),
            ));
        }
        Ok(())
    }

    /// The cloud as a [`PointCloud`] (see the module doc). Requires fields `x`, `y`, `z`.
    pub fn to_point_cloud(&self) -> Result<PointCloud, DecodeError> {
        self.validate()?;
        let mut xyz = [None, None, None];
        for (k, name) in ["x", "y", "z"].iter().enumerate() {
            let f = self.field(name).filter(|f| f.count >= 1).ok_or_else(|| {
                let names: Vec<&str> = self.fields.iter().map(|f| f.name.as_str()).collect();
                DecodeError::new("fields", format!("expected fields x, y and z, got {names:?}"))
            })?;
            xyz[k] = Some(f);
        }
        let n = self.len();
        let width = self.width as usize;
        let point_step = self.point_step as usize;
        let row_step = self.row_step as usize;
        let be = self.is_bigendian;
        // Per-field (name, field, element index) of the channels.
        let mut channel_specs: Vec<(String, &PointField, usize)> = Vec::new();
        for f in &self.fields {
            if f.name == "x" || f.name == "y" || f.name == "z" || f.name.is_empty() {
                continue;
            }
            match f.count {
                0 => {}
                1 => channel_specs.push((f.name.clone(), f, 0)),
                c => {
                    for k in 0..c as usize {
                        channel_specs.push((format!("{}_{k}", f.name), f, k));
                    }
                }
            }
        }
        let mut points = Vec::with_capacity(n);
        let mut channels: Vec<Channel> = channel_specs
            .iter()
            .map(|(name, _, _)| Channel { name: name.clone(), values: Vec::with_capacity(n) })
            .collect();
        let value_at = |base: usize, f: &PointField, k: usize, field_path: &str| -> Result<f64, DecodeError> {
            let size = datatype_size(f.datatype).unwrap_or(1);
            let start = base + f.offset as usize + k * size;
            self.data
                .get(start..start + size)
                .and_then(|b| read_value(b, f.datatype, be, is_packed_colour(f)))
                .ok_or_else(|| DecodeError::new(field_path, format!("value at byte {start} is outside data")))
        };
        for i in 0..n {
            let (row, col) = (i.checked_div(width).unwrap_or(0), i.checked_rem(width).unwrap_or(0));
            let base = row * row_step + col * point_step;
            let mut p = [0.0; 3];
            for (k, f) in xyz.iter().enumerate() {
                if let Some(f) = f {
                    p[k] = value_at(base, f, 0, &f.name)?;
                }
            }
            points.push(Vector3::new(p[0], p[1], p[2]));
            for (c, (name, f, k)) in channels.iter_mut().zip(channel_specs.iter()) {
                c.values.push(value_at(base, f, *k, name)?);
            }
        }
        Ok(PointCloud {
            points,
            channels,
            width,
            height: self.height as usize,
            stamp: Some(self.header.stamp.seconds()),
            frame_id: Some(self.header.frame_id.clone()),
        })
    }

    /// Packs a [`PointCloud`] into `fields` / `point_step` (e.g. from [`PointField::packed`]):
    /// `x`, `y`, `z` from the positions, every other field from the channel of the same name
    /// (`name_k` for element `k` of a multi-valued field). The shape is the cloud's
    /// `width × height` (or `len × 1` when they do not multiply to the length); `row_step` is
    /// `width · point_step`; `is_dense` is computed. Errors name a field without a channel or a
    /// layout that does not validate.
    pub fn from_point_cloud(
        cloud: &PointCloud,
        header: Header,
        fields: Vec<PointField>,
        point_step: u32,
        is_bigendian: bool,
    ) -> Result<Self, DecodeError> {
        let n = cloud.len();
        let (width, height) = if cloud.width * cloud.height == n { (cloud.width, cloud.height) } else { (n, 1) };
        let width_u32 = u32::try_from(width).map_err(|_| DecodeError::new("width", "too many points"))?;
        let height_u32 = u32::try_from(height).map_err(|_| DecodeError::new("height", "too many rows"))?;
        let row_step = width_u32
            .checked_mul(point_step)
            .ok_or_else(|| DecodeError::new("row_step", "width · point_step overflows uint32"))?;
        let mut msg = PointCloud2 {
            header,
            height: height_u32,
            width: width_u32,
            fields,
            is_bigendian,
            point_step,
            row_step,
            data: vec![0u8; row_step as usize * height],
            is_dense: cloud.is_dense(),
        };
        if n == 0 {
            msg.height = 1;
            msg.data.clear();
        }
        msg.validate()?;
        let point_step = point_step as usize;
        for f in &msg.fields {
            let Some(size) = datatype_size(f.datatype) else { continue };
            for k in 0..f.count as usize {
                let source: Box<dyn Fn(usize) -> f64> = match f.name.as_str() {
                    "x" => Box::new(|i| cloud.points[i].x),
                    "y" => Box::new(|i| cloud.points[i].y),
                    "z" => Box::new(|i| cloud.points[i].z),
                    name => {
                        let cname = if f.count == 1 { name.to_string() } else { format!("{name}_{k}") };
                        let values = cloud.channel(&cname).filter(|v| v.len() == n).ok_or_else(|| {
                            DecodeError::new(cname.clone(), "no channel of that name and length in the cloud")
                        })?;
                        Box::new(move |i| values[i])
                    }
                };
                let packed = is_packed_colour(f);
                for i in 0..n {
                    let start = i * point_step + f.offset as usize + k * size;
                    if let Some(out) = msg.data.get_mut(start..start + size) {
                        write_value(out, source(i), f.datatype, is_bigendian, packed);
                    }
                }
            }
        }
        Ok(msg)
    }
}

/// Smallest CDR size of a `PointField` (empty name, offset, datatype, count).
const MIN_POINT_FIELD_BYTES: usize = 5 + 4 + 1 + 4;
/// Smallest ROS 1 size of a `PointField` (its strings have no NUL).
const MIN_POINT_FIELD_BYTES_ROS1: usize = 4 + 4 + 1 + 4;

impl CdrMessage for PointCloud2 {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/PointCloud2";

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let header = Header::read_field(r, "header")?;
        let height = r.u32("height")?;
        let width = r.u32("width")?;
        let min_field = if r.is_ros1() { MIN_POINT_FIELD_BYTES_ROS1 } else { MIN_POINT_FIELD_BYTES };
        let fields = nested_seq(r, "fields", min_field, |r| {
            Ok(PointField {
                name: r.string("name")?,
                offset: r.u32("offset")?,
                datatype: r.u8("datatype")?,
                count: r.u32("count")?,
            })
        })?;
        let is_bigendian = r.bool("is_bigendian")?;
        let point_step = r.u32("point_step")?;
        let row_step = r.u32("row_step")?;
        let data = r.byte_seq("data")?;
        let is_dense = r.bool("is_dense")?;
        let msg = Self { header, height, width, fields, is_bigendian, point_step, row_step, data, is_dense };
        msg.validate()?;
        Ok(msg)
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.seq_len(self.fields.len());
        for f in &self.fields {
            w.string(&f.name);
            w.u32(f.offset);
            w.u8(f.datatype);
            w.u32(f.count);
        }
        w.bool(self.is_bigendian);
        w.u32(self.point_step);
        w.u32(self.row_step);
        w.byte_seq(&self.data);
        w.bool(self.is_dense);
    }
}
