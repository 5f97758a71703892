//! Odometry error metrics against ground truth: absolute trajectory error (ATE) after a rigid
//! SE(3) alignment, relative pose error (RPE), distance travelled.
//!
//! # Math
//!
//! Estimated poses `E_i` and true poses `G_i` (`T_world_lidar`, same stamps).
//!
//! * **Alignment** (Horn / Umeyama without scale): `S = argmin Σ ‖g_i − S e_i‖²` over SE(3) for
//!   the positions `e_i`, `g_i`: with centroids `ē`, `ḡ` and `W = Σ (g_i − ḡ)(e_i − ē)ᵀ = U Σ Vᵀ`,
//!   `R_S = U diag(1, 1, det(U Vᵀ)) Vᵀ`, `t_S = ḡ − R_S ē`.
//! * **ATE**: RMSE (and maximum) of `‖g_i − S e_i‖` (m).
//! * **RPE** over `Δ` frames: `F_i = (G_i⁻¹ G_{i+Δ})⁻¹ (E_i⁻¹ E_{i+Δ})`; RMSE of the translation
//!   `‖t(F_i)‖` (m) and of the rotation angle `‖Log R(F_i)‖` (rad). Independent of the alignment.
//! * **Distance**: `Σ ‖g_{i+1} − g_i‖` (m).

use nalgebra::{Matrix3, Vector3};
use rigcal_engine::{SE3, SO3};

/// The errors of an estimated trajectory against the truth (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct OdometryErrors {
    /// ATE RMSE after alignment, m.
    pub ate_rmse_m: f64,
    /// Largest aligned position error, m.
    pub ate_max_m: f64,
    /// RPE translation RMSE over `rpe_delta` frames, m.
    pub rpe_translation_rmse_m: f64,
    /// RPE rotation RMSE over `rpe_delta` frames, rad.
    pub rpe_rotation_rmse_rad: f64,
    /// The RPE's frame step `Δ`.
    pub rpe_delta: usize,
    /// Distance travelled by the truth, m.
    pub distance_m: f64,
    /// The alignment `S` (maps estimated positions onto the truth).
    pub alignment: SE3,
}

impl OdometryErrors {
    /// ATE RMSE as a percentage of the distance travelled.
    pub fn ate_percent(&self) -> f64 {
        100.0 * self.ate_rmse_m / self.distance_m.max(f64::MIN_POSITIVE)
    }
}

/// The SE(3) `S` minimizing `Σ ‖truth_i − S est_i‖²` (the slices have equal, ≥ 3 lengths);
/// identity if fewer than 3 points.
pub fn align_se3(est: &[Vector3<f64>], truth: &[Vector3<f64>]) -> SE3 {
    let n = est.len().min(truth.len());
    if n < 3 {
        return SE3::identity();
    }
    let me = est[..n].iter().sum::<Vector3<f64>>() / n as f64;
    let mg = truth[..n].iter().sum::<Vector3<f64>>() / n as f64;
    let mut w = Matrix3::zeros();
    for (e, g) in est.iter().zip(truth) {
        w += (g - mg) * (e - me).transpose();
    }
    let svd = w.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else { return SE3::identity() };
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * v_t;
    let rot = SO3::from_matrix(&r);
    SE3::new(rot, mg - rot.act(&me))
}

/// ATE, RPE over `rpe_delta` (≥ 1) frames and distance of `est` against `truth` (same length;
/// extra poses of the longer one are ignored).
pub fn evaluate(est: &[SE3], truth: &[SE3], rpe_delta: usize) -> OdometryErrors {
    let n = est.len().min(truth.len());
    let (est, truth) = (&est[..n], &truth[..n]);
    let pe: Vec<Vector3<f64>> = est.iter().map(|p| p.translation).collect();
    let pg: Vec<Vector3<f64>> = truth.iter().map(|p| p.translation).collect();
    let s = align_se3(&pe, &pg);
    let errs: Vec<f64> = pe.iter().zip(&pg).map(|(e, g)| (g - s.act(e)).norm()).collect();
    let rms =
        |v: &[f64]| if v.is_empty() { 0.0 } else { (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt() };
    let delta = rpe_delta.max(1);
    let (mut rt, mut rr) = (Vec::new(), Vec::new());
    for i in 0..n.saturating_sub(delta) {
        let g = truth[i].inverse().compose(&truth[i + delta]);
        let e = est[i].inverse().compose(&est[i + delta]);
        let f = g.inverse().compose(&e);
        rt.push(f.translation.norm());
        rr.push(f.rotation.log().norm());
    }
    OdometryErrors {
        ate_rmse_m: rms(&errs),
        ate_max_m: errs.iter().copied().fold(0.0, f64::max),
        rpe_translation_rmse_m: rms(&rt),
        rpe_rotation_rmse_rad: rms(&rr),
        rpe_delta: delta,
        distance_m: pg.windows(2).map(|w| (w[1] - w[0]).norm()).sum(),
        alignment: s,
    }
}
