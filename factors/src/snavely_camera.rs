//! The camera of Bundler / BAL (Snavely et al.), as an optimization variable.
//!
//! Nine parameters: rotation `R` (world to camera), translation `t`, focal length `f` (pixels)
//! and two radial distortion coefficients `k1, k2`. A world point `X` projects as
//!
//! ```text
//! P = R X + t                          (camera frame; the camera looks down −z)
//! p = −P_xy / P_z                      (normalized image plane)
//! uv = f · (1 + k1 |p|² + k2 |p|⁴) · p (pixels, origin at the image centre, y up)
//! ```
//!
//! Tangent (9): `[δω; δt; δf; δk1; δk2]` with `R ← R · Exp(δω)` (right perturbation, as every
//! rotation in rigcal) and the other eight parameters additive. Files store `R` as an
//! angle-axis vector (`ω` with `R = Exp(ω)`); that is only the storage, the variable keeps
//! an [`SO3`] so there is no singularity at π.

use nalgebra::Vector3;
use rigcal_engine::{downcast, Variable, SO3};
use serde::{Deserialize, Serialize};
use std::any::Any;

/// A Bundler / BAL camera; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SnavelyCamera {
    /// World-to-camera rotation.
    pub rotation: SO3,
    /// World-to-camera translation.
    pub translation: Vector3<f64>,
    /// Focal length in pixels.
    pub focal: f64,
    /// Radial distortion, second order.
    pub k1: f64,
    /// Radial distortion, fourth order.
    pub k2: f64,
}

impl SnavelyCamera {
    /// A camera from the nine BAL numbers `[ω(3), t(3), f, k1, k2]` (`ω` angle-axis).
    pub fn from_bal(p: &[f64; 9]) -> Self {
        Self {
            rotation: SO3::exp(&Vector3::new(p[0], p[1], p[2])),
            translation: Vector3::new(p[3], p[4], p[5]),
            focal: p[6],
            k1: p[7],
            k2: p[8],
        }
    }

    /// The nine BAL numbers `[ω(3), t(3), f, k1, k2]`.
    pub fn to_bal(&self) -> [f64; 9] {
        let w = self.rotation.log();
        let t = self.translation;
        [w[0], w[1], w[2], t[0], t[1], t[2], self.focal, self.k1, self.k2]
    }
}

#[typetag::serde(name = "SnavelyCamera")]
impl Variable for SnavelyCamera {
    fn dim(&self) -> usize {
        9
    }
    fn retract(&mut self, d: &[f64]) {
        self.rotation = self.rotation.compose(&SO3::exp(&Vector3::new(d[0], d[1], d[2])));
        self.translation += Vector3::new(d[3], d[4], d[5]);
        self.focal += d[6];
        self.k1 += d[7];
        self.k2 += d[8];
    }
    fn local(&self, other: &dyn Variable, out: &mut [f64]) -> bool {
        let Some(o) = downcast::<SnavelyCamera>(other) else { return false };
        let w = self.rotation.inverse().compose(&o.rotation).log();
        let t = o.translation - self.translation;
        out[..3].copy_from_slice(w.as_slice());
        out[3..6].copy_from_slice(t.as_slice());
        out[6] = o.focal - self.focal;
        out[7] = o.k1 - self.k1;
        out[8] = o.k2 - self.k2;
        true
    }
    fn clone_box(&self) -> Box<dyn Variable> {
        Box::new(self.clone())
    }
    fn assign(&mut self, other: &dyn Variable) -> bool {
        match downcast::<SnavelyCamera>(other) {
            Some(o) => {
                self.clone_from(o);
                true
            }
            None => false,
        }
    }
    fn is_finite(&self) -> bool {
        self.translation.iter().all(|x| x.is_finite())
            && self.rotation.quaternion().coords.iter().all(|x| x.is_finite())
            && self.focal.is_finite()
            && self.k1.is_finite()
            && self.k2.is_finite()
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bal_parameters_round_trip_and_retract_local_are_inverse() {
        let p = [0.3, -0.2, 0.1, 1.0, 2.0, -3.0, 500.0, -0.1, 0.01];
        let c = SnavelyCamera::from_bal(&p);
        for (a, b) in c.to_bal().iter().zip(&p) {
            assert!((a - b).abs() < 1e-12);
        }
        let d = [0.01, 0.02, -0.03, 0.1, 0.2, 0.3, 1.0, 0.001, -0.002];
        let mut c2 = c.clone();
        c2.retract(&d);
        let mut out = [0.0; 9];
        assert!(c.local(&c2, &mut out));
        for (a, b) in out.iter().zip(&d) {
            assert!((a - b).abs() < 1e-12, "{out:?}");
        }
    }
}
