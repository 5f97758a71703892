//! Pieces shared by the text trajectory readers (TUM, KITTI, EuRoC, CSV): iteration over data
//! lines, number parsing with located errors, quaternion and rotation-matrix checks, and the
//! stamp-order check that every reader applies.
//!
//! Rules common to all readers:
//!
//! * A UTF-8 byte-order mark at the start is ignored; `\r\n` line ends are accepted.
//! * Every number must be finite (`nan`, `inf` are errors naming line, column and field).
//! * A quaternion must have a norm within [`QUATERNION_NORM_TOLERANCE`] of 1; it is then
//!   normalized. A zero quaternion is an error.
//! * A rotation matrix (KITTI) must satisfy `max |RᵀR − I| ≤ ROTATION_MATRIX_TOLERANCE` and
//!   `det R > 0`; it is then projected onto the nearest rotation.
//! * Stamps must be strictly increasing; a repeated or decreasing stamp is an error naming both
//!   lines, unless [`DuplicateStamps::KeepFirst`] asks to drop exact repeats.
//! * A file without any pose is an error.

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use nalgebra::{Matrix3, Quaternion};
use rigcal_engine::lie::{SE3, SO3};

use super::Trajectory;
use crate::error::ReadError;

/// Largest accepted `|‖q‖ − 1|` of a quaternion read from a file before it is normalized.
///
/// Ground-truth files print quaternions with 4 decimals (TUM RGB-D), which leaves norms off by up
/// to ~2·10⁻⁴; 10⁻² accepts any rounding of a unit quaternion to 3 or more decimals while still
/// rejecting quaternions that are not meant to be unit (a zero, a scaled or a garbled one).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-2;

/// Largest accepted `max |RᵀR − I|` of a rotation block read from a file (KITTI).
///
/// KITTI ground truth prints 7 significant digits (errors ~10⁻⁶); 10⁻³ accepts such rounding and
/// rejects matrices that are not rotations.
pub const ROTATION_MATRIX_TOLERANCE: f64 = 1e-3;

/// What a reader does when two consecutive data lines carry the same stamp.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DuplicateStamps {
    /// An error naming both lines (the default: a trajectory needs strictly increasing stamps).
    #[default]
    Error,
    /// Keep the first pose of a run of equal stamps and drop the others. Some published ground
    /// truth and estimates have such repeats (TUM `fr2_desk_groundtruth.txt` repeats
    /// `1311868229.5760` on lines 10862 and 10863, from 4-decimal stamps; evo's EuRoC estimate
    /// `V102.txt` repeats four stamps). A stamp *before* the previous one is still an error.
    KeepFirst,
    /// Drop a repeated stamp only when its pose is exactly the kept one (ORB-SLAM writes such
    /// repeats); a repeat with a different pose is an error naming both lines.
    DropIdentical,
}

impl std::str::FromStr for DuplicateStamps {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "error" => Ok(DuplicateStamps::Error),
            "keep-first" => Ok(DuplicateStamps::KeepFirst),
            "drop-identical" => Ok(DuplicateStamps::DropIdentical),
            _ => Err(format!("expected error, keep-first or drop-identical, got `{s}`")),
        }
    }
}

impl std::fmt::Display for DuplicateStamps {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            DuplicateStamps::Error => "error",
            DuplicateStamps::KeepFirst => "keep-first",
            DuplicateStamps::DropIdentical => "drop-identical",
        })
    }
}

/// Units of a time column.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeUnit {
    /// Seconds.
    Seconds,
    /// Milliseconds.
    Milliseconds,
    /// Microseconds.
    Microseconds,
    /// Nanoseconds.
    Nanoseconds,
}

impl TimeUnit {
    /// How many units make a second.
    pub fn per_second(self) -> i64 {
        match self {
            TimeUnit::Seconds => 1,
            TimeUnit::Milliseconds => 1_000,
            TimeUnit::Microseconds => 1_000_000,
            TimeUnit::Nanoseconds => 1_000_000_000,
        }
    }

    /// The short name (`s`, `ms`, `us`, `ns`).
    pub fn name(self) -> &'static str {
        match self {
            TimeUnit::Seconds => "s",
            TimeUnit::Milliseconds => "ms",
            TimeUnit::Microseconds => "us",
            TimeUnit::Nanoseconds => "ns",
        }
    }

    /// The unit named `s`, `sec`, `ms`, `us`, `µs`, `ns` (case-insensitive), if any.
    pub fn from_name(name: &str) -> Option<Self> {
        match name.trim().to_ascii_lowercase().as_str() {
            "s" | "sec" | "secs" | "second" | "seconds" => Some(TimeUnit::Seconds),
            "ms" | "msec" | "millisecond" | "milliseconds" => Some(TimeUnit::Milliseconds),
            "us" | "µs" | "usec" | "microsecond" | "microseconds" => Some(TimeUnit::Microseconds),
            "ns" | "nsec" | "nanosecond" | "nanoseconds" => Some(TimeUnit::Nanoseconds),
            _ => None,
        }
    }
}

/// The text without a leading UTF-8 byte-order mark.
pub(crate) fn strip_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

/// Trimmed lines with their 1-based numbers, blank lines and `#` comment lines left out.
pub(crate) fn data_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    strip_bom(text)
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
}

/// A token as shown in an error: quoted, cut to 40 characters.
pub(crate) fn shown(token: &str) -> String {
    const MAX: usize = 40;
    if token.chars().count() <= MAX {
        format!("{token:?}")
    } else {
        let cut: String = token.chars().take(MAX).collect();
        format!("{cut:?}…")
    }
}

/// Parses a finite number in 1-based `column` called `name` of `line`.
pub(crate) fn number(source: &Path, line: usize, column: usize, name: &str, token: &str) -> Result<f64, ReadError> {
    match token.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(ReadError::at_line(
            source,
            line,
            format!("column {column} ({name}): expected a finite number, got {}", shown(token)),
        )),
    }
}

/// Parses a stamp in `unit` and converts it to seconds. Integer tokens are converted exactly
/// (split into whole seconds and the remainder), so nanosecond stamps lose no more than f64
/// rounding of the result.
pub(crate) fn stamp(
    source: &Path,
    line: usize,
    column: usize,
    name: &str,
    token: &str,
    unit: TimeUnit,
) -> Result<f64, ReadError> {
    let per_second = unit.per_second();
    let token = token.trim();
    if let Ok(ticks) = token.parse::<i64>() {
        let whole = ticks / per_second;
        let rest = ticks % per_second;
        return Ok(whole as f64 + rest as f64 / per_second as f64);
    }
    let value = number(source, line, column, name, token)?;
    let seconds = value / per_second as f64;
    if seconds.is_finite() {
        Ok(seconds)
    } else {
        Err(ReadError::at_line(source, line, format!("column {column} ({name}): stamp {value} is out of range")))
    }
}

/// Checks the column count of a line.
pub(crate) fn expect_columns(
    source: &Path,
    line: usize,
    found: usize,
    expected: usize,
    names: &str,
) -> Result<(), ReadError> {
    if found == expected {
        Ok(())
    } else {
        Err(ReadError::at_line(source, line, format!("expected {expected} columns ({names}), found {found}")))
    }
}

/// A rotation from quaternion coefficients `w + x i + y j + z k` read on `line`; `names` names
/// the columns in the error (e.g. `"qx qy qz qw"`).
pub(crate) fn rotation_from_quaternion(
    source: &Path,
    line: usize,
    names: &str,
    [w, x, y, z]: [f64; 4],
) -> Result<SO3, ReadError> {
    let norm = Quaternion::new(w, x, y, z).norm();
    if norm == 0.0 {
        return Err(ReadError::at_line(
            source,
            line,
            format!("quaternion ({names}) is zero: expected a unit quaternion"),
        ));
    }
    let off = (norm - 1.0).abs();
    if off.is_nan() || off > QUATERNION_NORM_TOLERANCE {
        return Err(ReadError::at_line(
            source,
            line,
            format!(
                "quaternion ({names}) has norm {norm}: expected a unit quaternion (norm within {QUATERNION_NORM_TOLERANCE} of 1)"
            ),
        ));
    }
    SO3::from_quaternion_coeffs(w, x, y, z).ok_or_else(|| {
        ReadError::at_line(source, line, format!("quaternion ({names}): expected finite, non-zero coefficients"))
    })
}

/// A rotation from a 3x3 block read on `line` (see [`ROTATION_MATRIX_TOLERANCE`]).
pub(crate) fn rotation_from_matrix(source: &Path, line: usize, m: &Matrix3<f64>) -> Result<SO3, ReadError> {
    let orthogonality = (m.transpose() * m - Matrix3::identity()).amax();
    let det = m.determinant();
    let not_rotation =
        orthogonality.is_nan() || orthogonality > ROTATION_MATRIX_TOLERANCE || det.is_nan() || det <= 0.0;
    if not_rotation {
        return Err(ReadError::at_line(
            source,
            line,
            format!(
                "rotation block (r11 … r33): expected a rotation matrix (max |RᵀR − I| ≤ {ROTATION_MATRIX_TOLERANCE}, \
                 det > 0), got max |RᵀR − I| = {orthogonality:.3e}, det = {det:.6}"
            ),
        ));
    }
    Ok(SO3::from_matrix(m))
}

/// Collects poses in file order and checks that stamps increase strictly.
pub(crate) struct PoseSink<'a> {
    source: &'a Path,
    duplicates: DuplicateStamps,
    stamps: Vec<f64>,
    poses: Vec<SE3>,
    last: Option<(usize, f64)>,
    dropped: usize,
}

impl<'a> PoseSink<'a> {
    /// An empty sink; errors name `source` (the file whose lines the stamps are on).
    pub(crate) fn new(source: &'a Path, duplicates: DuplicateStamps) -> Self {
        Self { source, duplicates, stamps: Vec::new(), poses: Vec::new(), last: None, dropped: 0 }
    }

    /// Adds the pose of `line` at `stamp` (seconds).
    pub(crate) fn push(&mut self, line: usize, stamp: f64, pose: SE3) -> Result<(), ReadError> {
        if let Some((last_line, last_stamp)) = self.last {
            if stamp == last_stamp {
                let identical = self.poses.last() == Some(&pose);
                match self.duplicates {
                    DuplicateStamps::KeepFirst => {
                        self.dropped += 1;
                        return Ok(());
                    }
                    DuplicateStamps::DropIdentical if identical => {
                        self.dropped += 1;
                        return Ok(());
                    }
                    DuplicateStamps::DropIdentical | DuplicateStamps::Error => {}
                }
                let what = if identical { "with the same pose" } else { "with a different pose" };
                return Err(ReadError::at_line(
                    self.source,
                    line,
                    format!(
                        "stamp {stamp} repeats the stamp of line {last_line} {what}: expected strictly increasing \
                         stamps (to keep the first of each repeat: `--duplicate-stamps keep-first`, or \
                         `duplicate_stamps = \"keep-first\"` in the config's trajectory source)"
                    ),
                ));
            }
            if stamp < last_stamp {
                return Err(ReadError::at_line(
                    self.source,
                    line,
                    format!(
                        "stamp {stamp} is before stamp {last_stamp} of line {last_line}: expected strictly increasing stamps"
                    ),
                ));
            }
        }
        self.last = Some((line, stamp));
        self.stamps.push(stamp);
        self.poses.push(pose);
        Ok(())
    }

    /// The trajectory; an error if no pose was added. `file` is the file named in that error.
    pub(crate) fn finish(self, file: &Path) -> Result<Trajectory, ReadError> {
        self.finish_counted(file).map(|(t, _)| t)
    }

    /// [`PoseSink::finish`], with the number of repeated stamps dropped.
    pub(crate) fn finish_counted(self, file: &Path) -> Result<(Trajectory, usize), ReadError> {
        if self.stamps.is_empty() {
            return Err(ReadError::in_file(file, "no poses: expected at least one data line"));
        }
        Ok((Trajectory { stamps: self.stamps, poses: self.poses, ..Trajectory::default() }, self.dropped))
    }
}

/// Formats a finite f64 so that parsing it gives the same value back (Rust's shortest
/// round-trip representation).
pub(crate) fn exact(v: f64) -> String {
    format!("{v}")
}
