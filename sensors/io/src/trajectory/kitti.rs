//! KITTI odometry pose files (12 numbers per line) with their times file.
//!
//! Format accepted for the poses: one pose per line, 12 numbers separated by whitespace, the
//! row-major 3x4 matrix `[R | t]` of `T_world_cam` (camera `k` in the frame of camera 0 at
//! time 0; `t` in metres):
//!
//! ```text
//! r11 r12 r13 tx r21 r22 r23 ty r31 r32 r33 tz
//! ```
//!
//! The times file (`times.txt` of the KITTI odometry benchmark, or `<stem>_times.txt`) has one
//! stamp in seconds per line; line `k` is the stamp of pose `k`. In both files blank lines and
//! `#` comment lines are skipped. The files must hold the same number of entries (the error
//! says which is shorter). The rotation block must be a rotation within
//! [`ROTATION_MATRIX_TOLERANCE`](super::ROTATION_MATRIX_TOLERANCE) and is projected onto the
//! nearest rotation; every number must be finite; stamps must increase strictly.
//!
//! Without a times file, [`read_kitti`] looks for `<stem>_times.txt`, then `times.txt`, next to
//! the poses; if neither exists it is an error unless [`ReadOptions::kitti_period`] gives a
//! period, in which case pose `k` is stamped `k · period` seconds.

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::cmp::Ordering;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use rigcal_engine::lie::SE3;

use super::options::ReadOptions;
use super::text::{self, PoseSink};
use super::Trajectory;
use crate::error::{read_text, ReadError};

/// The column names of a KITTI pose line, in order.
pub const KITTI_COLUMNS: [&str; 12] = ["r11", "r12", "r13", "tx", "r21", "r22", "r23", "ty", "r31", "r32", "r33", "tz"];

/// Parses the poses of a KITTI file: `(line, pose)` in file order.
fn parse_poses(text: &str, source: &Path) -> Result<Vec<(usize, SE3)>, ReadError> {
    let names = KITTI_COLUMNS.join(" ");
    let mut poses = Vec::new();
    for (line, content) in text::data_lines(text) {
        let tokens: Vec<&str> = content.split_whitespace().collect();
        text::expect_columns(source, line, tokens.len(), KITTI_COLUMNS.len(), &names)?;
        let mut v = [0.0; 12];
        for (k, ((slot, token), name)) in v.iter_mut().zip(&tokens).zip(KITTI_COLUMNS).enumerate() {
            *slot = text::number(source, line, k + 1, name, token)?;
        }
        let [r11, r12, r13, tx, r21, r22, r23, ty, r31, r32, r33, tz] = v;
        let r = Matrix3::new(r11, r12, r13, r21, r22, r23, r31, r32, r33);
        let rotation = text::rotation_from_matrix(source, line, &r)?;
        poses.push((line, SE3::new(rotation, Vector3::new(tx, ty, tz))));
    }
    if poses.is_empty() {
        return Err(ReadError::in_file(source, "no poses: expected at least one line of 12 numbers"));
    }
    Ok(poses)
}

/// Parses a KITTI times file: `(line, stamp)` in file order.
fn parse_times(text: &str, source: &Path) -> Result<Vec<(usize, f64)>, ReadError> {
    let mut stamps = Vec::new();
    for (line, content) in text::data_lines(text) {
        let tokens: Vec<&str> = content.split_whitespace().collect();
        text::expect_columns(source, line, tokens.len(), 1, "t")?;
        let token = tokens.first().copied().unwrap_or_default();
        stamps.push((line, text::number(source, line, 1, "t", token)?));
    }
    if stamps.is_empty() {
        return Err(ReadError::in_file(source, "no stamps: expected one stamp in seconds per line"));
    }
    Ok(stamps)
}

/// Parses KITTI poses with the stamps of a times file (strict defaults). `poses_source` and
/// `times_source` name the two files in errors; stamp-order errors name lines of the times file.
pub fn parse_kitti(
    poses: &str,
    poses_source: &Path,
    times: &str,
    times_source: &Path,
) -> Result<Trajectory, ReadError> {
    parse_kitti_with(poses, poses_source, times, times_source, &ReadOptions::default())
}

/// [`parse_kitti`] with `options` (`duplicate_stamps` applies).
pub fn parse_kitti_with(
    poses: &str,
    poses_source: &Path,
    times: &str,
    times_source: &Path,
    options: &ReadOptions,
) -> Result<Trajectory, ReadError> {
    parse_kitti_counted(poses, poses_source, times, times_source, options).map(|(t, _)| t)
}

/// [`parse_kitti_with`], with the number of repeated stamps dropped ([`super::DuplicateStamps`]).
pub(crate) fn parse_kitti_counted(
    poses: &str,
    poses_source: &Path,
    times: &str,
    times_source: &Path,
    options: &ReadOptions,
) -> Result<(Trajectory, usize), ReadError> {
    let poses = parse_poses(poses, poses_source)?;
    let stamps = parse_times(times, times_source)?;
    match poses.len().cmp(&stamps.len()) {
        Ordering::Equal => {}
        Ordering::Less => {
            return Err(ReadError::in_file(
                poses_source,
                format!(
                    "{} poses but {} stamps in {}: the poses file is shorter (expected one pose per stamp)",
                    poses.len(),
                    stamps.len(),
                    times_source.display()
                ),
            ))
        }
        Ordering::Greater => {
            return Err(ReadError::in_file(
                times_source,
                format!(
                    "{} stamps but {} poses in {}: the times file is shorter (expected one stamp per pose)",
                    stamps.len(),
                    poses.len(),
                    poses_source.display()
                ),
            ))
        }
    }
    let mut sink = PoseSink::new(times_source, options.duplicate_stamps);
    for ((line, stamp), (_, pose)) in stamps.into_iter().zip(poses) {
        sink.push(line, stamp, pose)?;
    }
    sink.finish_counted(poses_source)
}

/// Parses KITTI poses without a times file: pose `k` gets stamp `k · period` seconds.
/// `period` must be finite and positive.
pub fn parse_kitti_with_period(poses: &str, source: &Path, period: f64) -> Result<Trajectory, ReadError> {
    if !(period.is_finite() && period > 0.0) {
        return Err(ReadError::in_file(source, format!("KITTI period {period}: expected a finite period > 0 s")));
    }
    let poses = parse_poses(poses, source)?;
    let mut sink = PoseSink::new(source, Default::default());
    for (k, (line, pose)) in poses.into_iter().enumerate() {
        sink.push(line, k as f64 * period, pose)?;
    }
    sink.finish(source)
}

/// The times file that belongs to `poses_path`: `<stem>_times.txt`, then `times.txt`, in the same
/// folder, the first that exists.
pub fn find_kitti_times(poses_path: &Path) -> Option<PathBuf> {
    let dir = poses_path.parent().unwrap_or_else(|| Path::new(""));
    let mut candidates = Vec::new();
    if let Some(stem) = poses_path.file_stem().and_then(|s| s.to_str()) {
        candidates.push(dir.join(format!("{stem}_times.txt")));
    }
    candidates.push(dir.join("times.txt"));
    candidates.into_iter().find(|c| c.is_file() && c != poses_path)
}

/// Reads a KITTI poses file with its times file (strict defaults). Without `times_path`, the
/// times file is looked for with [`find_kitti_times`]; none found is an error.
pub fn read_kitti(poses_path: &Path, times_path: Option<&Path>) -> Result<Trajectory, ReadError> {
    read_kitti_with(poses_path, times_path, &ReadOptions::default())
}

/// [`read_kitti`] with `options`: `kitti_period` stamps the poses when no times file is given
/// or found.
pub fn read_kitti_with(
    poses_path: &Path,
    times_path: Option<&Path>,
    options: &ReadOptions,
) -> Result<Trajectory, ReadError> {
    read_kitti_counted(poses_path, times_path, options).map(|(t, _)| t)
}

/// [`read_kitti_with`], with the number of repeated stamps dropped ([`super::DuplicateStamps`]).
pub(crate) fn read_kitti_counted(
    poses_path: &Path,
    times_path: Option<&Path>,
    options: &ReadOptions,
) -> Result<(Trajectory, usize), ReadError> {
    let poses = read_text(poses_path)?;
    let times_path = match times_path {
        Some(p) => Some(p.to_path_buf()),
        None => find_kitti_times(poses_path),
    };
    match (times_path, options.kitti_period) {
        (Some(times_path), _) => {
            let times = read_text(&times_path)?;
            parse_kitti_counted(&poses, poses_path, &times, &times_path, options)
        }
        (None, Some(period)) => parse_kitti_with_period(&poses, poses_path, period).map(|t| (t, 0)),
        (None, None) => {
            let stem = poses_path.file_stem().and_then(|s| s.to_str()).unwrap_or("poses");
            Err(ReadError::in_file(
                poses_path,
                format!(
                    "KITTI poses have no stamps: expected a times file ({stem}_times.txt or times.txt next to the \
                     poses, or given explicitly), or a period in ReadOptions::kitti_period"
                ),
            ))
        }
    }
}

/// Writes the poses as KITTI text: one row-major `[R | t]` line of 12 numbers per pose, in
/// shortest round-trip form. Stamps are not part of the format: see [`write_kitti_times`].
pub fn write_kitti(trajectory: &Trajectory) -> String {
    let mut out = String::new();
    for pose in &trajectory.poses {
        let r = pose.rotation.matrix();
        let t = &pose.translation;
        let rows: Vec<String> = r
            .row_iter()
            .zip(t.iter())
            .map(|(row, t)| {
                let mut v: Vec<String> = row.iter().map(|x| text::exact(*x)).collect();
                v.push(text::exact(*t));
                v.join(" ")
            })
            .collect();
        let _ = writeln!(out, "{}", rows.join(" "));
    }
    out
}

/// Writes the stamps as a KITTI times file: one stamp in seconds per line, shortest round-trip
/// form.
pub fn write_kitti_times(trajectory: &Trajectory) -> String {
    let mut out = String::new();
    for t in &trajectory.stamps {
        let _ = writeln!(out, "{}", text::exact(*t));
    }
    out
}
