//! The study's metrics: RMS error, bias, NEES with its χ² interval, the Cramér–Rao bound from a
//! sparse Fisher information, and the efficiency.
//!
//! # Error
//!
//! `e = Log(X_true⁻¹ X_est) = [ω; v]` (rad, m): the right perturbation of the true extrinsic that
//! gives the estimate, in the camera frame, the tangent of `PipelineResult::covariance`.
//! `‖ω‖` is the rotation error; `‖v‖` equals `‖t_est − t_true‖` to first order.
//!
//! # RMS and bias
//!
//! Over `N` runs: `RMS_rot = √(Σ‖ω_i‖² / N)`, `RMS_trans = √(Σ‖v_i‖² / N)`; the bias is the norm
//! of the mean error, `‖Σ ω_i / N‖` and `‖Σ v_i / N‖`.
//!
//! # NEES
//!
//! `ε_i = e_iᵀ Σ_i⁺ e_i` with the reported covariance `Σ_i`. Directions the estimator reports
//! as weak (held) are excluded: with `U` an orthonormal basis of them (block-pure 6-vectors) and
//! `P = I − U Uᵀ`, `ε_i = (P e)ᵀ (P Σ P)⁺ (P e)`, the pseudo-inverse over the `d_i = 6 − #weak`
//! largest eigenvalues. For a consistent estimator `ε_i ~ χ²(d_i)`, so `Σ ε_i ~ χ²(D)` with
//! `D = Σ d_i`; the mean NEES `ε̄ = Σ ε_i / N` then lies in
//! `[χ²_{0.025}(D), χ²_{0.975}(D)] / N` with probability 0.95 ([`nees_interval`]), and the
//! estimator is called consistent when it does (the interval's centre is `D / N`, the mean dof).
//! The χ² quantile is Wilson–Hilferty's, `χ²_p(k) ≈ k (1 − 2/(9k) + z_p √(2/(9k)))³`
//! (relative error < 0.05 % for `k ≥ 30`, 0.75 % in the lower tail at `k = 10`; a study's `D` is
//! `N · dof ≥ 30` from 5 runs on), with `z_p` the standard normal quantile (Acklam's
//! rational approximation, relative error < 1.2·10⁻⁹).
//!
//! # Cramér–Rao bound
//!
//! For measurements `y` with independent Gaussian noise terms, written as whitened residuals
//! `r(θ; y)` (zero-mean, unit covariance at the truth), the Fisher information is
//! `F = E[Jᵀ J]`, `J = ∂r/∂θ`; to first order in the noise it is `Jᵀ J` at the noise-free
//! measurements (exact for a linear-Gaussian model). [`FisherProblem`] collects `J` block by
//! block (each noise term's residual by central differences in the parameters it depends on) for
//! two kinds of parameters: *global* ones (the extrinsic first, then nuisance: scales, time
//! offset, maps) and *banded* ones (one trajectory's poses and sample times, ordered in time so
//! that every residual touches a short window of them). `F = [[F_gg, F_gb], [F_bg, F_bb]]` with
//! `F_bb` banded; the banded parameters are eliminated by the Schur complement
//! `S = F_gg − F_gb F_bb⁻¹ F_bg` (banded Cholesky `F_bb = L Lᵀ`, `S = F_gg − YᵀY`, `L Y = F_bg`),
//! then the nuisance globals: `F_X = S_XX − S_Xn S_nn⁺ S_nX`, and `CRB = F_X⁻¹`, the bound on the
//! covariance of any unbiased estimator of `X` (rad², m²). Directions `F_X` does not determine
//! (eigenvalue below 10⁻⁹ of the largest after scaling `F_X` to unit diagonal) are reported as
//! unobservable and left out (pseudo-inverse).
//!
//! # Efficiency
//!
//! `η_rot = RMS_rot / √tr(CRB_ωω)`, `η_trans = RMS_trans / √tr(CRB_vv)`: 1 for an efficient
//! unbiased estimator, larger for a worse one. Unobservable directions of the bound are
//! projected out of the errors first. The bound holds for unbiased estimators of the model's
//! parameters: an estimator that holds a weak direction at a value (a prior) is biased there and
//! may come out below 1 along it, and with `N` runs the RMS itself scatters by about
//! `1/√(2 N · 3)` (13 % for 10 runs).

use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, SymmetricEigen, Vector3, Vector6};
use serde::Serialize;

/// Why a Fisher information could not be reduced to a bound.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FisherError {
    /// The banded block is not positive definite: some banded parameter has no information.
    #[error("the Fisher information of the banded parameters is not positive definite at parameter {index}")]
    NotPositiveDefinite {
        /// Index of the banded parameter where the factorization failed.
        index: usize,
    },
    /// A residual block's sizes disagree with its parameter list.
    #[error("residual block {block}: {message}")]
    Block {
        /// Index of the block.
        block: usize,
        /// What is wrong.
        message: String,
    },
}

/// A parameter of a [`FisherProblem`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Param {
    /// Global parameter `i` (the parameters of interest come first).
    Global(usize),
    /// Banded parameter `i`.
    Banded(usize),
}

/// The Fisher information `JᵀJ` of whitened residual blocks over global and banded parameters
/// (module documentation).
#[derive(Clone, Debug)]
pub struct FisherProblem {
    globals: usize,
    banded: usize,
    blocks: Vec<(Vec<Param>, DMatrix<f64>)>,
}

impl FisherProblem {
    /// An empty problem with `globals` global and `banded` banded parameters.
    pub fn new(globals: usize, banded: usize) -> Self {
        Self { globals, banded, blocks: Vec::new() }
    }

    /// Adds the Jacobian `jac` (rows: whitened residuals, columns: `params` in order).
    pub fn add(&mut self, params: Vec<Param>, jac: DMatrix<f64>) -> Result<(), FisherError> {
        let block = self.blocks.len();
        if jac.ncols() != params.len() {
            return Err(FisherError::Block {
                block,
                message: format!("{} columns for {} parameters", jac.ncols(), params.len()),
            });
        }
        for p in &params {
            let ok = match *p {
                Param::Global(i) => i < self.globals,
                Param::Banded(i) => i < self.banded,
            };
            if !ok {
                return Err(FisherError::Block { block, message: format!("parameter {p:?} out of range") });
            }
        }
        self.blocks.push((params, jac));
        Ok(())
    }

    /// Adds the block of residual `f` by central differences: `f(None)` is the residual at the
    /// linearization point, `f(Some((p, h)))` with parameter `p` moved by `h`; `steps` are the
    /// differencing steps of `params`.
    pub fn add_numeric(
        &mut self,
        params: Vec<Param>,
        steps: &[f64],
        f: impl Fn(Option<(Param, f64)>) -> DVector<f64>,
    ) -> Result<(), FisherError> {
        let m = f(None).len();
        let mut jac = DMatrix::zeros(m, params.len());
        for (c, (&p, &h)) in params.iter().zip(steps).enumerate() {
            let d = (f(Some((p, h))) - f(Some((p, -h)))) / (2.0 * h);
            jac.set_column(c, &d);
        }
        self.add(params, jac)
    }

    /// The information of the global parameters with the banded ones eliminated (Schur
    /// complement), `globals × globals`.
    pub fn global_information(&self) -> Result<DMatrix<f64>, FisherError> {
        let (ng, nb) = (self.globals, self.banded);
        let mut bw = 0usize;
        for (params, _) in &self.blocks {
            let b: Vec<usize> =
                params.iter().filter_map(|p| if let Param::Banded(i) = p { Some(*i) } else { None }).collect();
            if let (Some(lo), Some(hi)) = (b.iter().min(), b.iter().max()) {
                bw = bw.max(hi - lo);
            }
        }
        // Lower band: band[i * (bw + 1) + d] = F_bb[i][i − d].
        let w = bw + 1;
        let mut band = vec![0.0; nb * w];
        let mut fgb = DMatrix::<f64>::zeros(nb, ng);
        let mut fgg = DMatrix::<f64>::zeros(ng, ng);
        for (params, jac) in &self.blocks {
            let h = jac.transpose() * jac;
            for (a, pa) in params.iter().enumerate() {
                for (b, pb) in params.iter().enumerate() {
                    match (*pa, *pb) {
                        (Param::Global(i), Param::Global(j)) => fgg[(i, j)] += h[(a, b)],
                        (Param::Banded(i), Param::Global(j)) => fgb[(i, j)] += h[(a, b)],
                        (Param::Banded(i), Param::Banded(j)) if j <= i => band[i * w + (i - j)] += h[(a, b)],
                        _ => {}
                    }
                }
            }
        }
        // Banded Cholesky in place: band holds L.
        for j in 0..nb {
            let k0 = j.saturating_sub(bw);
            let mut d = band[j * w];
            for k in k0..j {
                let l = band[j * w + (j - k)];
                d -= l * l;
            }
            if !(d > 0.0 && d.is_finite()) {
                return Err(FisherError::NotPositiveDefinite { index: j });
            }
            let djj = d.sqrt();
            band[j * w] = djj;
            for i in (j + 1)..(j + w).min(nb) {
                let mut s = band[i * w + (i - j)];
                for k in i.saturating_sub(bw)..j {
                    s -= band[i * w + (i - k)] * band[j * w + (j - k)];
                }
                band[i * w + (i - j)] = s / djj;
            }
        }
        // L Y = F_bg, column by column.
        let mut y = fgb;
        for c in 0..ng {
            for i in 0..nb {
                let mut s = y[(i, c)];
                for k in i.saturating_sub(bw)..i {
                    s -= band[i * w + (i - k)] * y[(k, c)];
                }
                y[(i, c)] = s / band[i * w];
            }
        }
        Ok(fgg - y.transpose() * y)
    }
}

/// The Cramér–Rao bound of the first 6 global parameters (the extrinsic, `[ω; v]`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CramerRao {
    /// The bound on the covariance of `X` (rad², m²), pseudo-inverse over observable directions.
    pub covariance: Matrix6<f64>,
    /// Unit vectors (`[ω; v]`) the information does not determine.
    pub unobservable: Vec<Vector6<f64>>,
    /// `√tr(CRB_ωω)`, degrees.
    pub rotation_deg: f64,
    /// `√tr(CRB_vv)`, millimetres.
    pub translation_mm: f64,
}

/// Symmetric pseudo-inverse with relative eigenvalue threshold `tol`, after scaling to unit
/// diagonal; also returns the null vectors (in the original coordinates, unit norm).
fn pseudo_inverse(m: &DMatrix<f64>, tol: f64) -> (DMatrix<f64>, Vec<DVector<f64>>) {
    let n = m.nrows();
    let d = DVector::from_fn(n, |i, _| if m[(i, i)] > 0.0 { 1.0 / m[(i, i)].sqrt() } else { 1.0 });
    let dm = DMatrix::from_diagonal(&d);
    let scaled = &dm * m * &dm;
    let scaled = (&scaled + scaled.transpose()) * 0.5;
    let eig = SymmetricEigen::new(scaled);
    let max = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let mut inv = DMatrix::zeros(n, n);
    let mut null = Vec::new();
    for k in 0..n {
        let v = eig.eigenvectors.column(k);
        let l = eig.eigenvalues[k];
        if l > tol * max && max > 0.0 {
            inv += v * v.transpose() / l;
        } else {
            // F (D v) = D⁻¹ (scaled v) = 0: the null vector is D v.
            let u = &dm * v;
            null.push(u.normalize());
        }
    }
    (&dm * inv * &dm, null)
}

/// The bound on the first 6 global parameters from the global information `s` (banded ones
/// already eliminated, [`FisherProblem::global_information`]): the nuisance globals are
/// eliminated by the Schur complement, then the 6×6 information is inverted.
pub fn cramer_rao(s: &DMatrix<f64>) -> CramerRao {
    let n = s.nrows();
    let sxx = s.view((0, 0), (6, 6)).into_owned();
    let fx = if n > 6 {
        let sxn = s.view((0, 6), (6, n - 6)).into_owned();
        let snn = s.view((6, 6), (n - 6, n - 6)).into_owned();
        let (snn_inv, _) = pseudo_inverse(&snn, 1e-12);
        sxx - &sxn * snn_inv * sxn.transpose()
    } else {
        sxx
    };
    let (inv, null) = pseudo_inverse(&fx, 1e-9);
    let covariance = Matrix6::from_fn(|i, j| inv[(i, j)]);
    let unobservable: Vec<Vector6<f64>> = null.iter().map(|v| Vector6::from_fn(|i, _| v[i])).collect();
    CramerRao {
        rotation_deg: (covariance[(0, 0)] + covariance[(1, 1)] + covariance[(2, 2)]).max(0.0).sqrt().to_degrees(),
        translation_mm: 1e3 * (covariance[(3, 3)] + covariance[(4, 4)] + covariance[(5, 5)]).max(0.0).sqrt(),
        covariance,
        unobservable,
    }
}

/// The standard normal quantile `Φ⁻¹(p)`, `0 < p < 1` (Acklam's rational approximation).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383_577_518_672_69e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] =
        [-5.447609879822406e1, 1.615858368580409e2, -1.556989798598866e2, 6.680131188771972e1, -1.328068155288572e1];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [7.784695709041462e-3, 3.224671290700398e-1, 2.445134137142996, 3.754408661907416];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p <= 0.0 {
        f64::NEG_INFINITY
    } else if p >= 1.0 {
        f64::INFINITY
    } else if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// The `p` quantile of χ²(`k`) by the Wilson–Hilferty approximation.
pub fn chi2_quantile(p: f64, k: f64) -> f64 {
    if k <= 0.0 {
        return 0.0;
    }
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + normal_quantile(p) * a.sqrt()).max(0.0).powi(3)
}

/// The 95 % interval of the mean of `n` NEES values whose dof sum to `total_dof`:
/// `[χ²_{0.025}(D), χ²_{0.975}(D)] / n`.
pub fn nees_interval(total_dof: f64, n: usize) -> (f64, f64) {
    let n = n.max(1) as f64;
    (chi2_quantile(0.025, total_dof) / n, chi2_quantile(0.975, total_dof) / n)
}

/// The NEES of error `e` against covariance `cov`, excluding the directions `weak` (unit
/// `[ω; v]` vectors, block-pure): `(ε, dof)` (module documentation). `None` when the covariance
/// is not finite.
pub fn nees(e: &Vector6<f64>, cov: &Matrix6<f64>, weak: &[Vector6<f64>]) -> Option<(f64, usize)> {
    if !cov.iter().all(|v| v.is_finite()) || !e.iter().all(|v| v.is_finite()) {
        return None;
    }
    let mut basis: Vec<Vector6<f64>> = Vec::new();
    for w in weak {
        let mut u = *w;
        for b in &basis {
            u -= b * b.dot(&u);
        }
        if u.norm() > 1e-6 {
            basis.push(u.normalize());
        }
    }
    let mut p = Matrix6::identity();
    for b in &basis {
        p -= b * b.transpose();
    }
    let dof = 6 - basis.len();
    let pe = p * e;
    let pc = p * cov * p;
    let eig = SymmetricEigen::new((pc + pc.transpose()) * 0.5);
    let mut order: Vec<usize> = (0..6).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let mut value = 0.0;
    for &k in order.iter().take(dof) {
        let l = eig.eigenvalues[k];
        if l <= 0.0 {
            return None;
        }
        let c = eig.eigenvectors.column(k).dot(&pe);
        value += c * c / l;
    }
    Some((value, dof))
}

/// RMS and bias of a set of errors `[ω; v]`, projected onto the complement of `unobservable`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ErrorStats {
    /// RMS rotation error, degrees.
    pub rms_rotation_deg: f64,
    /// RMS translation error, millimetres.
    pub rms_translation_mm: f64,
    /// Norm of the mean rotation error, degrees.
    pub bias_rotation_deg: f64,
    /// Norm of the mean translation error, millimetres.
    pub bias_translation_mm: f64,
}

/// Orthogonal projector of each 3-block onto the complement of the block parts of `null`.
fn block_projectors(null: &[Vector6<f64>]) -> (Matrix3<f64>, Matrix3<f64>) {
    let proj = |parts: Vec<Vector3<f64>>| {
        let mut basis: Vec<Vector3<f64>> = Vec::new();
        for mut u in parts {
            for b in &basis {
                u -= b * b.dot(&u);
            }
            if u.norm() > 0.1 {
                basis.push(u.normalize());
            }
        }
        let mut p = Matrix3::identity();
        for b in &basis {
            p -= b * b.transpose();
        }
        p
    };
    (
        proj(null.iter().map(|n| n.fixed_rows::<3>(0).into_owned()).collect()),
        proj(null.iter().map(|n| n.fixed_rows::<3>(3).into_owned()).collect()),
    )
}

/// RMS and bias of `errors` with the directions `unobservable` projected out.
pub fn error_stats(errors: &[Vector6<f64>], unobservable: &[Vector6<f64>]) -> ErrorStats {
    let (pr, pt) = block_projectors(unobservable);
    let n = errors.len().max(1) as f64;
    let (mut sr, mut st) = (0.0, 0.0);
    let (mut mr, mut mt) = (Vector3::zeros(), Vector3::zeros());
    for e in errors {
        let r = pr * e.fixed_rows::<3>(0);
        let t = pt * e.fixed_rows::<3>(3);
        sr += r.norm_squared();
        st += t.norm_squared();
        mr += r;
        mt += t;
    }
    ErrorStats {
        rms_rotation_deg: (sr / n).sqrt().to_degrees(),
        rms_translation_mm: 1e3 * (st / n).sqrt(),
        bias_rotation_deg: (mr / n).norm().to_degrees(),
        bias_translation_mm: 1e3 * (mt / n).norm(),
    }
}

/// The efficiencies `(rotation, translation)`: RMS over the bound's `√trace` (module
/// documentation); `None` where the bound is zero.
pub fn efficiency(stats: &ErrorStats, crb: &CramerRao) -> (Option<f64>, Option<f64>) {
    let ratio = |a: f64, b: f64| if b > 0.0 && b.is_finite() { Some(a / b) } else { None };
    (ratio(stats.rms_rotation_deg, crb.rotation_deg), ratio(stats.rms_translation_mm, crb.translation_mm))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluation::synthetic::gauss;
    use rand::{rngs::StdRng, SeedableRng};

    #[test]
    fn chi2_quantiles_match_table_values() {
        // Table values (e.g. NIST/SEMATECH e-Handbook, upper critical values of χ²).
        let table = [
            (0.975, 10.0, 20.483),
            (0.025, 10.0, 3.247),
            (0.95, 30.0, 43.773),
            (0.05, 30.0, 18.493),
            (0.975, 60.0, 83.298),
            (0.025, 60.0, 40.482),
            (0.975, 100.0, 129.561),
            (0.025, 100.0, 74.222),
        ];
        for (p, k, want) in table {
            let got = chi2_quantile(p, k);
            // Wilson–Hilferty: < 0.05 % off from k = 30 on, 0.75 % in the lower tail at k = 10.
            let tol = if k >= 30.0 { 5e-4 } else { 1e-2 };
            assert!((got - want).abs() / want < tol, "χ²_{p}({k}) = {got}, table {want}");
        }
        assert!((normal_quantile(0.975) - 1.959964).abs() < 1e-6);
        assert!((normal_quantile(0.001) + 3.090232).abs() < 1e-6);
        let (lo, hi) = nees_interval(60.0, 10);
        assert!((lo - 4.0482).abs() < 0.02 && (hi - 8.3298).abs() < 0.02);
    }

    /// A random symmetric positive-definite 6×6 matrix with σ from 1e-3 to 1e-1.
    fn random_covariance(rng: &mut StdRng) -> Matrix6<f64> {
        let a = Matrix6::from_fn(|_, _| gauss(rng));
        let q = a.qr().q();
        let d = Matrix6::from_diagonal(&Vector6::from_fn(|i, _| (1e-3 * 10f64.powf(i as f64 / 2.5)).powi(2)));
        q * d * q.transpose()
    }

    #[test]
    fn nees_of_a_correctly_specified_gaussian_estimator_is_the_dof() {
        let mut rng = StdRng::seed_from_u64(7);
        let cov = random_covariance(&mut rng);
        let l = cov.cholesky().unwrap().l();
        let weak = [Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 1.0)];
        let n = 4000;
        let (mut sum6, mut sum5, mut dof5) = (0.0, 0.0, 0);
        for _ in 0..n {
            let e = l * Vector6::from_fn(|_, _| gauss(&mut rng));
            sum6 += nees(&e, &cov, &[]).unwrap().0;
            let (v, d) = nees(&e, &cov, &weak).unwrap();
            sum5 += v;
            dof5 += d;
        }
        let (lo, hi) = nees_interval(6.0 * n as f64, n);
        let m6 = sum6 / n as f64;
        assert!(m6 > lo && m6 < hi, "mean NEES {m6} outside [{lo}, {hi}]");
        assert!((m6 - 6.0).abs() < 0.25);
        assert_eq!(dof5, 5 * n);
        // Excluding a direction: P e ~ N(0, P Σ P), so its NEES is χ²(5).
        let (lo, hi) = nees_interval(dof5 as f64, n);
        let m5 = sum5 / n as f64;
        assert!(m5 > lo && m5 < hi && (m5 - 5.0).abs() < 0.25, "mean NEES {m5} outside [{lo}, {hi}]");
    }

    /// A linear-Gaussian toy: `y = A θ + noise`, θ = (x₀, x₁, n₀) global (x of interest, n
    /// nuisance) and a chain of banded states `b_k` with a random walk between them; the bound
    /// from [`FisherProblem`] must equal the closed-form `(Aᵀ W A)⁻¹` block.
    fn toy() -> (FisherProblem, DMatrix<f64>, usize) {
        let nb = 40;
        let ng = 8; // 6 of interest + 2 nuisance
        let np = ng + nb;
        let mut rows: Vec<(Vec<Param>, Vec<f64>, f64)> = Vec::new();
        let mut rng = StdRng::seed_from_u64(3);
        for k in 0..nb {
            // Measurement of b_k + a combination of the globals.
            let mut params: Vec<Param> = (0..ng).map(Param::Global).collect();
            params.push(Param::Banded(k));
            let coeffs: Vec<f64> = (0..=ng).map(|_| gauss(&mut rng)).collect();
            rows.push((params, coeffs, 0.1 + 0.01 * k as f64));
            if k + 1 < nb {
                rows.push((vec![Param::Banded(k), Param::Banded(k + 1)], vec![-1.0, 1.0], 0.05));
            }
            if k < 10 {
                rows.push((vec![Param::Global(k % ng)], vec![1.0], 0.3));
            }
        }
        let mut problem = FisherProblem::new(ng, nb);
        let mut a = DMatrix::zeros(rows.len(), np);
        let col = |p: &Param| match *p {
            Param::Global(i) => i,
            Param::Banded(i) => ng + i,
        };
        for (r, (params, coeffs, sigma)) in rows.iter().enumerate() {
            for (p, c) in params.iter().zip(coeffs) {
                a[(r, col(p))] += c / sigma;
            }
            // The residual as a function: whitened (Σ cᵢ θᵢ − y)/σ, linearized numerically.
            let steps = vec![1e-3; params.len()];
            let params2 = params.clone();
            problem
                .add_numeric(params.clone(), &steps, |p| {
                    let v: f64 = params2
                        .iter()
                        .zip(coeffs)
                        .map(|(q, c)| if p.is_some_and(|(pp, _)| pp == *q) { c * p.unwrap().1 } else { 0.0 })
                        .sum();
                    DVector::from_element(1, v / sigma)
                })
                .unwrap();
        }
        (problem, a, ng)
    }

    #[test]
    fn cramer_rao_bound_on_a_linear_gaussian_model_matches_the_inverse_fisher_information() {
        let (problem, a, _ng) = toy();
        let crb = cramer_rao(&problem.global_information().unwrap());
        let full = (a.transpose() * &a).try_inverse().unwrap();
        for i in 0..6 {
            for j in 0..6 {
                let want = full[(i, j)];
                assert!(
                    (crb.covariance[(i, j)] - want).abs() < 1e-8 * full[(i, i)].max(full[(j, j)]),
                    "CRB[{i},{j}] = {}, closed form {want}",
                    crb.covariance[(i, j)]
                );
            }
        }
        assert!(crb.unobservable.is_empty());
    }

    #[test]
    fn efficiency_of_the_least_squares_estimator_on_the_linear_model_is_one() {
        let (problem, a, _) = toy();
        let crb = cramer_rao(&problem.global_information().unwrap());
        // The least-squares estimate of a whitened linear model is efficient: error (AᵀA)⁻¹Aᵀ n.
        let pinv = (a.transpose() * &a).try_inverse().unwrap() * a.transpose();
        let mut rng = StdRng::seed_from_u64(11);
        let errors: Vec<Vector6<f64>> = (0..3000)
            .map(|_| {
                let n = DVector::from_fn(a.nrows(), |_, _| gauss(&mut rng));
                let e = &pinv * n;
                Vector6::from_fn(|i, _| e[i])
            })
            .collect();
        let stats = error_stats(&errors, &[]);
        let (er, et) = efficiency(&stats, &crb);
        let (er, et) = (er.unwrap(), et.unwrap());
        assert!((er - 1.0).abs() < 0.05 && (et - 1.0).abs() < 0.05, "efficiency {er} / {et}");
    }

    #[test]
    fn unobservable_direction_is_reported_and_left_out() {
        // Information about everything but the sum of translation x and nuisance-free z.
        let mut f = DMatrix::<f64>::identity(6, 6);
        f[(5, 5)] = 0.0;
        let crb = cramer_rao(&f);
        assert_eq!(crb.unobservable.len(), 1);
        assert!((crb.unobservable[0][5].abs() - 1.0).abs() < 1e-9);
        assert!((crb.covariance[(3, 3)] - 1.0).abs() < 1e-9 && crb.covariance[(5, 5)].abs() < 1e-9);
        let errors = [Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 5.0)];
        assert_eq!(error_stats(&errors, &crb.unobservable).rms_translation_mm, 0.0);
    }
}
