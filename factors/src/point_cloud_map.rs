//! A target map for ICP: points, a k-d tree over them, and per-point normals and planarity from
//! local PCA.
//!
//! # What it holds
//!
//! The finite points `q_j` of a cloud (metres, in the map frame; NaN / infinite points are
//! dropped when the map is built), an immutable k-d tree over them (kiddo, built once), and for
//! every point the PCA of its `k` nearest neighbours (itself included):
//!
//! ```text
//! c = (1/k) Σ q_i,    C = (1/k) Σ (q_i − c)(q_i − c)ᵀ,    C = Σ_a λ_a u_a u_aᵀ,  λ_0 ≤ λ_1 ≤ λ_2
//! normal     n_j = u_0 (smallest eigenvalue), oriented towards the viewpoint (nᵀ(v − q_j) ≥ 0)
//! curvature  σ_j = λ_0 / (λ_0 + λ_1 + λ_2)          (PCL's "surface variation", 0 on a plane)
//! planar_j   ⇔ σ_j ≤ max_curvature  and  λ_1 ≥ min_spread · λ_2  and  k neighbours found
//! ```
//!
//! The second condition rejects neighbourhoods that are nearly a line (a pole, a scan line),
//! whose `u_0` is not determined. Point-to-plane ICP uses only planar targets; point-to-point
//! uses all of them.
//!
//! Queries ([`PointCloudMap::nearest`]) are exact nearest neighbours in squared Euclidean
//! distance and allocate nothing.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use std::num::NonZero;
use thiserror::Error;

/// Why a map could not be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MapError {
    /// Fewer finite points than a neighbourhood needs.
    #[error("the map has {found} finite points; at least {required} are needed (k = {required} neighbours)")]
    TooFewPoints {
        /// Finite points given.
        found: usize,
        /// Neighbourhood size asked for.
        required: usize,
    },
    /// An option is out of range.
    #[error("invalid map option: {0}")]
    InvalidOption(String),
}

/// How normals and planarity are estimated.
#[derive(Clone, Debug, PartialEq)]
pub struct MapOptions {
    /// Neighbourhood size `k` of the PCA (the point itself included; at least 3).
    pub neighbours: usize,
    /// Neighbours farther than this (metres) are left out of the PCA (`f64::INFINITY`: none).
    pub max_neighbour_distance: f64,
    /// Largest surface variation `λ_0 / Σλ` of a planar point.
    pub max_curvature: f64,
    /// Smallest `λ_1 / λ_2` of a planar point (rejects line-like neighbourhoods).
    pub min_spread: f64,
    /// Normals are oriented towards this point (the sensor origin of the map frame).
    pub viewpoint: Vector3<f64>,
}

impl Default for MapOptions {
    fn default() -> Self {
        Self {
            neighbours: 10,
            max_neighbour_distance: f64::INFINITY,
            max_curvature: 0.05,
            min_spread: 0.05,
            viewpoint: Vector3::zeros(),
        }
    }
}

/// Points + k-d tree + per-point normals and planarity. See the module documentation.
pub struct PointCloudMap {
    points: Vec<Vector3<f64>>,
    normals: Vec<Vector3<f64>>,
    curvature: Vec<f64>,
    planar: Vec<bool>,
    tree: ImmutableKdTree<f64, 3>,
}

impl std::fmt::Debug for PointCloudMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointCloudMap")
            .field("points", &self.points.len())
            .field("planar", &self.planar_count())
            .finish()
    }
}

/// The PCA of a neighbourhood: `(normal, curvature, λ_1 / λ_2)`; `None` if degenerate (all
/// points equal or not finite).
pub fn local_pca(neighbourhood: &[Vector3<f64>]) -> Option<(Vector3<f64>, f64, f64)> {
    if neighbourhood.len() < 3 {
        return None;
    }
    let k = neighbourhood.len() as f64;
    let c: Vector3<f64> = neighbourhood.iter().sum::<Vector3<f64>>() / k;
    let mut cov = Matrix3::zeros();
    for q in neighbourhood {
        let d = q - c;
        cov += d * d.transpose();
    }
    cov /= k;
    if !cov.iter().all(|x| x.is_finite()) {
        return None;
    }
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let l0 = eig.eigenvalues[order[0]].max(0.0);
    let l1 = eig.eigenvalues[order[1]].max(0.0);
    let l2 = eig.eigenvalues[order[2]].max(0.0);
    let total = l0 + l1 + l2;
    if total <= 0.0 || !total.is_finite() {
        return None;
    }
    let n = eig.eigenvectors.column(order[0]).normalize();
    Some((n, l0 / total, l1 / l2))
}

impl PointCloudMap {
    /// Builds the map from `points` (non-finite points are dropped): the k-d tree once, then one
    /// k-nearest-neighbour PCA per point.
    pub fn new(points: &[Vector3<f64>], options: &MapOptions) -> Result<Self, MapError> {
        if options.neighbours < 3 {
            return Err(MapError::InvalidOption(format!("neighbours = {} (at least 3)", options.neighbours)));
        }
        if options.max_neighbour_distance.is_nan() || options.max_neighbour_distance <= 0.0 {
            return Err(MapError::InvalidOption(format!(
                "max_neighbour_distance = {} (must be > 0)",
                options.max_neighbour_distance
            )));
        }
        let points: Vec<Vector3<f64>> = points.iter().filter(|p| p.iter().all(|c| c.is_finite())).copied().collect();
        if points.len() < options.neighbours {
            return Err(MapError::TooFewPoints { found: points.len(), required: options.neighbours });
        }
        let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&coords);
        let k = NonZero::new(options.neighbours).ok_or_else(|| MapError::InvalidOption("neighbours = 0".into()))?;
        let max_d2 = options.max_neighbour_distance * options.max_neighbour_distance;
        let mut normals = Vec::with_capacity(points.len());
        let mut curvature = Vec::with_capacity(points.len());
        let mut planar = Vec::with_capacity(points.len());
        let mut hood: Vec<Vector3<f64>> = Vec::with_capacity(options.neighbours);
        for (q, c) in points.iter().zip(&coords) {
            hood.clear();
            for nb in tree.nearest_n::<SquaredEuclidean>(c, k) {
                if nb.distance <= max_d2 {
                    hood.push(points[nb.item as usize]);
                }
            }
            match local_pca(&hood) {
                Some((mut n, curv, spread)) => {
                    if n.dot(&(options.viewpoint - q)) < 0.0 {
                        n = -n;
                    }
                    normals.push(n);
                    curvature.push(curv);
                    planar.push(
                        hood.len() == options.neighbours
                            && curv <= options.max_curvature
                            && spread >= options.min_spread,
                    );
                }
                None => {
                    normals.push(Vector3::zeros());
                    curvature.push(f64::NAN);
                    planar.push(false);
                }
            }
        }
        Ok(Self { points, normals, curvature, planar, tree })
    }

    /// Number of (finite) points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// `true` if the map has no point (never, for a built map).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The points, in the map frame.
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points
    }

    /// Unit normals (zero where the PCA was degenerate), oriented towards the viewpoint.
    pub fn normals(&self) -> &[Vector3<f64>] {
        &self.normals
    }

    /// Surface variation `λ_0 / Σλ` of every point (NaN where the PCA was degenerate).
    pub fn curvature(&self) -> &[f64] {
        &self.curvature
    }

    /// Whether each point's neighbourhood is planar (see the module documentation).
    pub fn planar(&self) -> &[bool] {
        &self.planar
    }

    /// Number of planar points.
    pub fn planar_count(&self) -> usize {
        self.planar.iter().filter(|&&p| p).count()
    }

    /// The nearest map point to `query`: `(index, squared distance)`.
    #[inline]
    pub fn nearest(&self, query: &Vector3<f64>) -> (usize, f64) {
        let nb = self.tree.nearest_one::<SquaredEuclidean>(&[query.x, query.y, query.z]);
        (nb.item as usize, nb.distance)
    }
}
