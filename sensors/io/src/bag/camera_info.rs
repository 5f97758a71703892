//! `sensor_msgs/msg/CameraInfo`: intrinsics, distortion, rectification and projection of a
//! camera.
//!
//! # CDR layout
//!
//! ```text
//! RegionOfInterest { uint32 x_offset; uint32 y_offset; uint32 height; uint32 width; bool do_rectify }
//! CameraInfo { Header header; uint32 height; uint32 width; string distortion_model;
//!              sequence<float64> d; float64[9] k; float64[9] r; float64[12] p;
//!              uint32 binning_x; uint32 binning_y; RegionOfInterest roi }
//! ```
//!
//! `k` is the row-major 3x3 intrinsic matrix `[fx 0 cx; 0 fy cy; 0 0 1]` in pixels of the raw
//! image, `d` the distortion coefficients of `distortion_model` (`plumb_bob`: `k1 k2 t1 t2 k3`,
//! `rational_polynomial`: 8 values, `equidistant`: `k1..k4`), `r` the row-major rectification
//! rotation (stereo), `p` the row-major 3x4 projection of the rectified image. Frame: the optical
//! frame `header.frame_id` (z forward, x right, y down).
//!
//! ROS 1's `sensor_msgs/CameraInfo` has the same layout with the matrices named `D K R P`;
//! errors of a ROS 1 message name them so.

use super::cdr::{nested, CdrMessage, CdrReader, DecodeResult};
use super::cdr_write::CdrWriter;
use super::header::Header;

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RegionOfInterest {
    /// Left edge (pixels).
    pub x_offset: u32,
    /// Top edge (pixels).
    pub y_offset: u32,
    /// Height (pixels; 0 = full image).
    pub height: u32,
    /// Width (pixels; 0 = full image).
    pub width: u32,
    /// Whether the ROI is to be rectified.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct CameraInfo {
    /// Stamp and optical frame.
    pub header: Header,
    /// Image height (pixels).
    pub height: u32,
    /// Image width (pixels).
    pub width: u32,
    /// Distortion model name (`plumb_bob`, `rational_polynomial`, `equidistant`, …).
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Row-major 3x3 intrinsic matrix.
    pub k: [f64; 9],
    /// Row-major 3x3 rectification rotation.
    pub r: [f64; 9],
    /// Row-major 3x4 projection matrix.
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

impl CameraInfo {
    /// The stamp in seconds.
    pub fn stamp(&self) -> f64 {
        self.header.stamp.seconds()
    }
}

impl CdrMessage for CameraInfo {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/CameraInfo";

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let header = Header::read_field(r, "header")?;
        let height = r.u32("height")?;
        let width = r.u32("width")?;
        let distortion_model = r.string("distortion_model")?;
        let [dn, kn, rn, pn] = if r.is_ros1() { ["D", "K", "R", "P"] } else { ["d", "k", "r", "p"] };
        let d = r.f64_seq(dn)?;
        let k = r.f64_array::<9>(kn)?;
        let rr = r.f64_array::<9>(rn)?;
        let p = r.f64_array::<12>(pn)?;
        let binning_x = r.u32("binning_x")?;
        let binning_y = r.u32("binning_y")?;
        let roi = nested(r, "roi", |r| {
            Ok(RegionOfInterest {
                x_offset: r.u32("x_offset")?,
                y_offset: r.u32("y_offset")?,
                height: r.u32("height")?,
                width: r.u32("width")?,
                do_rectify: r.bool("do_rectify")?,
            })
        })?;
        Ok(Self { header, height, width, distortion_model, d, k, r: rr, p, binning_x, binning_y, roi })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.f64_seq(&self.d);
        w.f64_array(&self.k);
        w.f64_array(&self.r);
        w.f64_array(&self.p);
        w.u32(self.binning_x);
        w.u32(self.binning_y);
        w.u32(self.roi.x_offset);
        w.u32(self.roi.y_offset);
        w.u32(self.roi.height);
        w.u32(self.roi.width);
        w.bool(self.roi.do_rectify);
    }
}
