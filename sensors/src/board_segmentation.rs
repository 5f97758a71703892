//! Automatic segmentation of a calibration board's returns in a LiDAR cloud.
//!
//! The board is a free-standing flat rectangle of known size `W × H` (metres, its outline with
//! the border). Points are in the LiDAR frame (metres).
//!
//! 1. Optional region of interest: only points inside an axis-aligned box `[min, max]` (LiDAR
//!    frame) are kept (the fallback for a board touching other objects; Zhang et al. (2023) label the
//!    board by hand).
//! 2. Clusters: points are binned into cubic voxels of side `c = cluster_gap_m`; voxels that
//!    touch (26-neighbourhood) form one cluster (union-find). A free-standing board separated
//!    from everything else by more than `2c` is a cluster of its own.
//! 3. Candidates: for each cluster of at least `min_points`, the least-squares plane
//!    ([`fit_plane`]) and the cluster's extent along the two in-plane principal axes,
//!    `e = √(12 λ / N)` from the scatter's eigenvalues `λ₁ ≥ λ₂` (a uniform spread over a side
//!    of length `L` has variance `L²/12`; robust to the range noise's stray points, unlike
//!    max − min). A cluster is the board if its RMS plane distance is at most `max_rms_m` and
//!    the misfit `max(|e₁ − W'| / W', |e₂ − H'| / H') ≤ size_tolerance` (`W' ≥ H'` the board's
//!    sides sorted). Among several, the one with the most returns wins (the board is held
//!    close to the sensor; a small flat patch of the right outline elsewhere, e.g. a sign
//!    seen by few rays, has far fewer).
//! 4. Refinement: points farther than `3 · range_sigma_m` from the plane are dropped, and the
//!    plane is fitted again on the rest.
//!
//! Errors ([`SegmentationError`]) say how many clusters were tried and the best extents seen.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rigcal_factors::lidar_board_plane::{fit_plane, Plane};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use thiserror::Error;

/// How the board is found in a cloud.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentationSettings {
    /// Voxel side of the clustering (metres; default 0.1).
    pub cluster_gap_m: f64,
    /// Fewest points on the board (default 30).
    pub min_points: usize,
    /// Largest RMS plane distance of the board's cluster (metres; default 0.05).
    pub max_rms_m: f64,
    /// Relative tolerance on each side of the board (default 0.25).
    pub size_tolerance: f64,
    /// Range noise (metres; default 0.02): points beyond 3σ of the plane are dropped.
    pub range_sigma_m: f64,
}

impl Default for SegmentationSettings {
    fn default() -> Self {
        Self { cluster_gap_m: 0.1, min_points: 30, max_rms_m: 0.05, size_tolerance: 0.25, range_sigma_m: 0.02 }
    }
}

/// An axis-aligned box in the LiDAR frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoiBox {
    /// Lower corner (metres).
    pub min: [f64; 3],
    /// Upper corner (metres).
    pub max: [f64; 3],
}

impl RoiBox {
    /// Whether `p` is inside (bounds included).
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|k| self.min[k] <= p[k] && p[k] <= self.max[k])
    }
}

/// Why no board was found.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SegmentationError {
    /// A setting is out of range.
    #[error("board segmentation setting `{field}`: expected {expected}, got {got}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// What is valid.
        expected: &'static str,
        /// The value.
        got: String,
    },
    /// No cluster matched the board.
    #[error(
        "no board-sized planar cluster among {clusters} clusters of ≥ {min_points} points ({points} points{roi}); \
         board {w:.3} x {h:.3} m, closest cluster {best}"
    )]
    NotFound {
        /// Points considered (after the ROI).
        points: usize,
        /// Clusters large enough to test.
        clusters: usize,
        /// The minimum.
        min_points: usize,
        /// Board sides (sorted).
        w: f64,
        /// Board sides (sorted).
        h: f64,
        /// Description of the most board-like cluster.
        best: String,
        /// " inside the ROI" or "".
        roi: &'static str,
    },
}

/// The board's points and plane.
#[derive(Clone, Debug, PartialEq)]
pub struct BoardSegment {
    /// Indices of the board's points in the input.
    pub indices: Vec<usize>,
    /// Their plane (LiDAR frame, `distance ≥ 0`).
    pub plane: Plane,
    /// RMS distance of the kept points to the plane (metres).
    pub rms_m: f64,
    /// In-plane extents `e₁ ≥ e₂` of the kept points (metres, `√(12 λ / N)`).
    pub extent_m: [f64; 2],
    /// Clusters tested.
    pub clusters: usize,
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Centroid, plane, RMS and sorted in-plane extents of a point set.
fn describe(points: &[Vector3<f64>]) -> Option<(Plane, f64, [f64; 2], f64)> {
    let plane = fit_plane(points).ok()?;
    let n = points.len() as f64;
    let c = points.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let mut s = Matrix3::zeros();
    for p in points {
        let d = p - c;
        s += d * d.transpose();
    }
    let eig = SymmetricEigen::new(s);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let mut ext = [0.0; 2];
    for (slot, &axis) in order[..2].iter().enumerate() {
        // A uniform spread over a side of length L has variance L²/12.
        ext[slot] = (12.0 * eig.eigenvalues[axis].max(0.0) / n).sqrt();
    }
    let rms = (points.iter().map(|p| plane.signed_distance(p).powi(2)).sum::<f64>() / n).sqrt();
    Some((plane, rms, ext, c.norm()))
}

/// Finds the board of outline `board_w × board_h` metres in `points` (LiDAR frame). See the
/// module documentation.
pub fn segment_board(
    points: &[Vector3<f64>],
    board_w: f64,
    board_h: f64,
    roi: Option<&RoiBox>,
    settings: &SegmentationSettings,
) -> Result<BoardSegment, SegmentationError> {
    let s = settings;
    let setting = |field, expected, got: f64| SegmentationError::Setting { field, expected, got: got.to_string() };
    if !(s.cluster_gap_m.is_finite() && s.cluster_gap_m > 0.0) {
        return Err(setting("cluster_gap_m", "metres > 0", s.cluster_gap_m));
    }
    if !(s.max_rms_m.is_finite() && s.max_rms_m > 0.0) {
        return Err(setting("max_rms_m", "metres > 0", s.max_rms_m));
    }
    if !(s.size_tolerance.is_finite() && s.size_tolerance > 0.0 && s.size_tolerance < 1.0) {
        return Err(setting("size_tolerance", "a fraction in (0, 1)", s.size_tolerance));
    }
    if !(s.range_sigma_m.is_finite() && s.range_sigma_m > 0.0) {
        return Err(setting("range_sigma_m", "metres > 0", s.range_sigma_m));
    }
    if s.min_points < 3 {
        return Err(setting("min_points", "at least 3", s.min_points as f64));
    }
    let (bw, bh) = if board_w >= board_h { (board_w, board_h) } else { (board_h, board_w) };
    if !(bh.is_finite() && bh > 0.0) {
        return Err(setting("board size", "metres > 0", bh));
    }
    let kept: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].iter().all(|x| x.is_finite()) && roi.is_none_or(|r| r.contains(&points[i])))
        .collect();
    // Voxels and their union-find.
    let c = s.cluster_gap_m;
    let mut voxel_of: HashMap<[i64; 3], usize> = HashMap::new();
    let mut point_voxel = Vec::with_capacity(kept.len());
    for &i in &kept {
        let key = [0, 1, 2].map(|k| (points[i][k] / c).floor() as i64);
        let n = voxel_of.len();
        point_voxel.push(*voxel_of.entry(key).or_insert(n));
    }
    let mut parent: Vec<usize> = (0..voxel_of.len()).collect();
    for (key, &v) in &voxel_of {
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(&u) = voxel_of.get(&[key[0] + dx, key[1] + dy, key[2] + dz]) {
                        let (a, b) = (find(&mut parent, u), find(&mut parent, v));
                        if a != b {
                            parent[a.max(b)] = a.min(b);
                        }
                    }
                }
            }
        }
    }
    let mut clusters: HashMap<usize, Vec<usize>> = HashMap::new();
    for (slot, &i) in kept.iter().enumerate() {
        let root = find(&mut parent, point_voxel[slot]);
        clusters.entry(root).or_default().push(i);
    }
    let mut groups: Vec<Vec<usize>> = clusters.into_values().filter(|g| g.len() >= s.min_points).collect();
    groups.sort_by_key(|g| g[0]);
    let tested = groups.len();
    let mut best: Option<(f64, f64, Vec<usize>)> = None;
    let mut closest_miss: Option<(f64, String)> = None;
    for g in groups {
        let pts: Vec<Vector3<f64>> = g.iter().map(|&i| points[i]).collect();
        let Some((_, rms, ext, range)) = describe(&pts) else { continue };
        let misfit = ((ext[0] - bw) / bw).abs().max(((ext[1] - bh) / bh).abs());
        if rms <= s.max_rms_m && misfit <= s.size_tolerance {
            if best.as_ref().is_none_or(|(_, _, b)| g.len() > b.len()) {
                best = Some((misfit, range, g));
            }
        } else if closest_miss.as_ref().is_none_or(|(m, _)| misfit < *m) {
            closest_miss = Some((
                misfit,
                format!("{:.3} x {:.3} m, RMS {:.3} m, {} points at {:.1} m", ext[0], ext[1], rms, g.len(), range),
            ));
        }
    }
    let Some((_, _, group)) = best else {
        return Err(SegmentationError::NotFound {
            points: kept.len(),
            clusters: tested,
            min_points: s.min_points,
            w: bw,
            h: bh,
            best: closest_miss.map_or_else(|| "none".to_string(), |(_, d)| d),
            roi: if roi.is_some() { " inside the ROI" } else { "" },
        });
    };
    let pts: Vec<Vector3<f64>> = group.iter().map(|&i| points[i]).collect();
    let plane0 = describe(&pts).map(|d| d.0);
    let not_found = |why: &str| SegmentationError::NotFound {
        points: kept.len(),
        clusters: tested,
        min_points: s.min_points,
        w: bw,
        h: bh,
        best: why.to_string(),
        roi: if roi.is_some() { " inside the ROI" } else { "" },
    };
    let plane0 = plane0.ok_or_else(|| not_found("the board cluster is not planar"))?;
    let indices: Vec<usize> =
        group.into_iter().filter(|&i| plane0.signed_distance(&points[i]).abs() <= 3.0 * s.range_sigma_m).collect();
    let pts: Vec<Vector3<f64>> = indices.iter().map(|&i| points[i]).collect();
    if pts.len() < s.min_points {
        return Err(not_found("the board cluster has too few points within 3σ of its plane"));
    }
    let (plane, rms, extent, _) = describe(&pts).ok_or_else(|| not_found("the board cluster is not planar"))?;
    Ok(BoardSegment { indices, plane, rms_m: rms, extent_m: extent, clusters: tested })
}
