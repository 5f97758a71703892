//! The local map: a voxel hash of world points around the current pose (as Faster-LIO's iVox),
//! with nearest-neighbour search and local plane fits for point-to-plane registration.
//!
//! # Structure
//!
//! World points (m) are stored in cubic voxels of edge `s` ([`LocalMapOptions::voxel_size`]),
//! at most `N` per voxel and no two closer than `d_min` within a voxel, so the map density is
//! bounded wherever the rig goes and insertion is O(1) per point. Voxels whose centre is farther
//! than `radius` from the current position are dropped ([`LocalMap::remove_far`]).
//!
//! A query `q` searches the 27 voxels around it for its `k` nearest points; with `s` at least
//! the search distance, every point within `s` of `q` is found, so no k-d tree has to be rebuilt
//! as the map changes.
//!
//! # Plane fit
//!
//! The `k` neighbours `q_j` (all within `max_neighbour_distance`) give the centroid `c` and the
//! scatter `C = Σ (q_j − c)(q_j − c)ᵀ`; the normal `n` is the eigenvector of the smallest
//! eigenvalue. The plane is accepted if every `|nᵀ(q_j − c)| ≤ plane_tolerance` (m). The
//! point-to-plane residual of a world point `w` is then `r = nᵀ(w − c)` (m).

use super::error::LioError;
use super::voxel_downsample::{voxel_key, VoxelKey, VoxelMap};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// Options of the [`LocalMap`] (metres).
#[derive(Clone, Debug, PartialEq)]
pub struct LocalMapOptions {
    /// Voxel edge `s`, m.
    pub voxel_size: f64,
    /// At most this many points per voxel.
    pub max_points_per_voxel: usize,
    /// Minimum distance between two points of one voxel, m.
    pub min_point_distance: f64,
    /// Voxels farther than this from the current position are removed, m.
    pub radius: f64,
    /// Neighbours of a plane fit.
    pub neighbours: usize,
    /// Neighbours farther than this from the query reject the plane, m.
    pub max_neighbour_distance: f64,
    /// Largest distance of a neighbour from the fitted plane, m.
    pub plane_tolerance: f64,
}

impl Default for LocalMapOptions {
    fn default() -> Self {
        Self {
            voxel_size: 0.5,
            max_points_per_voxel: 20,
            min_point_distance: 0.1,
            radius: 100.0,
            neighbours: 5,
            max_neighbour_distance: 0.5,
            plane_tolerance: 0.1,
        }
    }
}

impl LocalMapOptions {
    /// Checks the ranges of the options.
    pub fn validate(&self) -> Result<(), LioError> {
        let bad = |name, expected, value: String| Err(LioError::InvalidOption { name, expected, value });
        if !(self.voxel_size.is_finite() && self.voxel_size > 0.0) {
            return bad("local_map.voxel_size", "finite and > 0", self.voxel_size.to_string());
        }
        if self.max_points_per_voxel == 0 {
            return bad("local_map.max_points_per_voxel", "≥ 1", "0".into());
        }
        if !(self.min_point_distance.is_finite() && self.min_point_distance >= 0.0) {
            return bad("local_map.min_point_distance", "finite and ≥ 0", self.min_point_distance.to_string());
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return bad("local_map.radius", "finite and > 0", self.radius.to_string());
        }
        if !(3..=MAX_NEIGHBOURS).contains(&self.neighbours) {
            return bad("local_map.neighbours", "in 3..=16", self.neighbours.to_string());
        }
        if !(self.max_neighbour_distance.is_finite() && self.max_neighbour_distance > 0.0) {
            return bad("local_map.max_neighbour_distance", "finite and > 0", self.max_neighbour_distance.to_string());
        }
        if !(self.plane_tolerance.is_finite() && self.plane_tolerance > 0.0) {
            return bad("local_map.plane_tolerance", "finite and > 0", self.plane_tolerance.to_string());
        }
        Ok(())
    }
}

/// Most neighbours a plane fit may ask for.
const MAX_NEIGHBOURS: usize = 16;

/// A local plane `nᵀ(w − c) = 0` (unit normal, a point on it; world frame, m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// Centroid of the neighbours.
    pub point: Vector3<f64>,
}

/// The voxel-hash local map (see the module documentation).
#[derive(Clone, Debug)]
pub struct LocalMap {
    options: LocalMapOptions,
    voxels: VoxelMap<Vec<Vector3<f64>>>,
    points: usize,
}

impl LocalMap {
    /// An empty map; errors on invalid options.
    pub fn new(options: LocalMapOptions) -> Result<Self, LioError> {
        options.validate()?;
        Ok(Self { options, voxels: VoxelMap::default(), points: 0 })
    }

    /// The options.
    pub fn options(&self) -> &LocalMapOptions {
        &self.options
    }

    /// Number of stored points.
    pub fn len(&self) -> usize {
        self.points
    }

    /// Whether the map holds no point.
    pub fn is_empty(&self) -> bool {
        self.points == 0
    }

    /// Number of occupied voxels.
    pub fn voxel_count(&self) -> usize {
        self.voxels.len()
    }

    /// Adds world points (m), respecting the per-voxel cap and spacing.
    pub fn insert(&mut self, points: &[Vector3<f64>]) {
        let d2 = self.options.min_point_distance.powi(2);
        for p in points {
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                continue;
            }
            let cell = self.voxels.entry(voxel_key(p, self.options.voxel_size)).or_default();
            if cell.len() >= self.options.max_points_per_voxel || cell.iter().any(|q| (q - p).norm_squared() < d2) {
                continue;
            }
            cell.push(*p);
            self.points += 1;
        }
    }

    /// Drops the voxels whose centre is farther than the radius from `center` (world, m).
    pub fn remove_far(&mut self, center: &Vector3<f64>) {
        let (s, r2) = (self.options.voxel_size, self.options.radius.powi(2));
        let mut removed = 0;
        self.voxels.retain(|k, cell| {
            let c = Vector3::new(k[0] as f64 + 0.5, k[1] as f64 + 0.5, k[2] as f64 + 0.5) * s;
            let keep = (c - center).norm_squared() <= r2;
            if !keep {
                removed += cell.len();
            }
            keep
        });
        self.points -= removed;
    }

    /// The `k` (≤ 16) nearest map points of `q` within `max_distance` (m) among the 27 voxels
    /// around `q`, nearest first, written to `out`; returns how many were found.
    pub fn nearest(&self, q: &Vector3<f64>, k: usize, max_distance: f64, out: &mut [(f64, Vector3<f64>)]) -> usize {
        let k = k.min(out.len()).min(MAX_NEIGHBOURS);
        let mut found = 0usize;
        let mut worst = max_distance * max_distance;
        let c: VoxelKey = voxel_key(q, self.options.voxel_size);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(cell) = self.voxels.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else { continue };
                    for p in cell {
                        let d2 = (p - q).norm_squared();
                        if d2 >= worst && found == k {
                            continue;
                        }
                        if d2 > max_distance * max_distance {
                            continue;
                        }
                        // Insertion into the sorted list of the best `k`.
                        let mut i = found.min(k - 1);
                        if found < k {
                            found += 1;
                        }
                        while i > 0 && out[i - 1].0 > d2 {
                            out[i] = out[i - 1];
                            i -= 1;
                        }
                        out[i] = (d2, *p);
                        if found == k {
                            worst = out[k - 1].0;
                        }
                    }
                }
            }
        }
        found
    }

    /// The plane through the neighbours of `q` (see the module documentation), or `None` when
    /// too few neighbours are near or they are not planar.
    pub fn plane(&self, q: &Vector3<f64>) -> Option<Plane> {
        let o = &self.options;
        let mut buf = [(0.0, Vector3::zeros()); MAX_NEIGHBOURS];
        let n = self.nearest(q, o.neighbours, o.max_neighbour_distance, &mut buf);
        if n < o.neighbours {
            return None;
        }
        let nb = &buf[..n];
        let c = nb.iter().fold(Vector3::zeros(), |a, (_, p)| a + p) / n as f64;
        let mut m = Matrix3::zeros();
        for (_, p) in nb {
            let d = p - c;
            m += d * d.transpose();
        }
        let eig = SymmetricEigen::new(m);
        let i = eig.eigenvalues.imin();
        let normal = eig.eigenvectors.column(i).into_owned();
        if !normal.iter().all(|v| v.is_finite()) {
            return None;
        }
        if nb.iter().any(|(_, p)| normal.dot(&(p - c)).abs() > o.plane_tolerance) {
            return None;
        }
        Some(Plane { normal, point: c })
    }
}
