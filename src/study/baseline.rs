//! The plain least-squares hand-eye calibration a user would write, the study's baseline: no
//! failure handling, no covariance, no observability test.
//!
//! 1. Time offset: the grid `δ ∈ [−range, range]` (step 2 ms) maximizing the Pearson
//!    correlation of the angular speeds `‖Log(R_k⁻¹ R_{k+1})‖ / Δt`, the camera's at its
//!    midpoints `τ` against the LiDAR's linearly interpolated at `τ + δ`; a parabola through the
//!    peak and its neighbours refines it.
//! 2. Motion pairs: from camera poses at least `pair_spacing_s` apart, to the first pose
//!    `pair_interval_s` later (skipped when a gap makes it more than 1.5× that);
//!    `B = P_a⁻¹ P_b` (camera units) and `A = T_L(τ_a + δ)⁻¹ T_L(τ_b + δ)`, the LiDAR poses on the
//!    SE(3) geodesic between samples.
//! 3. Rotation (Park & Martin 1994): `α_i = Log(R_A,i) = R_X Log(R_B,i)`, solved in least
//!    squares by the SVD of `Σ β_i α_iᵀ` (orthogonal Procrustes).
//! 4. Translation and scale: `(R_A − I) t_X − λ R_X t_B = −t_A` with `λ = 1/s` (metres per
//!    camera unit; `λ = 1` for a metric camera), linear least squares.
//! 5. Refinement: Levenberg–Marquardt over `X` (right perturbation `[ω; v]`) and `λ` of
//!    `Σ ρ(‖r_i‖²)` with `r_i = [Log((R_A R_X)ᵀ R_X R_B) / σ_r; (R_A t_X + t_A − λ R_X t_B − t_X) / σ_t]`,
//!    `σ_r = 0.2°`, `σ_t = 1 cm` (a user's guess) and the soft-L1 loss `ρ(z) = 2(√(1 + z) − 1)`
//!    (iteratively reweighted, weights `ρ'(z) = 1/√(1 + z)`); Jacobians by central differences.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3, Vector6};
use rigcal_engine::{SE3, SO3};
use rigcal_io::Trajectory;

/// Why the baseline failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BaselineError {
    /// Too few motion pairs.
    #[error("only {0} motion pairs could be formed: at least 10 are needed")]
    TooFewPairs(usize),
    /// The linear systems are singular (no rotation, no translation).
    #[error("degenerate motion: {0}")]
    Degenerate(&'static str),
}

/// The baseline's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaselineResult {
    /// `X = T_lidar_camera`.
    pub extrinsic: SE3,
    /// Camera units per metre (1 for a metric camera).
    pub scale: f64,
    /// `δ` (`t_lidar = t_camera + δ`).
    pub time_offset_s: f64,
    /// Motion pairs used.
    pub pairs: usize,
}

/// The LiDAR pose at `t` on the geodesic between samples, `None` outside.
fn pose_at(tr: &Trajectory, t: f64) -> Option<SE3> {
    let s = &tr.stamps;
    if t < s[0] || t > *s.last()? {
        return None;
    }
    let i = s.partition_point(|&x| x <= t).saturating_sub(1).min(s.len() - 2);
    let a = (t - s[i]) / (s[i + 1] - s[i]);
    let (p, q) = (&tr.poses[i], &tr.poses[i + 1]);
    Some(p.compose(&SE3::exp(&(p.between(q).log() * a))))
}

/// Angular speeds at the midpoints: `(t, ω)`.
fn angular_speeds(tr: &Trajectory) -> Vec<(f64, f64)> {
    tr.stamps
        .windows(2)
        .zip(tr.poses.windows(2))
        .map(|(t, p)| {
            (0.5 * (t[0] + t[1]), p[0].rotation.inverse().compose(&p[1].rotation).log().norm() / (t[1] - t[0]))
        })
        .collect()
}

/// Step 1: the time offset by angular-speed correlation within `±range_s`.
pub fn time_offset(lidar: &Trajectory, camera: &Trajectory, range_s: f64) -> f64 {
    let (wl, wc) = (angular_speeds(lidar), angular_speeds(camera));
    let lt: Vec<f64> = wl.iter().map(|p| p.0).collect();
    let corr = |d: f64| {
        let pts: Vec<(f64, f64)> = wc
            .iter()
            .filter_map(|&(t, w)| {
                let t = t + d;
                if t < lt[0] || t > *lt.last()? {
                    return None;
                }
                let i = lt.partition_point(|&x| x <= t).saturating_sub(1).min(lt.len() - 2);
                let a = (t - lt[i]) / (lt[i + 1] - lt[i]);
                Some((w, wl[i].1 * (1.0 - a) + wl[i + 1].1 * a))
            })
            .collect();
        let n = pts.len().max(1) as f64;
        let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
        let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
        for (x, y) in &pts {
            sxy += (x - mx) * (y - my);
            sxx += (x - mx).powi(2);
            syy += (y - my).powi(2);
        }
        sxy / (sxx * syy).sqrt().max(1e-300)
    };
    let step = 0.002;
    let n = (range_s / step).round() as i64;
    let c: Vec<(f64, f64)> = (-n..=n).map(|i| (i as f64 * step, corr(i as f64 * step))).collect();
    let best = (0..c.len()).max_by(|&a, &b| c[a].1.total_cmp(&c[b].1)).unwrap_or(0);
    if best == 0 || best + 1 == c.len() {
        return c[best].0;
    }
    let (y0, y1, y2) = (c[best - 1].1, c[best].1, c[best + 1].1);
    let den = y0 - 2.0 * y1 + y2;
    c[best].0 + if den < 0.0 { 0.5 * step * (y0 - y2) / den } else { 0.0 }
}

/// Steps 1–5 (module documentation); `metric`: the camera is metric (scale 1).
pub fn calibrate(lidar: &Trajectory, camera: &Trajectory, metric: bool) -> Result<BaselineResult, BaselineError> {
    let delta = time_offset(lidar, camera, 0.2);
    // Step 2: motion pairs.
    let (mut pairs, mut last) = (Vec::new(), f64::NEG_INFINITY);
    for a in 0..camera.stamps.len() {
        let ta = camera.stamps[a];
        if ta < last + 0.25 {
            continue;
        }
        let Some(b) = (a + 1..camera.stamps.len()).find(|&b| camera.stamps[b] >= ta + 1.0) else { break };
        let tb = camera.stamps[b];
        if let (true, Some(la), Some(lb)) = (tb - ta < 1.5, pose_at(lidar, ta + delta), pose_at(lidar, tb + delta)) {
            pairs.push((la.between(&lb), camera.poses[a].between(&camera.poses[b])));
            last = ta;
        }
    }
    if pairs.len() < 10 {
        return Err(BaselineError::TooFewPairs(pairs.len()));
    }
    // Step 3: rotation.
    let mut h = Matrix3::zeros();
    for (a, b) in &pairs {
        h += b.rotation.log() * a.rotation.log().transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (
        svd.u.ok_or(BaselineError::Degenerate("rotation SVD"))?,
        svd.v_t.ok_or(BaselineError::Degenerate("rotation SVD"))?,
    );
    let v = vt.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let rx = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    // Step 4: translation and scale.
    let cols = if metric { 3 } else { 4 };
    let mut m = DMatrix::zeros(3 * pairs.len(), cols);
    let mut y = DVector::zeros(3 * pairs.len());
    for (i, (a, b)) in pairs.iter().enumerate() {
        let ra = a.rotation.matrix() - Matrix3::identity();
        let rtb = rx * b.translation;
        m.view_mut((3 * i, 0), (3, 3)).copy_from(&ra);
        if metric {
            y.rows_mut(3 * i, 3).copy_from(&(rtb - a.translation));
        } else {
            m.view_mut((3 * i, 3), (3, 1)).copy_from(&(-rtb));
            y.rows_mut(3 * i, 3).copy_from(&(-a.translation));
        }
    }
    let sol = m.svd(true, true).solve(&y, 1e-12).map_err(|_| BaselineError::Degenerate("translation"))?;
    let mut x = SE3::new(SO3::from_matrix(&rx), Vector3::new(sol[0], sol[1], sol[2]));
    let mut lambda = if metric { 1.0 } else { sol[3] };
    if !(lambda.is_finite() && lambda > 0.0) {
        return Err(BaselineError::Degenerate("no positive scale"));
    }
    // Step 5: soft-L1 Levenberg–Marquardt.
    let (sr, st) = (0.2f64.to_radians(), 0.01);
    let residual = |x: &SE3, l: f64, (a, b): &(SE3, SE3)| {
        let rot = a.rotation.compose(&x.rotation).inverse().compose(&x.rotation.compose(&b.rotation)).log() / sr;
        let tr =
            (a.rotation.act(&x.translation) + a.translation - x.rotation.act(&b.translation) * l - x.translation) / st;
        Vector6::new(rot.x, rot.y, rot.z, tr.x, tr.y, tr.z)
    };
    let cost = |x: &SE3, l: f64| {
        pairs.iter().map(|p| 2.0 * ((1.0 + residual(x, l, p).norm_squared()).sqrt() - 1.0)).sum::<f64>()
    };
    let np = if metric { 6 } else { 7 };
    let moved = |x: &SE3, l: f64, d: &DVector<f64>| {
        (x.compose(&SE3::exp(&Vector6::from_fn(|i, _| d[i]))), if np == 7 { l + d[6] } else { l })
    };
    let mut mu = 1e-4;
    let mut c0 = cost(&x, lambda);
    for _ in 0..50 {
        let mut hm = DMatrix::<f64>::zeros(np, np);
        let mut g = DVector::<f64>::zeros(np);
        for p in &pairs {
            let r = residual(&x, lambda, p);
            let w = 1.0 / (1.0 + r.norm_squared()).sqrt();
            let mut j = DMatrix::<f64>::zeros(6, np);
            for c in 0..np {
                let mut e = DVector::zeros(np);
                e[c] = 1e-6;
                let (xp, lp) = moved(&x, lambda, &e);
                let (xm, lm) = moved(&x, lambda, &(-e));
                j.set_column(c, &((residual(&xp, lp, p) - residual(&xm, lm, p)) / 2e-6));
            }
            hm += j.transpose() * &j * w;
            g += j.transpose() * r * w;
        }
        let mut step_taken = false;
        while mu < 1e8 {
            let damped = &hm + DMatrix::from_diagonal(&hm.diagonal()) * mu;
            let Some(d) = damped.cholesky().map(|c| c.solve(&(-&g))) else { break };
            let (xn, ln) = moved(&x, lambda, &d);
            let c1 = cost(&xn, ln);
            if c1 < c0 {
                let small = d.norm() < 1e-10;
                (x, lambda, c0, mu) = (xn, ln, c1, (mu * 0.3).max(1e-10));
                step_taken = !small;
                break;
            }
            mu *= 10.0;
        }
        if !step_taken {
            break;
        }
    }
    if !(lambda.is_finite() && lambda > 0.0) {
        return Err(BaselineError::Degenerate("no positive scale"));
    }
    Ok(BaselineResult { extrinsic: x, scale: 1.0 / lambda, time_offset_s: delta, pairs: pairs.len() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::generator::generate;
    use crate::study::grid::{Cell, ExtrinsicSpec, Family, MotionKind, NoiseSpec};

    #[test]
    fn baseline_recovers_the_extrinsic_on_a_low_noise_cell() {
        let noise = |f| NoiseSpec {
            family: f,
            rotation_deg: 0.01,
            translation_mm: 1.0,
            step_percent: 0.0,
            drift_deg_per_m: 0.0,
        };
        let cell = Cell {
            name: "low-noise".into(),
            held_out: false,
            motion: MotionKind::Handheld,
            duration_s: 40.0,
            seed: 5,
            lidar_rate_hz: 20.0,
            camera_rate_hz: 20.0,
            camera_stamp_jitter_ms: 0.0,
            camera_metric: false,
            scale: 1.7,
            scale_drift: 0.0,
            time_offset_s: 0.03,
            extrinsic: ExtrinsicSpec { lever_arm_m: 0.3, rotation_deg: 30.0 },
            lidar_noise: noise(Family::White),
            camera_noise: noise(Family::White),
            failures: Vec::new(),
        };
        let g = generate(&cell, 1, true);
        let r = calibrate(&g.lidar, &g.camera, false).unwrap();
        let e = g.truth.extrinsic.between(&r.extrinsic).log();
        assert!(
            e.fixed_rows::<3>(0).norm().to_degrees() < 0.05,
            "rotation error {}°",
            e.fixed_rows::<3>(0).norm().to_degrees()
        );
        assert!(e.fixed_rows::<3>(3).norm() < 0.005, "translation error {} m", e.fixed_rows::<3>(3).norm());
        assert!((r.scale / 1.7 - 1.0).abs() < 0.005, "scale {}", r.scale);
        assert!((r.time_offset_s - 0.03).abs() < 0.002, "δ {}", r.time_offset_s);
    }
}
