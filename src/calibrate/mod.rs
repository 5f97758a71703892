//! The trajectory-based LiDAR-camera calibration pipeline (the paper's method, made robust):
//! time alignment, association, closed-form initialization, two-stage / joint / sliding-window
//! estimation and the observability analysis.
//!
//! * [`time_offset`]: first time offset from the cross-correlation of angular speeds.
//! * [`association`]: SE(3) interpolation of the denser trajectory at the other's stamps, gaps,
//!   VO jumps (new map segments), motion pairs.
//! * [`refine`]: nonlinear hand-eye with scale and time offset, marginal covariance, weak
//!   directions held.
//! * [`trajectory_fusion`]: the camera trajectory optimized with the LiDAR trajectory as prior
//!   (two-stage stage one; with `X` and `δ` free, the joint problem).
//! * [`pipeline`]: the whole calibration from two trajectories, in the mode asked for.

pub mod association;
pub mod pipeline;
pub mod refine;
pub mod time_offset;
pub mod trajectory_fusion;
