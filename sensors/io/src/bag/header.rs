//! `builtin_interfaces/msg/Time` and `std_msgs/msg/Header`, the stamp and frame of every stamped
//! ROS 2 message.
//!
//! CDR layout:
//!
//! ```text
//! Time   { int32 sec; uint32 nanosec }             // 8 bytes, 4-aligned
//! Header { Time stamp; string frame_id }
//! ```
//!
//! ROS 1 (see [`super::ros1_decode`]) serializes `time` as `uint32 sec; uint32 nsec` and puts a
//! `uint32 seq` before the stamp of a Header; both are read into the same types (`seq` is
//! dropped, `sec` must fit the `int32` of ROS 2).
//!
//! A stamp is `sec + nanosec·1e-9` seconds (usually since the Unix epoch, or since the start of a
//! simulation when `use_sim_time` was on); `nanosec` must be below 1e9.

use super::cdr::{nested, CdrMessage, CdrReader, DecodeError, DecodeResult};
use super::cdr_write::CdrWriter;

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, `0..1_000_000_000`.
    pub nanosec: u32,
}

impl Time {
    /// The stamp in seconds (as `f64`; sub-microsecond resolution for epoch stamps).
    pub fn seconds(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// The stamp in nanoseconds.
    pub fn nanos(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    /// The stamp nearest to `t` seconds (saturating at the `i32` range of `sec`).
    pub fn from_seconds(t: f64) -> Self {
        let ns = (t * 1e9).round();
        let ns = if ns.is_finite() { ns as i64 } else { 0 };
        Self::from_nanos(ns)
    }

    /// The stamp of `ns` nanoseconds (saturating at the `i32` range of `sec`).
    pub fn from_nanos(ns: i64) -> Self {
        let sec = ns.div_euclid(1_000_000_000);
        let nanosec = ns.rem_euclid(1_000_000_000) as u32;
        let sec = sec.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
        Self { sec, nanosec }
    }

    /// Reads a `Time` from `r`, checking `nanosec < 1e9` (ROS 1: an unsigned `sec` below 2^31,
    /// the field called `nsec`).
    pub fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        let (sec, ns_name) = if r.is_ros1() {
            let sec = r.u32("sec")?;
            let sec = i32::try_from(sec)
                .map_err(|_| r.error("sec", format!("{sec} s is beyond the int32 seconds of a ROS 2 stamp")))?;
            (sec, "nsec")
        } else {
            (r.i32("sec")?, "nanosec")
        };
        let nanosec = r.u32(ns_name)?;
        if nanosec >= 1_000_000_000 {
            return Err(r.error(ns_name, format!("expected < 1000000000, got {nanosec}")));
        }
        Ok(Self { sec, nanosec })
    }

    /// Writes a `Time`.
    pub fn write(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Header {
    /// Acquisition stamp.
    pub stamp: Time,
    /// Frame the data is expressed in.
    pub frame_id: String,
}

impl Header {
    /// A header at `t` seconds in `frame_id`.
    pub fn new(t: f64, frame_id: impl Into<String>) -> Self {
        Self { stamp: Time::from_seconds(t), frame_id: frame_id.into() }
    }

    /// Reads a nested header field called `name`.
    pub fn read_field(r: &mut CdrReader<'_>, name: &str) -> DecodeResult<Self> {
        nested(r, name, Self::read)
    }
}

impl CdrMessage for Header {
    const TYPE_NAME: &'static str = "std_msgs/msg/Header";

    fn read(r: &mut CdrReader<'_>) -> DecodeResult<Self> {
        if r.is_ros1() {
            r.u32("seq")?;
        }
        let stamp = nested(r, "stamp", Time::read)?;
        let frame_id = r.string("frame_id")?;
        Ok(Self { stamp, frame_id })
    }

    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }
}

/// Checks that every value is finite; the error names `field` and shows the values.
pub fn check_finite(field: &str, values: &[f64]) -> Result<(), DecodeError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(DecodeError::new(field, format!("expected finite numbers, got {values:?}")))
    }
}
