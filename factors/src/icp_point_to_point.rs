//! Point-to-point ICP factor: the offsets of scan points from their associated map points.
//!
//! # Frames, residual, units
//!
//! A correspondence `i` pairs a scan point `p_i` (metres, scan frame) with a map point `q_i`
//! (map frame). With `T = T_map_scan = (R, t)` (one key) or `T = T_world_map⁻¹ · T_world_scan`
//! (two keys):
//!
//! ```text
//! y_i = T p_i = R p_i + t
//! e_i = y_i − q_i                           (metres, 3 rows per correspondence, map frame)
//! ∂e_i/∂δ_scan = [ −R [p_i]×,  R ]          (right perturbation T ← T Exp([ω; v]))
//! ∂e_i/∂δ_map  = [ [y_i]×,    −I ]
//! ```
//!
//! # Noise and robust kernel, per correspondence
//!
//! Each correspondence has isotropic noise `σ` metres and its own robust kernel `ρ` on
//! `s_i = ‖e_i‖²/σ²`, so the cost is exactly `0.5 Σ_i ρ(s_i)`. As in
//! [`crate::icp_point_to_plane`] the kernel is applied by the factor with the square-root
//! transform: residual `g(s) e` with `g = √(ρ(s)/s)`, Jacobian
//! `(g I + 2 g'(s) e eᵀ/σ²) ∂e/∂δ` with `g'(s) = (ρ'(s) − ρ(s)/s) / (2 s g)`; the engine sees
//! noise `σ² I` and no kernel.

use crate::icp_point_to_plane::{check_keys, robust_scale, scan_to_map, IcpFactorError};
use nalgebra::{DMatrixViewMut, Matrix3, Vector3};
use rigcal_engine::lie::so3::hat;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, RobustKernel, Variable};
use serde::{Deserialize, Serialize};

/// A scan point with its associated map point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointCorrespondence {
    /// `p`: the point in the scan frame (metres).
    pub point: Vector3<f64>,
    /// `q`: the associated map point (map frame, metres).
    pub target: Vector3<f64>,
}

/// Point-to-point ICP residuals `T p_i − q_i`; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct IcpPointToPointFactor {
    #[serde(flatten)]
    core: FactorCore,
    correspondences: Vec<PointCorrespondence>,
    sigma: f64,
    /// Applied per correspondence by the factor itself (not reported to the engine).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    kernel: Option<RobustKernel>,
}

impl IcpPointToPointFactor {
    /// A factor on one pose `T_map_scan`, with noise `σ` metres per coordinate.
    pub fn new(pose: Key, correspondences: Vec<PointCorrespondence>, sigma: f64) -> Result<Self, IcpFactorError> {
        Self::build(vec![pose], correspondences, sigma)
    }

    /// A factor between `T_world_map` and `T_world_scan`.
    pub fn between(
        world_map: Key,
        world_scan: Key,
        correspondences: Vec<PointCorrespondence>,
        sigma: f64,
    ) -> Result<Self, IcpFactorError> {
        Self::build(vec![world_map, world_scan], correspondences, sigma)
    }

    fn build(keys: Vec<Key>, correspondences: Vec<PointCorrespondence>, sigma: f64) -> Result<Self, IcpFactorError> {
        check_keys(&keys)?;
        let noise = NoiseModel::isotropic(3 * correspondences.len(), sigma)?;
        if let Some(i) =
            correspondences.iter().position(|c| !c.point.iter().chain(c.target.iter()).all(|x| x.is_finite()))
        {
            return Err(IcpFactorError::BadCorrespondence(i));
        }
        Ok(Self { core: FactorCore::new(keys, noise), correspondences, sigma, kernel: None })
    }

    /// The same factor with a robust kernel on every correspondence (scale in units of `σ`).
    pub fn with_robust(mut self, kernel: RobustKernel) -> Self {
        self.kernel = Some(kernel);
        self
    }

    /// The correspondences.
    pub fn correspondences(&self) -> &[PointCorrespondence] {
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
impl Factor for IcpPointToPointFactor {
    // Keys and noise from the core; the kernel is the factor's own (applied per correspondence),
    // so `robust_kernel` keeps its default `None`.
    fn keys(&self) -> &[Key] {
        self.core.keys()
    }
    fn noise_model(&self) -> &NoiseModel {
        self.core.noise_model()
    }
    fn residual_dim(&self) -> usize {
        3 * self.correspondences.len()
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
            let e = y - c.target;
            // Robust Jacobian factor D = g I + 2 g' e eᵀ / σ² (identity without a kernel).
            let (g, dd) = match &self.kernel {
                Some(k) => {
                    let s = e.norm_squared() * inv_s2;
                    let (g, d1, rho) = robust_scale(k, s);
                    let gp = if s > 0.0 && g > 0.0 { (d1 - rho / s) / (2.0 * s * g) } else { 0.0 };
                    (g, 2.0 * gp * inv_s2)
                }
                None => (1.0, 0.0),
            };
            for k in 0..3 {
                residual[3 * i + k] = g * e[k];
            }
            if let Some(j) = jac.as_mut() {
                let d = Matrix3::identity() * g + e * e.transpose() * dd;
                let js_w = -(d * r * hat(&c.point));
                let js_v = d * r;
                let off = if two { 6 } else { 0 };
                for a in 0..3 {
                    for b in 0..3 {
                        j[(3 * i + a, off + b)] = js_w[(a, b)];
                        j[(3 * i + a, off + 3 + b)] = js_v[(a, b)];
                    }
                }
                if two {
                    let jm_w = d * hat(&y);
                    for a in 0..3 {
                        for b in 0..3 {
                            j[(3 * i + a, b)] = jm_w[(a, b)];
                            j[(3 * i + a, 3 + b)] = -d[(a, b)];
                        }
                    }
                }
            }
        }
        Ok(())
    }
}
