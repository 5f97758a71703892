//! # rigcal-factors
//!
//! The factors of rigcal, one file per factor, each with its math (residual, frames, units,
//! noise) in its doc comment and analytic Jacobians checked against central differences in its
//! tests; and the graph file formats (g2o) that turn files into factors and values.
//!
//! What it is not for: solving (that is `rigcal-engine`) or reading sensor recordings (that is
//! `rigcal-sensors`).
//!
//! Adding a factor: one new file here with a struct, `#[typetag::serde] impl Factor`, its
//! doc-commented math and a Jacobian test using `rigcal_engine::numeric::check_jacobians`; then
//! a `pub mod` line below. Nothing in the engine changes.

pub mod between_se2;
pub mod between_se3;
pub mod chordal_initialization;
pub mod g2o;
pub mod prior_se2;
pub mod prior_se3;

pub use between_se2::BetweenSE2;
pub use between_se3::BetweenSE3;
pub use prior_se2::PriorSE2;
pub use prior_se3::PriorSE3;
