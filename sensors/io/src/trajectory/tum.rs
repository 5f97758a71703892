//! TUM RGB-D trajectory files (`t tx ty tz qx qy qz qw`).
//!
//! Format accepted: one pose per line, 8 numbers separated by whitespace (spaces or tabs):
//!
//! * `t`: stamp in seconds (any float syntax, e.g. `1305031102.160407` or `1.7e9`);
//! * `tx ty tz`: position of the body in the world frame, metres;
//! * `qx qy qz qw`: orientation of the body in the world frame (Hamilton quaternion, **w last**).
//!
//! Together they are `T_world_body`. Lines whose first non-blank character is `#` and blank lines
//! are skipped. Every number must be finite, the quaternion must be unit within
//! [`QUATERNION_NORM_TOLERANCE`](super::QUATERNION_NORM_TOLERANCE) (it is then normalized), the
//! stamps must increase strictly (see [`DuplicateStamps`](super::DuplicateStamps)), and at least
//! one pose must be present.

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Vector3;
use rigcal_engine::lie::SE3;

use super::options::ReadOptions;
use super::text::{self, PoseSink};
use super::Trajectory;
use crate::error::{read_text, ReadError};

/// The column names of a TUM line, in order.
pub const TUM_COLUMNS: [&str; 8] = ["t", "tx", "ty", "tz", "qx", "qy", "qz", "qw"];

/// Parses TUM text; `source` names the file in errors. Strict defaults ([`ReadOptions::default`]).
pub fn parse_tum(text: &str, source: &Path) -> Result<Trajectory, ReadError> {
    parse_tum_with(text, source, &ReadOptions::default())
}

/// Parses TUM text with `options` (only `duplicate_stamps` applies).
pub fn parse_tum_with(text: &str, source: &Path, options: &ReadOptions) -> Result<Trajectory, ReadError> {
    parse_tum_counted(text, source, options).map(|(t, _)| t)
}

/// [`parse_tum_with`], with the number of repeated stamps dropped ([`super::DuplicateStamps`]).
pub(crate) fn parse_tum_counted(
    text: &str,
    source: &Path,
    options: &ReadOptions,
) -> Result<(Trajectory, usize), ReadError> {
    let mut sink = PoseSink::new(source, options.duplicate_stamps);
    let names = TUM_COLUMNS.join(" ");
    for (line, content) in text::data_lines(text) {
        let tokens: Vec<&str> = content.split_whitespace().collect();
        text::expect_columns(source, line, tokens.len(), TUM_COLUMNS.len(), &names)?;
        let mut v = [0.0; 8];
        for (k, ((slot, token), name)) in v.iter_mut().zip(&tokens).zip(TUM_COLUMNS).enumerate() {
            *slot = text::number(source, line, k + 1, name, token)?;
        }
        let [t, x, y, z, qx, qy, qz, qw] = v;
        let rotation = text::rotation_from_quaternion(source, line, "qx qy qz qw", [qw, qx, qy, qz])?;
        sink.push(line, t, SE3::new(rotation, Vector3::new(x, y, z)))?;
    }
    sink.finish_counted(source)
}

/// Reads a TUM file (strict defaults).
pub fn read_tum(path: &Path) -> Result<Trajectory, ReadError> {
    parse_tum(&read_text(path)?, path)
}

/// Reads a TUM file with `options`.
pub fn read_tum_with(path: &Path, options: &ReadOptions) -> Result<Trajectory, ReadError> {
    parse_tum_with(&read_text(path)?, path, options)
}

/// Writes a trajectory as TUM text, one `t tx ty tz qx qy qz qw` line per pose, every number in
/// Rust's shortest round-trip form (reading it back gives the same stamps and translations
/// bit for bit, and the same quaternion up to renormalization, ~1e-16).
///
/// A header comment `# t tx ty tz qx qy qz qw` comes first. Covariances are not written (TUM has
/// no place for them).
pub fn write_tum(trajectory: &Trajectory) -> String {
    let mut out = String::from("# t tx ty tz qx qy qz qw\n");
    for (t, pose) in trajectory.stamps.iter().zip(&trajectory.poses) {
        let q = pose.rotation.quaternion();
        let p = &pose.translation;
        let _ = writeln!(
            out,
            "{} {} {} {} {} {} {} {}",
            text::exact(*t),
            text::exact(p.x),
            text::exact(p.y),
            text::exact(p.z),
            text::exact(q.i),
            text::exact(q.j),
            text::exact(q.k),
            text::exact(q.w)
        );
    }
    out
}
