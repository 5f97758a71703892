//! ICP registration of a scan to a [`PointCloudMap`]: alternate k-d tree association and a few
//! engine iterations on one ICP factor, until the pose stops moving.
//!
//! # Algorithm
//!
//! Unknown: `T = T_map_scan` (scan points `p` in metres, scan frame). From an initial guess:
//!
//! 1. **Associate**: every finite scan point `p` is moved to `y = T p` and paired with its nearest
//!    map point `q` if `‖y − q‖ ≤ d_k` (the current maximum correspondence distance). For
//!    point-to-plane, `q` must be planar ([`PointCloudMap::planar`]) and brings its normal.
//! 2. **Solve**: one [`IcpPointToPlaneFactor`] or [`IcpPointToPointFactor`] (noise `σ`, robust
//!    kernel per correspondence) on the single pose key, `solver_iterations` iterations of the
//!    engine's LM / GN from the current `T`.
//! 3. **Schedule**: `d_{k+1} = max(shrink · d_k, final_correspondence_distance)`.
//! 4. **Stop** when `d_k` has reached its final value and the last update `Log(T_k⁻¹ T_{k+1})`
//!    has rotation `< rotation_tolerance` (rad) and translation `< translation_tolerance` (m),
//!    or after `max_iterations` associations (then `converged == false`).
//!
//! At the final pose the scan is associated once more at the final distance: `inliers` are those
//! correspondences, `rms` the RMS of their raw residuals (point-to-plane distances, or point
//! distances), and the covariance is the engine's marginal covariance of `T` ([`Optimizer::
//! marginal_covariance`], tangent `[ω; v]`, right perturbation, from `σ`).
//!
//! # Degeneracy
//!
//! The geometry constrains `T` through the point-to-plane information
//! `H = Σ J̃_iᵀ J̃_i` of the final correspondences with planar targets (for both metrics: a
//! point-to-point problem on a plane is as unconstrained as a point-to-plane one, only its
//! nearest-neighbour pairs hide it). The perturbation is first moved to the scan centroid `c`
//! (a rotation about the scan origin, when that origin is far from the points, is mostly a
//! translation of them, and would look weak against the translations): `T Exp(δ)` with
//! `δ = M δ_c`, `M = [[I, 0], [ĉ, I]]` (`C Exp(δ_c) C⁻¹ = Exp(Ad(C) δ_c)` for `C = (I, c)`), so
//! `H_c = Mᵀ H M`. Rotations are then put in metres, `H' = S⁻¹ H_c S⁻¹` with
//! `S = diag(L, L, L, 1, 1, 1)` and `L` the RMS distance of the scan points from their centroid,
//! so that eigenvalues compare. Every eigenvector of `H'` whose eigenvalue is below
//! `degeneracy_ratio · λ_max` is a weak direction, and the registration fails with
//! [`IcpError::Degenerate`] listing them (mapped back to `[ω; v]` at the scan origin through
//! `S⁻¹` and `M`, unit length): a single plane
//! gives three (rotation about its normal, two in-plane translations), a corridor (two parallel
//! walls and a floor) one (translation along it).

use nalgebra::{DMatrix, Matrix6, SymmetricEigen, Vector3, Vector6};
use rigcal_engine::{Factor, FactorGraph, Key, Optimizer, RobustKernel, SolverKind, SolverOptions, Values, SE3};
use rigcal_factors::icp_point_to_plane::{IcpFactorError, IcpPointToPlaneFactor, PlaneCorrespondence};
use rigcal_factors::icp_point_to_point::{IcpPointToPointFactor, PointCorrespondence};
use rigcal_factors::point_cloud_map::PointCloudMap;
use std::time::Instant;
use thiserror::Error;

/// The residual ICP minimizes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum IcpMetric {
    /// `nᵀ(T p − q)` to planar map points (default).
    #[default]
    PointToPlane,
    /// `T p − q` to any map point.
    PointToPoint,
}

/// Options of [`register_icp`].
#[derive(Clone, Debug, PartialEq)]
pub struct IcpOptions {
    /// Point-to-plane or point-to-point.
    pub metric: IcpMetric,
    /// Initial maximum correspondence distance `d_0` (metres).
    pub max_correspondence_distance: f64,
    /// Final maximum correspondence distance (metres, `≤ d_0`; equal for a fixed distance).
    pub final_correspondence_distance: f64,
    /// Factor `∈ (0, 1]` applied to the distance after each association.
    pub shrink: f64,
    /// Noise of one residual (metres).
    pub sigma: f64,
    /// Robust kernel per correspondence (scale in units of `sigma`); `None` for least squares.
    pub robust: Option<RobustKernel>,
    /// Maximum number of associations.
    pub max_iterations: usize,
    /// Engine iterations per association.
    pub solver_iterations: usize,
    /// Engine minimizer.
    pub solver: SolverKind,
    /// Convergence: rotation of the last update (radians).
    pub rotation_tolerance: f64,
    /// Convergence: translation of the last update (metres).
    pub translation_tolerance: f64,
    /// Fewer correspondences than this is an error (at least 6).
    pub min_correspondences: usize,
    /// Relative eigenvalue below which a direction of the information is weak.
    pub degeneracy_ratio: f64,
}

impl Default for IcpOptions {
    fn default() -> Self {
        Self {
            metric: IcpMetric::PointToPlane,
            max_correspondence_distance: 1.0,
            final_correspondence_distance: 1.0,
            shrink: 1.0,
            sigma: 0.02,
            robust: Some(RobustKernel::Cauchy(1.0)),
            max_iterations: 50,
            solver_iterations: 3,
            solver: SolverKind::LevenbergMarquardt,
            rotation_tolerance: 1e-7,
            translation_tolerance: 1e-7,
            min_correspondences: 6,
            degeneracy_ratio: 1e-3,
        }
    }
}

/// The outcome of a registration.
#[derive(Clone, Debug)]
pub struct IcpResult {
    /// `T_map_scan`.
    pub pose: SE3,
    /// Correspondences within the final distance at the final pose.
    pub inliers: usize,
    /// Finite scan points.
    pub scan_points: usize,
    /// RMS of the inliers' residuals (metres).
    pub rms: f64,
    /// Associations done.
    pub iterations: usize,
    /// Whether the update fell below the tolerances.
    pub converged: bool,
    /// Marginal covariance of `T` (`[ω; v]`, right perturbation).
    pub covariance: Matrix6<f64>,
    /// Eigenvalues of the scaled point-to-plane information `H'` (ascending; see the module doc).
    pub information_eigenvalues: Vector6<f64>,
    /// Wall-clock time of the registration (seconds).
    pub seconds: f64,
}

/// Why a registration failed.
#[derive(Debug, Error, Clone)]
pub enum IcpError {
    /// The scan has no finite point.
    #[error("the scan has no finite point")]
    EmptyScan,
    /// An option is out of range.
    #[error("invalid ICP option: {0}")]
    InvalidOption(String),
    /// Too few scan points found a map point within the correspondence distance.
    #[error("only {found} correspondences within {distance} m at association {iteration} ({required} required)")]
    TooFewCorrespondences {
        /// Correspondences found.
        found: usize,
        /// The minimum asked for.
        required: usize,
        /// The correspondence distance then (metres).
        distance: f64,
        /// The association (0-based).
        iteration: usize,
    },
    /// Some directions of the pose are not constrained by the geometry.
    #[error(
        "degenerate geometry: {} weak direction(s) [ω; v]: {}",
        weak_directions.len(),
        fmt_directions(weak_directions)
    )]
    Degenerate {
        /// Unit tangent directions `[ω; v]` with (relatively) negligible information.
        weak_directions: Vec<Vector6<f64>>,
        /// Eigenvalues of the scaled information (ascending).
        eigenvalues: Vector6<f64>,
        /// The estimate reached (unreliable along the weak directions).
        pose: Box<SE3>,
    },
    /// A factor could not be built.
    #[error(transparent)]
    Factor(#[from] IcpFactorError),
    /// The engine failed.
    #[error("engine: {0}")]
    Engine(String),
}

fn fmt_directions(d: &[Vector6<f64>]) -> String {
    d.iter()
        .map(|v| format!("[{}]", v.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(", ")))
        .collect::<Vec<_>>()
        .join(" ")
}

const POSE: Key = Key(0);

/// An ICP registration against one map, reusable for many scans (its buffers are kept).
pub struct IcpRegistration<'m> {
    map: &'m PointCloudMap,
    options: IcpOptions,
    scan: Vec<Vector3<f64>>,
    planes: Vec<PlaneCorrespondence>,
    points: Vec<PointCorrespondence>,
}

impl<'m> IcpRegistration<'m> {
    /// A registration against `map` with `options` (checked here).
    pub fn new(map: &'m PointCloudMap, options: IcpOptions) -> Result<Self, IcpError> {
        let o = &options;
        let bad = |m: String| Err(IcpError::InvalidOption(m));
        if !(o.sigma.is_finite() && o.sigma > 0.0) {
            return bad(format!("sigma = {}", o.sigma));
        }
        if !(o.max_correspondence_distance.is_finite() && o.max_correspondence_distance > 0.0) {
            return bad(format!("max_correspondence_distance = {}", o.max_correspondence_distance));
        }
        if !(o.final_correspondence_distance > 0.0 && o.final_correspondence_distance <= o.max_correspondence_distance)
        {
            return bad(format!(
                "final_correspondence_distance = {} (must be in (0, max_correspondence_distance])",
                o.final_correspondence_distance
            ));
        }
        if !(o.shrink > 0.0 && o.shrink <= 1.0) {
            return bad(format!("shrink = {} (must be in (0, 1])", o.shrink));
        }
        if o.max_iterations == 0 || o.solver_iterations == 0 {
            return bad("max_iterations and solver_iterations must be positive".into());
        }
        if o.min_correspondences < 6 {
            return bad(format!("min_correspondences = {} (at least 6)", o.min_correspondences));
        }
        if !(o.degeneracy_ratio >= 0.0 && o.degeneracy_ratio < 1.0) {
            return bad(format!("degeneracy_ratio = {}", o.degeneracy_ratio));
        }
        Ok(Self { map, options, scan: Vec::new(), planes: Vec::new(), points: Vec::new() })
    }

    /// The options.
    pub fn options(&self) -> &IcpOptions {
        &self.options
    }

    /// Pairs the scan at `pose` with the map within `max_distance`; returns the count.
    fn associate(&mut self, pose: &SE3, max_distance: f64) -> usize {
        let r = pose.rotation.matrix();
        let d2 = max_distance * max_distance;
        self.planes.clear();
        self.points.clear();
        let (map_points, normals, planar) = (self.map.points(), self.map.normals(), self.map.planar());
        for p in &self.scan {
            let y = r * p + pose.translation;
            let (j, dist2) = self.map.nearest(&y);
            if dist2 > d2 {
                continue;
            }
            match self.options.metric {
                IcpMetric::PointToPlane => {
                    if planar[j] {
                        self.planes.push(PlaneCorrespondence { point: *p, target: map_points[j], normal: normals[j] });
                    }
                }
                IcpMetric::PointToPoint => {
                    self.points.push(PointCorrespondence { point: *p, target: map_points[j] });
                    if planar[j] {
                        self.planes.push(PlaneCorrespondence { point: *p, target: map_points[j], normal: normals[j] });
                    }
                }
            }
        }
        match self.options.metric {
            IcpMetric::PointToPlane => self.planes.len(),
            IcpMetric::PointToPoint => self.points.len(),
        }
    }

    /// The factor of the current correspondences.
    fn factor(&self) -> Result<Box<dyn Factor>, IcpError> {
        let o = &self.options;
        Ok(match o.metric {
            IcpMetric::PointToPlane => {
                let mut f = IcpPointToPlaneFactor::new(POSE, self.planes.clone(), o.sigma)?;
                if let Some(k) = o.robust {
                    f = f.with_robust(k);
                }
                Box::new(f)
            }
            IcpMetric::PointToPoint => {
                let mut f = IcpPointToPointFactor::new(POSE, self.points.clone(), o.sigma)?;
                if let Some(k) = o.robust {
                    f = f.with_robust(k);
                }
                Box::new(f)
            }
        })
    }

    fn solver_options(&self) -> SolverOptions {
        SolverOptions {
            solver: self.options.solver,
            max_iterations: self.options.solver_iterations,
            threads: 1,
            ..SolverOptions::default()
        }
    }

    /// Registers `scan` (scan frame; non-finite points are skipped) from `initial`
    /// (`T_map_scan`). See the module documentation.
    pub fn register(&mut self, scan: &[Vector3<f64>], initial: &SE3) -> Result<IcpResult, IcpError> {
        let started = Instant::now();
        self.scan.clear();
        self.scan.extend(scan.iter().filter(|p| p.iter().all(|c| c.is_finite())));
        if self.scan.is_empty() {
            return Err(IcpError::EmptyScan);
        }
        let o = self.options.clone();
        let mut pose = *initial;
        let mut distance = o.max_correspondence_distance;
        let mut converged = false;
        let mut iterations = 0;
        let engine = |e: rigcal_engine::EngineError| IcpError::Engine(e.to_string());
        while iterations < o.max_iterations {
            let found = self.associate(&pose, distance);
            if found < o.min_correspondences {
                return Err(IcpError::TooFewCorrespondences {
                    found,
                    required: o.min_correspondences,
                    distance,
                    iteration: iterations,
                });
            }
            if iterations == 0 {
                // A degenerate geometry is reported before the solve drifts along it.
                self.check_degeneracy(&pose)?;
            }
            iterations += 1;
            let mut graph = FactorGraph::new();
            graph.add_boxed(self.factor()?);
            let mut values = Values::new();
            values.insert(POSE, pose).map_err(engine)?;
            let mut opt = Optimizer::new(&graph, &values, &[], self.solver_options()).map_err(engine)?;
            opt.run().map_err(engine)?;
            let next = *opt
                .values()
                .get::<SE3>(POSE)
                .ok_or_else(|| IcpError::Engine("the pose is missing from the solution".into()))?;
            let step = pose.between(&next).log();
            pose = next;
            let at_final = distance <= o.final_correspondence_distance;
            if at_final
                && step.fixed_rows::<3>(0).norm() < o.rotation_tolerance
                && step.fixed_rows::<3>(3).norm() < o.translation_tolerance
            {
                converged = true;
                break;
            }
            distance = (distance * o.shrink).max(o.final_correspondence_distance);
        }
        // Final association, statistics, degeneracy and covariance at the final pose.
        let found = self.associate(&pose, o.final_correspondence_distance);
        if found < o.min_correspondences {
            return Err(IcpError::TooFewCorrespondences {
                found,
                required: o.min_correspondences,
                distance: o.final_correspondence_distance,
                iteration: iterations,
            });
        }
        let rms = self.rms(&pose);
        let eigenvalues = self.check_degeneracy(&pose)?;
        let mut graph = FactorGraph::new();
        graph.add_boxed(self.factor()?);
        let mut values = Values::new();
        values.insert(POSE, pose).map_err(engine)?;
        let mut opt = Optimizer::new(&graph, &values, &[], self.solver_options()).map_err(engine)?;
        let cov = opt.marginal_covariance(&[POSE]).map_err(engine)?;
        let covariance = Matrix6::from_iterator(cov.matrix.iter().copied());
        Ok(IcpResult {
            pose,
            inliers: found,
            scan_points: self.scan.len(),
            rms,
            iterations,
            converged,
            covariance,
            information_eigenvalues: eigenvalues,
            seconds: started.elapsed().as_secs_f64(),
        })
    }

    /// RMS of the raw residuals of the current correspondences at `pose`.
    fn rms(&self, pose: &SE3) -> f64 {
        let r = pose.rotation.matrix();
        let (sum, n) = match self.options.metric {
            IcpMetric::PointToPlane => (
                self.planes
                    .iter()
                    .map(|c| c.normal.dot(&(r * c.point + pose.translation - c.target)).powi(2))
                    .sum::<f64>(),
                self.planes.len(),
            ),
            IcpMetric::PointToPoint => (
                self.points.iter().map(|c| (r * c.point + pose.translation - c.target).norm_squared()).sum::<f64>(),
                self.points.len(),
            ),
        };
        (sum / n.max(1) as f64).sqrt()
    }

    /// Eigen-analysis of the scaled point-to-plane information; `Err(Degenerate)` with the weak
    /// directions, else the eigenvalues (ascending).
    fn check_degeneracy(&self, pose: &SE3) -> Result<Vector6<f64>, IcpError> {
        let o = &self.options;
        // Point-to-plane information of the planar correspondences (fall back to the metric's
        // own factor when there are too few of them).
        let factor: Box<dyn Factor> = if self.planes.len() >= o.min_correspondences {
            let mut f = IcpPointToPlaneFactor::new(POSE, self.planes.clone(), o.sigma)?;
            if let Some(k) = o.robust {
                f = f.with_robust(k);
            }
            Box::new(f)
        } else {
            self.factor()?
        };
        let m = factor.residual_dim();
        let mut res = vec![0.0; m];
        let mut jac = DMatrix::zeros(m, 6);
        factor
            .evaluate(&[pose as &dyn rigcal_engine::Variable], &mut res, Some(jac.as_view_mut()))
            .map_err(|e| IcpError::Engine(e.to_string()))?;
        let h = jac.tr_mul(&jac) / (o.sigma * o.sigma);
        let n = self.scan.len().max(1) as f64;
        let c: Vector3<f64> = self.scan.iter().sum::<Vector3<f64>>() / n;
        let l = (self.scan.iter().map(|p| (p - c).norm_squared()).sum::<f64>() / n).sqrt().max(1e-9);
        // δ = M δ_c: the perturbation about the centroid.
        let mut m_c = Matrix6::identity();
        m_c.fixed_view_mut::<3, 3>(3, 0).copy_from(&c.cross_matrix());
        let mut hs = m_c.transpose() * Matrix6::from_iterator(h.iter().copied()) * m_c;
        for i in 0..6 {
            for j in 0..6 {
                let si = if i < 3 { l } else { 1.0 };
                let sj = if j < 3 { l } else { 1.0 };
                hs[(i, j)] /= si * sj;
            }
        }
        let eig = SymmetricEigen::new(hs);
        let mut order = [0usize, 1, 2, 3, 4, 5];
        order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let sorted = Vector6::from_iterator(order.iter().map(|&i| eig.eigenvalues[i]));
        let lmax = sorted[5].max(0.0);
        let mut weak = Vec::new();
        for &i in &order {
            let lambda = eig.eigenvalues[i];
            if lambda.is_nan() || lambda <= o.degeneracy_ratio * lmax {
                let mut d: Vector6<f64> = eig.eigenvectors.column(i).into_owned();
                for k in 0..3 {
                    d[k] /= l;
                }
                let d = (m_c * d).normalize();
                // Sign convention: largest component positive.
                let imax = d.iamax();
                weak.push(if d[imax] < 0.0 { -d } else { d });
            }
        }
        if weak.is_empty() {
            Ok(sorted)
        } else {
            Err(IcpError::Degenerate { weak_directions: weak, eigenvalues: sorted, pose: Box::new(*pose) })
        }
    }
}

/// Registers `scan` to `map` from `initial` (`T_map_scan`); see the module documentation.
pub fn register_icp(
    map: &PointCloudMap,
    scan: &[Vector3<f64>],
    initial: &SE3,
    options: &IcpOptions,
) -> Result<IcpResult, IcpError> {
    IcpRegistration::new(map, options.clone())?.register(scan, initial)
}
