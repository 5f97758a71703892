//! What a scene builder (garage, corridor) produces, and the functions that draw its walking loop.

use super::geometry::Primitive;
use super::SceneKind;
use nalgebra::Vector2;

/// What a scene builder produces.
pub(super) struct Layout {
    pub(super) kind: SceneKind,
    pub(super) primitives: Vec<Primitive>,
    pub(super) floor_marks: Vec<[f64; 4]>,
    pub(super) ceiling_lights: Vec<[f64; 4]>,
    pub(super) texture_contrast: f64,
    pub(super) path: Vec<Vector2<f64>>,
}

/// Appends the points of the segment `a → b` (excluding `b`) at most `step` apart.
pub(super) fn push_segment(path: &mut Vec<Vector2<f64>>, a: Vector2<f64>, b: Vector2<f64>, step: f64) {
    let n = (((b - a).norm() / step).ceil() as usize).max(1);
    for k in 0..n {
        path.push(a + (b - a) * (k as f64 / n as f64));
    }
}

/// Appends `n` points of the arc of `center`, `radius` from angle `a0` to `a1` (excluding `a1`).
pub(super) fn push_arc(path: &mut Vec<Vector2<f64>>, center: Vector2<f64>, radius: f64, a0: f64, a1: f64, n: usize) {
    for k in 0..n {
        let a = a0 + (a1 - a0) * (k as f64 / n as f64);
        path.push(center + Vector2::new(a.cos(), a.sin()) * radius);
    }
}
