//! Property tests of the Lie groups: exp / log round trips, the adjoint identity and
//! the right / left Jacobians of SO(3) and SE(3) against finite differences, on random
//! tangent vectors (including near-zero and near-π rotations).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use proptest::prelude::*;
use rigcal_engine::{SE3, SO3};

fn config() -> ProptestConfig {
    ProptestConfig { cases: 128, ..ProptestConfig::default() }
}

/// A rotation vector of angle up to `max_angle`, with some nearly-zero ones.
fn rotation_vector(max_angle: f64) -> impl Strategy<Value = Vector3<f64>> {
    let axis = (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_filter("non-zero axis", |(x, y, z)| x * x + y * y + z * z > 1e-4)
        .prop_map(|(x, y, z)| Vector3::new(x, y, z).normalize());
    let angle = prop_oneof![1 => 0.0..1e-7f64, 4 => 0.0..max_angle];
    (axis, angle).prop_map(|(a, t)| a * t)
}

fn twist(max_angle: f64) -> impl Strategy<Value = Vector6<f64>> {
    (rotation_vector(max_angle), -5.0..5.0f64, -5.0..5.0f64, -5.0..5.0f64)
        .prop_map(|(w, x, y, z)| Vector6::new(w.x, w.y, w.z, x, y, z))
}

fn small_rotation() -> impl Strategy<Value = Vector3<f64>> {
    rotation_vector(2.5)
}

fn numeric_right_jacobian_so3(w: &Vector3<f64>) -> Matrix3<f64> {
    let h = 1e-6;
    let r = SO3::exp(w);
    let mut j = Matrix3::zeros();
    for i in 0..3 {
        let mut d = Vector3::zeros();
        d[i] = h;
        let plus = r.inverse().compose(&SO3::exp(&(w + d))).log();
        let minus = r.inverse().compose(&SO3::exp(&(w - d))).log();
        j.set_column(i, &((plus - minus) / (2.0 * h)));
    }
    j
}

fn numeric_right_jacobian_se3(xi: &Vector6<f64>) -> Matrix6<f64> {
    let h = 1e-6;
    let t = SE3::exp(xi);
    let mut j = Matrix6::zeros();
    for i in 0..6 {
        let mut d = Vector6::zeros();
        d[i] = h;
        let plus = t.between(&SE3::exp(&(xi + d))).log();
        let minus = t.between(&SE3::exp(&(xi - d))).log();
        j.set_column(i, &((plus - minus) / (2.0 * h)));
    }
    j
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn so3_log_inverts_exp(w in rotation_vector(3.1)) {
        let back = SO3::exp(&w).log();
        prop_assert!((back - w).norm() < 1e-9 * (1.0 + w.norm()), "{w} -> {back}");
    }

    #[test]
    fn so3_exp_inverts_log_up_to_pi(w in rotation_vector(std::f64::consts::PI)) {
        let r = SO3::exp(&w);
        let again = SO3::exp(&r.log());
        prop_assert!((again.matrix() - r.matrix()).amax() < 1e-9);
        prop_assert!(r.log().norm() <= std::f64::consts::PI + 1e-9);
    }

    #[test]
    fn so3_adjoint_conjugates_exp(a in rotation_vector(3.0), w in small_rotation()) {
        let r = SO3::exp(&a);
        let lhs = r.compose(&SO3::exp(&w)).compose(&r.inverse());
        let rhs = SO3::exp(&(r.adjoint() * w));
        prop_assert!((lhs.matrix() - rhs.matrix()).amax() < 1e-9);
        prop_assert!((r.adjoint() - r.matrix()).amax() < 1e-12);
    }

    #[test]
    fn so3_right_jacobian_matches_finite_differences(w in small_rotation()) {
        let j = SO3::right_jacobian(&w);
        let n = numeric_right_jacobian_so3(&w);
        prop_assert!((j - n).amax() < 1e-6, "Jr({w}) = {j} vs {n}");
        let inv = SO3::right_jacobian_inv(&w);
        prop_assert!((inv * j - Matrix3::identity()).amax() < 1e-8);
        prop_assert!((SO3::left_jacobian(&w) - SO3::right_jacobian(&(-w))).amax() < 1e-12);
        prop_assert!((SO3::left_jacobian_inv(&w) * SO3::left_jacobian(&w) - Matrix3::identity()).amax() < 1e-8);
    }

    #[test]
    fn se3_log_inverts_exp(xi in twist(3.0)) {
        let back = SE3::exp(&xi).log();
        prop_assert!((back - xi).norm() < 1e-8 * (1.0 + xi.norm()), "{xi} -> {back}");
    }

    #[test]
    fn se3_group_axioms(a in twist(3.0), b in twist(3.0), c in twist(3.0), p in (-3.0..3.0f64, -3.0..3.0f64, -3.0..3.0f64)) {
        let (ta, tb, tc) = (SE3::exp(&a), SE3::exp(&b), SE3::exp(&c));
        let left = ta.compose(&tb).compose(&tc);
        let right = ta.compose(&tb.compose(&tc));
        prop_assert!((left.matrix() - right.matrix()).amax() < 1e-9);
        prop_assert!((ta.compose(&ta.inverse()).matrix() - SE3::identity().matrix()).amax() < 1e-12);
        let p = Vector3::new(p.0, p.1, p.2);
        prop_assert!((ta.act(&tb.act(&p)) - ta.compose(&tb).act(&p)).norm() < 1e-9);
        prop_assert!((ta.between(&tb).matrix() - ta.inverse().compose(&tb).matrix()).amax() < 1e-9);
    }

    #[test]
    fn se3_adjoint_conjugates_exp(a in twist(3.0), xi in twist(2.5)) {
        let t = SE3::exp(&a);
        let lhs = t.compose(&SE3::exp(&xi)).compose(&t.inverse());
        let rhs = SE3::exp(&(t.adjoint() * xi));
        prop_assert!((lhs.matrix() - rhs.matrix()).amax() < 1e-8 * (1.0 + a.norm()).powi(2));
    }

    #[test]
    fn se3_right_jacobian_matches_finite_differences(xi in twist(2.5)) {
        let j = SE3::right_jacobian(&xi);
        let n = numeric_right_jacobian_se3(&xi);
        prop_assert!((j - n).amax() < 1e-5, "Jr({xi}) = {j} vs {n}");
        let inv = SE3::right_jacobian_inv(&xi);
        prop_assert!((inv * j - Matrix6::identity()).amax() < 1e-8);
        prop_assert!((SE3::left_jacobian(&xi) - SE3::right_jacobian(&(-xi))).amax() < 1e-10);
        prop_assert!((SE3::left_jacobian_inv(&xi) * SE3::left_jacobian(&xi) - Matrix6::identity()).amax() < 1e-8);
    }
}
