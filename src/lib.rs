//! # rigcal
//!
//! Calibrates multi-sensor rigs (LiDAR, camera, IMU) on one factor-graph engine. This root
//! package is the facade: it re-exports the layers ([`engine`], [`factors`], [`io`], [`lio`],
//! [`sensors`], [`sim`]) and holds the command-line front end's building blocks. The layers
//! depend only downwards: `rigcal → rigcal-sensors → rigcal-lio → rigcal-io → rigcal-factors →
//! rigcal-engine`, and `rigcal-sim → rigcal-io`.

pub mod calibrate;
pub mod calibration_output;
pub mod config;
pub mod evaluation;
pub mod fuzzing;
pub mod inspect;
pub mod interrupt;
pub mod output;
pub mod simulate;
pub mod solve;
pub mod study;
pub mod visualize;

pub use rigcal_engine as engine;
pub use rigcal_factors as factors;
pub use rigcal_io as io;
pub use rigcal_lio as lio;
pub use rigcal_sensors as sensors;
pub use rigcal_sim as sim;
