//! The trajectory-based LiDAR-camera calibration pipeline (the paper's method, made robust):
//! time alignment, association, closed-form initialization, two-stage / joint / sliding-window
//! estimation and the observability analysis.
//!
//! * [`time_offset`]: first time offset from the cross-correlation of angular speeds.
//! * [`association`]: SE(3) interpolation of the denser trajectory at the other's stamps, gaps,
//!   VO jumps (new map segments), motion pairs.

pub mod association;
pub mod time_offset;
