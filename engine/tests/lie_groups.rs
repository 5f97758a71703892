//! Tests of the Lie groups in `rigcal_engine::lie` against their definitions.
//!
//! * `Exp` against the matrix exponential of the hat matrix (scaling and
//!   squaring + Taylor, implemented here independently of the library).
//! * `Log ∘ Exp = id` for rotation angles `< π` (up to the sign of `ω` at
//!   exactly `π`) and `Exp ∘ Log = id` everywhere, including angle `π`.
//! * Composition, inverse and action against homogeneous-matrix products.
//! * The adjoint identity `X Exp(ξ) X⁻¹ = Exp(Ad_X ξ)`.
//! * Right / left Jacobians against central differences of
//!   `Log(Exp(ξ)⁻¹ Exp(ξ + ε))` / `Log(Exp(ξ + ε) Exp(ξ)⁻¹)` at `ε = 0`, and
//!   against the power series `Σ (∓ad_ξ)ᵏ/(k+1)!` over the whole range of
//!   angles (which checks that the small-angle branches are continuous with the
//!   general formulas), and `J⁻¹ J = I`.
//!
//! Inputs: many seeded random ones plus special ones (zero, θ = 1e-9, 1e-5,
//! the series switch at θ = 0.5, π - 1e-6, exactly π, pure translations,
//! σ ≈ 0).

use nalgebra::{Matrix2, Matrix3, Matrix4, Matrix6, SMatrix, SVector, UnitQuaternion, Vector2, Vector3, Vector6};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rigcal_engine::lie::{hat, vee, Sim3, SE2, SE3, SO3};
use std::f64::consts::PI;

type Vector7 = SVector<f64, 7>;
type Matrix7 = SMatrix<f64, 7, 7>;

/// Tolerance for closed-form identities.
const TOL: f64 = 1e-9;
/// Tolerance for central differences.
const FD_TOL: f64 = 1e-6;
/// Central-difference step.
const H: f64 = 1e-6;

/// Angles that exercise every branch: zero, tiny, around the series switch
/// (θ² = 0.25), large, and near / at π.
const SPECIAL_ANGLES: [f64; 16] =
    [0.0, 1e-12, 1e-9, 1e-7, 1e-5, 2e-4, 1e-3, 1e-2, 0.1, 0.499_999_9, 0.5, 0.500_000_1, 1.0, 2.5, PI - 1e-6, PI];

// ---------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------

fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

/// Largest absolute entry.
fn amax<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> f64 {
    m.iter().fold(0.0_f64, |a, x| a.max(x.abs()))
}

/// Asserts `|a - b|_max <= tol (1 + |b|_max)`.
#[track_caller]
fn assert_close<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>, tol: f64, ctx: &str) {
    let err = amax(&(a - b));
    let scale = 1.0 + amax(b);
    assert!(err <= tol * scale, "{ctx}: error {err:e} > {tol:e} * {scale}\n left = {a}\n right = {b}");
}

/// Matrix exponential by scaling and squaring with a Taylor series.
fn expm<const N: usize>(a: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    // 1-norm.
    let norm = (0..N).map(|j| a.column(j).iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max);
    let mut squarings = 0;
    let mut scale = 1.0;
    while norm * scale > 0.125 {
        scale *= 0.5;
        squarings += 1;
    }
    let b = a * scale;
    let mut sum = SMatrix::<f64, N, N>::identity();
    let mut term = SMatrix::<f64, N, N>::identity();
    for k in 1..40 {
        term = term * b / f64::from(k);
        sum += term;
        if amax(&term) < 1e-20 {
            break;
        }
    }
    for _ in 0..squarings {
        sum = sum * sum;
    }
    sum
}

/// Reference series `Σ_k m^k/(k+1)!`.
fn phi_series<const N: usize>(m: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    let mut sum = SMatrix::<f64, N, N>::identity();
    let mut term = SMatrix::<f64, N, N>::identity();
    for k in 1..200 {
        term = term * m / f64::from(k + 1);
        sum += term;
        if amax(&term) < 1e-19 * amax(&sum) && k > 5 {
            break;
        }
    }
    sum
}

/// Central-difference Jacobian of `f` at 0.
fn fd_jacobian<const N: usize>(f: impl Fn(&SVector<f64, N>) -> SVector<f64, N>) -> SMatrix<f64, N, N> {
    let mut j = SMatrix::<f64, N, N>::zeros();
    for i in 0..N {
        let mut e = SVector::<f64, N>::zeros();
        e[i] = H;
        let col = (f(&e) - f(&-e)) / (2.0 * H);
        j.set_column(i, &col);
    }
    j
}

fn unit_vector(r: &mut StdRng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(r.random_range(-1.0..1.0), r.random_range(-1.0..1.0), r.random_range(-1.0..1.0));
        let n = v.norm();
        if n > 0.1 && n < 1.0 {
            return v / n;
        }
    }
}

fn rand_vec3(r: &mut StdRng, scale: f64) -> Vector3<f64> {
    Vector3::new(r.random_range(-scale..scale), r.random_range(-scale..scale), r.random_range(-scale..scale))
}

/// Rotation vectors: random angles in `[0, max_angle)` plus every special
/// angle on a few random axes.
fn rotvecs(r: &mut StdRng, n_random: usize, max_angle: f64) -> Vec<Vector3<f64>> {
    let mut out = Vec::new();
    for _ in 0..n_random {
        let angle = r.random_range(0.0..max_angle);
        out.push(unit_vector(r) * angle);
    }
    for &angle in &SPECIAL_ANGLES {
        for _ in 0..3 {
            out.push(unit_vector(r) * angle);
        }
        out.push(Vector3::x() * angle);
        out.push(-Vector3::z() * angle);
    }
    out
}

/// Uniformly random rotation (normalized 4-D Gaussian-like sample).
fn random_so3(r: &mut StdRng) -> SO3 {
    loop {
        let c: [f64; 4] = std::array::from_fn(|_| r.random_range(-1.0..1.0));
        let n2: f64 = c.iter().map(|x| x * x).sum();
        if n2 > 0.01 && n2 < 1.0 {
            return SO3::from_quaternion_coeffs(c[0], c[1], c[2], c[3]).unwrap();
        }
    }
}

fn se3_tangent(w: &Vector3<f64>, v: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)
}

fn sim3_tangent(w: &Vector3<f64>, v: &Vector3<f64>, sigma: f64) -> Vector7 {
    Vector7::from_column_slice(&[w.x, w.y, w.z, v.x, v.y, v.z, sigma])
}

/// SE(3) tangents: random, special angles, pure translations.
fn se3_tangents(r: &mut StdRng, n_random: usize, max_angle: f64) -> Vec<Vector6<f64>> {
    let mut out: Vec<Vector6<f64>> =
        rotvecs(r, n_random, max_angle).iter().map(|w| se3_tangent(w, &rand_vec3(r, 3.0))).collect();
    for _ in 0..10 {
        out.push(se3_tangent(&Vector3::zeros(), &rand_vec3(r, 5.0)));
    }
    out.push(Vector6::zeros());
    out
}

/// Sim(3) tangents: random, special angles with σ ≈ 0 and σ near the series
/// switch, pure translations, pure scale.
fn sim3_tangents(r: &mut StdRng, n_random: usize, max_angle: f64) -> Vec<Vector7> {
    const SIGMAS: [f64; 11] = [0.0, 1e-200, 1e-12, 1e-9, 1e-5, -1e-5, 0.3, -0.4999, 0.5, 0.5001, -1.2];
    let mut out = Vec::new();
    for w in rotvecs(r, n_random, max_angle) {
        let sigma = r.random_range(-1.5..1.5);
        out.push(sim3_tangent(&w, &rand_vec3(r, 3.0), sigma));
    }
    for &sigma in &SIGMAS {
        for &angle in &SPECIAL_ANGLES {
            let w = unit_vector(r) * angle;
            out.push(sim3_tangent(&w, &rand_vec3(r, 3.0), sigma));
        }
        out.push(sim3_tangent(&Vector3::zeros(), &Vector3::zeros(), sigma));
        out.push(sim3_tangent(&Vector3::zeros(), &rand_vec3(r, 5.0), sigma));
    }
    out
}

/// SE(2) tangents: random angles in `(-max, max)`, special angles of both
/// signs, pure translations.
fn se2_tangents(r: &mut StdRng, n_random: usize, max_angle: f64) -> Vec<Vector3<f64>> {
    let mut out = Vec::new();
    for _ in 0..n_random {
        out.push(Vector3::new(
            r.random_range(-max_angle..max_angle),
            r.random_range(-3.0..3.0),
            r.random_range(-3.0..3.0),
        ));
    }
    for &angle in &SPECIAL_ANGLES {
        for sign in [1.0, -1.0] {
            out.push(Vector3::new(sign * angle, r.random_range(-3.0..3.0), r.random_range(-3.0..3.0)));
        }
    }
    out.push(Vector3::new(0.0, 2.0, -1.0));
    out
}

fn random_se3(r: &mut StdRng) -> SE3 {
    SE3::new(random_so3(r), rand_vec3(r, 5.0))
}

fn random_sim3(r: &mut StdRng) -> Sim3 {
    let s = r.random_range(-1.5_f64..1.5).exp();
    Sim3::new(random_so3(r), rand_vec3(r, 5.0), s)
}

fn random_se2(r: &mut StdRng) -> SE2 {
    SE2::new(r.random_range(-PI..PI), Vector2::new(r.random_range(-5.0..5.0), r.random_range(-5.0..5.0)))
}

/// Rotation by exactly π about `axis` as an exact matrix `2aaᵀ - I`.
fn pi_rotation_matrix(axis: &Vector3<f64>) -> Matrix3<f64> {
    let a = axis.normalize();
    a * a.transpose() * 2.0 - Matrix3::identity()
}

/// Rotations with angles exactly π and π - 1e-6 in several constructions.
fn rotations_at_pi(r: &mut StdRng) -> Vec<SO3> {
    let mut out = Vec::new();
    for _ in 0..10 {
        let a = unit_vector(r);
        out.push(SO3::from_quaternion_coeffs(0.0, a.x, a.y, a.z).unwrap());
        out.push(SO3::from_matrix(&pi_rotation_matrix(&a)));
        out.push(SO3::exp(&(a * PI)));
        out.push(SO3::exp(&(a * (PI - 1e-6))));
        out.push(SO3::exp(&(a * (PI + 1e-6))));
    }
    for axis in [Vector3::x(), Vector3::y(), Vector3::z()] {
        out.push(SO3::from_matrix(&pi_rotation_matrix(&axis)));
    }
    out
}

/// Rotation-only distance between two rotations (angle of `a⁻¹ b`).
fn rot_dist(a: &SO3, b: &SO3) -> f64 {
    a.inverse().compose(b).log().norm()
}

// ---------------------------------------------------------------------------
// SO(3)
// ---------------------------------------------------------------------------

#[test]
fn so3_hat_vee() {
    let mut r = rng(1);
    for _ in 0..100 {
        let w = rand_vec3(&mut r, 3.0);
        let p = rand_vec3(&mut r, 3.0);
        assert_close(&(hat(&w) * p), &w.cross(&p), 1e-15, "hat is cross");
        assert_close(&hat(&w).transpose(), &-hat(&w), 0.0, "hat skew");
        assert_eq!(vee(&hat(&w)), w);
        // vee takes the skew-symmetric part.
        let sym = Matrix3::from_fn(|i, j| (i + j) as f64);
        assert_close(&vee(&(hat(&w) + sym)), &w, 1e-15, "vee skew part");
    }
}

#[test]
fn so3_exp_matches_matrix_exponential() {
    let mut r = rng(2);
    for w in rotvecs(&mut r, 300, 3.0 * PI) {
        let reference = expm(&hat(&w));
        assert_close(&SO3::exp(&w).matrix(), &reference, 1e-13, "SO3 exp");
    }
}

#[test]
fn so3_exp_is_unit_and_small_angles_are_first_order_exact() {
    for &theta in &[0.0, 1e-300, 1e-12, 1e-9, 1e-5] {
        let w = Vector3::new(1.0, -2.0, 2.0) / 3.0 * theta;
        let q = SO3::exp(&w);
        assert!((q.quaternion().norm() - 1.0).abs() < 1e-15);
        // For tiny angles R = I + W to second order.
        let expected = Matrix3::identity() + hat(&w) + hat(&w) * hat(&w) * 0.5;
        assert_close(&q.matrix(), &expected, 1e-16, "tiny-angle exp");
        // Log recovers w to full relative precision.
        let l = q.log();
        assert!((l - w).norm() <= 1e-15 * theta, "tiny-angle log at {theta}: {l} vs {w}");
    }
}

#[test]
fn so3_log_exp_roundtrip() {
    let mut r = rng(3);
    for w in rotvecs(&mut r, 500, PI) {
        let back = SO3::exp(&w).log();
        let theta = w.norm();
        if theta < PI - 1e-12 {
            assert_close(&back, &w, TOL, "SO3 log(exp(w))");
            // Relative accuracy too (exercises the small-angle branch).
            assert!((back - w).norm() <= 1e-13 * theta.max(1e-300) + 1e-300);
        } else {
            // At exactly π both ω and -ω are logarithms.
            let ok = (back - w).norm() < TOL || (back + w).norm() < TOL;
            assert!(ok, "log at π: {back} vs ±{w}");
        }
        assert!(back.norm() <= PI + 1e-15);
    }
}

#[test]
fn so3_exp_log_roundtrip() {
    let mut r = rng(4);
    let mut rots: Vec<SO3> = (0..500).map(|_| random_so3(&mut r)).collect();
    rots.extend(rotations_at_pi(&mut r));
    rots.extend(rotvecs(&mut r, 0, 1.0).iter().map(SO3::exp));
    for rot in rots {
        let w = rot.log();
        assert!(w.norm() <= PI + 1e-15, "log angle {} > π", w.norm());
        assert_close(&SO3::exp(&w).matrix(), &rot.matrix(), TOL, "SO3 exp(log)");
    }
}

#[test]
fn so3_log_at_exactly_pi() {
    let mut r = rng(5);
    for _ in 0..50 {
        let a = unit_vector(&mut r);
        for rot in [
            SO3::from_matrix(&pi_rotation_matrix(&a)),
            SO3::from_quaternion_coeffs(0.0, a.x, a.y, a.z).unwrap(),
            SO3::from_quaternion_coeffs(-1e-17, a.x, a.y, a.z).unwrap(),
        ] {
            let w = rot.log();
            assert!((w.norm() - PI).abs() < 1e-9, "angle {}", w.norm());
            assert!(w.normalize().cross(&a).norm() < 1e-9, "axis {w} vs {a}");
        }
    }
}

#[test]
fn so3_compose_inverse_act_match_matrices() {
    let mut r = rng(6);
    for _ in 0..300 {
        let a = random_so3(&mut r);
        let b = random_so3(&mut r);
        let p = rand_vec3(&mut r, 10.0);
        let (ma, mb) = (a.matrix(), b.matrix());
        assert_close(&a.compose(&b).matrix(), &(ma * mb), TOL, "compose");
        assert_close(&(a * b).matrix(), &(ma * mb), TOL, "mul");
        assert_close(&a.inverse().matrix(), &ma.transpose(), TOL, "inverse");
        assert_close(&a.act(&p), &(ma * p), TOL, "act");
        assert_close(&(a * p), &(ma * p), TOL, "mul vector");
        assert_close(&a.compose(&a.inverse()).matrix(), &Matrix3::identity(), TOL, "a a⁻¹");
        // Orthonormality of the matrix.
        assert_close(&(ma * ma.transpose()), &Matrix3::identity(), 1e-14, "RRᵀ");
        assert!((ma.determinant() - 1.0).abs() < 1e-14);
        assert_eq!(a.adjoint(), ma);
    }
    assert_eq!(SO3::identity().matrix(), Matrix3::identity());
}

#[test]
fn so3_adjoint_identity() {
    let mut r = rng(7);
    for w in rotvecs(&mut r, 200, PI) {
        let x = random_so3(&mut r);
        let lhs = x.compose(&SO3::exp(&w)).compose(&x.inverse());
        let rhs = SO3::exp(&(x.adjoint() * w));
        assert_close(&lhs.matrix(), &rhs.matrix(), TOL, "SO3 adjoint");
    }
}

#[test]
fn so3_right_jacobian_central_differences() {
    let mut r = rng(8);
    for w in rotvecs(&mut r, 200, PI) {
        let base_inv = SO3::exp(&w).inverse();
        let fd = fd_jacobian::<3>(|e| base_inv.compose(&SO3::exp(&(w + e))).log());
        assert_close(&SO3::right_jacobian(&w), &fd, FD_TOL, "SO3 Jr");
    }
}

#[test]
fn so3_left_jacobian_central_differences() {
    let mut r = rng(9);
    for w in rotvecs(&mut r, 200, PI) {
        let base_inv = SO3::exp(&w).inverse();
        let fd = fd_jacobian::<3>(|e| SO3::exp(&(w + e)).compose(&base_inv).log());
        assert_close(&SO3::left_jacobian(&w), &fd, FD_TOL, "SO3 Jl");
    }
}

#[test]
fn so3_jacobian_inverses() {
    let mut r = rng(10);
    let i3 = Matrix3::identity();
    for w in rotvecs(&mut r, 300, 1.8 * PI) {
        let jr = SO3::right_jacobian(&w);
        let jl = SO3::left_jacobian(&w);
        let jri = SO3::right_jacobian_inv(&w);
        let jli = SO3::left_jacobian_inv(&w);
        let scale = 1.0 + amax(&jri);
        assert_close(&(jri * jr), &i3, TOL * scale, "Jr⁻¹ Jr");
        assert_close(&(jr * jri), &i3, TOL * scale, "Jr Jr⁻¹");
        assert_close(&(jli * jl), &i3, TOL * scale, "Jl⁻¹ Jl");
        assert_close(&(jl * jli), &i3, TOL * scale, "Jl Jl⁻¹");
    }
}

#[test]
fn so3_jacobian_relations() {
    let mut r = rng(11);
    for w in rotvecs(&mut r, 200, 2.0 * PI) {
        let jr = SO3::right_jacobian(&w);
        assert_close(&SO3::left_jacobian(&-w), &jr, 1e-15, "Jr(w) = Jl(-w)");
        assert_close(&SO3::left_jacobian(&w), &(SO3::exp(&w).matrix() * jr), 1e-13, "Jl = R Jr");
        assert_close(&SO3::left_jacobian_inv(&-w), &SO3::right_jacobian_inv(&w), 1e-15, "Jr⁻¹(w) = Jl⁻¹(-w)");
    }
}

/// Closed-form Jacobians equal the series `Σ (∓ad)ᵏ/(k+1)!` at every angle,
/// in particular on both sides of every Taylor switch.
#[test]
fn so3_jacobians_match_series_across_branches() {
    let mut r = rng(12);
    let mut ws = rotvecs(&mut r, 100, PI);
    for k in 0..=200 {
        // Logarithmic sweep from 1e-10 to π.
        let theta = 1e-10 * (PI / 1e-10_f64).powf(f64::from(k) / 200.0);
        ws.push(unit_vector(&mut r) * theta);
    }
    for w in ws {
        let ad = hat(&w);
        let jr = phi_series(&-ad);
        let jl = phi_series(&ad);
        assert_close(&SO3::right_jacobian(&w), &jr, 1e-13, "Jr vs series");
        assert_close(&SO3::left_jacobian(&w), &jl, 1e-13, "Jl vs series");
        let jri = jr.try_inverse().unwrap();
        let jli = jl.try_inverse().unwrap();
        assert_close(&SO3::right_jacobian_inv(&w), &jri, 1e-12, "Jr⁻¹ vs series");
        assert_close(&SO3::left_jacobian_inv(&w), &jli, 1e-12, "Jl⁻¹ vs series");
    }
}

#[test]
fn so3_constructors() {
    assert!(SO3::from_quaternion_coeffs(0.0, 0.0, 0.0, 0.0).is_none());
    assert!(SO3::from_quaternion_coeffs(f64::NAN, 0.0, 0.0, 1.0).is_none());
    assert!(SO3::from_quaternion_coeffs(1.0, f64::INFINITY, 0.0, 0.0).is_none());
    for (w, x) in [(1e-320, 0.0), (1e-200, -1e-200), (1e300, 1e300)] {
        let q = SO3::from_quaternion_coeffs(w, x, 0.0, 0.0).expect("finite, nonzero");
        assert!((q.quaternion().norm() - 1.0).abs() < 1e-15);
    }
    let q = SO3::from_quaternion_coeffs(2.0, 0.0, 0.0, 2.0).unwrap();
    assert!((q.quaternion().norm() - 1.0).abs() < 1e-15);
    assert_close(&q.log(), &Vector3::new(0.0, 0.0, PI / 2.0), 1e-15, "normalized quaternion");
    // Hamilton convention: a +90° rotation about z maps x to y.
    assert_close(&q.act(&Vector3::x()), &Vector3::y(), 1e-15, "Hamilton");
    let nq = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3);
    assert_eq!(*SO3::from_quaternion(nq).quaternion(), nq);

    let mut r = rng(13);
    for _ in 0..100 {
        let rot = random_so3(&mut r);
        // Exact rotation matrices are reproduced.
        assert_close(&SO3::from_matrix(&rot.matrix()).matrix(), &rot.matrix(), 1e-14, "from_matrix(R)");
        // A perturbed matrix is projected to the nearest rotation.
        let noise = Matrix3::from_fn(|_, _| r.random_range(-1e-3..1e-3));
        let m = rot.matrix() + noise;
        let proj = SO3::from_matrix(&m).matrix();
        assert_close(&(proj * proj.transpose()), &Matrix3::identity(), 1e-14, "orth");
        assert!((proj.determinant() - 1.0).abs() < 1e-14);
        // Nearest: closer to m than small rotations of it.
        let d0 = (proj - m).norm();
        for _ in 0..10 {
            let other = (SO3::from_matrix(&proj).compose(&SO3::exp(&rand_vec3(&mut r, 1e-3)))).matrix();
            assert!(d0 <= (other - m).norm() + 1e-15);
        }
        // A reflection is mapped to a proper rotation.
        let refl = rot.matrix() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        assert!((SO3::from_matrix(&refl).matrix().determinant() - 1.0).abs() < 1e-14);
    }
    let bad = SO3::from_matrix(&Matrix3::from_element(f64::NAN));
    assert!(bad.quaternion().w.is_nan());
}

#[test]
fn so3_slerp() {
    let mut r = rng(14);
    for _ in 0..200 {
        let a = random_so3(&mut r);
        let b = random_so3(&mut r);
        assert_close(&a.slerp(&b, 0.0).matrix(), &a.matrix(), TOL, "slerp 0");
        assert_close(&a.slerp(&b, 1.0).matrix(), &b.matrix(), TOL, "slerp 1");
        let d = rot_dist(&a, &b);
        let alpha = r.random_range(0.0..1.0);
        let m = a.slerp(&b, alpha);
        assert!((rot_dist(&a, &m) - alpha * d).abs() < 1e-9);
        assert!((rot_dist(&m, &b) - (1.0 - alpha) * d).abs() < 1e-9);
    }
}

#[test]
fn so3_serde_roundtrip() {
    let mut r = rng(15);
    let a = random_so3(&mut r);
    let json = serde_json::to_string(&a).unwrap();
    let b: SO3 = serde_json::from_str(&json).unwrap();
    assert_close(&b.quaternion().coords, &a.quaternion().coords, 1e-15, "serde");
}

// ---------------------------------------------------------------------------
// SE(3)
// ---------------------------------------------------------------------------

#[test]
fn se3_exp_matches_matrix_exponential() {
    let mut r = rng(20);
    for xi in se3_tangents(&mut r, 300, 3.0 * PI) {
        let reference = expm(&SE3::hat(&xi));
        assert_close(&SE3::exp(&xi).matrix(), &reference, 1e-12, "SE3 exp");
    }
}

#[test]
fn se3_pure_translation() {
    let mut r = rng(21);
    for _ in 0..50 {
        let v = rand_vec3(&mut r, 10.0);
        let xi = se3_tangent(&Vector3::zeros(), &v);
        let t = SE3::exp(&xi);
        assert_eq!(t.rotation.matrix(), Matrix3::identity());
        assert_close(&t.translation, &v, 1e-15, "exp pure translation");
        assert_close(&t.log(), &xi, 1e-15, "log pure translation");
    }
}

#[test]
fn se3_log_exp_roundtrip() {
    let mut r = rng(22);
    for xi in se3_tangents(&mut r, 500, PI) {
        let t = SE3::exp(&xi);
        let back = t.log();
        let w = xi.fixed_rows::<3>(0).into_owned();
        if w.norm() < PI - 1e-12 {
            assert_close(&back, &xi, TOL, "SE3 log(exp)");
        } else {
            let bw = back.fixed_rows::<3>(0).into_owned();
            assert!((bw - w).norm() < TOL || (bw + w).norm() < TOL);
            assert_close(&SE3::exp(&back).matrix(), &t.matrix(), TOL, "at π");
        }
    }
}

#[test]
fn se3_exp_log_roundtrip() {
    let mut r = rng(23);
    let mut ts: Vec<SE3> = (0..500).map(|_| random_se3(&mut r)).collect();
    for rot in rotations_at_pi(&mut r) {
        ts.push(SE3::new(rot, rand_vec3(&mut r, 5.0)));
    }
    for _ in 0..10 {
        ts.push(SE3::new(SO3::identity(), rand_vec3(&mut r, 5.0)));
    }
    for t in ts {
        let xi = t.log();
        assert_close(&SE3::exp(&xi).matrix(), &t.matrix(), TOL, "SE3 exp(log)");
    }
}

#[test]
fn se3_compose_inverse_act_between_match_matrices() {
    let mut r = rng(24);
    for _ in 0..300 {
        let a = random_se3(&mut r);
        let b = random_se3(&mut r);
        let p = rand_vec3(&mut r, 10.0);
        let (ma, mb) = (a.matrix(), b.matrix());
        let ph = p.push(1.0);
        assert_close(&a.compose(&b).matrix(), &(ma * mb), TOL, "compose");
        assert_close(&(a * b).matrix(), &(ma * mb), TOL, "mul");
        assert_close(&a.inverse().matrix(), &ma.try_inverse().unwrap(), TOL, "inverse");
        assert_close(&a.between(&b).matrix(), &(ma.try_inverse().unwrap() * mb), TOL, "between");
        assert_close(&a.act(&p).push(1.0), &(ma * ph), TOL, "act");
        assert_close(&(a * p).push(1.0), &(ma * ph), TOL, "mul vector");
        assert_close(&SE3::from_matrix(&ma).matrix(), &ma, 1e-14, "from_matrix");
    }
    assert_eq!(SE3::identity().matrix(), Matrix4::identity());
}

#[test]
fn se3_adjoint_identity() {
    let mut r = rng(25);
    for xi in se3_tangents(&mut r, 200, PI) {
        let x = random_se3(&mut r);
        let lhs = x.compose(&SE3::exp(&xi)).compose(&x.inverse());
        let rhs = SE3::exp(&(x.adjoint() * xi));
        assert_close(&lhs.matrix(), &rhs.matrix(), TOL, "SE3 adjoint");
        let y = random_se3(&mut r);
        assert_close(&x.compose(&y).adjoint(), &(x.adjoint() * y.adjoint()), TOL, "Ad homomorphism");
        assert_close(&x.inverse().adjoint(), &x.adjoint().try_inverse().unwrap(), TOL, "Ad inverse");
        // ad is the derivative of Ad, and Ad_{Exp ξ} = exp(ad_ξ).
        assert_close(&SE3::exp(&xi).adjoint(), &expm(&SE3::ad(&xi)), 1e-12, "Ad(Exp) = exp(ad)");
    }
}

#[test]
fn se3_right_jacobian_central_differences() {
    let mut r = rng(26);
    for xi in se3_tangents(&mut r, 200, PI) {
        let base_inv = SE3::exp(&xi).inverse();
        let fd = fd_jacobian::<6>(|e| base_inv.compose(&SE3::exp(&(xi + e))).log());
        assert_close(&SE3::right_jacobian(&xi), &fd, FD_TOL, "SE3 Jr");
    }
}

#[test]
fn se3_left_jacobian_central_differences() {
    let mut r = rng(27);
    for xi in se3_tangents(&mut r, 200, PI) {
        let base_inv = SE3::exp(&xi).inverse();
        let fd = fd_jacobian::<6>(|e| SE3::exp(&(xi + e)).compose(&base_inv).log());
        assert_close(&SE3::left_jacobian(&xi), &fd, FD_TOL, "SE3 Jl");
    }
}

#[test]
fn se3_jacobian_inverses() {
    let mut r = rng(28);
    let i6 = Matrix6::identity();
    for xi in se3_tangents(&mut r, 300, 1.8 * PI) {
        let jr = SE3::right_jacobian(&xi);
        let jl = SE3::left_jacobian(&xi);
        let jri = SE3::right_jacobian_inv(&xi);
        let jli = SE3::left_jacobian_inv(&xi);
        let scale = 1.0 + amax(&jri) * amax(&jr);
        assert_close(&(jri * jr), &i6, TOL * scale, "Jr⁻¹ Jr");
        assert_close(&(jr * jri), &i6, TOL * scale, "Jr Jr⁻¹");
        assert_close(&(jli * jl), &i6, TOL * scale, "Jl⁻¹ Jl");
        assert_close(&(jl * jli), &i6, TOL * scale, "Jl Jl⁻¹");
    }
}

#[test]
fn se3_jacobian_relations() {
    let mut r = rng(29);
    for xi in se3_tangents(&mut r, 200, 2.0 * PI) {
        let jr = SE3::right_jacobian(&xi);
        assert_close(&SE3::left_jacobian(&-xi), &jr, 1e-15, "Jr(ξ) = Jl(-ξ)");
        assert_close(&SE3::left_jacobian(&xi), &(SE3::exp(&xi).adjoint() * jr), 1e-12, "Jl = Ad Jr");
    }
}

#[test]
fn se3_jacobians_match_series_across_branches() {
    let mut r = rng(30);
    let mut xis = se3_tangents(&mut r, 100, PI);
    for k in 0..=200 {
        let theta = 1e-10 * (PI / 1e-10_f64).powf(f64::from(k) / 200.0);
        xis.push(se3_tangent(&(unit_vector(&mut r) * theta), &rand_vec3(&mut r, 3.0)));
    }
    for xi in xis {
        let ad = SE3::ad(&xi);
        let jr = phi_series(&-ad);
        let jl = phi_series(&ad);
        assert_close(&SE3::right_jacobian(&xi), &jr, 1e-12, "Jr vs series");
        assert_close(&SE3::left_jacobian(&xi), &jl, 1e-12, "Jl vs series");
        let jri = jr.try_inverse().unwrap();
        let jli = jl.try_inverse().unwrap();
        assert_close(&SE3::right_jacobian_inv(&xi), &jri, 1e-11, "Jr⁻¹ vs series");
        assert_close(&SE3::left_jacobian_inv(&xi), &jli, 1e-11, "Jl⁻¹ vs series");
    }
}

#[test]
fn se3_interpolate() {
    let mut r = rng(31);
    for _ in 0..200 {
        let a = random_se3(&mut r);
        let b = random_se3(&mut r);
        assert_close(&a.interpolate(&b, 0.0).matrix(), &a.matrix(), TOL, "α=0");
        assert_close(&a.interpolate(&b, 1.0).matrix(), &b.matrix(), TOL, "α=1");
        let alpha = r.random_range(0.0..1.0);
        let m = a.interpolate(&b, alpha);
        assert_close(
            &m.translation,
            &(a.translation * (1.0 - alpha) + b.translation * alpha),
            TOL,
            "linear translation",
        );
        assert_close(&m.rotation.matrix(), &a.rotation.slerp(&b.rotation, alpha).matrix(), TOL, "slerp rotation");
    }
}

#[test]
fn se3_serde_roundtrip() {
    let mut r = rng(32);
    let a = random_se3(&mut r);
    let json = serde_json::to_string(&a).unwrap();
    let b: SE3 = serde_json::from_str(&json).unwrap();
    assert_close(&b.matrix(), &a.matrix(), 1e-15, "serde");
}

// ---------------------------------------------------------------------------
// Sim(3)
// ---------------------------------------------------------------------------

#[test]
fn sim3_exp_matches_matrix_exponential() {
    let mut r = rng(40);
    for xi in sim3_tangents(&mut r, 300, 3.0 * PI) {
        let reference = expm(&Sim3::hat(&xi));
        let s = Sim3::exp(&xi);
        assert_close(&s.matrix(), &reference, 1e-12, "Sim3 exp");
        assert!((s.scale - xi[6].exp()).abs() <= 1e-15 * s.scale);
    }
}

#[test]
fn sim3_reduces_to_se3_at_zero_scale() {
    let mut r = rng(41);
    for xi6 in se3_tangents(&mut r, 200, 2.0 * PI) {
        let w = xi6.fixed_rows::<3>(0).into_owned();
        let v = xi6.fixed_rows::<3>(3).into_owned();
        let se3 = SE3::exp(&xi6);
        for sigma in [0.0, 1e-200, 1e-14] {
            let xi = sim3_tangent(&w, &v, sigma);
            let sim = Sim3::exp(&xi);
            assert_close(&sim.matrix(), &se3.matrix(), 1e-13, "Sim3(σ≈0) = SE3");
        }
        let jr7 = Sim3::right_jacobian(&sim3_tangent(&w, &v, 0.0));
        let jr6: Matrix6<f64> = jr7.fixed_view::<6, 6>(0, 0).into_owned();
        assert_close(&jr6, &SE3::right_jacobian(&xi6), 1e-12, "Sim3 Jr ⊃ SE3 Jr");
        let jl7 = Sim3::left_jacobian(&sim3_tangent(&w, &v, 0.0));
        let jl6: Matrix6<f64> = jl7.fixed_view::<6, 6>(0, 0).into_owned();
        assert_close(&jl6, &SE3::left_jacobian(&xi6), 1e-12, "Sim3 Jl ⊃ SE3 Jl");
    }
}

#[test]
fn sim3_log_exp_roundtrip() {
    let mut r = rng(42);
    for xi in sim3_tangents(&mut r, 500, PI) {
        let s = Sim3::exp(&xi);
        let back = s.log();
        let w = xi.fixed_rows::<3>(0).into_owned();
        if w.norm() < PI - 1e-12 {
            assert_close(&back, &xi, TOL, "Sim3 log(exp)");
        } else {
            let bw = back.fixed_rows::<3>(0).into_owned();
            assert!((bw - w).norm() < TOL || (bw + w).norm() < TOL);
            assert!((back[6] - xi[6]).abs() < 1e-15);
            assert_close(&Sim3::exp(&back).matrix(), &s.matrix(), TOL, "at π");
        }
    }
}

#[test]
fn sim3_exp_log_roundtrip() {
    let mut r = rng(43);
    let mut ss: Vec<Sim3> = (0..500).map(|_| random_sim3(&mut r)).collect();
    for rot in rotations_at_pi(&mut r) {
        for scale in [1.0, 1.0 + 1e-9, 0.3, 2.0] {
            ss.push(Sim3::new(rot, rand_vec3(&mut r, 5.0), scale));
        }
    }
    for _ in 0..10 {
        ss.push(Sim3::new(SO3::identity(), rand_vec3(&mut r, 5.0), 1.0));
        ss.push(Sim3::new(SO3::identity(), Vector3::zeros(), 3.0));
    }
    for s in ss {
        let xi = s.log();
        assert_close(&Sim3::exp(&xi).matrix(), &s.matrix(), TOL, "Sim3 exp(log)");
    }
}

#[test]
fn sim3_compose_inverse_act_match_matrices() {
    let mut r = rng(44);
    for _ in 0..300 {
        let a = random_sim3(&mut r);
        let b = random_sim3(&mut r);
        let p = rand_vec3(&mut r, 10.0);
        let (ma, mb) = (a.matrix(), b.matrix());
        let ph = p.push(1.0);
        assert_close(&a.compose(&b).matrix(), &(ma * mb), TOL, "compose");
        assert_close(&(a * b).matrix(), &(ma * mb), TOL, "mul");
        assert_close(&a.inverse().matrix(), &ma.try_inverse().unwrap(), TOL, "inverse");
        assert_close(&a.between(&b).matrix(), &(ma.try_inverse().unwrap() * mb), TOL, "between");
        assert_close(&a.act(&p).push(1.0), &(ma * ph), TOL, "act");
        assert_close(&(a * p).push(1.0), &(ma * ph), TOL, "mul vector");
    }
    assert_eq!(Sim3::identity().matrix(), Matrix4::identity());
}

#[test]
fn sim3_adjoint_identity() {
    let mut r = rng(45);
    for xi in sim3_tangents(&mut r, 100, PI) {
        let x = random_sim3(&mut r);
        let lhs = x.compose(&Sim3::exp(&xi)).compose(&x.inverse());
        let rhs = Sim3::exp(&(x.adjoint() * xi));
        assert_close(&lhs.matrix(), &rhs.matrix(), TOL, "Sim3 adjoint");
        let y = random_sim3(&mut r);
        assert_close(&x.compose(&y).adjoint(), &(x.adjoint() * y.adjoint()), TOL, "Ad homomorphism");
        assert_close(&Sim3::exp(&xi).adjoint(), &expm(&Sim3::ad(&xi)), 1e-12, "Ad(Exp) = exp(ad)");
    }
}

#[test]
fn sim3_right_jacobian_central_differences() {
    let mut r = rng(46);
    for xi in sim3_tangents(&mut r, 150, PI) {
        let base_inv = Sim3::exp(&xi).inverse();
        let fd = fd_jacobian::<7>(|e| base_inv.compose(&Sim3::exp(&(xi + e))).log());
        assert_close(&Sim3::right_jacobian(&xi), &fd, FD_TOL, "Sim3 Jr");
    }
}

#[test]
fn sim3_left_jacobian_central_differences() {
    let mut r = rng(47);
    for xi in sim3_tangents(&mut r, 150, PI) {
        let base_inv = Sim3::exp(&xi).inverse();
        let fd = fd_jacobian::<7>(|e| Sim3::exp(&(xi + e)).compose(&base_inv).log());
        assert_close(&Sim3::left_jacobian(&xi), &fd, FD_TOL, "Sim3 Jl");
    }
}

#[test]
fn sim3_jacobian_inverses_and_relations() {
    let mut r = rng(48);
    let i7 = Matrix7::identity();
    for xi in sim3_tangents(&mut r, 200, 1.8 * PI) {
        let jr = Sim3::right_jacobian(&xi);
        let jl = Sim3::left_jacobian(&xi);
        let jri = Sim3::right_jacobian_inv(&xi);
        let jli = Sim3::left_jacobian_inv(&xi);
        let scale = 1.0 + amax(&jri) * amax(&jr);
        assert_close(&(jri * jr), &i7, TOL * scale, "Jr⁻¹ Jr");
        assert_close(&(jli * jl), &i7, TOL * scale, "Jl⁻¹ Jl");
        assert_close(&Sim3::left_jacobian(&-xi), &jr, 1e-15, "Jr(ξ) = Jl(-ξ)");
        assert_close(&jl, &(Sim3::exp(&xi).adjoint() * jr), 1e-11, "Jl = Ad Jr");
        assert_close(&jr, &phi_series(&-Sim3::ad(&xi)), 1e-12, "Jr vs series");
    }
}

/// The W(θ, σ) coefficients are continuous across their branches (zero σ,
/// double series for σ² + θ² < 1/4, general formula).
#[test]
fn sim3_exp_continuous_across_branches() {
    let mut r = rng(49);
    let axis = unit_vector(&mut r);
    let v = rand_vec3(&mut r, 3.0);
    // Points on both sides of the circle σ² + θ² = 1/4 and of σ = 0.
    for k in 0..=64 {
        let phi = f64::from(k) / 64.0 * 2.0 * PI;
        for rad in [0.5 * (1.0 - 1e-9), 0.5, 0.5 * (1.0 + 1e-9)] {
            let theta = (rad * phi.cos()).abs();
            let sigma = rad * phi.sin();
            let xi = sim3_tangent(&(axis * theta), &v, sigma);
            let s = Sim3::exp(&xi);
            assert_close(&s.matrix(), &expm(&Sim3::hat(&xi)), 1e-13, "switch circle");
            assert_close(&s.log(), &xi, 1e-12, "log on switch circle");
        }
    }
    for &theta in &SPECIAL_ANGLES {
        for sigma in [0.0, 1e-300, 1e-200, 1e-100, 1e-16, 1e-12, 1e-8, -1e-8] {
            let xi = sim3_tangent(&(axis * theta), &v, sigma);
            let s = Sim3::exp(&xi);
            assert_close(&s.matrix(), &expm(&Sim3::hat(&xi)), 1e-13, "σ ≈ 0");
            let back = s.log();
            if theta < PI - 1e-12 {
                assert_close(&back, &xi, 1e-12, "log σ ≈ 0");
            }
        }
    }
}

#[test]
fn sim3_serde_roundtrip() {
    let mut r = rng(50);
    let a = random_sim3(&mut r);
    let json = serde_json::to_string(&a).unwrap();
    let b: Sim3 = serde_json::from_str(&json).unwrap();
    assert_close(&b.matrix(), &a.matrix(), 1e-15, "serde");
}

// ---------------------------------------------------------------------------
// SE(2)
// ---------------------------------------------------------------------------

#[test]
fn se2_angle_wrapping() {
    let cases = [
        (0.0, 0.0),
        (PI, PI),
        (-PI, PI),
        (3.0 * PI, PI),
        (-3.0 * PI, PI),
        (2.0 * PI, 0.0),
        (1.5 * PI, -0.5 * PI),
        (-1.5 * PI, 0.5 * PI),
        (7.0, 7.0 - 2.0 * PI),
        (-7.0, -7.0 + 2.0 * PI),
        (-PI + 1e-15, -PI + 1e-15),
    ];
    for (input, expected) in cases {
        let t = SE2::new(input, Vector2::zeros()).theta();
        assert!((t - expected).abs() < 1e-14, "wrap({input}) = {t}, expected {expected}");
        assert!(t > -PI && t <= PI);
    }
    let mut r = rng(60);
    for _ in 0..1000 {
        let th = r.random_range(-100.0..100.0);
        let t = SE2::new(th, Vector2::zeros());
        assert!(t.theta() > -PI && t.theta() <= PI);
        assert!(
            ((t.theta() - th) / (2.0 * PI)).fract().abs().min(1.0 - ((t.theta() - th) / (2.0 * PI)).fract().abs())
                < 1e-12
        );
    }
}

#[test]
fn se2_exp_matches_matrix_exponential() {
    let mut r = rng(61);
    for xi in se2_tangents(&mut r, 300, 3.0 * PI) {
        let reference = expm(&SE2::hat(&xi));
        assert_close(&SE2::exp(&xi).matrix(), &reference, 1e-12, "SE2 exp");
    }
}

#[test]
fn se2_log_exp_roundtrip() {
    let mut r = rng(62);
    for xi in se2_tangents(&mut r, 500, PI) {
        let back = SE2::exp(&xi).log();
        if xi.x.abs() < PI - 1e-12 || xi.x == PI {
            assert_close(&back, &xi, TOL, "SE2 log(exp)");
        } else {
            // ω = -π maps to the same element as ω = +π with v → -v.
            assert_close(&back, &Vector3::new(PI, -xi.y, -xi.z), TOL, "at -π");
        }
    }
}

#[test]
fn se2_exp_log_roundtrip() {
    let mut r = rng(63);
    let mut ts: Vec<SE2> = (0..500).map(|_| random_se2(&mut r)).collect();
    for th in [PI, -PI, PI - 1e-6, -PI + 1e-6, 0.0, 1e-9, 1e-5] {
        ts.push(SE2::new(th, Vector2::new(1.0, -2.0)));
    }
    for t in ts {
        let xi = t.log();
        assert!(xi.x > -PI && xi.x <= PI);
        assert_close(&SE2::exp(&xi).matrix(), &t.matrix(), TOL, "SE2 exp(log)");
    }
}

#[test]
fn se2_compose_inverse_act_between_match_matrices() {
    let mut r = rng(64);
    for _ in 0..300 {
        let a = random_se2(&mut r);
        let b = random_se2(&mut r);
        let p = Vector2::new(r.random_range(-9.0..9.0), r.random_range(-9.0..9.0));
        let (ma, mb) = (a.matrix(), b.matrix());
        let ph = p.push(1.0);
        assert_close(&a.compose(&b).matrix(), &(ma * mb), TOL, "compose");
        assert_close(&(a * b).matrix(), &(ma * mb), TOL, "mul");
        assert_close(&a.inverse().matrix(), &ma.try_inverse().unwrap(), TOL, "inverse");
        assert_close(&a.between(&b).matrix(), &(ma.try_inverse().unwrap() * mb), TOL, "between");
        assert_close(&a.act(&p).push(1.0), &(ma * ph), TOL, "act");
        assert_close(&(a * p).push(1.0), &(ma * ph), TOL, "mul vector");
        let rm: Matrix2<f64> = ma.fixed_view::<2, 2>(0, 0).into_owned();
        assert_eq!(a.rotation_matrix(), rm);
        assert!(a.compose(&b).theta() > -PI && a.compose(&b).theta() <= PI);
    }
    assert_eq!(SE2::identity().matrix(), Matrix3::identity());
}

#[test]
fn se2_adjoint_identity() {
    let mut r = rng(65);
    for xi in se2_tangents(&mut r, 200, PI) {
        let x = random_se2(&mut r);
        let lhs = x.compose(&SE2::exp(&xi)).compose(&x.inverse());
        let rhs = SE2::exp(&(x.adjoint() * xi));
        assert_close(&lhs.matrix(), &rhs.matrix(), TOL, "SE2 adjoint");
        assert_close(&SE2::exp(&xi).adjoint(), &expm(&SE2::ad(&xi)), 1e-12, "Ad(Exp) = exp(ad)");
    }
}

#[test]
fn se2_right_jacobian_central_differences() {
    let mut r = rng(66);
    for xi in se2_tangents(&mut r, 200, PI) {
        let base_inv = SE2::exp(&xi).inverse();
        let fd = fd_jacobian::<3>(|e| base_inv.compose(&SE2::exp(&(xi + e))).log());
        assert_close(&SE2::right_jacobian(&xi), &fd, FD_TOL, "SE2 Jr");
    }
}

#[test]
fn se2_left_jacobian_central_differences() {
    let mut r = rng(67);
    for xi in se2_tangents(&mut r, 200, PI) {
        let base_inv = SE2::exp(&xi).inverse();
        let fd = fd_jacobian::<3>(|e| SE2::exp(&(xi + e)).compose(&base_inv).log());
        assert_close(&SE2::left_jacobian(&xi), &fd, FD_TOL, "SE2 Jl");
    }
}

#[test]
fn se2_jacobian_inverses_relations_and_series() {
    let mut r = rng(68);
    let i3 = Matrix3::identity();
    let mut xis = se2_tangents(&mut r, 200, 1.8 * PI);
    for k in 0..=200 {
        let theta = 1e-10 * (PI / 1e-10_f64).powf(f64::from(k) / 200.0);
        xis.push(Vector3::new(theta, r.random_range(-3.0..3.0), r.random_range(-3.0..3.0)));
    }
    for xi in xis {
        let jr = SE2::right_jacobian(&xi);
        let jl = SE2::left_jacobian(&xi);
        let jri = SE2::right_jacobian_inv(&xi);
        let jli = SE2::left_jacobian_inv(&xi);
        let scale = 1.0 + amax(&jri) * amax(&jr);
        assert_close(&(jri * jr), &i3, TOL * scale, "Jr⁻¹ Jr");
        assert_close(&(jli * jl), &i3, TOL * scale, "Jl⁻¹ Jl");
        assert_close(&SE2::left_jacobian(&-xi), &jr, 1e-15, "Jr(ξ) = Jl(-ξ)");
        assert_close(&jl, &(SE2::exp(&xi).adjoint() * jr), 1e-12, "Jl = Ad Jr");
        let ad = SE2::ad(&xi);
        let jr_s = phi_series(&-ad);
        let jl_s = phi_series(&ad);
        assert_close(&jr, &jr_s, 1e-12, "Jr vs series");
        assert_close(&jl, &jl_s, 1e-12, "Jl vs series");
        if xi.x.abs() <= PI {
            assert_close(&jri, &jr_s.try_inverse().unwrap(), 1e-11, "Jr⁻¹ vs series");
            assert_close(&jli, &jl_s.try_inverse().unwrap(), 1e-11, "Jl⁻¹ vs series");
        }
    }
}

/// SE(2) is the planar subgroup of SE(3): exp, log and Jacobians agree with
/// the SE(3) ones restricted to `[ωz; vx; vy]`.
#[test]
fn se2_agrees_with_planar_se3() {
    let mut r = rng(69);
    let idx = [2usize, 3, 4];
    for xi in se2_tangents(&mut r, 200, PI) {
        let xi6 = Vector6::new(0.0, 0.0, xi.x, xi.y, xi.z, 0.0);
        let t2 = SE2::exp(&xi);
        let t3 = SE3::exp(&xi6);
        assert_close(&t2.translation, &t3.translation.fixed_rows::<2>(0).into_owned(), 1e-14, "planar translation");
        let jr6 = SE3::right_jacobian(&xi6);
        let jl6 = SE3::left_jacobian(&xi6);
        let jr3 = Matrix3::from_fn(|i, j| jr6[(idx[i], idx[j])]);
        let jl3 = Matrix3::from_fn(|i, j| jl6[(idx[i], idx[j])]);
        assert_close(&SE2::right_jacobian(&xi), &jr3, 1e-13, "planar Jr");
        assert_close(&SE2::left_jacobian(&xi), &jl3, 1e-13, "planar Jl");
    }
}

#[test]
fn se2_serde_roundtrip() {
    let mut r = rng(70);
    let a = random_se2(&mut r);
    let json = serde_json::to_string(&a).unwrap();
    let b: SE2 = serde_json::from_str(&json).unwrap();
    assert_close(&b.matrix(), &a.matrix(), 1e-15, "serde");
}
