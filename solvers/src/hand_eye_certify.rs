//! Globally optimal hand-eye calibration `A X = X B` with one unknown camera scale, by a
//! semidefinite (SDP) relaxation, with a duality-gap certificate (cargo feature `certify`).
//!
//! # Problem
//!
//! Motion pairs `i = 1 … n` ([`MotionPair`]): the LiDAR motion `A_i = (R_Ai, t_Ai)` in metres
//! and the camera motion `B_i = (R_Bi, t_Bi)` in camera units over the same interval. The
//! unknowns are `X = T_lidar_camera = (R, t_X)` (maps camera points into the LiDAR frame,
//! metres) and the scale `s` (camera units per metre). The rig gives `A_i X = X B̃_i` with
//! `B̃_i = (R_Bi, t_Bi / s)`:
//!
//! ```text
//! R_Ai R = R R_Bi                                   (rotation)
//! R_Ai t_X + t_Ai = R t_Bi / s + t_X                (translation, metres)
//! ```
//!
//! Multiplying the translation equation by `s` and writing `t' = s t_X` (camera units) makes it
//! **linear** in the unknowns:
//!
//! ```text
//! e_i = (R_Ai − I) t' + s t_Ai − R t_Bi             (camera units)
//! ```
//!
//! For a metric camera ([`CertifyOptions::estimate_scale`] false) `s = 1` and `t' = t_X`.
//!
//! # Cost
//!
//! ```text
//! f = (1/n) Σ_i [ w_r ‖R_Ai R − R R_Bi‖²_F + (w_t / τ²) ‖e_i‖² ],   τ² = (1/n) Σ_i ‖t_Bi‖²
//! ```
//!
//! `w_r`, `w_t` are [`CertifyOptions::rotation_weight`] and
//! [`CertifyOptions::translation_weight`]. Dividing by `n` and by the mean squared camera
//! translation `τ²` makes both terms dimensionless and of order one per pair whatever the
//! number of pairs, the metric size of the motions and the camera's units, so the SDP data are
//! well conditioned (the cost matrix has eigenvalues of order one) and the tolerances below
//! mean the same on every rig. For small errors the rotation term is `4 (1 − cos θ) ≈ 2 θ²` for
//! a residual rotation angle `θ`, and the translation term is the squared translation residual relative
//! to the typical motion. Note that this is the *algebraic* cost of the equations as written
//! (the translation residual in camera units), not the closed form's metric residual: the two
//! estimators agree on exact data and differ at noise level.
//!
//! # Quadratic form, and the translation eliminated
//!
//! With `u = [vec(R); h]` (`vec` column-major, 9 entries, and the homogenizing `h`, `h² = 1`)
//! and `y = [t'; s]` (`y = t'` for a metric camera, whose `t_Ai` multiplies `h` instead of `s`),
//! every residual is linear: `vec(R_A R − R R_B) = (I ⊗ R_A − R_Bᵀ ⊗ I) vec(R)` and
//! `e_i = G_i u + H_i y` with `G_i = [−(t_Biᵀ ⊗ I), 0 or t_Ai]`, `H_i = [R_Ai − I, t_Ai]` (or
//! `R_Ai − I`). So `f = [u; y]ᵀ Q [u; y]` with `Q ⪰ 0`. The direct lifting would take
//! `x = [vec R; t'; s; h]` (14 unknowns, `Z = x xᵀ`, 14 × 14): the same unknowns. `y` enters no constraint, so it is
//! eliminated exactly: for fixed `u` the minimum over `y` is at `y = −Q_yy⁺ Q_yu u` and equals
//! `uᵀ Q_red u` with the Schur complement `Q_red = Q_uu − Q_uy Q_yy⁺ Q_yu` (10 × 10). The 14 × 14
//! relaxation below and the 10 × 10 one have the same optimal value (any `W ⪰ 0` extends to
//! `Z = M W Mᵀ ⪰ 0`, `M = [I; −Q_yy⁺ Q_yu]`, with equal cost, and `tr(Q Z) ≥ tr(Q_red W)` for
//! every `Z ⪰ 0`), and the smaller one is better conditioned. `Q_yy⁺` is the pseudo-inverse
//! (after equilibration; eigenvalues below `1e-12` of the largest dropped): along a direction
//! the data do not determine (e.g. `t_X` along the axis of planar motion) `y` takes the
//! minimum-norm value, 0 along a coordinate-aligned direction;
//! [`CertifiedHandEye::translation_rank`] says how many directions were determined.
//!
//! # Constraints, relaxation
//!
//! `R ∈ SO(3)` and `h² = 1` are quadratic equalities in `u`, each written `uᵀ A_k u = b_k`:
//!
//! ```text
//! c_jᵀ c_k = δ_jk h²         columns orthonormal (RᵀR = I), 6
//! r_pᵀ r_q = δ_pq h²         rows orthonormal (RRᵀ = I), 5 (the 6th is implied: both traces are ‖R‖²_F)
//! c_a × c_b = h c_c          right-handed, (a, b, c) cyclic, 9
//! h² = 1                     1
//! ```
//!
//! `s` is free in sign in this problem. For planar motion with the scale estimated that
//! matters: `(Rot(axis, π) R, −s)` fits exactly as well as `(R, s)`, the relaxation's solution
//! mixes the two (rank 2, `λ₂/λ₁` of order one) and the result is **not certified** (or, if the
//! rounding lands on the twin, refused as a negative scale). The sign constraint `s h ≥ 0`
//! (`tr(B W) ≥ 0`) does not help: an equal mixture of the twins satisfies it.
//!
//! The redundant row and handedness constraints are what makes the relaxation tight in
//! practice (Briales & Gonzalez-Jimenez 2017; Giamou et al. 2019 for this very problem). With
//! `W = u uᵀ` the problem is `min tr(Q_red W)` s.t. `tr(A_k W) = b_k`, `rank W = 1`; dropping
//! the rank gives the SDP `min tr(Q_red W)` s.t. `tr(A_k W) = b_k`, `W ⪰ 0`, solved by clarabel
//! with its PSD triangle cone (see [`solve_sdp`] for the vectorization).
//!
//! # Rounding
//!
//! The top eigenvector of `W`, signed so that `h > 0`, gives `vec(R)`, projected onto SO(3) by
//! SVD (`R = U diag(1, 1, det(U Vᵀ)) Vᵀ`). A few Gauss-Newton steps on SO(3)
//! (`R ← R Exp(δ)`) polish it to the local minimum of `uᵀ Q_red u` it lies next to (this only
//! lowers the cost; it removes the interior-point solver's rounding, which is far larger than
//! the residual cost of an exact rig). Then `y` is the exact linear least squares for that `R`,
//! `t_X = t'/s`, and `s ≤ 0` is refused ([`CertifyError::NonPositiveScale`]; `s ≤ 1e-6 s_ref`,
//! `s_ref` the ratio of the rms camera and LiDAR translations, counts as zero).
//!
//! # Certificate
//!
//! For any multipliers `λ` let `S(λ) = Q_red + Σ_k λ_k A_k`. Every feasible `u` has `‖u‖² = 4`
//! (`‖vec R‖² = 3`, `h² = 1`), so
//!
//! ```text
//! f(u) = uᵀ S(λ) u − Σ_k λ_k b_k ≥ −bᵀλ + 4 min(0, λ_min(S(λ)))  =: d(λ)
//! ```
//!
//! is a rigorous lower bound on the global minimum for *any* `λ`, whatever the solver's
//! accuracy. Two multiplier vectors are tried and the larger bound is kept: clarabel's dual
//! solution, and that dual corrected by the smallest change making `S(λ) û = 0` at the rounded
//! `û` (the KKT condition; this removes the solver's residual, so an exact fit gets a gap at
//! rounding level). The report gives the lower bound `d*`, the cost `f(û)` of the feasible
//! rounded solution, the absolute gap `f − d*` and the relative gap
//! `(f − d*) / max(f, cost_floor)`, and `λ₂/λ₁` of `W` (rank-1-ness). The solution is
//! **certified** globally optimal (to the gap) when the relative gap is below
//! [`CertifyOptions::gap_tolerance`] and `λ₂/λ₁` below [`CertifyOptions::rank_tolerance`].
//! The floor keeps an exact fit from dividing rounding noise by zero: the cost and the bound
//! are both evaluated on the assembled `Q_red`, whose eigenvalues are of order one, so rounding
//! puts both at ≈ 1e-16 on an exact rig, and the bound carries an allowance for the
//! floating-point error of its own evaluation (≈ 2e-14 here). The default floor `1e-7` is a
//! per-pair rotation residual of about `2e-4` rad (0.013°), far below real sensor noise: below
//! it the absolute gap must be under `gap_tolerance · 1e-7`.
//!
//! # Scope
//!
//! One scale only: pairs from several VO segments (distinct [`MotionPair::segment`]s, each with
//! its own scale) are refused with [`CertifyError::MultipleSegments`] when the scale is
//! estimated. (With per-segment `t'_k = s_k t_X` the constraint `t'_k s_l = t'_l s_k` ties the
//! segments; it is quadratic but stops `y` from being eliminated, and the tightness of that
//! larger relaxation is not established here.) For a metric camera the segments do not matter.
//!
//! BLAS / LAPACK come from the system OpenBLAS (`libopenblas`), linked here.

use crate::hand_eye_closed_form::MotionPair;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::{DMatrix, DVector, Matrix3, SymmetricEigen, Vector3};
use rigcal_engine::{SE3, SO3};

// clarabel's PSD cone calls BLAS / LAPACK through `blas-sys` / `lapack-sys`, which declare the
// Fortran symbols but link nothing: the system OpenBLAS provides them (Debian: libopenblas-dev).
#[link(name = "openblas")]
extern "C" {}

/// Settings of [`certify_hand_eye`].
#[derive(Clone, Debug, PartialEq)]
pub struct CertifyOptions {
    /// Estimate the camera scale `s` (camera units per metre); else the camera is metric, `s = 1`.
    pub estimate_scale: bool,
    /// `w_r`, the weight of the rotation residual `‖R_A R − R R_B‖²_F`.
    pub rotation_weight: f64,
    /// `w_t`, the weight of the translation residual, relative to the mean squared camera
    /// translation (see the module documentation).
    pub translation_weight: f64,
    /// Relative duality gap below which the solution counts as certified.
    pub gap_tolerance: f64,
    /// `λ₂/λ₁` of the SDP solution below which it counts as rank one.
    pub rank_tolerance: f64,
    /// Cost below which the relative gap is measured against this floor instead of the cost.
    pub cost_floor: f64,
}

impl Default for CertifyOptions {
    fn default() -> Self {
        Self {
            estimate_scale: true,
            rotation_weight: 1.0,
            translation_weight: 1.0,
            gap_tolerance: 1e-6,
            rank_tolerance: 1e-4,
            cost_floor: 1e-7,
        }
    }
}

/// The certified estimate and its certificate.
#[derive(Clone, Debug, PartialEq)]
pub struct CertifiedHandEye {
    /// `X = T_lidar_camera`.
    pub extrinsic: SE3,
    /// Camera scale `s` (camera units per metre); exactly 1 for a metric camera.
    pub scale: f64,
    /// `d*`: a rigorous lower bound on the global minimum of the cost.
    pub lower_bound: f64,
    /// The cost `f` of the returned (feasible) solution.
    pub cost: f64,
    /// `f − d*`.
    pub absolute_gap: f64,
    /// `(f − d*) / max(f, cost_floor)`.
    pub relative_gap: f64,
    /// `λ₂/λ₁` of the SDP solution `W` (0 for an exactly rank-one `W`).
    pub eigenvalue_ratio: f64,
    /// The relative gap and the eigenvalue ratio are within their tolerances: the solution is
    /// globally optimal (up to the gap).
    pub certified: bool,
    /// Interior-point iterations of the SDP solver.
    pub solver_iterations: u32,
    /// The optimal value of the SDP as the solver reports it (primal objective).
    pub sdp_objective: f64,
    /// How many of the translation / scale unknowns (`t'`, and `s` when estimated) the data
    /// determine; fewer than 3 (4 with the scale) means some took the minimum-norm value (see
    /// the module documentation).
    pub translation_rank: usize,
}

/// Why no certified estimate exists.
#[derive(Clone, Debug, thiserror::Error, PartialEq)]
pub enum CertifyError {
    /// Not enough motion pairs.
    #[error("the certified hand-eye needs at least {needed} motion pairs, got {got}")]
    TooFewPairs {
        /// Needed.
        needed: usize,
        /// Given.
        got: usize,
    },
    /// A pose is not finite.
    #[error("motion pair {0} is not finite")]
    NonFinite(usize),
    /// An option is out of range.
    #[error("invalid option: {0}")]
    InvalidOptions(&'static str),
    /// The pairs belong to several VO segments, each with its own scale.
    #[error(
        "the motion pairs span {count} VO segments with a scale each; the SDP certificate covers \
         one scale only (certify one segment's pairs, or use hand_eye_closed_form)"
    )]
    MultipleSegments {
        /// Number of distinct segments.
        count: usize,
    },
    /// The SDP solver did not solve the relaxation.
    #[error("the SDP solver failed: {status}")]
    Solver {
        /// clarabel's status (or the setup error).
        status: String,
    },
    /// The recovered scale is not positive: at most `1e-6` of the ratio of the rms camera and
    /// LiDAR translations (zero to rounding), or not finite.
    #[error(
        "the estimated camera scale {0} is not positive (the data fit no positive scale, or carry no translation)"
    )]
    NonPositiveScale(f64),
    /// A numerical failure (overflowing data, a failed decomposition).
    #[error("numerical failure: {0}")]
    Numerical(&'static str),
}

/// A solution of [`solve_sdp`].
#[derive(Clone, Debug, PartialEq)]
pub struct SdpSolution {
    /// The primal solution `X ⪰ 0` (n × n, symmetric).
    pub primal: DMatrix<f64>,
    /// The multipliers `λ_k` of the equality constraints, such that
    /// `C + Σ_k λ_k A_k − Σ_j μ_j B_j ⪰ 0` (dual feasibility) and the dual objective is
    /// `−Σ_k λ_k b_k + Σ_j μ_j c_j`.
    pub multipliers: Vec<f64>,
    /// The multipliers `μ_j ≥ 0` of the inequality constraints.
    pub inequality_multipliers: Vec<f64>,
    /// `tr(C X)` as the solver reports it.
    pub primal_objective: f64,
    /// `−bᵀλ` as the solver reports it.
    pub dual_objective: f64,
    /// Interior-point iterations.
    pub iterations: u32,
}

/// `x`-index of the upper-triangle entry `(i, j)`, `i ≤ j`, in clarabel's column-major packing.
fn triangle_index(i: usize, j: usize) -> usize {
    j * (j + 1) / 2 + i
}

/// Solves the small dense SDP `min tr(C X)` s.t. `tr(A_k X) = b_k` (`equalities`),
/// `tr(B_j X) ≥ c_j` (`inequalities`), `X ⪰ 0` (all n × n; only the symmetric part of each
/// matrix counts) with clarabel.
///
/// The variable is the vector `x` of the upper-triangle entries `X_ij`, `i ≤ j`, packed column
/// by column (`(0,0), (0,1), (1,1), (0,2), …`). clarabel's PSD triangle cone holds the *scaled*
/// vector `svec(X)` with off-diagonal entries times `√2` (so that `svec(X)·svec(Y) = tr(X Y)`);
/// the cone rows are `s = D x`, `D = diag(1 or √2)`, i.e. `A = −D`, `b = 0`. A linear function
/// `tr(M X)` of `x` has coefficient `M_ii` on a diagonal entry and `M_ij + M_ji` on an
/// off-diagonal one. The cones are, in order, the zero cone of the equalities
/// (`tr(A_k X) + s = b_k`), the nonnegative cone of the inequalities (`−tr(B_j X) + s = −c_j`)
/// and the PSD triangle. clarabel's stationarity `q + A_eqᵀ z_eq − A_inᵀ z_in − D z_psd = 0`
/// reads `C + Σ_k z_k A_k − Σ_j z_j B_j = smat(z_psd) ⪰ 0`, so the multipliers are clarabel's
/// `z` of the equality and inequality rows.
pub fn solve_sdp(
    c: &DMatrix<f64>,
    equalities: &[(DMatrix<f64>, f64)],
    inequalities: &[(DMatrix<f64>, f64)],
) -> Result<SdpSolution, CertifyError> {
    let n = c.nrows();
    let constraints: Vec<&(DMatrix<f64>, f64)> = equalities.iter().chain(inequalities).collect();
    if n == 0 || c.ncols() != n || constraints.iter().any(|(a, _)| a.nrows() != n || a.ncols() != n) {
        return Err(CertifyError::InvalidOptions("SDP matrices must be square and of one size"));
    }
    if c.iter().chain(constraints.iter().flat_map(|(a, _)| a.iter())).any(|v| !v.is_finite())
        || constraints.iter().any(|(_, b)| !b.is_finite())
    {
        return Err(CertifyError::Numerical("non-finite SDP data"));
    }
    let nvar = n * (n + 1) / 2;
    let m = equalities.len();
    let p = inequalities.len();
    let linear = |mat: &DMatrix<f64>| -> Vec<f64> {
        let mut out = vec![0.0; nvar];
        for j in 0..n {
            for i in 0..=j {
                out[triangle_index(i, j)] = if i == j { mat[(i, i)] } else { mat[(i, j)] + mat[(j, i)] };
            }
        }
        out
    };
    let q = linear(c);
    let (mut rows, mut cols, mut vals) = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::with_capacity(m + nvar);
    for (k, (a, bk)) in constraints.iter().enumerate() {
        let sign = if k < m { 1.0 } else { -1.0 };
        for (idx, v) in linear(a).into_iter().enumerate() {
            if v != 0.0 {
                rows.push(k);
                cols.push(idx);
                vals.push(sign * v);
            }
        }
        b.push(sign * bk);
    }
    for j in 0..n {
        for i in 0..=j {
            let idx = triangle_index(i, j);
            rows.push(m + p + idx);
            cols.push(idx);
            vals.push(if i == j { -1.0 } else { -std::f64::consts::SQRT_2 });
            b.push(0.0);
        }
    }
    let a_mat = CscMatrix::new_from_triplets(m + p + nvar, nvar, rows, cols, vals);
    let p_mat = CscMatrix::zeros((nvar, nvar));
    let mut cones = Vec::new();
    if m > 0 {
        cones.push(SupportedConeT::ZeroConeT(m));
    }
    if p > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(p));
    }
    cones.push(SupportedConeT::PSDTriangleConeT(n));
    let settings = DefaultSettings {
        verbose: false,
        max_iter: 200,
        tol_gap_abs: 1e-11,
        tol_gap_rel: 1e-11,
        tol_feas: 1e-11,
        tol_ktratio: 1e-8,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&p_mat, &q, &a_mat, &b, &cones, settings)
        .map_err(|e| CertifyError::Solver { status: format!("setup: {e}") })?;
    solver.solve();
    let sol = &solver.solution;
    if !matches!(sol.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return Err(CertifyError::Solver { status: format!("{:?}", sol.status) });
    }
    if sol.x.iter().chain(sol.z.iter()).any(|v| !v.is_finite()) {
        return Err(CertifyError::Solver { status: format!("{:?} with a non-finite solution", sol.status) });
    }
    let mut primal = DMatrix::zeros(n, n);
    for j in 0..n {
        for i in 0..=j {
            let v = sol.x[triangle_index(i, j)];
            primal[(i, j)] = v;
            primal[(j, i)] = v;
        }
    }
    Ok(SdpSolution {
        primal,
        multipliers: sol.z[..m].to_vec(),
        inequality_multipliers: sol.z[m..m + p].to_vec(),
        primal_objective: sol.obj_val,
        dual_objective: sol.obj_val_dual,
        iterations: sol.iterations,
    })
}

fn finite(p: &SE3) -> bool {
    p.translation.iter().all(|v| v.is_finite()) && p.rotation.matrix().iter().all(|v| v.is_finite())
}

/// Eigenvalues (ascending) and eigenvectors of a finite symmetric matrix.
fn sorted_eigen(m: &DMatrix<f64>) -> Result<(Vec<f64>, DMatrix<f64>), CertifyError> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(CertifyError::Numerical("non-finite matrix in an eigendecomposition"));
    }
    let sym = (m + m.transpose()) * 0.5;
    let eig = SymmetricEigen::try_new(sym, f64::EPSILON, 10_000)
        .ok_or(CertifyError::Numerical("symmetric eigendecomposition did not converge"))?;
    let mut order: Vec<usize> = (0..m.nrows()).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let values = order.iter().map(|&i| eig.eigenvalues[i]).collect();
    let vectors = DMatrix::from_fn(m.nrows(), m.nrows(), |r, c| eig.eigenvectors[(r, order[c])]);
    Ok((values, vectors))
}

/// Index of `R_ij` in `u = [vec(R); h]` (column-major).
fn rix(i: usize, j: usize) -> usize {
    3 * j + i
}
const H: usize = 9;

/// Adds `coef · u_p u_q` to the quadratic form `uᵀ A u` (symmetrically).
fn bilinear(a: &mut DMatrix<f64>, p: usize, q: usize, coef: f64) {
    a[(p, q)] += 0.5 * coef;
    a[(q, p)] += 0.5 * coef;
}

/// The constraints `uᵀ A_k u = b_k` of `R ∈ SO(3)`, `h² = 1` (see the module documentation).
fn so3_constraints() -> Vec<(DMatrix<f64>, f64)> {
    let mut out = Vec::new();
    // Columns: c_jᵀ c_k = δ_jk h².
    for j in 0..3 {
        for k in j..3 {
            let mut a = DMatrix::zeros(10, 10);
            for i in 0..3 {
                bilinear(&mut a, rix(i, j), rix(i, k), 1.0);
            }
            if j == k {
                a[(H, H)] -= 1.0;
            }
            out.push((a, 0.0));
        }
    }
    // Rows: r_pᵀ r_q = δ_pq h², without (2, 2) (implied by the others).
    for p in 0..3 {
        for q in p..3 {
            if (p, q) == (2, 2) {
                continue;
            }
            let mut a = DMatrix::zeros(10, 10);
            for j in 0..3 {
                bilinear(&mut a, rix(p, j), rix(q, j), 1.0);
            }
            if p == q {
                a[(H, H)] -= 1.0;
            }
            out.push((a, 0.0));
        }
    }
    // Handedness: c_a × c_b = h c_c, (a, b, c) cyclic, each component m.
    for (ca, cb, cc) in [(0, 1, 2), (1, 2, 0), (2, 0, 1)] {
        for m in 0..3 {
            let (m1, m2) = ((m + 1) % 3, (m + 2) % 3);
            let mut a = DMatrix::zeros(10, 10);
            bilinear(&mut a, rix(m1, ca), rix(m2, cb), 1.0);
            bilinear(&mut a, rix(m2, ca), rix(m1, cb), -1.0);
            bilinear(&mut a, H, rix(m, cc), -1.0);
            out.push((a, 0.0));
        }
    }
    let mut a = DMatrix::zeros(10, 10);
    a[(H, H)] = 1.0;
    out.push((a, 1.0));
    out
}

fn u_of(r: &Matrix3<f64>) -> DVector<f64> {
    let mut u = DVector::zeros(10);
    for j in 0..3 {
        for i in 0..3 {
            u[rix(i, j)] = r[(i, j)];
        }
    }
    u[H] = 1.0;
    u
}

fn project_so3(m: &Matrix3<f64>) -> Result<Matrix3<f64>, CertifyError> {
    let svd = m.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(CertifyError::Numerical("SVD of the rotation block"));
    };
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Ok(u * d * v_t)
}

/// The assembled cost: `f(u, y) = [u; y]ᵀ Q [u; y]` in blocks, and the reduced `Q_red`.
struct Cost {
    q_red: DMatrix<f64>,
    /// `y = gain · u` minimizes the cost for fixed `u` (`gain = −Q_yy⁺ Q_yu`).
    gain: DMatrix<f64>,
    translation_rank: usize,
}

fn assemble(pairs: &[MotionPair], options: &CertifyOptions) -> Result<Cost, CertifyError> {
    let n = pairs.len() as f64;
    let ny = if options.estimate_scale { 4 } else { 3 };
    let tau2 = pairs.iter().map(|p| p.camera.translation.norm_squared()).sum::<f64>() / n;
    let tau2 = if tau2 > 0.0 && tau2.is_finite() { tau2 } else { 1.0 };
    let wr = options.rotation_weight / n;
    let wt = options.translation_weight / (n * tau2);
    let mut quu = DMatrix::zeros(10, 10);
    let mut quy = DMatrix::zeros(10, ny);
    let mut qyy = DMatrix::zeros(ny, ny);
    for p in pairs {
        let ra = p.lidar.rotation.matrix();
        let rb = p.camera.rotation.matrix();
        let (ta, tb) = (p.lidar.translation, p.camera.translation);
        // Rotation: vec(R_A R − R R_B) = M vec(R), M = I ⊗ R_A − R_Bᵀ ⊗ I.
        let mut mrot = DMatrix::zeros(9, 10);
        for j in 0..3 {
            for i in 0..3 {
                for k in 0..3 {
                    // (R_A R)_ij = Σ_k R_A[i,k] R[k,j];  (R R_B)_ij = Σ_k R[i,k] R_B[k,j].
                    mrot[(rix(i, j), rix(k, j))] += ra[(i, k)];
                    mrot[(rix(i, j), rix(i, k))] -= rb[(k, j)];
                }
            }
        }
        quu += mrot.transpose() * &mrot * wr;
        // Translation: e = G u + H y.
        let mut g = DMatrix::zeros(3, 10);
        let mut h = DMatrix::zeros(3, ny);
        for i in 0..3 {
            for j in 0..3 {
                g[(i, rix(i, j))] = -tb[j];
                h[(i, j)] = ra[(i, j)] - if i == j { 1.0 } else { 0.0 };
            }
            if options.estimate_scale {
                h[(i, 3)] = ta[i];
            } else {
                g[(i, H)] = ta[i];
            }
        }
        quu += g.transpose() * &g * wt;
        quy += g.transpose() * &h * wt;
        qyy += h.transpose() * &h * wt;
    }
    if quu.iter().chain(quy.iter()).chain(qyy.iter()).any(|v| !v.is_finite()) {
        return Err(CertifyError::Numerical("the cost overflows (motion pairs too large)"));
    }
    // Equilibrated pseudo-inverse of Q_yy.
    // A column that is numerically zero (`R_A − I` along the axis of planar motion, 1e-17 from
    // rounding) is dropped, not blown up to unit size.
    let dmax = (0..ny).map(|i| qyy[(i, i)]).fold(0.0, f64::max);
    let d = DVector::from_iterator(
        ny,
        (0..ny).map(|i| if qyy[(i, i)] > 1e-20 * dmax { 1.0 / qyy[(i, i)].sqrt() } else { 0.0 }),
    );
    let dm = DMatrix::from_diagonal(&d);
    let (vals, vecs) = sorted_eigen(&(&dm * &qyy * &dm))?;
    let vmax = vals.iter().cloned().fold(0.0, f64::max);
    let mut pinv = DMatrix::zeros(ny, ny);
    let mut rank = 0;
    for (k, &v) in vals.iter().enumerate() {
        if vmax > 0.0 && v > 1e-12 * vmax {
            let col = vecs.column(k);
            pinv += col * col.transpose() / v;
            rank += 1;
        }
    }
    let qyy_pinv = &dm * pinv * &dm;
    let gain = -(&qyy_pinv * quy.transpose());
    let q_red = &quu + &quy * &gain;
    let q_red = (&q_red + q_red.transpose()) * 0.5;
    Ok(Cost { q_red, gain, translation_rank: rank })
}

/// Gauss-Newton on SO(3) for `uᵀ Q u`, `u = [vec(R); 1]`, from `r0`; never increases the cost.
fn polish(q: &DMatrix<f64>, r0: &Matrix3<f64>) -> Matrix3<f64> {
    let cost = |r: &Matrix3<f64>| {
        let u = u_of(r);
        (u.transpose() * q * &u)[(0, 0)]
    };
    let mut r = *r0;
    let mut f = cost(&r);
    for _ in 0..30 {
        let u = u_of(&r);
        let mut jac = DMatrix::zeros(10, 3);
        for k in 0..3 {
            let dr = r * rigcal_engine::lie::hat(&Vector3::ith(k, 1.0));
            for j in 0..3 {
                for i in 0..3 {
                    jac[(rix(i, j), k)] = dr[(i, j)];
                }
            }
        }
        let lhs = jac.transpose() * q * &jac;
        let rhs = -(jac.transpose() * q * &u);
        let Some(step) = lhs.lu().solve(&rhs) else { break };
        let delta = Vector3::new(step[0], step[1], step[2]);
        if !delta.iter().all(|v| v.is_finite()) {
            break;
        }
        let candidate = r * SO3::exp(&delta).matrix();
        let fc = cost(&candidate);
        if fc.is_nan() || fc >= f {
            break;
        }
        r = candidate;
        f = fc;
        if delta.norm() < 1e-15 {
            break;
        }
    }
    r
}

/// `d(λ) = −bᵀλ + 4 min(0, λ_min(Q + Σ λ_k A_k))`, the rigorous lower bound of the module
/// documentation, less an allowance for the floating-point error of its evaluation.
fn lower_bound(q: &DMatrix<f64>, constraints: &[(DMatrix<f64>, f64)], lambda: &[f64]) -> Result<f64, CertifyError> {
    let mut s = q.clone();
    let mut offset = 0.0;
    for ((a, b), l) in constraints.iter().zip(lambda) {
        s += a * *l;
        offset -= b * l;
    }
    let (vals, _) = sorted_eigen(&s)?;
    // Floating-point allowance: a backward-stable symmetric eigensolver's eigenvalues are off by
    // at most ≈ n ε ‖S‖_F, and the sum `−bᵀλ` by ≈ m ε Σ|λ_k b_k|.
    let n = q.nrows() as f64;
    let allowance = 4.0 * n * f64::EPSILON * s.norm()
        + constraints.len() as f64
            * f64::EPSILON
            * constraints.iter().zip(lambda).map(|((_, b), l)| (b * l).abs()).sum::<f64>();
    Ok(offset + 4.0 * vals[0].min(0.0) - allowance)
}

/// The multipliers nearest `lambda` with `(Q + Σ λ_k A_k) u = 0` (minimum-norm correction).
fn kkt_multipliers(
    q: &DMatrix<f64>,
    constraints: &[(DMatrix<f64>, f64)],
    lambda: &[f64],
    u: &DVector<f64>,
) -> Option<Vec<f64>> {
    let mut s = q.clone();
    for ((a, _), l) in constraints.iter().zip(lambda) {
        s += a * *l;
    }
    let residual = -(s * u);
    let mut jac = DMatrix::zeros(u.len(), constraints.len());
    for (k, (a, _)) in constraints.iter().enumerate() {
        jac.set_column(k, &(a * u));
    }
    let correction = jac.svd(true, true).solve(&residual, 1e-12).ok()?;
    let out: Vec<f64> = lambda.iter().zip(correction.iter()).map(|(l, c)| l + c).collect();
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// Globally optimal `X` and scale from motion pairs, with a duality-gap certificate; see the
/// module documentation.
pub fn certify_hand_eye(pairs: &[MotionPair], options: &CertifyOptions) -> Result<CertifiedHandEye, CertifyError> {
    if pairs.len() < 3 {
        return Err(CertifyError::TooFewPairs { needed: 3, got: pairs.len() });
    }
    if let Some(i) = pairs.iter().position(|p| !finite(&p.lidar) || !finite(&p.camera)) {
        return Err(CertifyError::NonFinite(i));
    }
    let nonneg = |v: f64| v.is_finite() && v >= 0.0;
    if !nonneg(options.rotation_weight) || !nonneg(options.translation_weight) {
        return Err(CertifyError::InvalidOptions("weights must be finite and non-negative"));
    }
    if options.rotation_weight + options.translation_weight <= 0.0 {
        return Err(CertifyError::InvalidOptions("at least one weight must be positive"));
    }
    if !nonneg(options.gap_tolerance) || !nonneg(options.rank_tolerance) || !nonneg(options.cost_floor) {
        return Err(CertifyError::InvalidOptions("tolerances must be finite and non-negative"));
    }
    if options.estimate_scale {
        let mut segments: Vec<usize> = pairs.iter().map(|p| p.segment).collect();
        segments.sort_unstable();
        segments.dedup();
        if segments.len() > 1 {
            return Err(CertifyError::MultipleSegments { count: segments.len() });
        }
    }

    let cost = assemble(pairs, options)?;
    let constraints = so3_constraints();
    let sdp = solve_sdp(&cost.q_red, &constraints, &[])?;

    // Rank-1-ness and rounding.
    let (vals, vecs) = sorted_eigen(&sdp.primal)?;
    let l1 = vals[9];
    if l1 <= 0.0 {
        return Err(CertifyError::Numerical("the SDP solution is zero"));
    }
    let eigenvalue_ratio = vals[8].max(0.0) / l1;
    let top = vecs.column(9);
    let sign = if top[H] < 0.0 { -1.0 } else { 1.0 };
    let raw = Matrix3::from_fn(|i, j| sign * top[rix(i, j)]);
    let r_round = project_so3(&raw)?;
    let r = polish(&cost.q_red, &r_round);
    let u = u_of(&r);
    let f = (u.transpose() * &cost.q_red * &u)[(0, 0)];

    // Certificate: the better of the solver's multipliers and their KKT correction at û.
    let mut d = lower_bound(&cost.q_red, &constraints, &sdp.multipliers)?;
    if let Some(kkt) = kkt_multipliers(&cost.q_red, &constraints, &sdp.multipliers, &u) {
        d = d.max(lower_bound(&cost.q_red, &constraints, &kkt)?);
    }
    let absolute_gap = f - d;
    let relative_gap = absolute_gap / f.max(options.cost_floor).max(f64::MIN_POSITIVE);

    // Translation and scale: exact least squares for this R.
    let y = &cost.gain * &u;
    let (t_x, scale) = if options.estimate_scale {
        let s = y[3];
        // A scale that is zero to rounding (no usable translation) is as wrong as a negative one.
        let mean_sq = |f: &dyn Fn(&MotionPair) -> f64| pairs.iter().map(f).sum::<f64>() / pairs.len() as f64;
        let lidar_sq = mean_sq(&|p| p.lidar.translation.norm_squared());
        let camera_sq = mean_sq(&|p| p.camera.translation.norm_squared());
        let s_ref = if lidar_sq > 0.0 && camera_sq > 0.0 { (camera_sq / lidar_sq).sqrt() } else { 1.0 };
        if !(s > 1e-6 * s_ref && s.is_finite()) {
            return Err(CertifyError::NonPositiveScale(s));
        }
        (Vector3::new(y[0], y[1], y[2]) / s, s)
    } else {
        (Vector3::new(y[0], y[1], y[2]), 1.0)
    };
    if !t_x.iter().all(|v| v.is_finite()) || !f.is_finite() || !d.is_finite() {
        return Err(CertifyError::Numerical("non-finite estimate"));
    }
    let certified = relative_gap <= options.gap_tolerance && eigenvalue_ratio <= options.rank_tolerance;
    Ok(CertifiedHandEye {
        extrinsic: SE3::new(SO3::from_matrix(&r), t_x),
        scale,
        lower_bound: d,
        cost: f,
        absolute_gap,
        relative_gap,
        eigenvalue_ratio,
        certified,
        solver_iterations: sdp.iterations,
        sdp_objective: sdp.primal_objective,
        translation_rank: cost.translation_rank,
    })
}
