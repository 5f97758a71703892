//! Reprojection factor: a landmark seen by a camera on a moving body (bundle adjustment).
//!
//! A landmark `p_w` (world frame, metres) is observed at pixel `z = (u, v)` by a camera mounted
//! on a body with pose `T_world_body` through the extrinsic `T_body_camera`:
//!
//! ```text
//! p_b = T_world_body⁻¹ · p_w,   p_c = T_body_camera⁻¹ · p_b
//! r   = π(p_c; θ) − z                                (2, pixels; π and θ: crate::camera_model)
//! ```
//!
//! Keys, in Jacobian column order:
//!
//! * [`ReprojectionFactor::new`]: `[T_world_body (SE3), T_body_camera (SE3), landmark (Point3)]`;
//! * [`ReprojectionFactor::with_fixed_extrinsic`]: `[T_world_body, landmark]` with a constant
//!   `T_body_camera` stored in the factor; [`ReprojectionFactor::camera_pose`] is the plain
//!   bundle-adjustment case `T_body_camera = I`, i.e. keys `[T_world_camera, landmark]`;
//! * either, after [`ReprojectionFactor::with_intrinsics`]: `.., intrinsics (VectorVariable)`
//!   last, holding the intrinsics vector of the factor's camera model (layout in
//!   [`crate::camera_model`]); without it the factor's own camera is a constant.
//!
//! Jacobians (right perturbations `T ← T · Exp([ω; v])`, `J_π = ∂π/∂p_c`):
//!
//! ```text
//! ∂p_c/∂δ_wb = R_bcᵀ [p_b^, −I]        (Exp(−δ) p_b ≈ p_b − ω × p_b − v = p_b + p_b^ ω − v)
//! ∂p_c/∂δ_bc = [p_c^, −I]
//! ∂p_c/∂p_w  = R_bcᵀ R_wbᵀ
//! ∂r/∂· = J_π ∂p_c/∂·,   ∂r/∂θ = ∂π/∂θ
//! ```
//!
//! A landmark at depth `≤ MIN_DEPTH` in the camera (or intrinsics that are not a valid camera)
//! makes the residual undefined ([`FactorError::Undefined`]): the engine rejects such a step.
//! The noise model is the pixel noise (dimension 2, e.g. `NoiseModel::isotropic(2, 1.0)`), with
//! an optional robust kernel on this one observation.

use crate::camera_model::{CameraError, CameraModel};
use nalgebra::{DMatrixViewMut, Matrix3, Matrix3x6, Vector2, Vector3};
use rigcal_engine::factor::variable_as;
use rigcal_engine::lie::so3::hat;
use rigcal_engine::{Factor, FactorCore, FactorError, Key, NoiseModel, Point3, Variable, VectorVariable, SE3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Problems building a camera factor.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CameraFactorError {
    /// The noise model's dimension is not the residual's.
    #[error("noise model has dimension {found}, the residual {expected}")]
    NoiseDimension {
        /// Residual dimension.
        expected: usize,
        /// Noise dimension.
        found: usize,
    },
    /// A measurement is not finite.
    #[error("measurement {0} is not finite")]
    NonFinite(String),
    /// A camera model problem.
    #[error(transparent)]
    Camera(#[from] CameraError),
}

pub(crate) fn undefined(e: CameraError) -> FactorError {
    FactorError::Undefined(e.to_string())
}

/// Reads the camera of a factor: its own constant, or the intrinsics variable at `index`.
pub(crate) fn camera_from(
    camera: &CameraModel,
    vars: &[&dyn Variable],
    index: Option<usize>,
) -> Result<CameraModel, FactorError> {
    match index {
        None => Ok(*camera),
        Some(i) => {
            let v = variable_as::<VectorVariable>(vars, i)?;
            camera.with_parameters(v.0.as_slice()).map_err(undefined)
        }
    }
}

/// `π(T_body_camera⁻¹ T_world_body⁻¹ p_w) − z`; see the module documentation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ReprojectionFactor {
    #[serde(flatten)]
    core: FactorCore,
    /// The observed pixel `z = (u, v)`.
    pub measured: Vector2<f64>,
    /// The camera model (its intrinsics are used unless an intrinsics variable is attached).
    pub camera: CameraModel,
    /// The constant `T_body_camera`, if the extrinsic is not a variable.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    fixed_extrinsic: Option<SE3>,
    #[serde(default)]
    has_intrinsics: bool,
}

impl ReprojectionFactor {
    fn build(
        keys: Vec<Key>,
        measured: Vector2<f64>,
        camera: CameraModel,
        fixed_extrinsic: Option<SE3>,
        noise: NoiseModel,
    ) -> Result<Self, CameraFactorError> {
        if noise.dim() != 2 {
            return Err(CameraFactorError::NoiseDimension { expected: 2, found: noise.dim() });
        }
        if !measured.iter().all(|x| x.is_finite()) {
            return Err(CameraFactorError::NonFinite(format!("pixel {measured:?}")));
        }
        if let Some(t) = &fixed_extrinsic {
            if !t.translation.iter().chain(t.rotation.quaternion().coords.iter()).all(|x| x.is_finite()) {
                return Err(CameraFactorError::NonFinite("extrinsic".into()));
            }
        }
        Ok(Self { core: FactorCore::new(keys, noise), measured, camera, fixed_extrinsic, has_intrinsics: false })
    }

    /// Keys `[T_world_body, T_body_camera, landmark]`; `noise` of dimension 2 (pixels).
    pub fn new(
        world_body: Key,
        body_camera: Key,
        landmark: Key,
        measured: Vector2<f64>,
        camera: CameraModel,
        noise: NoiseModel,
    ) -> Result<Self, CameraFactorError> {
        Self::build(vec![world_body, body_camera, landmark], measured, camera, None, noise)
    }

    /// Keys `[T_world_body, landmark]` with the constant extrinsic `T_body_camera`.
    pub fn with_fixed_extrinsic(
        world_body: Key,
        landmark: Key,
        body_camera: SE3,
        measured: Vector2<f64>,
        camera: CameraModel,
        noise: NoiseModel,
    ) -> Result<Self, CameraFactorError> {
        Self::build(vec![world_body, landmark], measured, camera, Some(body_camera), noise)
    }

    /// Plain bundle adjustment: keys `[T_world_camera, landmark]` (`T_body_camera = I`).
    pub fn camera_pose(
        world_camera: Key,
        landmark: Key,
        measured: Vector2<f64>,
        camera: CameraModel,
        noise: NoiseModel,
    ) -> Result<Self, CameraFactorError> {
        Self::with_fixed_extrinsic(world_camera, landmark, SE3::identity(), measured, camera, noise)
    }

    /// Makes the intrinsics a variable: `key` (a `VectorVariable` in the layout of the factor's
    /// camera model) is appended to the keys.
    pub fn with_intrinsics(mut self, key: Key) -> Self {
        if !self.has_intrinsics {
            self.core.keys.push(key);
            self.has_intrinsics = true;
        }
        self
    }

    rigcal_engine::impl_with_robust!();

    /// The constant extrinsic `T_body_camera`, if it is not a variable.
    pub fn fixed_extrinsic(&self) -> Option<&SE3> {
        self.fixed_extrinsic.as_ref()
    }
}

#[typetag::serde]
impl Factor for ReprojectionFactor {
    rigcal_engine::impl_factor_core!();
    fn residual_dim(&self) -> usize {
        2
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let t_wb = variable_as::<SE3>(vars, 0)?;
        let (t_bc, landmark_index) = match &self.fixed_extrinsic {
            Some(t) => (*t, 1),
            None => (*variable_as::<SE3>(vars, 1)?, 2),
        };
        let p_w = variable_as::<Point3>(vars, landmark_index)?.0;
        let intr_index = self.has_intrinsics.then_some(landmark_index + 1);
        let camera = camera_from(&self.camera, vars, intr_index)?;
        let p_b = t_wb.inverse().act(&p_w);
        let p_c = t_bc.inverse().act(&p_b);
        let proj = camera.project_fixed(&p_c).map_err(undefined)?;
        let r = proj.uv - self.measured;
        residual.copy_from_slice(r.as_slice());
        if let Some(mut jac) = jacobian {
            let r_bc_t: Matrix3<f64> = t_bc.rotation.matrix().transpose();
            let jp = proj.d_point;
            let mut d_wb = Matrix3x6::zeros();
            d_wb.fixed_view_mut::<3, 3>(0, 0).copy_from(&(r_bc_t * hat(&p_b)));
            d_wb.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-r_bc_t));
            jac.fixed_view_mut::<2, 6>(0, 0).copy_from(&(jp * d_wb));
            let mut col = 6;
            if self.fixed_extrinsic.is_none() {
                let mut d_bc = Matrix3x6::zeros();
                d_bc.fixed_view_mut::<3, 3>(0, 0).copy_from(&hat(&p_c));
                d_bc.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-Matrix3::identity()));
                jac.fixed_view_mut::<2, 6>(0, col).copy_from(&(jp * d_bc));
                col += 6;
            }
            let r_cw: Matrix3<f64> = r_bc_t * t_wb.rotation.matrix().transpose();
            jac.fixed_view_mut::<2, 3>(0, col).copy_from(&(jp * r_cw));
            col += 3;
            if self.has_intrinsics {
                for c in 0..camera.num_parameters() {
                    jac[(0, col + c)] = proj.d_intrinsics[(0, c)];
                    jac[(1, col + c)] = proj.d_intrinsics[(1, c)];
                }
            }
        }
        Ok(())
    }
}

/// The camera-frame point `T_body_camera⁻¹ · T_world_body⁻¹ · p_w` (for tests and tools).
pub fn camera_point(world_body: &SE3, body_camera: &SE3, p_world: &Vector3<f64>) -> Vector3<f64> {
    body_camera.inverse().act(&world_body.inverse().act(p_world))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera_model::test_support::{cameras, random_point_in_view};
    use nalgebra::Vector6;
    use rand::{rngs::StdRng, Rng, SeedableRng};
    use rigcal_engine::numeric::check_jacobians;
    use rigcal_engine::RobustKernel;

    fn random_pose(rng: &mut StdRng, angle: f64, dist: f64) -> SE3 {
        let mut xi = Vector6::zeros();
        for k in 0..6 {
            xi[k] = rng.random_range(-1.0..1.0) * if k < 3 { angle } else { dist };
        }
        SE3::exp(&xi)
    }

    /// A body pose, extrinsic and world landmark with the landmark in view of the camera.
    fn scene(rng: &mut StdRng) -> (SE3, SE3, Vector3<f64>) {
        let t_wb = random_pose(rng, 2.0, 5.0);
        let t_bc = random_pose(rng, 1.5, 0.5);
        let p_c = random_point_in_view(rng);
        let p_w = t_wb.act(&t_bc.act(&p_c));
        (t_wb, t_bc, p_w)
    }

    #[test]
    fn jacobians_match_central_differences_for_every_variant() {
        let mut rng = StdRng::seed_from_u64(3);
        for cam in cameras() {
            for trial in 0..200 {
                let (t_wb, t_bc, p_w) = scene(&mut rng);
                let z = Vector2::new(rng.random_range(0.0..640.0), rng.random_range(0.0..480.0));
                let intr = VectorVariable::from_slice(&cam.parameters());
                let lm = Point3(p_w);
                let noise = NoiseModel::isotropic(2, 1.0).unwrap();
                let (a, b, l, k) = (Key(0), Key(1), Key(2), Key(3));
                let with_intr = trial % 2 == 1;
                // Full: [wb, bc, l, (k)].
                let mut f = ReprojectionFactor::new(a, b, l, z, cam, noise.clone()).unwrap();
                let mut vars: Vec<&dyn Variable> = vec![&t_wb, &t_bc, &lm];
                if with_intr {
                    f = f.with_intrinsics(k);
                    vars.push(&intr);
                }
                check_jacobians(&f, &vars, 1e-6, 1e-5).unwrap();
                // Fixed extrinsic: [wb, l, (k)].
                let mut g = ReprojectionFactor::with_fixed_extrinsic(a, l, t_bc, z, cam, noise).unwrap();
                let mut vars: Vec<&dyn Variable> = vec![&t_wb, &lm];
                if with_intr {
                    g = g.with_intrinsics(k);
                    vars.push(&intr);
                }
                check_jacobians(&g, &vars, 1e-6, 1e-5).unwrap();
            }
        }
    }

    #[test]
    fn zero_residual_at_truth_and_serde_round_trip() {
        let mut rng = StdRng::seed_from_u64(4);
        for cam in cameras() {
            let (t_wb, t_bc, p_w) = scene(&mut rng);
            let z = cam.project_point(&camera_point(&t_wb, &t_bc, &p_w)).unwrap();
            let lm = Point3(p_w);
            let intr = VectorVariable::from_slice(&cam.parameters());
            let f = ReprojectionFactor::new(Key(0), Key(1), Key(2), z, cam, NoiseModel::isotropic(2, 0.5).unwrap())
                .unwrap()
                .with_intrinsics(Key(3))
                .with_robust(RobustKernel::Huber(1.345));
            let vars: [&dyn Variable; 4] = [&t_wb, &t_bc, &lm, &intr];
            let mut r = [1.0; 2];
            f.evaluate(&vars, &mut r, None).unwrap();
            assert!(r.iter().all(|x| x.abs() < 1e-9), "{r:?}");
            // A perturbed state and the round trip give the same residual.
            let t_wb2 = t_wb.compose(&SE3::exp(&Vector6::new(0.01, 0.0, 0.02, 0.05, -0.03, 0.0)));
            let vars: [&dyn Variable; 4] = [&t_wb2, &t_bc, &lm, &intr];
            f.evaluate(&vars, &mut r, None).unwrap();
            let boxed: Box<dyn Factor> = Box::new(f);
            let json = serde_json::to_string(&boxed).unwrap();
            let back: Box<dyn Factor> = serde_json::from_str(&json).unwrap();
            assert_eq!(back.keys(), boxed.keys());
            assert_eq!(back.robust_kernel(), boxed.robust_kernel());
            let mut r2 = [0.0; 2];
            back.evaluate(&vars, &mut r2, None).unwrap();
            assert_eq!(r, r2);
            // Fixed-extrinsic variant.
            let g =
                ReprojectionFactor::with_fixed_extrinsic(Key(0), Key(2), t_bc, z, cam, NoiseModel::unit(2)).unwrap();
            let boxed: Box<dyn Factor> = Box::new(g);
            let back: Box<dyn Factor> = serde_json::from_str(&serde_json::to_string(&boxed).unwrap()).unwrap();
            let vars: [&dyn Variable; 2] = [&t_wb, &lm];
            back.evaluate(&vars, &mut r2, None).unwrap();
            assert!(r2.iter().all(|x| x.abs() < 1e-9));
        }
    }

    #[test]
    fn error_cases() {
        let cam = cameras()[1];
        let z = Vector2::new(1.0, 2.0);
        assert!(matches!(
            ReprojectionFactor::camera_pose(Key(0), Key(1), z, cam, NoiseModel::unit(3)),
            Err(CameraFactorError::NoiseDimension { expected: 2, found: 3 })
        ));
        assert!(ReprojectionFactor::camera_pose(Key(0), Key(1), Vector2::new(f64::NAN, 0.0), cam, NoiseModel::unit(2))
            .is_err());
        // Landmark behind the camera: undefined.
        let f = ReprojectionFactor::camera_pose(Key(0), Key(1), z, cam, NoiseModel::unit(2)).unwrap();
        let pose = SE3::identity();
        let behind = Point3::new(0.0, 0.0, -2.0);
        let mut r = [0.0; 2];
        assert!(matches!(f.evaluate(&[&pose, &behind], &mut r, None), Err(FactorError::Undefined(_))));
        // Intrinsics of the wrong length or invalid: undefined; wrong variable type: an error.
        let g = f.clone().with_intrinsics(Key(2));
        let front = Point3::new(0.0, 0.0, 2.0);
        let short = VectorVariable::from_slice(&[1.0, 2.0]);
        assert!(matches!(g.evaluate(&[&pose, &front, &short], &mut r, None), Err(FactorError::Undefined(_))));
        let mut p = cam.parameters();
        p[0] = -1.0;
        let neg = VectorVariable::from_slice(&p);
        assert!(matches!(g.evaluate(&[&pose, &front, &neg], &mut r, None), Err(FactorError::Undefined(_))));
        assert!(matches!(f.evaluate(&[&front, &pose], &mut r, None), Err(FactorError::WrongVariableType { .. })));
    }
}
