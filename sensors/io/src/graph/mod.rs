//! Graph file formats: files that turn into factors and values of the engine.
//!
//! * [`g2o`]: g2o pose graphs (`VERTEX_SE3:QUAT`, `EDGE_SE3:QUAT`, `VERTEX_SE2`, `EDGE_SE2`),
//!   read into [`rigcal_factors::BetweenSE3`] / [`rigcal_factors::BetweenSE2`] factors and
//!   written back.
//! * [`bal`]: Bundle Adjustment in the Large problems (Snavely cameras and landmarks).

pub mod bal;
pub mod g2o;
