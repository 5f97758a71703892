//! Generic CSV trajectories whose columns are found by their header names.
//!
//! Format accepted: a header line, then one pose per line with as many fields as the header.
//!
//! * Delimiter: [`CsvOptions::delimiter`], or detected from the header: `,` if it has one, else
//!   `;`, else a tab, else runs of whitespace.
//! * Header names are matched case-insensitively after trimming spaces and quotes, a leading `#`
//!   and a trailing unit in brackets (`x [m]`, `time (ns)`). The columns looked for, each
//!   first match in this order of names:
//!   - time: `t`, `time`, `timestamp`, `stamp`, `%time`, `sec`, `secs`, `seconds`, optionally with a
//!     unit suffix `_s`, `_sec`, `_ms`, `_us`, `_ns` (`timestamp_ns`, `t_s`, …);
//!   - position: `x` / `tx` / `t_x` / `p_x` / `px` / `pos_x` / `position_x` / `translation_x` /
//!     `p_rs_r_x`, or a name ending in `.position.x` (same for `y`, `z`);
//!   - orientation (Hamilton, any column order): `qx` / `q_x` / `quat_x` / `orientation_x` /
//!     `rotation_x` / `q_rs_x`, or a name ending in `.orientation.x` (same for `y`, `z`, `w`).
//!
//!   Other columns are ignored (they may hold anything). A missing column is an error listing
//!   the names that were looked for and the header that was found.
//! * Time unit: [`CsvOptions::time_unit`] if set; else the unit the name carries (suffix or
//!   bracket, `%time` of `rostopic echo -p` is nanoseconds); else seconds. Integer stamps are
//!   converted exactly.
//! * After the header, blank lines and `#` lines are skipped. The common checks apply (finite
//!   numbers, unit quaternion within
//!   [`QUATERNION_NORM_TOLERANCE`](super::QUATERNION_NORM_TOLERANCE), strictly increasing stamps,
//!   at least one pose). Poses are `T_world_body`.

#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use nalgebra::Vector3;
use rigcal_engine::lie::SE3;

use super::options::ReadOptions;
use super::text::{self, PoseSink, TimeUnit};
use super::Trajectory;
use crate::error::{read_text, ReadError};

/// Options of the generic CSV reader.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CsvOptions {
    /// Unit of the time column; `None` (default) takes it from the column name, else seconds.
    pub time_unit: Option<TimeUnit>,
    /// Field delimiter; `None` (default) detects it from the header. `' '` means runs of
    /// whitespace.
    pub delimiter: Option<char>,
}

/// Names a time column may have (before a unit suffix).
const TIME_NAMES: [&str; 8] = ["t", "time", "timestamp", "stamp", "%time", "sec", "secs", "seconds"];
/// Unit suffixes of a time column name.
const TIME_SUFFIXES: [(&str, Option<TimeUnit>); 6] = [
    ("", None),
    ("_s", Some(TimeUnit::Seconds)),
    ("_sec", Some(TimeUnit::Seconds)),
    ("_ms", Some(TimeUnit::Milliseconds)),
    ("_us", Some(TimeUnit::Microseconds)),
    ("_ns", Some(TimeUnit::Nanoseconds)),
];
/// Position name patterns; `{}` is the axis.
const POSITION_NAMES: [&str; 9] =
    ["{}", "t{}", "t_{}", "p_{}", "p{}", "pos_{}", "position_{}", "translation_{}", "p_rs_r_{}"];
/// Orientation name patterns; `{}` is the component.
const QUATERNION_NAMES: [&str; 6] = ["q{}", "q_{}", "quat_{}", "orientation_{}", "rotation_{}", "q_rs_{}"];

/// A header name as matched: lower case, trimmed of spaces, quotes, a leading `#` and a trailing
/// bracketed unit, which is returned separately.
fn normalize(name: &str) -> (String, Option<TimeUnit>) {
    let mut n = name.trim().trim_matches('"').trim_matches('\'').trim().to_lowercase();
    let mut unit = None;
    for (open, close) in [('[', ']'), ('(', ')')] {
        if n.ends_with(close) {
            if let Some(pos) = n.rfind(open) {
                let inner = n.get(pos + 1..n.len() - close.len_utf8()).unwrap_or_default();
                unit = unit.or(TimeUnit::from_name(inner));
                n.truncate(pos);
                n = n.trim().to_string();
            }
        }
    }
    let n = n.trim_start_matches('#').trim().to_string();
    (n, unit)
}

/// The delimiter of a header line.
fn detect_delimiter(header: &str) -> char {
    [',', ';', '\t'].into_iter().find(|d| header.contains(*d)).unwrap_or(' ')
}

/// Splits a line at `delimiter` (`' '`: runs of whitespace).
fn split(line: &str, delimiter: char) -> Vec<&str> {
    if delimiter == ' ' {
        line.split_whitespace().collect()
    } else {
        line.split(delimiter).map(str::trim).collect()
    }
}

/// The columns of the header.
struct Columns {
    time: usize,
    time_unit: TimeUnit,
    position: [usize; 3],
    /// `w, x, y, z`.
    quaternion: [usize; 4],
}

/// The first column whose normalized name is one of `candidates` (in candidate order) or ends in
/// `suffix`.
fn find(names: &[String], candidates: &[String], suffix: Option<&str>) -> Option<usize> {
    candidates
        .iter()
        .find_map(|c| names.iter().position(|n| n == c))
        .or_else(|| suffix.and_then(|s| names.iter().position(|n| n.ends_with(s))))
}

/// Finds the columns in the header on `line`.
fn find_columns(source: &Path, line: usize, header: &[&str], options: &CsvOptions) -> Result<Columns, ReadError> {
    let normalized: Vec<(String, Option<TimeUnit>)> = header.iter().map(|h| normalize(h)).collect();
    let names: Vec<String> = normalized.iter().map(|(n, _)| n.clone()).collect();
    let missing = |what: &str, candidates: &[String], suffix: Option<&str>| {
        let mut expected = candidates.join(", ");
        if let Some(s) = suffix {
            expected.push_str(&format!(", or a name ending in {s}"));
        }
        ReadError::at_line(
            source,
            line,
            format!(
                "header: no column for {what}: expected one of {expected} (case-insensitive); the header has: {}",
                names.join(", ")
            ),
        )
    };

    let mut time_candidates = Vec::new();
    for base in TIME_NAMES {
        for (suffix, _) in TIME_SUFFIXES {
            time_candidates.push(format!("{base}{suffix}"));
        }
    }
    let time = find(&names, &time_candidates, None).ok_or_else(|| missing("time", &time_candidates, None))?;
    let (time_name, bracket_unit) = normalized.get(time).cloned().unwrap_or_default();
    let suffix_unit = TIME_SUFFIXES
        .iter()
        .filter(|(s, _)| !s.is_empty())
        .find(|(s, _)| time_name.ends_with(s) && TIME_NAMES.contains(&time_name.trim_end_matches(s)))
        .and_then(|(_, u)| *u);
    let name_unit = if time_name == "%time" { Some(TimeUnit::Nanoseconds) } else { None };
    let time_unit = options.time_unit.or(suffix_unit).or(bracket_unit).or(name_unit).unwrap_or(TimeUnit::Seconds);

    let mut position = [0; 3];
    for (slot, axis) in position.iter_mut().zip(["x", "y", "z"]) {
        let candidates: Vec<String> = POSITION_NAMES.iter().map(|p| p.replace("{}", axis)).collect();
        let suffix = format!(".position.{axis}");
        *slot = find(&names, &candidates, Some(&suffix)).ok_or_else(|| missing(axis, &candidates, Some(&suffix)))?;
    }
    let mut quaternion = [0; 4];
    for (slot, c) in quaternion.iter_mut().zip(["w", "x", "y", "z"]) {
        let candidates: Vec<String> = QUATERNION_NAMES.iter().map(|p| p.replace("{}", c)).collect();
        let suffix = format!(".orientation.{c}");
        *slot = find(&names, &candidates, Some(&suffix))
            .ok_or_else(|| missing(&format!("q{c}"), &candidates, Some(&suffix)))?;
    }
    Ok(Columns { time, time_unit, position, quaternion })
}

/// Parses CSV text with default [`ReadOptions`]; `source` names the file in errors.
pub fn parse_csv(text: &str, source: &Path) -> Result<Trajectory, ReadError> {
    parse_csv_with(text, source, &ReadOptions::default())
}

/// Parses CSV text with `options` (`csv` and `duplicate_stamps` apply).
pub fn parse_csv_with(text: &str, source: &Path, options: &ReadOptions) -> Result<Trajectory, ReadError> {
    parse_csv_counted(text, source, options).map(|(t, _)| t)
}

/// [`parse_csv_with`], with the number of repeated stamps dropped ([`super::DuplicateStamps`]).
pub(crate) fn parse_csv_counted(
    text: &str,
    source: &Path,
    options: &ReadOptions,
) -> Result<(Trajectory, usize), ReadError> {
    let mut lines =
        text::strip_bom(text).lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty());
    let Some((header_line, header)) = lines.next() else {
        return Err(ReadError::in_file(source, "empty file: expected a header line naming the columns"));
    };
    let delimiter = options.csv.delimiter.unwrap_or_else(|| detect_delimiter(header));
    let header_fields = split(header, delimiter);
    let columns = find_columns(source, header_line, &header_fields, &options.csv)?;
    let header_names: Vec<String> = header_fields.iter().map(|h| h.trim().to_string()).collect();
    let name = |k: usize| header_names.get(k).map(String::as_str).unwrap_or("?");

    let mut sink = PoseSink::new(source, options.duplicate_stamps);
    for (line, content) in lines.filter(|(_, l)| !l.starts_with('#')) {
        let fields = split(content, delimiter);
        if fields.len() != header_fields.len() {
            return Err(ReadError::at_line(
                source,
                line,
                format!(
                    "expected {} columns (as in the header on line {header_line}), found {}",
                    header_fields.len(),
                    fields.len()
                ),
            ));
        }
        let field = |k: usize| fields.get(k).copied().unwrap_or_default();
        let value = |k: usize| text::number(source, line, k + 1, name(k), field(k));
        let t =
            text::stamp(source, line, columns.time + 1, name(columns.time), field(columns.time), columns.time_unit)?;
        let [px, py, pz] = columns.position;
        let position = Vector3::new(value(px)?, value(py)?, value(pz)?);
        let [qw, qx, qy, qz] = columns.quaternion;
        let q = [value(qw)?, value(qx)?, value(qy)?, value(qz)?];
        let names = format!("{} {} {} {}", name(qx), name(qy), name(qz), name(qw));
        let rotation = text::rotation_from_quaternion(source, line, &names, q)?;
        sink.push(line, t, SE3::new(rotation, position))?;
    }
    sink.finish_counted(source)
}

/// Reads a CSV file with default [`ReadOptions`].
pub fn read_csv(path: &Path) -> Result<Trajectory, ReadError> {
    parse_csv(&read_text(path)?, path)
}

/// Reads a CSV file with `options`.
pub fn read_csv_with(path: &Path, options: &ReadOptions) -> Result<Trajectory, ReadError> {
    parse_csv_with(&read_text(path)?, path, options)
}
