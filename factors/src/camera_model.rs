//! Pinhole camera with lens distortion: projection `π`, its Jacobians, and unprojection.
//!
//! A point `p = (X, Y, Z)` of the camera frame (metres, `Z` along the optical axis, `x` right,
//! `y` down) projects to pixels `uv = π(p)`:
//!
//! ```text
//! x = X / Z,  y = Y / Z                                  (normalized image plane; Z > ε)
//! (x_d, y_d) = D(x, y)                                   (distortion model, below)
//! u = fx · x_d + cx,   v = fy · y_d + cy                 (pixels)
//! ```
//!
//! Distortion models ([`Distortion`]):
//!
//! * `None`: `D(x, y) = (x, y)`.
//! * `RadialTangential {k1, k2, p1, p2, k3}` (OpenCV `distortCoefficients` order, Kalibr
//!   `radtan` with `k3 = 0`): with `r² = x² + y²`, `ρ = 1 + k1 r² + k2 r⁴ + k3 r⁶`,
//!   `x_d = x ρ + 2 p1 x y + p2 (r² + 2x²)`, `y_d = y ρ + p1 (r² + 2y²) + 2 p2 x y`.
//! * `Equidistant {k1, k2, k3, k4}` (OpenCV `fisheye`, Kalibr `equidistant`): with
//!   `r = √(x² + y²)`, `θ = atan(r)`, `θ_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)`,
//!   `x_d = (θ_d / r) x`, `y_d = (θ_d / r) y` (`θ_d / r → 1` as `r → 0`).
//!
//! Points with `Z ≤` [`MIN_DEPTH`] are an error ([`CameraError::BehindCamera`]), also for the
//! fisheye model (this crate's factors do not model rays beyond 90° from the axis).
//!
//! # Intrinsics parameter vector
//!
//! [`CameraModel::parameters`] / [`CameraModel::from_parameters`] use the layout
//!
//! ```text
//! [fx, fy, cx, cy]                          Distortion::None              (N = 4)
//! [fx, fy, cx, cy, k1, k2, p1, p2, k3]      Distortion::RadialTangential  (N = 9)
//! [fx, fy, cx, cy, k1, k2, k3, k4]          Distortion::Equidistant       (N = 8)
//! ```
//!
//! so that intrinsics can be a `VectorVariable` of that length; the Jacobian `∂uv/∂θ`
//! returned by [`CameraModel::project`] has its columns in the same order.
//!
//! # Jacobians
//!
//! `∂uv/∂p = diag(fx, fy) · ∂D/∂(x, y) · [[1/Z, 0, −X/Z²], [0, 1/Z, −Y/Z²]]`, with `∂D/∂(x, y)`
//! derived in closed form for each model (for the fisheye model written through
//! `g = (ds/dr)/r`, `s = θ_d / r`, so that `∂x_d/∂x = s + x² g`, `∂x_d/∂y = x y g`, which stays
//! accurate as `r → 0`). `∂uv/∂(fx, fy, cx, cy) = [[x_d, 0, 1, 0], [0, y_d, 0, 1]]` and the
//! distortion columns are `diag(fx, fy) · ∂D/∂k`.
//!
//! # Unprojection
//!
//! [`CameraModel::unproject`] inverts `π` up to depth: it returns the ray `(x, y, 1)` through a
//! pixel. Radial-tangential: Gauss-Newton on `D(x, y) = (x_d, y_d)` from `(x_d, y_d)`;
//! equidistant: Newton on the scalar `θ_d(θ)`, then `r = tan θ`. Both check convergence and that
//! the solution lies where `D` is locally invertible; otherwise
//! [`CameraError::UndistortionFailed`]. Used for initialization (board PnP) and tests.

use nalgebra::{Matrix2, Matrix2x3, Matrix2xX, SMatrix, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Smallest depth `Z` (metres) of a point that can be projected.
pub const MIN_DEPTH: f64 = 1e-6;

/// The largest intrinsics vector length (radial-tangential).
pub const MAX_PARAMETERS: usize = 9;

/// Problems with a camera model or a projection.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CameraError {
    /// A parameter is not finite, or a focal length is not positive.
    #[error("camera parameter {name} is {value}; expected a finite value{}", if *.name == "fx" || *.name == "fy" { " > 0" } else { "" })]
    InvalidParameter {
        /// Parameter name (`fx`, `k1`, ...).
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// An intrinsics vector of the wrong length for the distortion model.
    #[error("intrinsics vector has {found} entries; the {model} model has {expected}")]
    ParameterCount {
        /// The distortion model.
        model: &'static str,
        /// Its parameter count.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// The point is not in front of the camera (`Z ≤ MIN_DEPTH`) or not finite.
    #[error("point ({x:.6}, {y:.6}, {z:.6}) is not in front of the camera (z must exceed {MIN_DEPTH})")]
    BehindCamera {
        /// Camera-frame x.
        x: f64,
        /// Camera-frame y.
        y: f64,
        /// Camera-frame depth.
        z: f64,
    },
    /// Iterative undistortion did not converge (pixel outside the invertible region).
    #[error("cannot undistort pixel ({u:.3}, {v:.3}): {reason}")]
    UndistortionFailed {
        /// Pixel column.
        u: f64,
        /// Pixel row.
        v: f64,
        /// What went wrong.
        reason: String,
    },
}

/// Which distortion model (without its coefficients).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistortionKind {
    /// No distortion.
    None,
    /// OpenCV / Kalibr radial-tangential.
    RadialTangential,
    /// OpenCV fisheye / Kalibr equidistant.
    Equidistant,
}

impl DistortionKind {
    /// Length of the intrinsics vector `[fx, fy, cx, cy, distortion..]` of this model.
    pub fn num_parameters(self) -> usize {
        match self {
            DistortionKind::None => 4,
            DistortionKind::RadialTangential => 9,
            DistortionKind::Equidistant => 8,
        }
    }

    fn name(self) -> &'static str {
        match self {
            DistortionKind::None => "none",
            DistortionKind::RadialTangential => "radial_tangential",
            DistortionKind::Equidistant => "equidistant",
        }
    }
}

/// Lens distortion with its coefficients. See the module documentation for the formulas.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum Distortion {
    /// No distortion.
    None,
    /// OpenCV / Kalibr radial-tangential (`radtan`).
    RadialTangential {
        /// Radial `r²` coefficient.
        k1: f64,
        /// Radial `r⁴` coefficient.
        k2: f64,
        /// First tangential coefficient.
        p1: f64,
        /// Second tangential coefficient.
        p2: f64,
        /// Radial `r⁶` coefficient (0 for Kalibr).
        #[serde(default)]
        k3: f64,
    },
    /// OpenCV fisheye / Kalibr equidistant.
    Equidistant {
        /// `θ³` coefficient.
        k1: f64,
        /// `θ⁵` coefficient.
        k2: f64,
        /// `θ⁷` coefficient.
        k3: f64,
        /// `θ⁹` coefficient.
        k4: f64,
    },
}

impl Distortion {
    /// The model without its coefficients.
    pub fn kind(&self) -> DistortionKind {
        match self {
            Distortion::None => DistortionKind::None,
            Distortion::RadialTangential { .. } => DistortionKind::RadialTangential,
            Distortion::Equidistant { .. } => DistortionKind::Equidistant,
        }
    }

    /// `(x_d, y_d)`, `∂(x_d, y_d)/∂(x, y)` and `∂(x_d, y_d)/∂k` (columns in coefficient order,
    /// unused columns zero).
    fn apply(&self, x: f64, y: f64) -> (Vector2<f64>, Matrix2<f64>, SMatrix<f64, 2, 5>) {
        let mut dk = SMatrix::<f64, 2, 5>::zeros();
        match *self {
            Distortion::None => (Vector2::new(x, y), Matrix2::identity(), dk),
            Distortion::RadialTangential { k1, k2, p1, p2, k3 } => {
                let r2 = x * x + y * y;
                let r4 = r2 * r2;
                let r6 = r4 * r2;
                let rho = 1.0 + k1 * r2 + k2 * r4 + k3 * r6;
                let drho = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4; // dρ/d(r²)
                let xd = x * rho + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
                let yd = y * rho + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
                let dxx = rho + 2.0 * x * x * drho + 2.0 * p1 * y + 6.0 * p2 * x;
                let dxy = 2.0 * x * y * drho + 2.0 * p1 * x + 2.0 * p2 * y;
                let dyx = 2.0 * x * y * drho + 2.0 * p1 * x + 2.0 * p2 * y;
                let dyy = rho + 2.0 * y * y * drho + 6.0 * p1 * y + 2.0 * p2 * x;
                // Columns k1, k2, p1, p2, k3.
                dk[(0, 0)] = x * r2;
                dk[(1, 0)] = y * r2;
                dk[(0, 1)] = x * r4;
                dk[(1, 1)] = y * r4;
                dk[(0, 2)] = 2.0 * x * y;
                dk[(1, 2)] = r2 + 2.0 * y * y;
                dk[(0, 3)] = r2 + 2.0 * x * x;
                dk[(1, 3)] = 2.0 * x * y;
                dk[(0, 4)] = x * r6;
                dk[(1, 4)] = y * r6;
                (Vector2::new(xd, yd), Matrix2::new(dxx, dxy, dyx, dyy), dk)
            }
            Distortion::Equidistant { k1, k2, k3, k4 } => {
                let r2 = x * x + y * y;
                let r = r2.sqrt();
                let (s, g, theta_over_r, theta) = if r < 1e-10 {
                    // s = θ_d / r ≈ 1 + (k1 − 1/3) r², g = (ds/dr)/r ≈ 2 (k1 − 1/3).
                    (1.0 + (k1 - 1.0 / 3.0) * r2, 2.0 * (k1 - 1.0 / 3.0), 1.0, r)
                } else {
                    let theta = r.atan();
                    let t2 = theta * theta;
                    let poly = 1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)));
                    let dpoly = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)));
                    let theta_d = theta * poly;
                    let s = theta_d / r;
                    // ds/dr = (θ_d'(θ) θ'(r) r − θ_d) / r², θ'(r) = 1 / (1 + r²).
                    let ds_dr = (dpoly * r / (1.0 + r2) - theta_d) / r2;
                    (s, ds_dr / r, theta / r, theta)
                };
                let t2 = theta * theta;
                let dxx = s + x * x * g;
                let dxy = x * y * g;
                let dyy = s + y * y * g;
                // ∂x_d/∂k_i = x (θ / r) θ^(2i).
                let mut tp = t2;
                for i in 0..4 {
                    dk[(0, i)] = x * theta_over_r * tp;
                    dk[(1, i)] = y * theta_over_r * tp;
                    tp *= t2;
                }
                (Vector2::new(s * x, s * y), Matrix2::new(dxx, dxy, dxy, dyy), dk)
            }
        }
    }
}

/// A pinhole camera `(fx, fy, cx, cy)` (pixels) with lens [`Distortion`]; always valid (finite
/// parameters, positive focal lengths). See the module documentation for the projection, the
/// Jacobians and the intrinsics vector layout.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "CameraModelRaw", into = "CameraModelRaw")]
pub struct CameraModel {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    distortion: Distortion,
}

/// The serialized form of a [`CameraModel`] (validated when read).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraModelRaw {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    #[serde(default = "no_distortion")]
    distortion: Distortion,
}

fn no_distortion() -> Distortion {
    Distortion::None
}

impl TryFrom<CameraModelRaw> for CameraModel {
    type Error = CameraError;
    fn try_from(r: CameraModelRaw) -> Result<Self, CameraError> {
        CameraModel::new(r.fx, r.fy, r.cx, r.cy, r.distortion)
    }
}

impl From<CameraModel> for CameraModelRaw {
    fn from(c: CameraModel) -> Self {
        CameraModelRaw { fx: c.fx, fy: c.fy, cx: c.cx, cy: c.cy, distortion: c.distortion }
    }
}

/// A projection with its Jacobians (see [`CameraModel::project`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Projection {
    /// The pixel `π(p)`.
    pub uv: Vector2<f64>,
    /// `∂uv/∂p` (2x3).
    pub d_point: Matrix2x3<f64>,
    /// `∂uv/∂θ` (2xN) in the intrinsics vector layout of the module documentation.
    pub d_intrinsics: Matrix2xX<f64>,
}

/// Projection with Jacobians in fixed-size storage (`d_intrinsics` columns beyond the model's
/// parameter count are zero): allocation-free, for the factors.
pub(crate) struct FixedProjection {
    pub uv: Vector2<f64>,
    pub d_point: Matrix2x3<f64>,
    pub d_intrinsics: SMatrix<f64, 2, MAX_PARAMETERS>,
}

fn check(name: &'static str, value: f64, positive: bool) -> Result<(), CameraError> {
    if value.is_finite() && (!positive || value > 0.0) {
        Ok(())
    } else {
        Err(CameraError::InvalidParameter { name, value })
    }
}

impl CameraModel {
    /// A camera from focal lengths and principal point (pixels) and a distortion model;
    /// an error for non-finite values or non-positive focal lengths.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, distortion: Distortion) -> Result<Self, CameraError> {
        check("fx", fx, true)?;
        check("fy", fy, true)?;
        check("cx", cx, false)?;
        check("cy", cy, false)?;
        match distortion {
            Distortion::None => {}
            Distortion::RadialTangential { k1, k2, p1, p2, k3 } => {
                for (n, v) in [("k1", k1), ("k2", k2), ("p1", p1), ("p2", p2), ("k3", k3)] {
                    check(n, v, false)?;
                }
            }
            Distortion::Equidistant { k1, k2, k3, k4 } => {
                for (n, v) in [("k1", k1), ("k2", k2), ("k3", k3), ("k4", k4)] {
                    check(n, v, false)?;
                }
            }
        }
        Ok(Self { fx, fy, cx, cy, distortion })
    }

    /// A distortion-free pinhole camera.
    pub fn pinhole(fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Self, CameraError> {
        Self::new(fx, fy, cx, cy, Distortion::None)
    }

    /// A camera of the given model from its intrinsics vector (layout in the module docs).
    pub fn from_parameters(kind: DistortionKind, params: &[f64]) -> Result<Self, CameraError> {
        let expected = kind.num_parameters();
        if params.len() != expected {
            return Err(CameraError::ParameterCount { model: kind.name(), expected, found: params.len() });
        }
        let p = params;
        let distortion = match kind {
            DistortionKind::None => Distortion::None,
            DistortionKind::RadialTangential => {
                Distortion::RadialTangential { k1: p[4], k2: p[5], p1: p[6], p2: p[7], k3: p[8] }
            }
            DistortionKind::Equidistant => Distortion::Equidistant { k1: p[4], k2: p[5], k3: p[6], k4: p[7] },
        };
        Self::new(p[0], p[1], p[2], p[3], distortion)
    }

    /// The same model with other parameter values (`params` in the intrinsics vector layout).
    pub fn with_parameters(&self, params: &[f64]) -> Result<Self, CameraError> {
        Self::from_parameters(self.kind(), params)
    }

    /// The intrinsics vector (layout in the module documentation).
    pub fn parameters(&self) -> Vec<f64> {
        let mut v = vec![self.fx, self.fy, self.cx, self.cy];
        match self.distortion {
            Distortion::None => {}
            Distortion::RadialTangential { k1, k2, p1, p2, k3 } => v.extend([k1, k2, p1, p2, k3]),
            Distortion::Equidistant { k1, k2, k3, k4 } => v.extend([k1, k2, k3, k4]),
        }
        v
    }

    /// Length of the intrinsics vector.
    pub fn num_parameters(&self) -> usize {
        self.kind().num_parameters()
    }

    /// The distortion model.
    pub fn kind(&self) -> DistortionKind {
        self.distortion.kind()
    }

    /// The distortion with its coefficients.
    pub fn distortion(&self) -> &Distortion {
        &self.distortion
    }

    /// Focal length along x (pixels).
    pub fn fx(&self) -> f64 {
        self.fx
    }
    /// Focal length along y (pixels).
    pub fn fy(&self) -> f64 {
        self.fy
    }
    /// Principal point column (pixels).
    pub fn cx(&self) -> f64 {
        self.cx
    }
    /// Principal point row (pixels).
    pub fn cy(&self) -> f64 {
        self.cy
    }

    /// `π(p)` only (no Jacobians).
    pub fn project_point(&self, p: &Vector3<f64>) -> Result<Vector2<f64>, CameraError> {
        Ok(self.project_fixed(p)?.uv)
    }

    /// `π(p)` with `∂uv/∂p` and `∂uv/∂θ` (module documentation); an error if `Z ≤ MIN_DEPTH`.
    pub fn project(&self, p: &Vector3<f64>) -> Result<Projection, CameraError> {
        let f = self.project_fixed(p)?;
        let n = self.num_parameters();
        Ok(Projection {
            uv: f.uv,
            d_point: f.d_point,
            d_intrinsics: Matrix2xX::from_fn(n, |r, c| f.d_intrinsics[(r, c)]),
        })
    }

    /// The allocation-free projection used by the factors.
    pub(crate) fn project_fixed(&self, p: &Vector3<f64>) -> Result<FixedProjection, CameraError> {
        if p.z.is_nan() || p.z <= MIN_DEPTH || !p.x.is_finite() || !p.y.is_finite() || !p.z.is_finite() {
            return Err(CameraError::BehindCamera { x: p.x, y: p.y, z: p.z });
        }
        let iz = 1.0 / p.z;
        let x = p.x * iz;
        let y = p.y * iz;
        let (d, dd, dk) = self.distortion.apply(x, y);
        let uv = Vector2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy);
        let d_norm = Matrix2x3::new(iz, 0.0, -x * iz, 0.0, iz, -y * iz);
        let f = Matrix2::new(self.fx, 0.0, 0.0, self.fy);
        let d_point = f * dd * d_norm;
        let mut di = SMatrix::<f64, 2, MAX_PARAMETERS>::zeros();
        di[(0, 0)] = d.x;
        di[(1, 1)] = d.y;
        di[(0, 2)] = 1.0;
        di[(1, 3)] = 1.0;
        let nd = self.num_parameters() - 4;
        for c in 0..nd {
            di[(0, 4 + c)] = self.fx * dk[(0, c)];
            di[(1, 4 + c)] = self.fy * dk[(1, c)];
        }
        Ok(FixedProjection { uv, d_point, d_intrinsics: di })
    }

    /// The ray `(x, y, 1)` (normalized, undistorted image coordinates) through pixel `uv`, so
    /// that `π(λ · ray) = uv` for every `λ > 0`. See the module documentation.
    pub fn unproject(&self, uv: &Vector2<f64>) -> Result<Vector3<f64>, CameraError> {
        let fail = |reason: &str| CameraError::UndistortionFailed { u: uv.x, v: uv.y, reason: reason.to_string() };
        if !uv.x.is_finite() || !uv.y.is_finite() {
            return Err(fail("pixel is not finite"));
        }
        let target = Vector2::new((uv.x - self.cx) / self.fx, (uv.y - self.cy) / self.fy);
        match self.distortion {
            Distortion::None => Ok(Vector3::new(target.x, target.y, 1.0)),
            Distortion::RadialTangential { .. } => {
                let mut p = target;
                let tol = 1e-14 * (1.0 + target.norm());
                for _ in 0..100 {
                    let (d, j, _) = self.distortion.apply(p.x, p.y);
                    let e = d - target;
                    let det = j.determinant();
                    if !det.is_finite() || det <= 0.0 {
                        return Err(fail("distortion is not invertible here (Jacobian determinant ≤ 0)"));
                    }
                    if e.norm() <= tol {
                        return Ok(Vector3::new(p.x, p.y, 1.0));
                    }
                    let step = j.try_inverse().map(|ji| ji * e).ok_or_else(|| fail("singular Jacobian"))?;
                    p -= step;
                    if !p.x.is_finite() || !p.y.is_finite() || p.norm() > 1e6 {
                        return Err(fail("iteration diverged"));
                    }
                }
                // Accept a solution at the limit of double precision.
                let (d, _, _) = self.distortion.apply(p.x, p.y);
                if (d - target).norm() <= 1e-10 * (1.0 + target.norm()) {
                    Ok(Vector3::new(p.x, p.y, 1.0))
                } else {
                    Err(fail("no convergence in 100 iterations"))
                }
            }
            Distortion::Equidistant { k1, k2, k3, k4 } => {
                let theta_d = target.norm();
                if theta_d < 1e-15 {
                    return Ok(Vector3::new(target.x, target.y, 1.0));
                }
                let f = |t: f64| {
                    let t2 = t * t;
                    let v = t * (1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))));
                    let dv = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)));
                    (v, dv)
                };
                let mut theta = theta_d.min(1.5);
                let mut converged = false;
                for _ in 0..100 {
                    let (v, dv) = f(theta);
                    if dv.is_nan() || dv <= 0.0 {
                        return Err(fail("θ_d(θ) is not increasing here"));
                    }
                    let step = (v - theta_d) / dv;
                    theta -= step;
                    if !theta.is_finite() || theta <= 0.0 {
                        return Err(fail("iteration diverged"));
                    }
                    if step.abs() <= 1e-15 * (1.0 + theta) {
                        converged = true;
                        break;
                    }
                }
                let (v, dv) = f(theta);
                if !converged && (v - theta_d).abs() > 1e-12 * (1.0 + theta_d) {
                    return Err(fail("no convergence in 100 iterations"));
                }
                if dv.is_nan() || dv <= 0.0 || theta >= std::f64::consts::FRAC_PI_2 - 1e-9 {
                    return Err(fail("ray is 90° or more from the optical axis"));
                }
                let scale = theta.tan() / theta_d;
                Ok(Vector3::new(target.x * scale, target.y * scale, 1.0))
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod test_support {
    //! Cameras and random inputs shared by the camera factors' tests.
    use super::*;
    use rand::{rngs::StdRng, Rng};

    /// One camera of each distortion model (realistic VGA-ish parameters).
    pub fn cameras() -> Vec<CameraModel> {
        vec![
            CameraModel::pinhole(520.0, 515.0, 320.0, 240.0).unwrap(),
            CameraModel::new(
                458.654,
                457.296,
                367.215,
                248.375,
                Distortion::RadialTangential {
                    k1: -0.28340811,
                    k2: 0.07395907,
                    p1: 0.00019359,
                    p2: 1.76187114e-05,
                    k3: 0.01,
                },
            )
            .unwrap(),
            CameraModel::new(
                380.0,
                381.0,
                320.0,
                240.0,
                Distortion::Equidistant { k1: -0.013, k2: 0.02, k3: -0.012, k4: 0.003 },
            )
            .unwrap(),
        ]
    }

    /// A random point in front of the camera within a ~±40° cone, depth 0.5–10 m.
    pub fn random_point_in_view(rng: &mut StdRng) -> Vector3<f64> {
        let z = rng.random_range(0.5..10.0);
        Vector3::new(rng.random_range(-0.8..0.8) * z, rng.random_range(-0.6..0.6) * z, z)
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::*;
    use super::*;
    use rand::{rngs::StdRng, Rng, SeedableRng};

    #[test]
    fn projection_jacobians_match_central_differences() {
        let mut rng = StdRng::seed_from_u64(11);
        let h = 1e-6;
        for cam in cameras() {
            for trial in 0..200 {
                let mut p = random_point_in_view(&mut rng);
                if trial % 20 == 0 {
                    // On and very near the optical axis (the fisheye's r → 0 branch).
                    p.x = [0.0, 1e-12, 1e-7, 1e-4][trial / 20 % 4];
                    p.y = 0.0;
                }
                let proj = cam.project(&p).unwrap();
                for c in 0..3 {
                    let mut pp = p;
                    let mut pm = p;
                    pp[c] += h;
                    pm[c] -= h;
                    let num = (cam.project_point(&pp).unwrap() - cam.project_point(&pm).unwrap()) / (2.0 * h);
                    let err = (proj.d_point.column(c) - num).amax();
                    assert!(err < 1e-5 * (1.0 + num.amax()), "{cam:?} ∂uv/∂p col {c}: {err:e}");
                }
                let params = cam.parameters();
                assert_eq!(proj.d_intrinsics.ncols(), params.len());
                for c in 0..params.len() {
                    let mut a = params.clone();
                    let mut b = params.clone();
                    a[c] += h;
                    b[c] -= h;
                    let ua = cam.with_parameters(&a).unwrap().project_point(&p).unwrap();
                    let ub = cam.with_parameters(&b).unwrap().project_point(&p).unwrap();
                    let num = (ua - ub) / (2.0 * h);
                    let err = (proj.d_intrinsics.column(c) - num).amax();
                    assert!(err < 1e-5 * (1.0 + num.amax()), "{cam:?} ∂uv/∂θ col {c}: {err:e}");
                }
            }
        }
    }

    #[test]
    fn project_unproject_round_trip() {
        let mut rng = StdRng::seed_from_u64(5);
        for cam in cameras() {
            for _ in 0..500 {
                let p = random_point_in_view(&mut rng);
                let uv = cam.project_point(&p).unwrap();
                let ray = cam.unproject(&uv).unwrap();
                let expected = p / p.z;
                assert!((ray - expected).amax() < 1e-9, "{cam:?}: {ray} vs {expected}");
                let back = cam.project_point(&(ray * rng.random_range(0.1..5.0))).unwrap();
                assert!((back - uv).amax() < 1e-7);
            }
        }
    }

    #[test]
    fn parameters_round_trip_and_serde() {
        for cam in cameras() {
            let p = cam.parameters();
            assert_eq!(p.len(), cam.num_parameters());
            assert_eq!(CameraModel::from_parameters(cam.kind(), &p).unwrap(), cam);
            let s = serde_json::to_string(&cam).unwrap();
            let back: CameraModel = serde_json::from_str(&s).unwrap();
            assert_eq!(back, cam);
        }
        let json = r#"{"fx": 500, "fy": 500, "cx": 320, "cy": 240}"#;
        let c: CameraModel = serde_json::from_str(json).unwrap();
        assert_eq!(c.kind(), DistortionKind::None);
        let bad = r#"{"fx": -500, "fy": 500, "cx": 320, "cy": 240}"#;
        assert!(serde_json::from_str::<CameraModel>(bad).is_err());
    }

    #[test]
    fn error_cases() {
        assert!(matches!(
            CameraModel::pinhole(0.0, 500.0, 0.0, 0.0),
            Err(CameraError::InvalidParameter { name: "fx", .. })
        ));
        assert!(CameraModel::pinhole(500.0, f64::NAN, 0.0, 0.0).is_err());
        assert!(CameraModel::pinhole(500.0, 500.0, f64::INFINITY, 0.0).is_err());
        assert!(CameraModel::new(
            1.0,
            1.0,
            0.0,
            0.0,
            Distortion::Equidistant { k1: 0.0, k2: f64::NAN, k3: 0.0, k4: 0.0 }
        )
        .is_err());
        let cam = cameras()[1];
        assert!(matches!(
            cam.with_parameters(&[1.0, 2.0, 3.0, 4.0]),
            Err(CameraError::ParameterCount { expected: 9, found: 4, .. })
        ));
        for z in [0.0, -1.0, 1e-9, f64::NAN] {
            assert!(matches!(cam.project(&Vector3::new(0.1, 0.2, z)), Err(CameraError::BehindCamera { .. })));
        }
        // Strong barrel distortion folds over far from the centre: undistortion must refuse.
        let folded = CameraModel::new(
            500.0,
            500.0,
            0.0,
            0.0,
            Distortion::RadialTangential { k1: -0.5, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 },
        )
        .unwrap();
        assert!(matches!(folded.unproject(&Vector2::new(2000.0, 0.0)), Err(CameraError::UndistortionFailed { .. })));
        assert!(folded.unproject(&Vector2::new(f64::NAN, 0.0)).is_err());
        // Fisheye: θ_d beyond the image of a 90° ray.
        let fish =
            CameraModel::new(300.0, 300.0, 0.0, 0.0, Distortion::Equidistant { k1: 0.0, k2: 0.0, k3: 0.0, k4: 0.0 })
                .unwrap();
        assert!(fish.unproject(&Vector2::new(300.0 * 1.6, 0.0)).is_err());
        assert!(fish.unproject(&Vector2::new(300.0 * 1.5, 0.0)).is_ok());
    }
}
