//! `livox_ros_driver/CustomMsg` and `livox_ros_driver2/CustomMsg`: the Livox drivers' own point
//! message (`xfer_format = 1`, what FAST-LIO and most Livox pipelines record), and its
//! conversion to [`PointCloud`].
//!
//! # Layout (the drivers' `msg/CustomMsg.msg` and `msg/CustomPoint.msg`)
//!
//! ```text
//! CustomPoint { uint32 offset_time;            // ns after timebase
//!               float32 x; float32 y; float32 z;  // m
//!               uint8 reflectivity; uint8 tag; uint8 line }
//! CustomMsg   { Header header; uint64 timebase; // ns since the epoch, time of the first point
//!               uint32 point_num; uint8 lidar_id; uint8[3] rsvd; CustomPoint[] points }
//! ```
//!
//! Both drivers define the same fields (ROS 1 and ROS 2 serializations are read alike, see
//! [`super::ros1_decode`]). `point_num` must equal the number of points.
//!
//! # Conversion
//!
//! Positions are `x y z`; channels `reflectivity`, `tag`, `line` and `offset_time`, the latter in
//! ns **after the header stamp** (`offset_time + timebase − stamp`; the drivers set the stamp to
//! `timebase`, so the values are then the message's own), so that the per-point time convention
//! is that of a Livox PointCloud2 with `offset_time` ([`super::point_formats`]).

use super::cdr::{nested_seq, same_type, CdrMessage, CdrReader, DecodeError, DecodeResult};
use super::cdr_write::CdrWriter;
use super::header::Header;
use crate::pointcloud::{Channel, PointCloud};
use nalgebra::Vector3;

/// One point of a [`LivoxCustomMsg`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LivoxPoint {
    /// ns after the message's `timebase`.
    pub offset_time: u32,
    /// Position (m).
    pub x: f32,
    /// Position (m).
    pub y: f32,
    /// Position (m).
    pub z: f32,
    /// Reflectivity, 0–255.
    pub reflectivity: u8,
    /// Return / noise tag bits.
    pub tag: u8,
    /// Laser line number.
    pub line: u8,
}

/// `livox_ros_driver/CustomMsg` (also `livox_ros_driver2/CustomMsg`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LivoxCustomMsg {
    /// Stamp and LiDAR frame.
    pub header: Header,
    /// Time of the first point, ns since the epoch.
    pub timebase: u64,
    /// Number of points (equal to `points.len()`).
    pub point_num: u32,
    /// Device id.
    pub lidar_id: u8,
    /// Reserved bytes.
    pub rsvd: [u8; 3],
    /// The points.
    pub points: Vec<LivoxPoint>,
}

/// The type names of the Livox custom message (both drivers; `pkg/Type` is accepted too).
pub const LIVOX_CUSTOM_TYPES: [&str; 2] = ["livox_ros_driver/msg/CustomMsg", "livox_ros_driver2/msg/CustomMsg"];

/// Whether `type_name` is a Livox custom message.
pub fn is_livox_custom(type_name: &str) -> bool {
    LIVOX_CUSTOM_TYPES.iter().any(|t| same_type(t, type_name))
}

/// Smallest size of a `CustomPoint` (both serializations).
const MIN_POINT_BYTES: usize = 4 + 12 + 3;

impl LivoxCustomMsg {
    /// The points as a [`PointCloud`] (see the module documentation).
    pub fn to_point_cloud(&self) -> Result<PointCloud, DecodeError> {
        // i128: the difference of a u64 and an i64 stamp always fits.
        let shift = (i128::from(self.timebase) - i128::from(self.header.stamp.nanos())) as f64;
        let n = self.points.len();
        let mut points = Vec::with_capacity(n);
        let mut ch: [Vec<f64>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
        for p in &self.points {
            points.push(Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z)));
            ch[0].push(f64::from(p.offset_time) + shift);
            ch[1].push(f64::from(p.reflectivity));
            ch[2].push(f64::from(p.tag));
            ch[3].push(f64::from(p.line));
        }
        let [offset_time, reflectivity, tag, line] = ch;
        let channels = vec![
            Channel { name: "offset_time".into(), values: offset_time },
            Channel { name: "reflectivity".into(), values: reflectivity },
            Channel { name: "tag".into(), values: tag },
            Channel { name: "line".into(), values: line },
        ];
        Ok(PointCloud {
            points,
            channels,
            width: n,
            height: 1,
            stamp: Some(self.header.stamp.seconds()),
            frame_id: Some(self.header.frame_id.clone()),
        })
    }
}

impl CdrMessage for LivoxCustomMsg {
    const TYPE_NAME: &'static str = "livox_ros_driver2/msg/CustomMsg";

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let header = Header::read_field(r, "header")?;
        let timebase = r.u64("timebase")?;
        let point_num = r.u32("point_num")?;
        let lidar_id = r.u8("lidar_id")?;
        let rsvd = [r.u8("rsvd")?, r.u8("rsvd")?, r.u8("rsvd")?];
        let points = nested_seq(r, "points", MIN_POINT_BYTES, |r| {
            Ok(LivoxPoint {
                offset_time: r.u32("offset_time")?,
                x: r.f32("x")?,
                y: r.f32("y")?,
                z: r.f32("z")?,
                reflectivity: r.u8("reflectivity")?,
                tag: r.u8("tag")?,
                line: r.u8("line")?,
            })
        })?;
        if points.len() != point_num as usize {
            return Err(r.error("point_num", format!("{point_num}, but the message has {} points", points.len())));
        }
        Ok(Self { header, timebase, point_num, lidar_id, rsvd, points })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u64(self.timebase);
        w.u32(self.point_num);
        w.u8(self.lidar_id);
        for b in self.rsvd {
            w.u8(b);
        }
        w.seq_len(self.points.len());
        for p in &self.points {
            w.u32(p.offset_time);
            w.f32(p.x);
            w.f32(p.y);
            w.f32(p.z);
            w.u8(p.reflectivity);
            w.u8(p.tag);
            w.u8(p.line);
        }
    }
}
