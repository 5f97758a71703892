//! # rigcal-sensors
//!
//! Sensor plugins: the layer that turns recordings into variables and factors of a calibration.
//!
//! * [`sensor`]: the [`Sensor`] plugin trait; [`plugins`]: LiDAR, camera, IMU, pose source;
//!   [`source`]: where a trajectory comes from; [`problem`]: the [`CalibrationProblem`] they fill.
//! * [`checkerboard_detection`]: checkerboard inner corners in an image, in board order;
//!   [`board_segmentation`]: the board's returns in a LiDAR cloud.
//!
//! Depends on `rigcal-io` (the readers, with the rosbag2 `.db3` reader on), `rigcal-lio` (the
//! LiDAR plugin's `odometry` source), `rigcal-factors` and `rigcal-engine`, and the chessboard
//! detector. What it is not for: reading files (`rigcal-io`), the odometry itself (`rigcal-lio`),
//! the simulator (`rigcal-sim`, a dev-dependency of the board tests only), the factors
//! (`rigcal-factors`) and the solver (`rigcal-engine`). Layering:
//! `rigcal → rigcal-sensors → rigcal-lio → rigcal-io → rigcal-factors → rigcal-engine`.

pub mod board_segmentation;
pub mod checkerboard_detection;
pub mod plugins;
pub mod problem;
pub mod sensor;
pub mod source;

pub use problem::CalibrationProblem;
pub use rigcal_factors as factors;
pub use sensor::{LoadProgress, Sensor, SensorData, SensorError, SensorKind, TrajectoryHints};
pub use source::TrajectorySource;
