//! When a solve must be repeated because its noise models depend on the estimate.
//!
//! The hand-eye refinement and the trajectory fusion build noise models at the current
//! estimate: a hand-eye factor's motion covariances and a LiDAR prior's covariance are moved
//! by `X = T_lidar_camera`, the VO covariance of eq. 13 grows with the metric speed (so with
//! `1 / s`), and the time offset `δ` picks which LiDAR poses are used. After a solve the models
//! are rebuilt at the solution and the problem solved again. That second solve changes nothing
//! worth its cost when the calibration variables hardly moved: the weights then change by about
//! 1 % or less, which moves the estimate by about 1 % of its distance from the differently
//! weighted one (far below its σ).
//!
//! Thresholds: the rotation of `X` by less than 1e-3 rad (0.057°; the covariances are rotated
//! by it, a relative change of the same size), its translation by less than 1 mm (it enters the
//! moved covariance through the lever arm: `Δt σ_ω / σ_v`, ~2e-4 with the default LiDAR noise),
//! every scale by less than 1 % (relative; eq. 13's speed, so the VO covariance, scales with
//! `1 / s`), `δ` by less than 1 ms (it picks the LiDAR poses whose noise is used). Measured on
//! the 10-minute recording of `examples/time_handeye.rs`: the fusion's first solve moves the
//! scale by 0.23 %, and the second then changed it by 8e-7 (relative).

use super::refine::{scale_key, EXTRINSIC_KEY, TIME_OFFSET_KEY};
use rigcal_engine::{Values, VectorVariable, SE3};

/// Largest rotation change of `X` that counts as unmoved, radians.
pub const ROTATION_TOLERANCE_RAD: f64 = 1e-3;
/// Largest translation change of `X` that counts as unmoved, metres.
pub const TRANSLATION_TOLERANCE_M: f64 = 1e-3;
/// Largest relative scale change that counts as unmoved.
pub const SCALE_TOLERANCE: f64 = 1e-2;
/// Largest time-offset change that counts as unmoved, seconds.
pub const TIME_OFFSET_TOLERANCE_S: f64 = 1e-3;

/// Whether the calibration variables (`X`, the scales of `segments` segments, `δ`) moved from
/// `before` to `after` by more than the module's thresholds; a variable missing from either
/// counts as unmoved.
pub fn calibration_moved(before: &Values, after: &Values, segments: usize) -> bool {
    if let (Some(a), Some(b)) = (before.get::<SE3>(EXTRINSIC_KEY), after.get::<SE3>(EXTRINSIC_KEY)) {
        let d = a.between(b);
        if d.rotation.log().norm() > ROTATION_TOLERANCE_RAD
            || (b.translation - a.translation).norm() > TRANSLATION_TOLERANCE_M
        {
            return true;
        }
    }
    let scalar = |v: &Values, k| v.get::<VectorVariable>(k).and_then(|s| s.0.iter().next().copied());
    for k in (0..segments).map(scale_key) {
        if let (Some(a), Some(b)) = (scalar(before, k), scalar(after, k)) {
            // (NaN counts as moved.)
            if (b - a).abs().is_nan() || (b - a).abs() > SCALE_TOLERANCE * a.abs() {
                return true;
            }
        }
    }
    if let (Some(a), Some(b)) = (scalar(before, TIME_OFFSET_KEY), scalar(after, TIME_OFFSET_KEY)) {
        if (b - a).abs().is_nan() || (b - a).abs() > TIME_OFFSET_TOLERANCE_S {
            return true;
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector6;

    fn values(x: SE3, s: f64, delta: f64) -> Values {
        let mut v = Values::new();
        v.insert(EXTRINSIC_KEY, x).unwrap();
        v.insert(scale_key(0), VectorVariable::scalar(s)).unwrap();
        v.insert(TIME_OFFSET_KEY, VectorVariable::scalar(delta)).unwrap();
        v
    }

    #[test]
    fn each_variable_moves_the_calibration_beyond_its_threshold_only() {
        let x = SE3::exp(&Vector6::new(0.1, -0.2, 0.3, 0.05, 0.1, -0.02));
        let base = values(x, 2.0, 0.03);
        assert!(!calibration_moved(&base, &base, 1));
        let nudge = |w: Vector6<f64>| x.compose(&SE3::exp(&w));
        for (after, moved) in [
            (values(nudge(Vector6::new(5e-4, 0.0, 0.0, 0.0, 0.0, 0.0)), 2.0, 0.03), false),
            (values(nudge(Vector6::new(2e-3, 0.0, 0.0, 0.0, 0.0, 0.0)), 2.0, 0.03), true),
            (values(nudge(Vector6::new(0.0, 0.0, 0.0, 0.0, 5e-4, 0.0)), 2.0, 0.03), false),
            (values(nudge(Vector6::new(0.0, 0.0, 0.0, 0.0, 2e-3, 0.0)), 2.0, 0.03), true),
            (values(x, 2.01, 0.03), false),
            (values(x, 2.04, 0.03), true),
            (values(x, 2.0, 0.0305), false),
            (values(x, 2.0, 0.032), true),
            (values(x, f64::NAN, 0.03), true),
        ] {
            assert_eq!(calibration_moved(&base, &after, 1), moved, "{:?}", after.get::<SE3>(EXTRINSIC_KEY));
        }
    }
}
