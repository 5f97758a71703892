//! Point-to-plane ICP factor: the signed distances of scan points to the tangent planes of their
//! associated map points.
//!
//! # Frames, residual, units
//!
//! A correspondence `i` pairs a scan point `p_i` (metres, scan frame) with a map point `q_i` and
//! the unit normal `n_i` of the map's surface at `q_i` (both in the map frame). With the scan pose
//! in the map `T = T_map_scan = (R, t)` (one key), or `T = T_world_map⁻¹ · T_world_scan` (two
//! keys, scan-to-scan or scan-to-submap between two poses of a graph):
//!
//! ```text
//! y_i = T p_i = R p_i + t                  (the scan point in the map frame)
//! e_i = n_iᵀ (y_i − q_i)                   (metres, one row per correspondence)
//! ```
//!
//! Jacobians for right perturbations `T ← T · Exp([ω; v])` (rotation first), with `m_i = Rᵀ n_i`:
//!
//! ```text
//! ∂e_i/∂δ_scan = [ (p_i × m_i)ᵀ,  m_iᵀ ]     since  T Exp(δ) p ≈ y + R(ω × p + v)
//! ∂e_i/∂δ_map  = [ (n_i × y_i)ᵀ, −n_iᵀ ]     since  (T_wm Exp(δ))⁻¹ T_ws p ≈ y − ω × y − v
//! ```
//!
//! # Noise and robust kernel, per correspondence
//!
//! Every row has standard deviation `σ` (metres) and its own robust kernel `ρ` (scale in units of
//! `σ`), so the factor's cost is exactly `0.5 Σ_i ρ(e_i² / σ²)` (`0.5 Σ e_i²/σ²` without a
//! kernel). The engine applies one kernel to a whole factor, so this factor applies it itself, by
//! the square-root transform: with `w = e/σ`, `s = w²` and `g(s) = √(ρ(s)/s)` (`g(0) = √ρ'(0)`)
//! it returns the residual `g(s) · e` and its exact Jacobian `(ρ'(s)/g(s)) ∂e/∂δ`, and reports
//! no kernel to the engine. Its noise model is `σ² I`, so the engine's whitened residual squares
//! to `ρ(s_i)` per row; the gradient is that of the robust cost (`Σ ρ'(s) w ∂w/∂δ`), and Gauss-
//! Newton weights an outlier row by `ρ'² s / ρ` (vs `ρ'` for IRLS). With no kernel the residual
//! is the distance itself, in metres.
//!
//! The correspondences are plain data (serialized with the factor); re-associating them is the
//! job of `rigcal_solvers::icp_registration`, which builds a new factor per association.

use nalgebra::{DMatrixViewMut, Matrix3, Vector3};
use rigcal_engine::factor::variable_as;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseError, NoiseModel, RobustKernel, Variable, SE3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A scan point with its map point and the map's unit normal there.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaneCorrespondence {
    /// `p`: the point in the scan frame (metres).
    pub point: Vector3<f64>,
    /// `q`: the associated map point (map frame, metres).
    pub target: Vector3<f64>,
    /// `n`: unit normal of the map surface at `q` (map frame).
    pub normal: Vector3<f64>,
}

/// Why an ICP factor could not be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum IcpFactorError {
    /// `σ` is not a positive finite number.
    #[error("bad noise: {0}")]
    Noise(#[from] NoiseError),
    /// A correspondence has a non-finite coordinate or a zero normal.
    #[error("correspondence {0} has a non-finite coordinate or a zero normal")]
    BadCorrespondence(usize),
    /// Two-key factors need two different keys.
    #[error("the map and scan keys are the same ({0})")]
    SameKeys(Key),
}

/// The square-root robust transform at squared whitened norm `s` (shared with the
/// point-to-point factor): `(g(s), ρ'(s), ρ(s))` with `g(s) = √(ρ(s)/s)`, `g(0) = √ρ'(0)`.
#[inline]
pub(crate) fn robust_scale(kernel: &RobustKernel, s: f64) -> (f64, f64, f64) {
    let [rho, d1, _] = kernel.evaluate(s);
    if s > 0.0 {
        let g = (rho / s).max(0.0).sqrt();
        (g, d1, rho)
    } else {
        let d0 = kernel.evaluate(0.0)[1].max(0.0);
        (d0.sqrt(), d0, 0.0)
    }
}

/// The pose that maps scan points into the map frame, from the factor's variables.
#[inline]
pub(crate) fn scan_to_map(keys: usize, vars: &[&dyn Variable]) -> Result<SE3, FactorError> {
    if keys == 1 {
        Ok(*variable_as::<SE3>(vars, 0)?)
    } else {
        let a = variable_as::<SE3>(vars, 0)?;
        let b = variable_as::<SE3>(vars, 1)?;
        Ok(a.between(b))
    }
}

pub(crate) fn check_keys(keys: &[Key]) -> Result<(), IcpFactorError> {
    if keys.len() == 2 && keys[0] == keys[1] {
        return Err(IcpFactorError::SameKeys(keys[0]));
    }
    Ok(())
}

/// Point-to-plane ICP residuals `n_iᵀ(T p_i − q_i)`; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct IcpPointToPlaneFactor {
    #[serde(flatten)]
    core: FactorCore,
    correspondences: Vec<PlaneCorrespondence>,
    sigma: f64,
    /// Applied per correspondence by the factor itself (not reported to the engine).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    kernel: Option<RobustKernel>,
}

impl IcpPointToPlaneFactor {
    /// A factor on one pose `T_map_scan`, with noise `σ` metres per correspondence. Normals are
    /// normalized.
    pub fn new(pose: Key, correspondences: Vec<PlaneCorrespondence>, sigma: f64) -> Result<Self, IcpFactorError> {
        Self::build(vec![pose], correspondences, sigma)
    }

    /// A factor between `T_world_map` and `T_world_scan` (the scan pose in the map is
    /// `T_world_map⁻¹ T_world_scan`).
    pub fn between(
        world_map: Key,
        world_scan: Key,
        correspondences: Vec<PlaneCorrespondence>,
        sigma: f64,
    ) -> Result<Self, IcpFactorError> {
        Self::build(vec![world_map, world_scan], correspondences, sigma)
    }

    fn build(
        keys: Vec<Key>,
        mut correspondences: Vec<PlaneCorrespondence>,
        sigma: f64,
    ) -> Result<Self, IcpFactorError> {
        check_keys(&keys)?;
        let noise = NoiseModel::isotropic(correspondences.len(), sigma)?;
        for (i, c) in correspondences.iter_mut().enumerate() {
            let norm = c.normal.norm();
            let finite = c.point.iter().chain(c.target.iter()).all(|x| x.is_finite());
            if !finite || !norm.is_finite() || norm < 1e-12 {
                return Err(IcpFactorError::BadCorrespondence(i));
            }
            c.normal /= norm;
        }
        Ok(Self { core: FactorCore::new(keys, noise), correspondences, sigma, kernel: None })
    }

    /// The same factor with a robust kernel on every correspondence (scale in units of `σ`).
    pub fn with_robust(mut self, kernel: RobustKernel) -> Self {
        self.kernel = Some(kernel);
        self
    }

    /// The correspondences.
    pub fn correspondences(&self) -> &[PlaneCorrespondence] {
        &self.correspondences
    }

    /// `σ` in metres.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// The per-correspondence robust kernel.
    pub fn kernel(&self) -> Option<&RobustKernel> {
        self.kernel.as_ref()
    }
}

#[typetag::serde]
impl Factor for IcpPointToPlaneFactor {
    // Keys and noise from the core; the kernel is the factor's own (applied per correspondence),
    // so `robust_kernel` keeps its default `None`.
    fn keys(&self) -> &[Key] {
        self.core.keys()
    }
    fn noise_model(&self) -> &NoiseModel {
        self.core.noise_model()
    }
    fn residual_dim(&self) -> usize {
        self.correspondences.len()
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let two = self.core.keys.len() == 2;
        let t = scan_to_map(self.core.keys.len(), vars)?;
        let r: Matrix3<f64> = t.rotation.matrix();
        let inv_s2 = 1.0 / (self.sigma * self.sigma);
        let mut jac = jacobian;
        for (i, c) in self.correspondences.iter().enumerate() {
            let y = r * c.point + t.translation;
            let e = c.normal.dot(&(y - c.target));
            let (g, dg) = match &self.kernel {
                Some(k) => {
                    let (g, d1, _) = robust_scale(k, e * e * inv_s2);
                    (g, if g > 0.0 { d1 / g } else { 0.0 })
                }
                None => (1.0, 1.0),
            };
            residual[i] = g * e;
            if let Some(j) = jac.as_mut() {
                let m = r.transpose() * c.normal;
                let dw = c.point.cross(&m);
                let off = if two { 6 } else { 0 };
                for k in 0..3 {
                    j[(i, off + k)] = dg * dw[k];
                    j[(i, off + 3 + k)] = dg * m[k];
                }
                if two {
                    let dwm = c.normal.cross(&y);
                    for k in 0..3 {
                        j[(i, k)] = dg * dwm[k];
                        j[(i, 3 + k)] = -dg * c.normal[k];
                    }
                }
            }
        }
        Ok(())
    }
}
