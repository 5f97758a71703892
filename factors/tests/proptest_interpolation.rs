//! Property tests of SE(3) interpolation on random trajectories with random,
//! non-uniform stamps: both interpolations pass through the samples, the geodesic is
//! `T_k Exp(α ξ_k)` with the velocity `ξ_k / Δt`, the returned velocity is the derivative of the
//! pose (finite differences), the pose is continuous across knots, and queries outside the
//! stamps are refused.

use nalgebra::Vector6;
use proptest::prelude::*;
use rigcal_engine::SE3;
use rigcal_factors::pose_interpolation::Interpolation;
use rigcal_factors::PoseSnippet;

#[derive(Debug, Clone)]
struct Samples {
    stamps: Vec<f64>,
    poses: Vec<SE3>,
}

/// A random walk of poses (steps up to ~0.6 rad / 0.5 m) at stamps with random gaps.
fn samples() -> impl Strategy<Value = Samples> {
    let step = (prop::array::uniform3(-0.35..0.35f64), prop::array::uniform3(-0.3..0.3f64), 0.01..0.5f64);
    (-100.0..100.0f64, prop::collection::vec(step, 2..12)).prop_map(|(t0, steps)| {
        let mut stamps = vec![t0];
        let mut poses = vec![SE3::exp(&Vector6::new(0.3, -0.2, 0.1, 1.0, 2.0, -0.5))];
        for (w, v, dt) in steps {
            let xi = Vector6::new(w[0], w[1], w[2], v[0], v[1], v[2]);
            poses.push(poses.last().unwrap().compose(&SE3::exp(&xi)));
            stamps.push(stamps.last().unwrap() + dt);
        }
        Samples { stamps, poses }
    })
}

fn close(a: &SE3, b: &SE3, tol: f64) -> bool {
    a.between(b).log().norm() < tol
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn interpolation_passes_through_the_samples(s in samples()) {
        for kind in [Interpolation::Geodesic, Interpolation::CubicHermite] {
            let snippet = PoseSnippet::new(s.stamps.clone(), s.poses.clone()).unwrap().with_interpolation(kind);
            for (t, p) in s.stamps.iter().zip(&s.poses) {
                let (q, w) = snippet.interpolate(*t).unwrap();
                prop_assert!(close(&q, p, 1e-9), "{kind:?} at the sample t = {t}");
                prop_assert!(w.iter().all(|x| x.is_finite()));
            }
            prop_assert!(snippet.interpolate(snippet.start() - 1e-3).is_err());
            prop_assert!(snippet.interpolate(snippet.end() + 1e-3).is_err());
            prop_assert!(snippet.interpolate(f64::NAN).is_err());
        }
    }

    #[test]
    fn geodesic_is_the_constant_twist_between_samples(s in samples(), alpha in 0.0..1.0f64, k in 0usize..16) {
        let snippet = PoseSnippet::new(s.stamps.clone(), s.poses.clone()).unwrap();
        let k = k % (s.stamps.len() - 1);
        let dt = s.stamps[k + 1] - s.stamps[k];
        let t = s.stamps[k] + alpha * dt;
        let (pose, w) = snippet.interpolate(t).unwrap();
        let xi = s.poses[k].between(&s.poses[k + 1]).log();
        let expected = s.poses[k].compose(&SE3::exp(&(xi * ((t - s.stamps[k]) / dt))));
        prop_assert!(close(&pose, &expected, 1e-9));
        prop_assert!((w - xi / dt).norm() < 1e-9 * (1.0 + w.norm()));
    }

    #[test]
    fn velocity_is_the_derivative_of_the_pose(s in samples(), alpha in 0.05..0.95f64, k in 0usize..16, cubic in any::<bool>()) {
        let kind = if cubic { Interpolation::CubicHermite } else { Interpolation::Geodesic };
        let snippet = PoseSnippet::new(s.stamps.clone(), s.poses.clone()).unwrap().with_interpolation(kind);
        let k = k % (s.stamps.len() - 1);
        let dt = s.stamps[k + 1] - s.stamps[k];
        let t = s.stamps[k] + alpha * dt;
        let h = 1e-6 * dt;
        let (p, w) = snippet.interpolate(t).unwrap();
        let plus = snippet.pose_at(t + h).unwrap();
        let minus = snippet.pose_at(t - h).unwrap();
        let numeric = (p.between(&plus).log() - p.between(&minus).log()) / (2.0 * h);
        prop_assert!((numeric - w).norm() < 1e-4 * (1.0 + w.norm()), "{kind:?}: {numeric} vs {w}");
    }

    #[test]
    fn pose_is_continuous_across_knots(s in samples(), cubic in any::<bool>()) {
        let kind = if cubic { Interpolation::CubicHermite } else { Interpolation::Geodesic };
        let snippet = PoseSnippet::new(s.stamps.clone(), s.poses.clone()).unwrap().with_interpolation(kind);
        for k in 1..s.stamps.len() - 1 {
            let e = 1e-9;
            let before = snippet.pose_at(s.stamps[k] - e).unwrap();
            let after = snippet.pose_at(s.stamps[k] + e).unwrap();
            prop_assert!(close(&before, &after, 1e-6), "{kind:?}: jump at knot {k}");
        }
    }
}
