//! Variables: the manifold elements a problem optimizes.
//!
//! A [`Variable`] is an element `x` of a manifold of dimension `d` with
//!
//! * retraction `x ⊕ δ = x · Exp(δ)` for `δ ∈ R^d` (right perturbation; for R^n simply `x + δ`),
//! * local coordinates `x.local(y) = Log(x⁻¹ · y)` (for R^n `y − x`), so that
//!   `x ⊕ x.local(y) = y`.
//!
//! Tangent vectors are rotation first: `[ω; v]` for SE(3), `[ω; v; σ]` for Sim(3) (σ = log
//! scale), `[ω; vx; vy]` for SE(2). The trait is object safe and serializable with typetag, so a
//! [`crate::Values`] of mixed types round-trips through JSON. New variable types implement it in
//! their own file and are registered by `#[typetag::serde]` on the impl.

use crate::lie::{Sim3, SE2, SE3, SO3};
use nalgebra::{DVector, Vector3, Vector6};
use serde::{Deserialize, Serialize};
use std::any::Any;
use std::fmt::Debug;

/// A manifold element that can be optimized.
#[typetag::serde(tag = "type")]
pub trait Variable: Send + Sync + Debug + Any {
    /// Dimension of the tangent space.
    fn dim(&self) -> usize;
    /// Applies `x ← x ⊕ δ` in place; `delta.len() == self.dim()`.
    fn retract(&mut self, delta: &[f64]);
    /// Writes `self.local(other) = Log(self⁻¹ · other)` into `out` (`out.len() == dim`).
    /// Returns `false` if `other` is not of the same type and dimension.
    fn local(&self, other: &dyn Variable, out: &mut [f64]) -> bool;
    /// A boxed copy.
    fn clone_box(&self) -> Box<dyn Variable>;
    /// Copies the value of `other` (same type) into `self` without allocating; returns `false`
    /// if the types differ.
    fn assign(&mut self, other: &dyn Variable) -> bool;
    /// `true` if every number of the value is finite.
    fn is_finite(&self) -> bool;
    /// For downcasting.
    fn as_any(&self) -> &dyn Any;
}

impl Clone for Box<dyn Variable> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// Downcasts a variable to its concrete type.
pub fn downcast<T: Variable>(v: &dyn Variable) -> Option<&T> {
    v.as_any().downcast_ref::<T>()
}

macro_rules! common_methods {
    () => {
        fn clone_box(&self) -> Box<dyn Variable> {
            Box::new(self.clone())
        }
        fn assign(&mut self, other: &dyn Variable) -> bool {
            match other.as_any().downcast_ref::<Self>() {
                Some(o) => {
                    self.clone_from(o);
                    true
                }
                None => false,
            }
        }
        fn as_any(&self) -> &dyn Any {
            self
        }
    };
}

#[typetag::serde(name = "SO3")]
impl Variable for SO3 {
    fn dim(&self) -> usize {
        3
    }
    fn retract(&mut self, delta: &[f64]) {
        *self = self.compose(&SO3::exp(&Vector3::from_column_slice(delta)));
    }
    fn local(&self, other: &dyn Variable, out: &mut [f64]) -> bool {
        let Some(o) = downcast::<SO3>(other) else { return false };
        out.copy_from_slice(self.inverse().compose(o).log().as_slice());
        true
    }
    fn is_finite(&self) -> bool {
        self.quaternion().coords.iter().all(|c| c.is_finite())
    }
    common_methods!();
}

#[typetag::serde(name = "SE3")]
impl Variable for SE3 {
    fn dim(&self) -> usize {
        6
    }
    fn retract(&mut self, delta: &[f64]) {
        *self = self.compose(&SE3::exp(&Vector6::from_column_slice(delta)));
    }
    fn local(&self, other: &dyn Variable, out: &mut [f64]) -> bool {
        let Some(o) = downcast::<SE3>(other) else { return false };
        out.copy_from_slice(self.between(o).log().as_slice());
        true
    }
    fn is_finite(&self) -> bool {
        self.rotation.quaternion().coords.iter().all(|c| c.is_finite())
            && self.translation.iter().all(|c| c.is_finite())
    }
    common_methods!();
}

#[typetag::serde(name = "Sim3")]
impl Variable for Sim3 {
    fn dim(&self) -> usize {
        7
    }
    fn retract(&mut self, delta: &[f64]) {
        *self = self.compose(&Sim3::exp(&nalgebra::SVector::<f64, 7>::from_column_slice(delta)));
    }
    fn local(&self, other: &dyn Variable, out: &mut [f64]) -> bool {
        let Some(o) = downcast::<Sim3>(other) else { return false };
        out.copy_from_slice(self.inverse().compose(o).log().as_slice());
        true
    }
    fn is_finite(&self) -> bool {
        self.rotation.quaternion().coords.iter().all(|c| c.is_finite())
            && self.translation.iter().all(|c| c.is_finite())
            && self.scale.is_finite()
    }
    common_methods!();
}

#[typetag::serde(name = "SE2")]
impl Variable for SE2 {
    fn dim(&self) -> usize {
        3
    }
    fn retract(&mut self, delta: &[f64]) {
        *self = self.compose(&SE2::exp(&Vector3::from_column_slice(delta)));
    }
    fn local(&self, other: &dyn Variable, out: &mut [f64]) -> bool {
        let Some(o) = downcast::<SE2>(other) else { return false };
        out.copy_from_slice(self.between(o).log().as_slice());
        true
    }
    fn is_finite(&self) -> bool {
        self.theta().is_finite() && self.translation.iter().all(|c| c.is_finite())
    }
    common_methods!();
}

/// A point of R^n (scales, time offsets, landmarks, biases, intrinsics...).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct VectorVariable(pub DVector<f64>);

impl VectorVariable {
    /// A vector variable from a slice.
    pub fn from_slice(v: &[f64]) -> Self {
        VectorVariable(DVector::from_column_slice(v))
    }
    /// A one-dimensional variable.
    pub fn scalar(v: f64) -> Self {
        VectorVariable(DVector::from_element(1, v))
    }
}

#[typetag::serde(name = "Vector")]
impl Variable for VectorVariable {
    fn dim(&self) -> usize {
        self.0.len()
    }
    fn retract(&mut self, delta: &[f64]) {
        for (x, d) in self.0.iter_mut().zip(delta) {
            *x += d;
        }
    }
    fn local(&self, other: &dyn Variable, out: &mut [f64]) -> bool {
        let Some(o) = downcast::<VectorVariable>(other) else { return false };
        if o.0.len() != self.0.len() {
            return false;
        }
        for ((r, a), b) in out.iter_mut().zip(self.0.iter()).zip(o.0.iter()) {
            *r = b - a;
        }
        true
    }
    fn is_finite(&self) -> bool {
        self.0.iter().all(|c| c.is_finite())
    }
    common_methods!();
}

/// A point of R^3 (landmarks, positions): the fixed-size, allocation-free counterpart of a
/// 3-dimensional [`VectorVariable`]; retraction `p ⊕ δ = p + δ`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Point3(pub Vector3<f64>);

impl Point3 {
    /// A point from its coordinates.
    pub fn new(x: f64, y: f64, z: f64) -> Self {
        Point3(Vector3::new(x, y, z))
    }
}

#[typetag::serde(name = "Point3")]
impl Variable for Point3 {
    fn dim(&self) -> usize {
        3
    }
    fn retract(&mut self, delta: &[f64]) {
        self.0 += Vector3::new(delta[0], delta[1], delta[2]);
    }
    fn local(&self, other: &dyn Variable, out: &mut [f64]) -> bool {
        let Some(o) = downcast::<Point3>(other) else { return false };
        out[..3].copy_from_slice((o.0 - self.0).as_slice());
        true
    }
    fn is_finite(&self) -> bool {
        self.0.iter().all(|c| c.is_finite())
    }
    common_methods!();
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_retract_local(x: &dyn Variable, delta: &[f64]) {
        let mut y = x.clone_box();
        y.retract(delta);
        let mut out = vec![0.0; x.dim()];
        assert!(x.local(y.as_ref(), &mut out));
        for (a, b) in out.iter().zip(delta) {
            assert!((a - b).abs() < 1e-12, "local(retract(d)) != d: {out:?} vs {delta:?}");
        }
    }

    #[test]
    fn retract_then_local_is_identity_for_every_variable_type() {
        let d3 = [0.1, -0.2, 0.3];
        let d6 = [0.1, -0.2, 0.3, 1.0, 2.0, -3.0];
        let d7 = [0.1, -0.2, 0.3, 1.0, 2.0, -3.0, 0.2];
        let base_se3 = SE3::exp(&Vector6::new(0.4, 0.1, -0.7, 3.0, 1.0, 2.0));
        check_retract_local(&SO3::exp(&Vector3::new(0.3, 0.2, 0.1)), &d3);
        check_retract_local(&base_se3, &d6);
        check_retract_local(&Sim3::identity(), &d7);
        check_retract_local(&SE2::new(0.3, nalgebra::Vector2::new(1.0, 2.0)), &d3);
        check_retract_local(&VectorVariable::from_slice(&[1.0, 2.0, 3.0]), &d3);
        check_retract_local(&Point3::new(1.0, 2.0, 3.0), &d3);
    }

    #[test]
    fn assign_and_downcast_check_types() {
        let mut a: Box<dyn Variable> = Box::new(SE3::identity());
        let b = SE3::exp(&Vector6::new(0.1, 0.2, 0.3, 1.0, 2.0, 3.0));
        assert!(a.assign(&b));
        assert_eq!(downcast::<SE3>(a.as_ref()), Some(&b));
        assert!(!a.assign(&SO3::identity()));
        let mut out = [0.0; 6];
        assert!(!a.local(&SO3::identity(), &mut out));
    }

    #[test]
    fn variables_round_trip_through_json() {
        let v: Vec<Box<dyn Variable>> = vec![
            Box::new(SE3::exp(&Vector6::new(0.1, 0.2, 0.3, 1.0, 2.0, 3.0))),
            Box::new(VectorVariable::scalar(2.5)),
        ];
        let s = serde_json::to_string(&v).unwrap();
        let back: Vec<Box<dyn Variable>> = serde_json::from_str(&s).unwrap();
        let mut out = [0.0; 6];
        assert!(v[0].local(back[0].as_ref(), &mut out));
        assert!(out.iter().all(|x| x.abs() < 1e-12));
        assert_eq!(downcast::<VectorVariable>(back[1].as_ref()).unwrap().0[0], 2.5);
    }
}
