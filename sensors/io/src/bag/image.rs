//! Images: `sensor_msgs/msg/Image` (raw pixels) and `sensor_msgs/msg/CompressedImage` (JPEG /
//! PNG / … bytes). Pixels are kept as bytes; nothing is decoded.
//!
//! # CDR layout
//!
//! ```text
//! Image           { Header header; uint32 height; uint32 width; string encoding;
//!                   uint8 is_bigendian; uint32 step; sequence<uint8> data }
//! CompressedImage { Header header; string format; sequence<uint8> data }
//! ```
//!
//! `step` is the row length in bytes; `data` holds `step · height` bytes (checked when decoding).
//! `encoding` names the pixel layout (`rgb8`, `bgr8`, `mono8`, `mono16`, `bayer_rggb8`, `32FC1`,
//! …); `format` the compression (`jpeg`, `png`, or e.g. `rgb8; jpeg compressed bgr8`). The frame
//! is the camera's optical frame `header.frame_id`.

use super::cdr::{CdrMessage, CdrReader, DecodeResult};
use super::cdr_write::CdrWriter;
use super::header::Header;

/// `sensor_msgs/msg/Image`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Image {
    /// Stamp and optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`rgb8`, `mono16`, …).
    pub encoding: String,
    /// Whether multi-byte pixel values are big-endian.
    pub is_bigendian: bool,
    /// Row length in bytes.
    pub step: u32,
    /// `step · height` bytes of pixels.
    pub data: Vec<u8>,
}

impl CdrMessage for Image {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/Image";

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let header = Header::read_field(r, "header")?;
        let height = r.u32("height")?;
        let width = r.u32("width")?;
        let encoding = r.string("encoding")?;
        let is_bigendian = r.u8("is_bigendian")? != 0;
        let step = r.u32("step")?;
        let data = r.byte_seq("data")?;
        let expected = u64::from(step) * u64::from(height);
        if expected != data.len() as u64 {
            return Err(r.error(
                "data",
                format!("expected step·height = {step}·{height} = {expected} bytes, got {}", data.len()),
            ));
        }
        if height > 0 && u64::from(step) < u64::from(width) {
            return Err(r.error("step", format!("expected at least width = {width} bytes per row, got {step}")));
        }
        Ok(Self { header, height, width, encoding, is_bigendian, step, data })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(u8::from(self.is_bigendian));
        w.u32(self.step);
        w.byte_seq(&self.data);
    }
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CompressedImage {
    /// Stamp and optical frame.
    pub header: Header,
    /// Compression format (`jpeg`, `png`, …).
    pub format: String,
    /// The compressed bytes.
    pub data: Vec<u8>,
}

impl CdrMessage for CompressedImage {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/CompressedImage";

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let header = Header::read_field(r, "header")?;
        let format = r.string("format")?;
        let data = r.byte_seq("data")?;
        Ok(Self { header, format, data })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.format);
        w.byte_seq(&self.data);
    }
}

/// An image read from a bag topic: raw or compressed.
#[derive(Clone, Debug, PartialEq)]
pub enum ImageMessage {
    /// A `sensor_msgs/msg/Image`.
    Raw(Image),
    /// A `sensor_msgs/msg/CompressedImage`.
    Compressed(CompressedImage),
}

impl ImageMessage {
    /// The header.
    pub fn header(&self) -> &Header {
        match self {
            ImageMessage::Raw(i) => &i.header,
            ImageMessage::Compressed(i) => &i.header,
        }
    }

    /// The stamp in seconds.
    pub fn stamp(&self) -> f64 {
        self.header().stamp.seconds()
    }

    /// The pixel or compressed bytes.
    pub fn data(&self) -> &[u8] {
        match self {
            ImageMessage::Raw(i) => &i.data,
            ImageMessage::Compressed(i) => &i.data,
        }
    }
}
