//! Bundle Adjustment in the Large (BAL) problem files: reader and writer.
//!
//! Format (whitespace separated, as in `grail.cs.washington.edu/projects/bal`):
//!
//! ```text
//! num_cameras num_points num_observations
//! camera_index point_index x y          (num_observations lines; pixels, origin at the
//!                                        image centre, y up)
//! 9 numbers per camera                  (angle-axis ω, t, f, k1, k2)
//! 3 numbers per point                   (world coordinates)
//! ```
//!
//! The numbers of the parameter section are usually one per line but any whitespace is
//! accepted. Cameras become [`SnavelyCamera`] variables `c<i>`, points [`Point3`] variables
//! `p<j>`, observations [`SnavelyReprojection`] factors with σ = 1 px, so the cost is half the
//! sum of squared reprojection errors in pixels, as Ceres's `simple_bundle_adjuster` and
//! GTSAM's `SFMExample_bal`. Errors name the file, the line and what was expected; an index
//! out of range, a non-finite number, a missing or extra number, or a camera or point that
//! no observation uses (its parameters would be undetermined) is an error.

use nalgebra::{Vector2, Vector3};
use rigcal_engine::factor::factor_as;
use rigcal_engine::{FactorGraph, Key, NoiseModel, Point3, Values};
use rigcal_factors::snavely_camera::SnavelyCamera;
use rigcal_factors::snavely_reprojection::SnavelyReprojection;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of the BAL reader and writer.
#[derive(Debug, Error)]
pub enum BalError {
    /// The file could not be read.
    #[error("{path}: {error}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// A line is malformed.
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What was wrong and what was expected.
        message: String,
    },
    /// The values given to the writer do not match the problem.
    #[error("{0}")]
    Values(String),
}

/// A BAL problem as a factor graph.
#[derive(Debug)]
pub struct BalProblem {
    /// One [`SnavelyReprojection`] per observation, in file order.
    pub graph: FactorGraph,
    /// Cameras `c0..` then points `p0..`.
    pub values: Values,
    /// Number of cameras.
    pub cameras: usize,
    /// Number of points.
    pub points: usize,
}

/// Key of camera `i`.
pub fn camera_key(i: usize) -> Key {
    Key::symbol('c', i as u64)
}

/// Key of point `j`.
pub fn point_key(j: usize) -> Key {
    Key::symbol('p', j as u64)
}

/// `true` if the text starts like a BAL file (three non-negative integers on the first line).
pub fn looks_like_bal(text: &str) -> bool {
    let first = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
    let tokens: Vec<&str> = first.split_whitespace().collect();
    tokens.len() == 3 && tokens.iter().all(|t| t.parse::<usize>().is_ok())
}

/// Reads a BAL file.
pub fn read(path: &Path) -> Result<BalProblem, BalError> {
    let text = std::fs::read_to_string(path).map_err(|error| BalError::Io { path: path.to_path_buf(), error })?;
    parse(&text, path)
}

/// Tokens with their 1-based line numbers.
struct Tokens<'a> {
    lines: std::iter::Enumerate<std::str::Lines<'a>>,
    current: std::str::SplitWhitespace<'a>,
    line: usize,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str) -> Self {
        Self { lines: text.lines().enumerate(), current: "".split_whitespace(), line: 0 }
    }
    fn next(&mut self) -> Option<(&'a str, usize)> {
        loop {
            if let Some(t) = self.current.next() {
                return Some((t, self.line));
            }
            let (i, l) = self.lines.next()?;
            self.line = i + 1;
            self.current = l.split_whitespace();
        }
    }
}

/// Parses the text of a BAL file (`path` is used in error messages).
pub fn parse(text: &str, path: &Path) -> Result<BalProblem, BalError> {
    let err = |line: usize, message: String| BalError::Parse { path: path.to_path_buf(), line, message };
    let mut tok = Tokens::new(text);
    let mut last_line = 1;
    let mut next_token = |what: &str, last_line: &mut usize| -> Result<(&str, usize), BalError> {
        match tok.next() {
            Some((t, l)) => {
                *last_line = l;
                Ok((t, l))
            }
            None => Err(err(*last_line, format!("file ends early: expected {what}"))),
        }
    };
    let mut header = [0usize; 3];
    for (k, name) in ["num_cameras", "num_points", "num_observations"].iter().enumerate() {
        let (t, l) = next_token(&format!("the header's {name}"), &mut last_line)?;
        header[k] =
            t.parse().map_err(|_| err(l, format!("header: expected {name} (a non-negative integer), found '{t}'")))?;
    }
    let [cameras, points, observations] = header;
    if cameras == 0 || points == 0 || observations == 0 {
        return Err(err(
            1,
            format!("header: {cameras} cameras, {points} points, {observations} observations: all must be positive"),
        ));
    }
    let mut obs: Vec<(usize, usize, Vector2<f64>)> = Vec::with_capacity(observations);
    let mut camera_used = vec![false; cameras];
    let mut point_used = vec![false; points];
    let number = |t: &str, l: usize, what: &str| -> Result<f64, BalError> {
        let v: f64 = t.parse().map_err(|_| err(l, format!("expected {what} (a number), found '{t}'")))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(err(l, format!("{what} is not finite ('{t}')")))
        }
    };
    for k in 0..observations {
        let what = format!("observation {k}");
        let (t, l) = next_token(&format!("the camera index of {what}"), &mut last_line)?;
        let ci: usize = t.parse().map_err(|_| err(l, format!("{what}: expected a camera index, found '{t}'")))?;
        if ci >= cameras {
            return Err(err(l, format!("{what}: camera index {ci} out of range (the header says {cameras} cameras)")));
        }
        let (t, l) = next_token(&format!("the point index of {what}"), &mut last_line)?;
        let pi: usize = t.parse().map_err(|_| err(l, format!("{what}: expected a point index, found '{t}'")))?;
        if pi >= points {
            return Err(err(l, format!("{what}: point index {pi} out of range (the header says {points} points)")));
        }
        let (t, l) = next_token(&format!("the x pixel of {what}"), &mut last_line)?;
        let x = number(t, l, &format!("{what}: x"))?;
        let (t, l) = next_token(&format!("the y pixel of {what}"), &mut last_line)?;
        let y = number(t, l, &format!("{what}: y"))?;
        camera_used[ci] = true;
        point_used[pi] = true;
        obs.push((ci, pi, Vector2::new(x, y)));
    }
    let mut values = Values::new();
    for i in 0..cameras {
        let mut p = [0.0; 9];
        for (k, v) in p.iter_mut().enumerate() {
            let what = format!("camera {i} parameter {k}");
            let (t, l) = next_token(&what, &mut last_line)?;
            *v = number(t, l, &what)?;
        }
        values.insert(camera_key(i), SnavelyCamera::from_bal(&p)).map_err(|e| BalError::Values(e.to_string()))?;
    }
    for j in 0..points {
        let mut p = [0.0; 3];
        for (k, v) in p.iter_mut().enumerate() {
            let what = format!("point {j} coordinate {k}");
            let (t, l) = next_token(&what, &mut last_line)?;
            *v = number(t, l, &what)?;
        }
        values.insert(point_key(j), Point3(Vector3::from(p))).map_err(|e| BalError::Values(e.to_string()))?;
    }
    if let Some((t, l)) = tok.next() {
        return Err(err(
            l,
            format!("unexpected '{t}' after the last point (the header says {cameras} cameras and {points} points)"),
        ));
    }
    if let Some(i) = camera_used.iter().position(|u| !u) {
        return Err(err(1, format!("camera {i} has no observation: its parameters are undetermined")));
    }
    if let Some(j) = point_used.iter().position(|u| !u) {
        return Err(err(1, format!("point {j} has no observation: its position is undetermined")));
    }
    let mut graph = FactorGraph::new();
    let noise = NoiseModel::unit(2);
    for (ci, pi, uv) in obs {
        graph.add(SnavelyReprojection::new(camera_key(ci), point_key(pi), uv, noise.clone()));
    }
    Ok(BalProblem { graph, values, cameras, points })
}

/// Writes the problem with the given values in BAL format (observations as read, then the
/// parameters of every camera and point, one number per line).
pub fn to_string(problem: &BalProblem, values: &Values) -> Result<String, BalError> {
    let mut s = String::new();
    let _ = writeln!(s, "{} {} {}", problem.cameras, problem.points, problem.graph.len());
    for f in problem.graph.factors() {
        let r = factor_as::<SnavelyReprojection>(f.as_ref())
            .ok_or_else(|| BalError::Values(format!("factor {} is not a BAL observation", f.type_name())))?;
        let (c, p) = (r_index(f.keys()[0]), r_index(f.keys()[1]));
        let _ = writeln!(s, "{c} {p} {:.16e} {:.16e}", r.observed.x, r.observed.y);
    }
    for i in 0..problem.cameras {
        let c = values
            .get::<SnavelyCamera>(camera_key(i))
            .ok_or_else(|| BalError::Values(format!("no camera value for {}", camera_key(i))))?;
        for v in c.to_bal() {
            let _ = writeln!(s, "{v:.16e}");
        }
    }
    for j in 0..problem.points {
        let p = values
            .get::<Point3>(point_key(j))
            .ok_or_else(|| BalError::Values(format!("no point value for {}", point_key(j))))?;
        for v in p.0.iter() {
            let _ = writeln!(s, "{v:.16e}");
        }
    }
    Ok(s)
}

fn r_index(k: Key) -> u64 {
    k.index()
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = "2 1 2\n0 0 -1.0 2.0\n1 0 3.0 -4.0\n\
        0\n0\n0\n0\n0\n-5\n500\n0\n0\n\
        0.1\n0\n0\n1\n0\n-5\n500\n0\n0\n\
        0.5\n0.5\n-1\n";

    #[test]
    fn reads_a_tiny_problem_and_writes_it_back() {
        let p = parse(TINY, Path::new("tiny.bal")).unwrap();
        assert_eq!((p.cameras, p.points, p.graph.len()), (2, 1, 2));
        let text = to_string(&p, &p.values).unwrap();
        let q = parse(&text, Path::new("again.bal")).unwrap();
        let a = p.graph.cost(&p.values).unwrap();
        let b = q.graph.cost(&q.values).unwrap();
        assert!((a - b).abs() <= 1e-12 * a.max(1.0), "{a} vs {b}");
    }

    #[test]
    fn malformed_files_name_the_line_and_what_was_expected() {
        let cases = [
            ("", "header"),
            ("2 1 x\n", "tiny.bal:1: header: expected num_observations"),
            ("2 1 2\n0 0 -1.0 2.0\n5 0 3.0 -4.0\n", "tiny.bal:3: observation 1: camera index 5 out of range"),
            ("2 1 2\n0 0 -1.0 nan\n", "tiny.bal:2: observation 0: y is not finite"),
            ("2 1 2\n0 0 -1.0 2.0\n1 0 3.0 -4.0\n0\n", "file ends early: expected camera 0 parameter 1"),
            ("1 2 1\n0 0 1 1\n0\n0\n0\n0\n0\n-5\n500\n0\n0\n1\n1\n1\n2\n2\n2\n", "point 1 has no observation"),
        ];
        for (text, expected) in cases {
            let e = parse(text, Path::new("tiny.bal")).unwrap_err().to_string();
            assert!(e.contains(expected), "{e:?} should contain {expected:?}");
        }
        let extra = format!("{TINY}7\n");
        let e = parse(&extra, Path::new("tiny.bal")).unwrap_err().to_string();
        assert!(e.contains(":25: unexpected '7'"), "{e}");
    }
}
