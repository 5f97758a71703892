//! # rigcal-sensors
//!
//! Sensor plugins, recording readers (trajectories, MCAP / ROS 2 bags, point clouds) and the rig
//! simulator: the layer that turns recordings into variables and factors.
//!
//! What it is not for: the factors themselves (`rigcal-factors`) and the solver
//! (`rigcal-engine`). It is filled by the sensors-and-recordings issue; for now it only fixes its
//! place in the layering (`rigcal → rigcal-sensors → rigcal-factors → rigcal-engine`).

pub use rigcal_factors as factors;
