//! Choosing the trajectory reader: [`TrajectoryFormat`], its detection from a file's name and
//! content, and [`read_trajectory`].
//!
//! Detection ([`detect`]):
//!
//! 1. by extension: `.tum` is TUM, `.kitti` is KITTI;
//! 2. by content, from the first non-blank line and the first data line:
//!    - a first line `#timestamp…` with commas (the EuRoC header) is EuRoC;
//!    - a first line that is not a `#` comment and has a field that is not a number is a CSV
//!      header (CSV);
//!    - otherwise the first data line decides: 12 whitespace-separated numbers is KITTI, 8 is TUM,
//!      8 or more comma-separated numbers is EuRoC (headerless);
//! 3. otherwise `.csv` is CSV; anything else is an error naming what was found.

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use super::options::ReadOptions;
use super::text;
use super::{csv, euroc, kitti, tum, Trajectory};
use crate::error::{read_text, ReadError};

/// A trajectory file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TrajectoryFormat {
    /// TUM RGB-D `t tx ty tz qx qy qz qw` ([`tum`]).
    Tum,
    /// KITTI 3x4 pose rows with a times file ([`kitti`]).
    Kitti,
    /// EuRoC MAV CSV, ns stamps, quaternion w first ([`euroc`]).
    Euroc,
    /// CSV with a header naming the columns ([`csv`]).
    Csv,
}

impl TrajectoryFormat {
    /// The lower-case name (`tum`, `kitti`, `euroc`, `csv`), as accepted by [`FromStr`].
    pub fn name(self) -> &'static str {
        match self {
            TrajectoryFormat::Tum => "tum",
            TrajectoryFormat::Kitti => "kitti",
            TrajectoryFormat::Euroc => "euroc",
            TrajectoryFormat::Csv => "csv",
        }
    }
}

impl fmt::Display for TrajectoryFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for TrajectoryFormat {
    type Err = String;

    /// `tum`, `kitti`, `euroc` or `csv`, case-insensitive.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "tum" => Ok(TrajectoryFormat::Tum),
            "kitti" => Ok(TrajectoryFormat::Kitti),
            "euroc" => Ok(TrajectoryFormat::Euroc),
            "csv" => Ok(TrajectoryFormat::Csv),
            _ => Err(format!("unknown trajectory format {}: expected tum, kitti, euroc or csv", text::shown(s))),
        }
    }
}

/// Whether every field parses as a number.
fn all_numbers(fields: &[&str]) -> bool {
    !fields.is_empty() && fields.iter().all(|f| f.trim().parse::<f64>().is_ok())
}

/// Detects the format of `content`, the text of `path` (see the module doc for the rules).
pub fn detect(path: &Path, content: &str) -> Result<TrajectoryFormat, ReadError> {
    let extension = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    match extension.as_deref() {
        Some("tum") => return Ok(TrajectoryFormat::Tum),
        Some("kitti") => return Ok(TrajectoryFormat::Kitti),
        _ => {}
    }
    let first = text::strip_bom(content).lines().map(str::trim).find(|l| !l.is_empty());
    if let Some(first) = first {
        if let Some(comment) = first.strip_prefix('#') {
            if comment.trim_start().to_ascii_lowercase().starts_with("timestamp") && comment.contains(',') {
                return Ok(TrajectoryFormat::Euroc);
            }
        } else {
            let fields: Vec<&str> = first.split([',', ';', '\t', ' ']).filter(|f| !f.trim().is_empty()).collect();
            if !all_numbers(&fields) {
                return Ok(TrajectoryFormat::Csv);
            }
        }
    }
    if let Some((_, data)) = text::data_lines(content).next() {
        let by_comma: Vec<&str> = data.split(',').collect();
        if by_comma.len() >= 8 && all_numbers(&by_comma) {
            return Ok(TrajectoryFormat::Euroc);
        }
        let by_space: Vec<&str> = data.split_whitespace().collect();
        if all_numbers(&by_space) {
            match by_space.len() {
                12 => return Ok(TrajectoryFormat::Kitti),
                8 => return Ok(TrajectoryFormat::Tum),
                _ => {}
            }
        }
    }
    if extension.as_deref() == Some("csv") {
        return Ok(TrajectoryFormat::Csv);
    }
    let what = match text::data_lines(content).next() {
        Some((line, data)) => format!("line {line} is {}", text::shown(data)),
        None => "no data line".to_string(),
    };
    Err(ReadError::in_file(
        path,
        format!(
            "cannot tell the trajectory format ({what}): expected 8 numbers (TUM), 12 numbers (KITTI), a \
             #timestamp header or ≥ 8 comma-separated numbers (EuRoC), or a CSV header; or name the format"
        ),
    ))
}

/// Reads a trajectory file in `format`, or in the detected format when `None` (strict defaults;
/// KITTI looks for its times file next to the poses).
pub fn read_trajectory(path: &Path, format: Option<TrajectoryFormat>) -> Result<Trajectory, ReadError> {
    read_trajectory_with(path, format, &ReadOptions::default())
}

/// [`read_trajectory`] with `options`.
pub fn read_trajectory_with(
    path: &Path,
    format: Option<TrajectoryFormat>,
    options: &ReadOptions,
) -> Result<Trajectory, ReadError> {
    read_trajectory_counted(path, format, options).map(|(t, _)| t)
}

/// [`read_trajectory_with`], with the number of repeated stamps the reader dropped
/// ([`ReadOptions::duplicate_stamps`]), for a summary to report.
pub fn read_trajectory_counted(
    path: &Path,
    format: Option<TrajectoryFormat>,
    options: &ReadOptions,
) -> Result<(Trajectory, usize), ReadError> {
    let content = read_text(path)?;
    let format = match format {
        Some(f) => f,
        None => detect(path, &content)?,
    };
    match format {
        TrajectoryFormat::Tum => tum::parse_tum_counted(&content, path, options),
        TrajectoryFormat::Euroc => euroc::parse_euroc_counted(&content, path, options),
        TrajectoryFormat::Csv => csv::parse_csv_counted(&content, path, options),
        TrajectoryFormat::Kitti => kitti::read_kitti_counted(path, None, options),
    }
}
