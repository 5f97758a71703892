//! The error every step of the LiDAR-inertial odometry returns ([`LioError`]): bad input (empty
//! scans, stamps that go backwards, no IMU between frames, non-finite values) and bad options.
//! The front end never panics on input; it reports what was wrong and where (stamps in seconds).

use thiserror::Error;

/// Why the LiDAR-inertial odometry could not take an input or process a frame.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LioError {
    /// An option is out of its range.
    #[error("LIO option `{name}` must be {expected}, got {value}")]
    InvalidOption {
        /// The option's name.
        name: &'static str,
        /// What it must be.
        expected: &'static str,
        /// What it was.
        value: String,
    },
    /// A scan has no usable (finite, in-range) point.
    #[error("LiDAR frame at {stamp_s} s has no usable point ({raw} raw points)")]
    EmptyScan {
        /// Frame start, seconds.
        stamp_s: f64,
        /// Raw points in the frame.
        raw: usize,
    },
    /// A scan's per-point arrays disagree in length or hold a bad time offset.
    #[error("LiDAR frame at {stamp_s} s is malformed: {reason}")]
    MalformedScan {
        /// Frame start, seconds.
        stamp_s: f64,
        /// What is wrong.
        reason: String,
    },
    /// A LiDAR frame does not start after the previous one.
    #[error("LiDAR frame stamps must increase: {stamp_s} s after {previous_s} s")]
    NonMonotonicScan {
        /// The previous frame's start, seconds.
        previous_s: f64,
        /// The offending frame's start, seconds.
        stamp_s: f64,
    },
    /// An IMU sample does not come after the previous one.
    #[error("IMU stamps must increase: {stamp_s} s after {previous_s} s")]
    NonMonotonicImu {
        /// The previous sample's stamp, seconds.
        previous_s: f64,
        /// The offending sample's stamp, seconds.
        stamp_s: f64,
    },
    /// A measurement or stamp is NaN or infinite.
    #[error("non-finite {what} at {stamp_s} s")]
    NonFinite {
        /// Which value.
        what: &'static str,
        /// Its stamp, seconds.
        stamp_s: f64,
    },
    /// No IMU sample lies between the previous state and the end of a frame.
    #[error("no IMU sample between {from_s} s and {to_s} s (IMU buffer ends at {last_s:?} s)")]
    NoImu {
        /// Start of the interval to propagate over, seconds.
        from_s: f64,
        /// End of the interval, seconds.
        to_s: f64,
        /// Stamp of the newest buffered IMU sample, if any.
        last_s: Option<f64>,
    },
    /// IMU samples exist, but with a gap longer than the allowed hold time.
    #[error("IMU gap of {gap_s} s around {at_s} s exceeds the allowed {max_gap_s} s")]
    ImuGap {
        /// Length of the gap, seconds.
        gap_s: f64,
        /// Where it is, seconds.
        at_s: f64,
        /// The option `max_imu_gap_s`.
        max_gap_s: f64,
    },
    /// The filter's information matrix was not positive definite (diverged state).
    #[error("LIO update at {stamp_s} s: information matrix not positive definite")]
    Singular {
        /// Frame start, seconds.
        stamp_s: f64,
    },
    /// The initial state could not be found from the IMU.
    #[error("LIO initialization at {stamp_s} s: {reason}")]
    Initialization {
        /// Start of the initialization window, seconds.
        stamp_s: f64,
        /// What was wrong.
        reason: String,
    },
    /// The odometry lost the map or its state left the plausible range.
    #[error("LIO diverged at the frame of {stamp_s} s: {reason}")]
    Diverged {
        /// Frame start, seconds.
        stamp_s: f64,
        /// What showed it.
        reason: String,
    },
    /// The sliding-window smoother could not build, solve or marginalize its window.
    #[error("LIO smoother at the frame of {stamp_s} s: {reason}")]
    Smoother {
        /// Reference time of the frame, seconds.
        stamp_s: f64,
        /// What failed.
        reason: String,
    },
}
