//! g2o pose-graph files: reader and writer.
//!
//! Supported lines (whitespace separated; `#` starts a comment):
//!
//! * `VERTEX_SE3:QUAT id x y z qx qy qz qw`
//! * `EDGE_SE3:QUAT i j x y z qx qy qz qw` + 21 values: the upper triangle (row-major) of the
//!   6×6 information matrix in g2o's `[t; q.vec]` order. It is reordered to `[ω; v]` and
//!   otherwise taken as is, as GTSAM's `readG2o` does, so the cost equals GTSAM's
//!   `graph.error` on the same file ([`rigcal_factors::BetweenSE3`]).
//! * `VERTEX_SE2 id x y θ`
//! * `EDGE_SE2 i j dx dy dθ I11 I12 I13 I22 I23 I33` (`[x, y, θ]` order, reordered to
//!   `[θ, x, y]`; [`rigcal_factors::BetweenSE2`]).
//! * `FIX id...`: vertices held fixed.
//!
//! A file with edges but no vertices is initialized by chaining odometry edges (`j = i + 1`)
//! from the smallest id, then any remaining edge (breadth first). An information matrix that
//! is not symmetric positive definite is an error naming the line, unless
//! [`NonPositiveDefinite::Project`] is chosen, which replaces it by the nearest positive
//! definite matrix (eigenvalues clipped to `1e-9 λ_max`) and counts the edges so changed.
//! Any other malformed line is an error with the file, line number and what was expected.

use nalgebra::{DMatrix, Matrix3, Matrix6, Quaternion, UnitQuaternion, Vector2, Vector3};
use rigcal_engine::factor::factor_as;
use rigcal_engine::{downcast, FactorGraph, Key, NoiseError, NoiseModel, Values, SE2, SE3, SO3};
use rigcal_factors::{BetweenSE2, BetweenSE3};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of the g2o reader and writer.
#[derive(Debug, Error)]
pub enum G2oError {
    /// The file could not be read or written.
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
    /// The file as a whole is unusable.
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
}

/// What to do with information matrices that are not positive definite.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum NonPositiveDefinite {
    /// Reject the file (default).
    #[default]
    Error,
    /// Replace them by the nearest positive-definite matrix.
    Project,
}

/// A pose graph read from a g2o file.
#[derive(Debug)]
pub struct G2oGraph {
    /// One between factor per edge, in file order.
    pub graph: FactorGraph,
    /// One pose per vertex (given or chained from the edges), in file order.
    pub values: Values,
    /// Vertices of `FIX` lines.
    pub fixed: Vec<Key>,
    /// `true` for SE(3), `false` for SE(2).
    pub is_3d: bool,
    /// `true` if the poses were built by chaining edges (no VERTEX lines).
    pub chained_initialization: bool,
    /// Edges whose information matrix was projected to positive definite.
    pub projected_edges: usize,
}

/// Reads a g2o file.
pub fn read(path: &Path, policy: NonPositiveDefinite) -> Result<G2oGraph, G2oError> {
    let text = std::fs::read_to_string(path).map_err(|error| G2oError::Io { path: path.to_path_buf(), error })?;
    parse(&text, path, policy)
}

struct Edge3 {
    i: u64,
    j: u64,
    z: SE3,
}

struct Edge2 {
    i: u64,
    j: u64,
    z: SE2,
}

/// Parses g2o text; `path` is used in error messages only.
pub fn parse(text: &str, path: &Path, policy: NonPositiveDefinite) -> Result<G2oGraph, G2oError> {
    let err = |line: usize, message: String| G2oError::Parse { path: path.to_path_buf(), line, message };
    let mut v3: Vec<(u64, SE3)> = Vec::new();
    let mut v2: Vec<(u64, SE2)> = Vec::new();
    let mut e3: Vec<(Edge3, NoiseModel)> = Vec::new();
    let mut e2: Vec<(Edge2, NoiseModel)> = Vec::new();
    let mut fixed = Vec::new();
    let mut edge_lines: Vec<usize> = Vec::new();
    let mut projected = 0;
    let mut not_pd: Vec<(usize, f64)> = Vec::new();
    for (ln, raw) in text.lines().enumerate() {
        let line = ln + 1;
        let content = raw.split('#').next().unwrap_or("");
        let mut tok = content.split_whitespace();
        let Some(tag) = tok.next() else { continue };
        let rest: Vec<&str> = tok.collect();
        let nums = |expected: usize, what: &str| -> Result<Vec<f64>, G2oError> {
            if rest.len() != expected {
                return Err(err(line, format!("{tag}: expected {expected} values ({what}), found {}", rest.len())));
            }
            rest.iter()
                .enumerate()
                .map(|(k, s)| {
                    let v: f64 =
                        s.parse().map_err(|_| err(line, format!("{tag}: value {} ('{s}') is not a number", k + 1)))?;
                    if v.is_finite() {
                        Ok(v)
                    } else {
                        Err(err(line, format!("{tag}: value {} is {s}; expected a finite number", k + 1)))
                    }
                })
                .collect()
        };
        let id = |x: f64, k: usize| -> Result<u64, G2oError> {
            if x >= 0.0 && x.fract() == 0.0 && x < 9.0e15 {
                Ok(x as u64)
            } else {
                Err(err(line, format!("{tag}: id {k} is {x}; expected a non-negative integer")))
            }
        };
        match tag {
            "VERTEX_SE3:QUAT" => {
                let n = nums(8, "id x y z qx qy qz qw")?;
                let q = quaternion(n[4], n[5], n[6], n[7]).map_err(|m| err(line, format!("{tag}: {m}")))?;
                v3.push((id(n[0], 1)?, SE3::new(q, Vector3::new(n[1], n[2], n[3]))));
            }
            "EDGE_SE3:QUAT" => {
                let n = nums(30, "i j x y z qx qy qz qw and 21 information entries")?;
                let q = quaternion(n[5], n[6], n[7], n[8]).map_err(|m| err(line, format!("{tag}: {m}")))?;
                let mut m = Matrix6::zeros();
                let mut k = 9;
                for r in 0..6 {
                    for c in r..6 {
                        m[(r, c)] = n[k];
                        m[(c, r)] = n[k];
                        k += 1;
                    }
                }
                let info = DMatrix::from_fn(6, 6, |r, c| m[(G2O_TO_TANGENT_SE3[r], G2O_TO_TANGENT_SE3[c])]);
                let (noise, changed) = noise_from_information(&info, policy, &mut not_pd, line)
                    .map_err(|m| err(line, format!("{tag}: information {m}")))?;
                projected += changed as usize;
                let edge = Edge3 { i: id(n[0], 1)?, j: id(n[1], 2)?, z: SE3::new(q, Vector3::new(n[2], n[3], n[4])) };
                if edge.i == edge.j {
                    return Err(err(line, format!("{tag}: edge from vertex {} to itself", edge.i)));
                }
                e3.push((edge, noise));
                edge_lines.push(line);
            }
            "VERTEX_SE2" => {
                let n = nums(4, "id x y theta")?;
                v2.push((id(n[0], 1)?, SE2::new(n[3], Vector2::new(n[1], n[2]))));
            }
            "EDGE_SE2" => {
                let n = nums(11, "i j dx dy dtheta I11 I12 I13 I22 I23 I33")?;
                let m = Matrix3::new(n[5], n[6], n[7], n[6], n[8], n[9], n[7], n[9], n[10]);
                let info = DMatrix::from_fn(3, 3, |r, c| m[(G2O_TO_TANGENT_SE2[r], G2O_TO_TANGENT_SE2[c])]);
                let (noise, changed) = noise_from_information(&info, policy, &mut not_pd, line)
                    .map_err(|m| err(line, format!("{tag}: information {m}")))?;
                projected += changed as usize;
                let edge = Edge2 { i: id(n[0], 1)?, j: id(n[1], 2)?, z: SE2::new(n[4], Vector2::new(n[2], n[3])) };
                if edge.i == edge.j {
                    return Err(err(line, format!("{tag}: edge from vertex {} to itself", edge.i)));
                }
                e2.push((edge, noise));
                edge_lines.push(line);
            }
            "FIX" => {
                if rest.is_empty() {
                    return Err(err(line, "FIX: expected at least one vertex id".into()));
                }
                for (k, s) in rest.iter().enumerate() {
                    let v: u64 = s
                        .parse()
                        .map_err(|_| err(line, format!("FIX: id {} ('{s}') is not a non-negative integer", k + 1)))?;
                    fixed.push(Key(v));
                }
            }
            other => {
                return Err(err(
                    line,
                    format!(
                    "unknown record '{other}'; expected VERTEX_SE3:QUAT, EDGE_SE3:QUAT, VERTEX_SE2, EDGE_SE2 or FIX"
                ),
                ))
            }
        }
    }
    if !not_pd.is_empty() {
        let shown: Vec<String> =
            not_pd.iter().take(5).map(|(l, e)| format!("line {l} (smallest eigenvalue {e:.3e})")).collect();
        return Err(G2oError::Invalid {
            path: path.to_path_buf(),
            message: format!(
                "{} edges have information matrices that are not positive definite: {}{}; pass --project-information \
                 (NonPositiveDefinite::Project) to replace them by the nearest positive-definite matrices",
                not_pd.len(),
                shown.join(", "),
                if not_pd.len() > 5 { ", ..." } else { "" }
            ),
        });
    }
    let is_3d = !(v3.is_empty() && e3.is_empty());
    if is_3d && !(v2.is_empty() && e2.is_empty()) {
        return Err(G2oError::Invalid {
            path: path.to_path_buf(),
            message: "file mixes SE(3) and SE(2) records".into(),
        });
    }
    if v3.is_empty() && e3.is_empty() && v2.is_empty() && e2.is_empty() {
        return Err(G2oError::Invalid { path: path.to_path_buf(), message: "no vertices and no edges".into() });
    }
    let mut values = Values::new();
    let mut graph = FactorGraph::new();
    let chained;
    if is_3d {
        chained = v3.is_empty();
        let poses = if chained {
            chain(
                e3.iter().map(|(e, _)| (e.i, e.j, e.z)).collect(),
                SE3::identity(),
                |a, z| a.compose(z),
                |z| z.inverse(),
            )
        } else {
            v3
        };
        for (id, p) in poses {
            values.insert(Key(id), p).map_err(|_| G2oError::Invalid {
                path: path.to_path_buf(),
                message: format!("vertex {id} is defined twice"),
            })?;
        }
        for (e, noise) in e3 {
            graph.add(BetweenSE3::new(Key(e.i), Key(e.j), e.z, noise));
        }
    } else {
        chained = v2.is_empty();
        let poses = if chained {
            chain(
                e2.iter().map(|(e, _)| (e.i, e.j, e.z)).collect(),
                SE2::identity(),
                |a, z| a.compose(z),
                |z| z.inverse(),
            )
        } else {
            v2
        };
        for (id, p) in poses {
            values.insert(Key(id), p).map_err(|_| G2oError::Invalid {
                path: path.to_path_buf(),
                message: format!("vertex {id} is defined twice"),
            })?;
        }
        for (e, noise) in e2 {
            graph.add(BetweenSE2::new(Key(e.i), Key(e.j), e.z, noise));
        }
    }
    for (f, line) in graph.factors().iter().zip(&edge_lines) {
        for k in f.keys() {
            if !values.contains(*k) {
                return Err(G2oError::Parse {
                    path: path.to_path_buf(),
                    line: *line,
                    message: format!("edge refers to vertex {k}, which is not defined by a VERTEX line"),
                });
            }
        }
    }
    for k in &fixed {
        if !values.contains(*k) {
            return Err(G2oError::Invalid {
                path: path.to_path_buf(),
                message: format!("FIX names vertex {k}, which is not defined"),
            });
        }
    }
    Ok(G2oGraph { graph, values, fixed, is_3d, chained_initialization: chained, projected_edges: projected })
}

/// Row/column of the g2o `[t; q]` information for each `[ω; v]` tangent index.
const G2O_TO_TANGENT_SE3: [usize; 6] = [3, 4, 5, 0, 1, 2];
/// Row/column of the g2o `[x, y, θ]` information for each `[θ, x, y]` tangent index.
const G2O_TO_TANGENT_SE2: [usize; 3] = [2, 0, 1];

fn quaternion(x: f64, y: f64, z: f64, w: f64) -> Result<SO3, String> {
    let n = (x * x + y * y + z * z + w * w).sqrt();
    if n.is_nan() || n <= 1e-6 {
        return Err(format!("quaternion ({x}, {y}, {z}, {w}) has norm {n}; expected a unit quaternion"));
    }
    if (n - 1.0).abs() > 1e-3 {
        return Err(format!(
            "quaternion ({x}, {y}, {z}, {w}) has norm {n:.6}; expected a unit quaternion (|q| = 1 within 1e-3)"
        ));
    }
    Ok(SO3::from_quaternion(UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))))
}

/// The noise model of an edge. Returns `Ok((model, projected))`; an information matrix that is
/// not positive definite is projected (and `Err(min_eigenvalue)` reported alongside in the
/// error policy so that the reader can count every such edge before failing).
fn noise_from_information(
    info: &DMatrix<f64>,
    policy: NonPositiveDefinite,
    not_pd: &mut Vec<(usize, f64)>,
    line: usize,
) -> Result<(NoiseModel, bool), String> {
    match NoiseModel::from_information(info) {
        Ok(m) => Ok((m, false)),
        Err(NoiseError::NotPositiveDefinite { min_eigenvalue }) => {
            if policy == NonPositiveDefinite::Error {
                not_pd.push((line, min_eigenvalue));
            }
            NoiseModel::from_information_projected(info, 1e-9).map_err(|e| e.to_string())
        }
        Err(e) => Err(e.to_string()),
    }
}

/// Initial poses from edges: odometry chain from the smallest id, then breadth first.
fn chain<P: Copy>(
    edges: Vec<(u64, u64, P)>,
    origin: P,
    compose: impl Fn(&P, &P) -> P,
    inverse: impl Fn(&P) -> P,
) -> Vec<(u64, P)> {
    let mut adj: BTreeMap<u64, Vec<(u64, P, bool)>> = BTreeMap::new();
    for &(i, j, z) in &edges {
        adj.entry(i).or_default().push((j, z, true));
        adj.entry(j).or_default().push((i, z, false));
    }
    let mut pose: HashMap<u64, P> = HashMap::new();
    let ids: Vec<u64> = adj.keys().copied().collect();
    for &root in &ids {
        if pose.contains_key(&root) {
            continue;
        }
        pose.insert(root, origin);
        let mut queue = VecDeque::from([root]);
        while let Some(a) = queue.pop_front() {
            let pa = pose[&a];
            // Odometry neighbours (id ± 1) first, so the chain follows the trajectory.
            let mut nbrs = adj[&a].clone();
            nbrs.sort_by_key(|(b, _, _)| (b.abs_diff(a) != 1, *b));
            for (b, z, forward) in nbrs {
                if pose.contains_key(&b) {
                    continue;
                }
                let pb = if forward { compose(&pa, &z) } else { compose(&pa, &inverse(&z)) };
                pose.insert(b, pb);
                if b.abs_diff(a) == 1 {
                    queue.push_front(b);
                } else {
                    queue.push_back(b);
                }
            }
        }
    }
    ids.into_iter().map(|id| (id, pose[&id])).collect()
}

/// What [`to_string`] cannot write as g2o.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum G2oWriteError {
    /// A variable that is neither SE(3) nor SE(2).
    #[error("variable {0} is neither SE3 nor SE2; g2o cannot hold it")]
    Variable(Key),
    /// A factor that is not a pose-graph edge (the factor's type name).
    #[error("factor {0} is not a pose-graph edge; g2o cannot hold it")]
    Factor(&'static str),
}

/// Writes a pose graph as g2o text: the vertices of `values` (in order), the edges of the
/// between factors of `graph` with their information matrices (back in g2o order), and a `FIX`
/// line for `fixed`.
pub fn to_string(graph: &FactorGraph, values: &Values, fixed: &[Key]) -> Result<String, G2oWriteError> {
    let mut s = String::new();
    for (k, v) in values.iter() {
        if let Some(p) = downcast::<SE3>(v) {
            let q = p.rotation.quaternion();
            let t = p.translation;
            writeln!(s, "VERTEX_SE3:QUAT {} {} {} {} {} {} {} {}", k.0, t.x, t.y, t.z, q.i, q.j, q.k, q.w).unwrap();
        } else if let Some(p) = downcast::<SE2>(v) {
            writeln!(s, "VERTEX_SE2 {} {} {} {}", k.0, p.translation.x, p.translation.y, p.theta()).unwrap();
        } else {
            return Err(G2oWriteError::Variable(k));
        }
    }
    for f in graph.factors() {
        if let Some(e) = factor_as::<BetweenSE3>(f.as_ref()) {
            let (i, j) = (f.keys()[0].0, f.keys()[1].0);
            let q = e.measured.rotation.quaternion();
            let t = e.measured.translation;
            let info = f.noise_model().information();
            write!(s, "EDGE_SE3:QUAT {i} {j} {} {} {} {} {} {} {}", t.x, t.y, t.z, q.i, q.j, q.k, q.w).unwrap();
            // g2o index r ↔ tangent index.
            let inv = invert_perm(&G2O_TO_TANGENT_SE3);
            for r in 0..6 {
                for c in r..6 {
                    write!(s, " {}", info[(inv[r], inv[c])]).unwrap();
                }
            }
            s.push('\n');
        } else if let Some(e) = factor_as::<BetweenSE2>(f.as_ref()) {
            let (i, j) = (f.keys()[0].0, f.keys()[1].0);
            let info = f.noise_model().information();
            let inv = invert_perm(&G2O_TO_TANGENT_SE2);
            write!(
                s,
                "EDGE_SE2 {i} {j} {} {} {}",
                e.measured.translation.x,
                e.measured.translation.y,
                e.measured.theta()
            )
            .unwrap();
            for r in 0..3 {
                for c in r..3 {
                    write!(s, " {}", info[(inv[r], inv[c])]).unwrap();
                }
            }
            s.push('\n');
        } else {
            return Err(G2oWriteError::Factor(f.type_name()));
        }
    }
    if !fixed.is_empty() {
        let ids: Vec<String> = fixed.iter().map(|k| k.0.to_string()).collect();
        writeln!(s, "FIX {}", ids.join(" ")).unwrap();
    }
    Ok(s)
}

fn invert_perm<const N: usize>(p: &[usize; N]) -> [usize; N] {
    let mut inv = [0; N];
    for (k, &v) in p.iter().enumerate() {
        inv[v] = k;
    }
    inv
}
