//! [`SimulationError`]: what the simulator returns for bad settings or failed output.

use std::path::PathBuf;

/// An error of the rig simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimulationError {
    /// A setting is out of range or inconsistent; `field` is its dotted path in the
    /// simulation config (`lidar.points_per_frame`).
    #[error("simulation setting `{field}`: expected {expected}, got {got}")]
    Config {
        /// Dotted path of the setting.
        field: String,
        /// What a valid value looks like.
        expected: String,
        /// The value given.
        got: String,
    },
    /// The caller's `should_stop` hook stopped the simulation (Ctrl-C) before its end.
    #[error("the simulation was interrupted before its end")]
    Interrupted,
    /// Writing an output file failed.
    #[error("cannot write {path}: {message}")]
    Output {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

impl SimulationError {
    /// A [`SimulationError::Config`] for `field`.
    pub fn config(field: impl Into<String>, expected: impl Into<String>, got: impl std::fmt::Display) -> Self {
        SimulationError::Config { field: field.into(), expected: expected.into(), got: got.to_string() }
    }

    /// The error with its field's first path segment replaced by `table` (a model validated on
    /// its own names its settings `vo.rate_hz`; in a simulation config they are under
    /// `visual_odometry` or `lidar_odometry`).
    pub fn under(self, table: &str) -> Self {
        match self {
            SimulationError::Config { field, expected, got } => {
                let rest = field.split_once('.').map(|(_, r)| r).unwrap_or(&field);
                SimulationError::Config { field: format!("{table}.{rest}"), expected, got }
            }
            other => other,
        }
    }
}
