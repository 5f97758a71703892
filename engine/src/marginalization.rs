//! Marginalization: variables eliminated from a problem by the Schur complement of its
//! linearization, leaving a Gaussian prior ([`MarginalPrior`]) on the variables they were
//! connected to (their Markov blanket). The building block of sliding-window estimation.
//!
//! # Math
//!
//! Let `F_m` be the factors that touch at least one of the variables to eliminate (`m`), and `r`
//! the other free variables those factors touch. Linearized at the current values `x̄` with the
//! right perturbation `x = x̄ ⊕ Δ`, with the whitened and robust-corrected residuals `r̃` and
//! Jacobians `J̃ = [J̃_r  J̃_m]` of `F_m` (the same ones the optimizer uses, see
//! [`crate::robust`]),
//!
//! ```text
//! Σ_{f ∈ F_m} ½ ρ(‖W r_f(x̄ ⊕ Δ)‖²) ≈ c + bᵀ Δ + ½ Δᵀ H Δ,     H = J̃ᵀ J̃,  b = J̃ᵀ r̃,
//! H = [[H_rr, H_rm], [H_mr, H_mm]],  b = [b_r; b_m].
//! ```
//!
//! Minimizing over `Δ_m` leaves a quadratic in `Δ_r` alone:
//!
//! ```text
//! H* = H_rr − H_rm H_mm⁺ H_mr,     b* = b_r − H_rm H_mm⁺ b_m,
//! min_{Δ_m} (…) = c* + b*ᵀ Δ_r + ½ Δ_rᵀ H* Δ_r.
//! ```
//!
//! `H_mm⁺` is a pseudo-inverse by eigen-decomposition: eigenvalues below
//! `relative_tolerance · λ_max(H_mm)` (directions of the eliminated variables the factors do not
//! determine) are dropped instead of inverted, so an undetermined variable costs nothing and
//! produces no NaN. `H*` is symmetrized and decomposed as `H* = V Λ Vᵀ`; keeping the `k`
//! eigenvalues above `relative_tolerance · max diag(H_rr)` (the information before elimination:
//! cancellation leaves eigenvalues of order `ε ‖H_rr‖` where `H*` is zero) gives the square root
//!
//! ```text
//! S = Λ_k^{1/2} V_kᵀ   (k × dim r, so H* = Sᵀ S on its range),
//! e(x) = S Δ(x) + (S⁺)ᵀ b*,    (S⁺)ᵀ = Λ_k^{-1/2} V_kᵀ,
//! Δ(x) = [x̄_1.local(x_1); …; x̄_n.local(x_n)]     (for SE(3): Log(x̄⁻¹ x)),
//! ```
//!
//! so that `½‖e‖² = ½ ΔᵀH*Δ + b*ᵀ V_k V_kᵀ Δ + const = ½ ΔᵀH*Δ + b*ᵀΔ + const` (the gradient
//! `b*` of a least-squares problem lies in the range of `H*`). The residual dimension is the
//! rank `k`; the noise model is the unit one (the information is inside `S`).
//!
//! Jacobian of `e` with respect to the right perturbation of `x_i`: `S_i · ∂Δ_i/∂δ`, where
//! `S_i` is the column block of variable `i` and, with `ξ = x̄_i.local(x_i)`,
//! `∂ Log(x̄⁻¹ x Exp(δ)) / ∂δ = Jr⁻¹(ξ)` for the Lie groups (SO(3), SE(3), Sim(3), SE(2)) and the
//! identity for vector spaces; other variable types are differentiated by central differences
//! of `local`.
//!
//! The prior is exact for the linearized problem: on a linear-Gaussian problem, eliminating
//! variables and then solving gives the same estimate and the same marginal covariance of the
//! remaining variables as solving the whole problem; on a nonlinear one the difference is the
//! linearization error at `x̄` (zero if `x̄` is the optimum of the whole problem).

use crate::error::EngineError;
use crate::factor::{Factor, FactorError};
use crate::graph::FactorGraph;
use crate::key::Key;
use crate::lie::{Sim3, SE2, SE3, SO3};
use crate::noise::NoiseModel;
use crate::values::Values;
use crate::variable::{Point3, Variable, VectorVariable};
use nalgebra::{DMatrix, DMatrixViewMut, DVector, SVector, SymmetricEigen, Vector3, Vector6};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};

/// Eigenvalues below this fraction of the largest are treated as zero (default of
/// [`marginalize`]).
pub const DEFAULT_RELATIVE_TOLERANCE: f64 = 1e-10;

/// The parts given to [`MarginalPrior::new`] do not make a prior.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum MarginalPriorError {
    /// Not one linearization point per key.
    #[error("{keys} keys but {points} linearization points")]
    KeyCount {
        /// Number of keys.
        keys: usize,
        /// Number of linearization points.
        points: usize,
    },
    /// A key is listed twice.
    #[error("variable {0} appears twice in the marginal prior")]
    RepeatedKey(Key),
    /// `S` or `e₀` has the wrong size.
    #[error("square-root information is {rows}x{cols} and offset {offset}: expected k x {expected_cols} and k")]
    Shape {
        /// Rows of `S`.
        rows: usize,
        /// Columns of `S`.
        cols: usize,
        /// Length of `e₀`.
        offset: usize,
        /// `Σ dim` of the variables, the columns `S` must have.
        expected_cols: usize,
    },
    /// `S`, `e₀` or a linearization point has a non-finite number.
    #[error("the marginal prior has non-finite numbers")]
    NonFinite,
}

/// A Gaussian prior on some variables, the result of eliminating others; see the module
/// documentation. Residual `e(x) = S Δ(x) + e₀` with `Δ(x)` the local coordinates of the
/// variables relative to their values `x̄` at marginalization, dimension = rank of the prior.
#[derive(Debug, Serialize, Deserialize)]
pub struct MarginalPrior {
    keys: Vec<Key>,
    /// `x̄`, one per key.
    linearization_point: Vec<Box<dyn Variable>>,
    /// `S` (`rank × Σ dim`).
    sqrt_information: DMatrix<f64>,
    /// `e₀ = (S⁺)ᵀ b*`.
    offset: DVector<f64>,
    noise: NoiseModel,
}

impl Clone for MarginalPrior {
    fn clone(&self) -> Self {
        Self {
            keys: self.keys.clone(),
            linearization_point: self.linearization_point.clone(),
            sqrt_information: self.sqrt_information.clone(),
            offset: self.offset.clone(),
            noise: self.noise.clone(),
        }
    }
}

impl MarginalPrior {
    /// A prior from its parts: the keys, their linearization points `x̄`, `S` (`k × Σ dim`) and
    /// `e₀` (`k`). Errors if the sizes disagree, a key repeats or a number is not finite.
    pub fn new(
        keys: Vec<Key>,
        linearization_point: Vec<Box<dyn Variable>>,
        sqrt_information: DMatrix<f64>,
        offset: DVector<f64>,
    ) -> Result<Self, MarginalPriorError> {
        if keys.len() != linearization_point.len() {
            return Err(MarginalPriorError::KeyCount { keys: keys.len(), points: linearization_point.len() });
        }
        let mut seen = HashSet::new();
        if let Some(k) = keys.iter().find(|k| !seen.insert(**k)) {
            return Err(MarginalPriorError::RepeatedKey(*k));
        }
        let n: usize = linearization_point.iter().map(|v| v.dim()).sum();
        if sqrt_information.ncols() != n || sqrt_information.nrows() != offset.len() {
            return Err(MarginalPriorError::Shape {
                rows: sqrt_information.nrows(),
                cols: sqrt_information.ncols(),
                offset: offset.len(),
                expected_cols: n,
            });
        }
        if sqrt_information.iter().chain(offset.iter()).any(|x| !x.is_finite())
            || linearization_point.iter().any(|v| !v.is_finite())
        {
            return Err(MarginalPriorError::NonFinite);
        }
        let noise = NoiseModel::unit(offset.len());
        Ok(Self { keys, linearization_point, sqrt_information, offset, noise })
    }

    /// The values `x̄` the prior was linearized at, in key order.
    pub fn linearization_point(&self) -> &[Box<dyn Variable>] {
        &self.linearization_point
    }

    /// `S` (`rank × Σ dim`), column blocks in key order.
    pub fn sqrt_information(&self) -> &DMatrix<f64> {
        &self.sqrt_information
    }

    /// The information `H* = Sᵀ S` in the tangent space at `x̄`.
    pub fn information(&self) -> DMatrix<f64> {
        self.sqrt_information.transpose() * &self.sqrt_information
    }

    /// The constant part of the residual, `e₀ = (S⁺)ᵀ b*` (the residual at `x̄`).
    pub fn offset(&self) -> &DVector<f64> {
        &self.offset
    }

    /// The rank of the prior (its residual dimension).
    pub fn rank(&self) -> usize {
        self.offset.len()
    }

    /// Dimension of each variable, in key order.
    pub fn dims(&self) -> Vec<usize> {
        self.linearization_point.iter().map(|v| v.dim()).collect()
    }

    /// `Δ(x)` into `delta`.
    fn local_coordinates(&self, vars: &[&dyn Variable], delta: &mut [f64]) -> Result<(), FactorError> {
        let mut o = 0;
        for (i, (xbar, x)) in self.linearization_point.iter().zip(vars).enumerate() {
            let d = xbar.dim();
            if x.dim() != d || !xbar.local(*x, &mut delta[o..o + d]) {
                return Err(FactorError::WrongVariableType {
                    index: i,
                    expected: "the type of the marginal prior's linearization point",
                    found: format!("{x:?}").chars().take(40).collect(),
                });
            }
            o += d;
        }
        Ok(())
    }
}

/// `∂ x̄.local(x ⊕ δ) / ∂δ` at `δ = 0` (`d × d`).
pub fn local_coordinates_jacobian(xbar: &dyn Variable, x: &dyn Variable) -> Result<DMatrix<f64>, FactorError> {
    let d = xbar.dim();
    let mut xi = vec![0.0; d];
    if x.dim() != d || !xbar.local(x, &mut xi) {
        return Err(FactorError::WrongVariableType {
            index: 0,
            expected: "the type of the linearization point",
            found: format!("{x:?}").chars().take(40).collect(),
        });
    }
    let any = x.as_any();
    if any.is::<SE3>() {
        let m = SE3::right_jacobian_inv(&Vector6::from_column_slice(&xi));
        return Ok(DMatrix::from_column_slice(6, 6, m.as_slice()));
    }
    if any.is::<SO3>() {
        let m = SO3::right_jacobian_inv(&Vector3::from_column_slice(&xi));
        return Ok(DMatrix::from_column_slice(3, 3, m.as_slice()));
    }
    if any.is::<SE2>() {
        let m = SE2::right_jacobian_inv(&Vector3::from_column_slice(&xi));
        return Ok(DMatrix::from_column_slice(3, 3, m.as_slice()));
    }
    if any.is::<Sim3>() {
        let m = Sim3::right_jacobian_inv(&SVector::<f64, 7>::from_column_slice(&xi));
        return Ok(DMatrix::from_column_slice(7, 7, m.as_slice()));
    }
    if any.is::<VectorVariable>() || any.is::<Point3>() {
        return Ok(DMatrix::identity(d, d));
    }
    // Any other variable type: central differences of `local`.
    let mut j = DMatrix::zeros(d, d);
    crate::numeric::central_difference_jacobian(&[x], d, 1e-6, j.as_view_mut(), |v, out| {
        if xbar.local(v[0], out) {
            Ok(())
        } else {
            Err(FactorError::Undefined("local coordinates undefined".into()))
        }
    })?;
    Ok(j)
}

#[typetag::serde]
impl Factor for MarginalPrior {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        self.offset.len()
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        if vars.len() != self.keys.len() {
            return Err(FactorError::Undefined(format!(
                "marginal prior has {} keys and got {} variables",
                self.keys.len(),
                vars.len()
            )));
        }
        let n = self.sqrt_information.ncols();
        let mut delta = DVector::zeros(n);
        self.local_coordinates(vars, delta.as_mut_slice())?;
        let e = &self.sqrt_information * &delta + &self.offset;
        residual.copy_from_slice(e.as_slice());
        if let Some(mut jac) = jacobian {
            let mut o = 0;
            for (i, (xbar, x)) in self.linearization_point.iter().zip(vars).enumerate() {
                let d = xbar.dim();
                let jl = local_coordinates_jacobian(xbar.as_ref(), *x).map_err(|e| match e {
                    FactorError::WrongVariableType { expected, found, .. } => {
                        FactorError::WrongVariableType { index: i, expected, found }
                    }
                    other => other,
                })?;
                let block = self.sqrt_information.columns(o, d) * jl;
                jac.columns_mut(o, d).copy_from(&block);
                o += d;
            }
        }
        Ok(())
    }
}

/// Settings of [`marginalize_with`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarginalizationOptions {
    /// Eigenvalues of `H_mm` below this fraction of its largest, and of `H*` below this
    /// fraction of the largest diagonal entry of `H_rr`, are dropped.
    pub relative_tolerance: f64,
}

impl Default for MarginalizationOptions {
    fn default() -> Self {
        Self { relative_tolerance: DEFAULT_RELATIVE_TOLERANCE }
    }
}

/// What [`marginalize`] produced.
#[derive(Debug)]
pub struct Marginalization {
    /// The prior on the remaining connected variables; `None` when they get no information
    /// (rank 0) or there are none.
    pub prior: Option<MarginalPrior>,
    /// Indices (into the graph) of the factors that touched an eliminated variable: the prior
    /// replaces them, so a caller drops them from its problem.
    pub factors: Vec<usize>,
    /// The remaining variables the eliminated ones were connected to (free ones, in order of
    /// first appearance), including those that got no information.
    pub markov_blanket: Vec<Key>,
    /// Rank of `H_mm` (the information of the eliminated variables); below their total
    /// dimension when some of their directions are not determined.
    pub eliminated_rank: usize,
    /// Total dimension of the eliminated variables.
    pub eliminated_dim: usize,
}

/// Eliminates the variables `eliminate` from `graph` linearized at `values`, with the default
/// options; see [`marginalize_with`].
pub fn marginalize(
    graph: &FactorGraph,
    values: &Values,
    eliminate: &[Key],
    fixed: &[Key],
) -> Result<Marginalization, EngineError> {
    marginalize_with(graph, values, eliminate, fixed, &MarginalizationOptions::default())
}

/// Eliminates the variables `eliminate` from `graph` linearized at `values` (the module
/// documentation gives the math). Variables in `fixed` are held constant (they get no columns,
/// as in the optimizer); eliminating a fixed variable is an error. The prior is on the other
/// free variables of the factors touching the eliminated ones.
pub fn marginalize_with(
    graph: &FactorGraph,
    values: &Values,
    eliminate: &[Key],
    fixed: &[Key],
    options: &MarginalizationOptions,
) -> Result<Marginalization, EngineError> {
    let fixed: HashSet<Key> = fixed.iter().copied().collect();
    let elim: HashSet<Key> = eliminate.iter().copied().collect();
    for k in eliminate {
        if !values.contains(*k) {
            return Err(EngineError::MissingValue(*k));
        }
        if fixed.contains(k) {
            return Err(EngineError::NoCovariance(*k));
        }
    }
    let factors: Vec<usize> = graph
        .factors()
        .iter()
        .enumerate()
        .filter(|(_, f)| f.keys().iter().any(|k| elim.contains(k)))
        .map(|(i, _)| i)
        .collect();
    // Columns: remaining free variables first (order of first appearance), then eliminated.
    let mut remaining: Vec<Key> = Vec::new();
    let mut seen: HashSet<Key> = HashSet::new();
    for &fi in &factors {
        let f = graph.factors()[fi].as_ref();
        for k in f.keys() {
            if !values.contains(*k) {
                return Err(EngineError::MissingVariable { factor: fi, type_name: f.type_name().to_string(), key: *k });
            }
            if !elim.contains(k) && !fixed.contains(k) && seen.insert(*k) {
                remaining.push(*k);
            }
        }
    }
    let dim_of = |k: &Key| values.get_dyn(*k).map(|v| v.dim()).unwrap_or(0);
    let mut offsets: HashMap<Key, usize> = HashMap::new();
    let mut n = 0;
    for k in remaining.iter().chain(eliminate.iter()) {
        if !offsets.contains_key(k) {
            offsets.insert(*k, n);
            n += dim_of(k);
        }
    }
    let nr: usize = remaining.iter().map(dim_of).sum();
    let nm = n - nr;

    // H = Σ J̃ᵀ J̃ and b = Σ J̃ᵀ r̃ over the factors touching the eliminated variables.
    let mut h = DMatrix::<f64>::zeros(n, n);
    let mut b = DVector::<f64>::zeros(n);
    for &fi in &factors {
        let f = graph.factors()[fi].as_ref();
        let bad = |message: String| EngineError::BadFactor { factor: fi, message };
        let vars: Vec<&dyn Variable> = f.keys().iter().filter_map(|k| values.get_dyn(*k)).collect();
        let m = f.residual_dim();
        if f.noise_model().dim() != m {
            return Err(bad(format!(
                "{}: noise model has dimension {}, residual {m}",
                f.type_name(),
                f.noise_model().dim()
            )));
        }
        let width: usize = vars.iter().map(|v| v.dim()).sum();
        let mut r = vec![0.0; m];
        let mut j = DMatrix::<f64>::zeros(m, width);
        f.evaluate(&vars, &mut r, Some(j.as_view_mut()))
            .map_err(|e| bad(format!("{} cannot be linearized: {e}", f.type_name())))?;
        if r.iter().chain(j.iter()).any(|x| !x.is_finite()) {
            return Err(bad(format!("{}: non-finite residual or Jacobian at the linearization point", f.type_name())));
        }
        f.noise_model().whiten(&mut r);
        f.noise_model().whiten_jacobian(j.as_view_mut());
        if let Some(kernel) = f.robust_kernel() {
            kernel.correct(&mut r, Some(j.as_view_mut()));
        }
        // Scatter the factor's column blocks into the global columns (fixed keys dropped).
        let mut cols: Vec<(usize, usize, usize)> = Vec::new(); // (local col, global col, dim)
        let mut lc = 0;
        for (k, v) in f.keys().iter().zip(&vars) {
            if let Some(&g) = offsets.get(k) {
                cols.push((lc, g, v.dim()));
            }
            lc += v.dim();
        }
        let rv = DVector::from_column_slice(&r);
        for &(la, ga, da) in &cols {
            let ja = j.columns(la, da);
            let mut bseg = b.rows_mut(ga, da);
            bseg += ja.transpose() * &rv;
            for &(lb, gb, db) in &cols {
                let jb = j.columns(lb, db);
                let mut hblock = h.view_mut((ga, gb), (da, db));
                hblock += ja.transpose() * jb;
            }
        }
    }
    let h = (&h + h.transpose()) * 0.5;

    // Pseudo-inverse of H_mm by eigen-decomposition.
    let h_mm = h.view((nr, nr), (nm, nm)).into_owned();
    let eig = SymmetricEigen::new(h_mm);
    let lmax = eig.eigenvalues.iter().fold(0.0f64, |a, &l| a.max(l));
    let tol = options.relative_tolerance * lmax;
    let mut eliminated_rank = 0;
    let inv_l = eig.eigenvalues.map(|l| {
        if l > tol && l > 0.0 {
            eliminated_rank += 1;
            1.0 / l
        } else {
            0.0
        }
    });
    let h_mm_pinv = &eig.eigenvectors * DMatrix::from_diagonal(&inv_l) * eig.eigenvectors.transpose();
    let h_rm = h.view((0, nr), (nr, nm));
    let h_rr = h.view((0, 0), (nr, nr));
    let k_gain = h_rm * &h_mm_pinv; // nr × nm
    let h_star = h_rr - &k_gain * h_rm.transpose();
    let h_star = (&h_star + h_star.transpose()) * 0.5;
    let b_star = b.rows(0, nr) - &k_gain * b.rows(nr, nm);
    if h_star.iter().chain(b_star.iter()).any(|x| !x.is_finite()) {
        return Err(EngineError::Linear("marginalization produced non-finite numbers".into()));
    }

    // Square root H* = Sᵀ S on its range.
    let mut prior = None;
    if nr > 0 {
        // Relative to the information before elimination: cancellation in H_rr − H_rm H_mm⁺ H_mr
        // leaves eigenvalues of order ε‖H_rr‖ where the result should be zero.
        let scale = (0..nr).map(|i| h_rr[(i, i)]).fold(0.0f64, f64::max);
        let eig = SymmetricEigen::new(h_star);
        let tol = options.relative_tolerance * scale;
        let kept: Vec<usize> = (0..nr).filter(|&i| eig.eigenvalues[i] > tol && eig.eigenvalues[i] > 0.0).collect();
        if !kept.is_empty() {
            let rank = kept.len();
            let mut s = DMatrix::zeros(rank, nr);
            let mut e0 = DVector::zeros(rank);
            for (row, &i) in kept.iter().enumerate() {
                let l = eig.eigenvalues[i];
                let v = eig.eigenvectors.column(i);
                s.row_mut(row).copy_from(&(v.transpose() * l.sqrt()));
                e0[row] = v.dot(&b_star) / l.sqrt();
            }
            let points: Vec<Box<dyn Variable>> =
                remaining.iter().filter_map(|k| values.get_dyn(*k).map(|v| v.clone_box())).collect();
            prior = Some(
                MarginalPrior::new(remaining.clone(), points, s, e0).map_err(|e| EngineError::Linear(e.to_string()))?,
            );
        }
    }
    Ok(Marginalization { prior, factors, markov_blanket: remaining, eliminated_rank, eliminated_dim: nm })
}
