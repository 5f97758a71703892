//! EuRoC MAV ground-truth and estimate CSV files (`timestamp [ns], p xyz, q wxyz, …`).
//!
//! Format accepted: comma-separated lines of at least 8 numbers, in this order:
//!
//! ```text
//! #timestamp [ns], p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], …
//! ```
//!
//! * column 1: stamp in **nanoseconds** (an integer, converted exactly; a float is accepted too),
//!   unless the header's first column says `[s]`, `[ms]` or `[us]`;
//! * columns 2–4: position of the body `S` (the IMU of the EuRoC rig) in the world `R`, metres;
//! * columns 5–8: orientation `q_RS`, Hamilton quaternion, **w first**.
//!
//! Together they are `T_world_body = T_R_S`. Further columns (velocity, gyroscope and
//! accelerometer biases of the ground truth) are ignored, so both the 17-column ground truth and
//! the 8-column estimate format read. Blank lines and `#` lines (the header) are skipped; spaces
//! around the commas are allowed. The common checks apply (finite numbers, unit quaternion within
//! [`QUATERNION_NORM_TOLERANCE`](super::QUATERNION_NORM_TOLERANCE), strictly increasing stamps,
//! at least one pose).

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Vector3;
use rigcal_engine::lie::SE3;

use super::options::ReadOptions;
use super::text::{self, PoseSink, TimeUnit};
use super::Trajectory;
use crate::error::{read_text, ReadError};

/// The names of the 8 columns a EuRoC line must start with.
pub const EUROC_COLUMNS: [&str; 8] =
    ["timestamp [ns]", "p_RS_R_x", "p_RS_R_y", "p_RS_R_z", "q_RS_w", "q_RS_x", "q_RS_y", "q_RS_z"];

/// The unit of the stamps as given by a `#timestamp [unit]` header line (nanoseconds otherwise).
fn stamp_unit(text: &str) -> TimeUnit {
    let first = text::strip_bom(text).lines().map(str::trim).find(|l| !l.is_empty()).unwrap_or_default();
    let Some(header) = first.strip_prefix('#') else {
        return TimeUnit::Nanoseconds;
    };
    let column = header.split(',').next().unwrap_or_default();
    column
        .split_once('[')
        .and_then(|(_, rest)| rest.split_once(']'))
        .and_then(|(unit, _)| TimeUnit::from_name(unit))
        .unwrap_or(TimeUnit::Nanoseconds)
}

/// Parses EuRoC CSV text (strict defaults); `source` names the file in errors.
pub fn parse_euroc(text: &str, source: &Path) -> Result<Trajectory, ReadError> {
    parse_euroc_with(text, source, &ReadOptions::default())
}

/// [`parse_euroc`] with `options` (`duplicate_stamps` applies).
pub fn parse_euroc_with(text: &str, source: &Path, options: &ReadOptions) -> Result<Trajectory, ReadError> {
    parse_euroc_counted(text, source, options).map(|(t, _)| t)
}

/// [`parse_euroc_with`], with the number of repeated stamps dropped ([`super::DuplicateStamps`]).
pub(crate) fn parse_euroc_counted(
    text: &str,
    source: &Path,
    options: &ReadOptions,
) -> Result<(Trajectory, usize), ReadError> {
    let unit = stamp_unit(text);
    let stamp_name = format!("timestamp [{}]", unit.name());
    let mut sink = PoseSink::new(source, options.duplicate_stamps);
    for (line, content) in text::data_lines(text) {
        let tokens: Vec<&str> = content.split(',').map(str::trim).collect();
        if tokens.len() < EUROC_COLUMNS.len() {
            return Err(ReadError::at_line(
                source,
                line,
                format!(
                    "expected at least 8 comma-separated columns ({}, …), found {}",
                    EUROC_COLUMNS.join(", "),
                    tokens.len()
                ),
            ));
        }
        let mut v = [0.0; 8];
        for (k, ((slot, token), name)) in v.iter_mut().zip(&tokens).zip(EUROC_COLUMNS).enumerate() {
            *slot = if k == 0 {
                text::stamp(source, line, 1, &stamp_name, token, unit)?
            } else {
                text::number(source, line, k + 1, name, token)?
            };
        }
        let [t, x, y, z, qw, qx, qy, qz] = v;
        let rotation = text::rotation_from_quaternion(source, line, "q_RS_w q_RS_x q_RS_y q_RS_z", [qw, qx, qy, qz])?;
        sink.push(line, t, SE3::new(rotation, Vector3::new(x, y, z)))?;
    }
    sink.finish_counted(source)
}

/// Reads a EuRoC CSV file (strict defaults).
pub fn read_euroc(path: &Path) -> Result<Trajectory, ReadError> {
    parse_euroc(&read_text(path)?, path)
}

/// Reads a EuRoC CSV file with `options`.
pub fn read_euroc_with(path: &Path, options: &ReadOptions) -> Result<Trajectory, ReadError> {
    parse_euroc_with(&read_text(path)?, path, options)
}

/// Writes the 8-column EuRoC estimate format with its `#timestamp [ns], …` header. Stamps are
/// rounded to whole nanoseconds (f64 seconds near 1.4·10⁹ resolve ~0.2 µs, so this loses
/// nothing the stamps held); positions and quaternions are in shortest round-trip form.
pub fn write_euroc(trajectory: &Trajectory) -> String {
    let mut out = String::from(
        "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []\n",
    );
    for (t, pose) in trajectory.stamps.iter().zip(&trajectory.poses) {
        let q = pose.rotation.quaternion();
        let p = &pose.translation;
        let _ = writeln!(
            out,
            "{:.0},{},{},{},{},{},{},{}",
            t * 1e9,
            text::exact(p.x),
            text::exact(p.y),
            text::exact(p.z),
            text::exact(q.w),
            text::exact(q.i),
            text::exact(q.j),
            text::exact(q.k)
        );
    }
    out
}
