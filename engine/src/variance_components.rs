//! Variance component estimation: the noise of groups of factors estimated from the data.
//!
//! # Model
//!
//! Every residual row `i` of the graph has a nominal noise, given by its factor's noise model:
//! whitened with it, `e_i = (W_f r_f)_i` has unit variance *if the nominal model is right*.
//! The rows are split into noise **groups** `g = 1..G` (e.g. "lidar rotation", "lidar
//! translation", "vo step"); within a group the nominal covariance is assumed right up to one
//! unknown factor, the **variance factor** `σ²_g`:
//!
//! ```text
//! Cov(e_g) = σ²_g I        (the covariance of the raw residuals of g is σ²_g Σ_nominal)
//! ```
//!
//! `σ²_g` is dimensionless (it multiplies the nominal covariance; `σ_g = √σ²_g` multiplies the
//! nominal standard deviations, in whatever units they have). Rows not assigned to any group
//! keep their nominal noise (`σ² = 1`, not estimated): priors, say, or factors whose noise is
//! known. A group is given per factor or per range of a factor's *whitened* rows
//! ([`NoiseGroups::assign_rows`]), so the rotation rows `0..3` of a 6-dof pose factor can
//! form one group and its translation rows `3..6` another. For unit, isotropic and diagonal
//! noise models whitened row `i` is raw row `i` divided by its σ; for a full (correlated)
//! model, whitened row `i` mixes raw rows `i..m` (`W` is upper triangular), and the grouping
//! is of whitened rows.
//!
//! # Estimator (Förstner 1979; Koch 1999, ch. 3.6)
//!
//! With the current factors applied (each row of group `g` whitened by `W/σ_g`), let `x̂` be the
//! least-squares solution, `J̃` the whitened Jacobian (free variables only) and
//! `H = J̃ᵀ J̃` at `x̂`. The hat matrix `J̃ H⁻¹ J̃ᵀ` projects the whitened residuals onto the
//! range of the Jacobian; its diagonal `h_i` says how much of row `i` the parameters absorb,
//! and `1 − h_i` is the row's **partial redundancy**. Per group:
//!
//! ```text
//! n_g   = number of rows of g
//! red_g = Σ_{i∈g} (1 − h_i) = n_g − tr(J̃_g H⁻¹ J̃_gᵀ)            (redundancy)
//! q_g   = Σ_{i∈g} e_i²                                         (nominal whitened χ²)
//! σ²_g ← q_g / red_g       ( = σ²_g · (r̃_gᵀ r̃_g) / red_g with the current weights)
//! ```
//!
//! Then the factors are re-weighted with the new `σ²_g`, the problem re-solved from the last
//! solution, and so on until the relative change `|σ²_new / σ²_old − 1|` of every estimated
//! group is below [`VarianceComponentOptions::tolerance`] (or
//! [`VarianceComponentOptions::max_iterations`]). At the fixed point the whitened χ² of every
//! group equals its redundancy, `r̃_gᵀ r̃_g = red_g`; without grouping (one group) this is the
//! familiar a-posteriori variance factor `σ̂² = rᵀ P r / (m − u)`. The redundancies add up to
//! the total redundancy: `Σ_i (1 − h_i) = m − tr(H⁻¹ H) = m − u`, with `m` rows and `u` free
//! scalar parameters (rows of no group take the remainder).
//!
//! Why `red_g`: for a linear model whose current weights are the true ones,
//! `E[r̃_gᵀ r̃_g] = tr(R_g)` with `R = I − J̃ H⁻¹ J̃ᵀ`, i.e. `red_g`; the iteration looks for the
//! weights that make every group's χ² agree with that expectation. It converges linearly
//! (measured: 7 updates for the linear test problem, 13 to 23 for the SE(3) pose graphs at a
//! tolerance of 1e-8); every update costs one warm-started solve and one selected inversion.
//!
//! With [`VarianceEstimator::MaximumLikelihood`] the update is `σ²_g ← q_g / n_g`: the
//! maximum-likelihood estimate, biased low by `red_g / n_g` (it ignores the degrees of freedom
//! the parameters take). The redundancies are computed all the same (they decide
//! estimability).
//!
//! Guards:
//! * **estimability**: a group whose redundancy is below
//!   [`VarianceComponentOptions::min_redundancy`] (its rows are absorbed by parameters they
//!   alone determine) is reported as not estimable and keeps its current factor; no division
//!   by ~0 happens, nothing becomes NaN;
//! * **positivity**: the new factor is clamped to
//!   [`VarianceComponentOptions::variance_factor_bounds`] (a group that fits exactly would
//!   otherwise get σ² = 0 and an infinite weight); clamping is reported.
//!
//! # Computing the redundancies
//!
//! `tr(J̃_g H⁻¹ J̃_gᵀ) = Σ_f Σ_{i ∈ rows of f in g} j̃_iᵀ Σ_f j̃_i`, where `Σ_f` is the joint
//! covariance (the block of `H⁻¹`) of the free variables factor `f` touches. Every such block
//! lies on the block sparsity pattern of `H` (a factor couples all its variables), so only the
//! blocks of `H⁻¹` on that pattern are needed: a *selected inverse*
//! ([`crate::selected_inverse`]: a block Cholesky factorization of `H` in a fill-reducing
//! order and the Takahashi recursion on the pattern of the factor), `O(Σ_j |S_j|² d³)` work,
//! the order of one factorization, and the memory of the factor. No dense inverse is formed
//! and no column of `H⁻¹` is solved for.
//!
//! # Gauge and fixed variables
//!
//! As everywhere in the engine: variables held fixed have no columns (they are not
//! parameters: `u` counts free scalars only), and a gauge must be removed by fixed keys or
//! priors. If `H` is singular at the solution, the estimate fails with
//! [`EngineError::Indeterminate`] naming the variables, never with numbers.
//!
//! # Robust kernels
//!
//! Factors keep their robust kernels during every re-solve (the kernel acts on the residual
//! whitened with the current `σ_g`, so its threshold follows the estimated noise). For the
//! estimate itself, the IRLS weight of each factor at the solution, `w_f = ρ'(‖r̃_f‖²)`, is
//! taken as a fixed weight: the rows are whitened by `√w_f W / σ_g`, the kernel is dropped, and
//! `q_g`, `h_i` are those of this weighted linear model (`q_g = Σ w_f e_i²`; weights are
//! floored at `1e-12` to keep it positive definite). Down-weighting also shrinks the χ² of
//! the inliers (with Huber at 1.5, by 13% for one-row factors), so the update divides by the
//! *expected* weighted χ² instead of the plain redundancy, a Fisher-consistency correction
//! in the spirit of Huber's "proposal 2" scale:
//!
//! ```text
//! κ_f   = E[ρ'(s) s] / m_f,   s ~ χ²_{m_f}      (1 without a kernel)
//! σ²_g ← q_g / Σ_{i∈g} κ_f(i) (1 − h_i)
//! ```
//!
//! (`κ` by quadrature, once per kernel and residual dimension). At the fixed point the
//! whitened χ² of a group is that expected value, not `red_g`. Outliers keep an influence
//! that depends on the kernel: a redescending kernel (Tukey) gives them weight ~0 (they then
//! count `κ (1 − h_i)` with no χ², a small bias low of the order of their fraction), Cauchy
//! bounds their χ² by `a²`, Huber lets it grow like `a |e|`. The reported `redundancy` is the
//! plain `Σ (1 − h_i)` of the weighted model.
//!
//! # Assumptions
//!
//! Rows are independent across groups (no correlated noise model may straddle two groups for
//! the estimate to be the textbook one; it still runs); the linearization at the solution
//! describes the problem (the usual Laplace approximation, as for the covariances); the
//! nominal noise is right *up to one factor per group*.

use crate::covariance::MarginalCovariance;
use crate::error::EngineError;
use crate::graph::FactorGraph;
use crate::key::Key;
use crate::optimizer::{Optimizer, SolverOptions, Summary};
use crate::robust::RobustKernel;
use crate::row_scaled::RowScaledFactor;
use crate::selected_inverse::SelectedInverse;
use crate::values::Values;
use crate::variable::Variable;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::ops::Range;
use std::sync::Arc;
use std::time::Instant;
use thiserror::Error;

/// Why a variance component estimation could not be set up or run.
#[derive(Debug, Error)]
pub enum VarianceComponentError {
    /// No group was defined.
    #[error("no noise group was defined")]
    NoGroups,
    /// A group has no residual rows.
    #[error("noise group {group} ('{name}') has no residual rows")]
    EmptyGroup {
        /// Index of the group.
        group: usize,
        /// Its name.
        name: String,
    },
    /// An assignment names a group that was not added.
    #[error("factor {factor} is assigned to group {group}, but only {groups} groups exist")]
    UnknownGroup {
        /// The factor of the assignment.
        factor: usize,
        /// The group index it names.
        group: usize,
        /// Number of groups.
        groups: usize,
    },
    /// An assignment names a factor the graph does not have.
    #[error("factor index {factor} is out of range: the graph has {len} factors")]
    UnknownFactor {
        /// The index.
        factor: usize,
        /// Number of factors of the graph.
        len: usize,
    },
    /// A row range is empty or beyond the factor's residual.
    #[error("factor {factor}: rows {start}..{end} are empty or outside its residual of dimension {dim}")]
    BadRows {
        /// The factor.
        factor: usize,
        /// Start of the range.
        start: usize,
        /// End of the range.
        end: usize,
        /// The factor's residual dimension.
        dim: usize,
    },
    /// A row is assigned twice.
    #[error("factor {factor}: row {row} is assigned to group {first} and to group {second}")]
    OverlappingRows {
        /// The factor.
        factor: usize,
        /// The row.
        row: usize,
        /// Its first group.
        first: usize,
        /// Its second group.
        second: usize,
    },
    /// An option has a value that cannot work.
    #[error("invalid variance component option: {0}")]
    BadOptions(String),
    /// The engine failed (setup, solve, singular normal equations).
    #[error(transparent)]
    Engine(#[from] EngineError),
}

/// A noise group, as returned by [`NoiseGroups::add_group`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct GroupId(pub usize);

/// One assignment of residual rows to a group.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RowAssignment {
    /// Index of the factor in the graph.
    pub factor: usize,
    /// The whitened rows (`None`: all rows of the factor).
    pub rows: Option<Range<usize>>,
    /// The group.
    pub group: GroupId,
}

/// The noise groups of a graph: names, and which rows of which factors belong to each.
///
/// Factors are named by their index in the [`FactorGraph`] (insertion order); the factors
/// themselves are not changed.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct NoiseGroups {
    names: Vec<String>,
    assignments: Vec<RowAssignment>,
}

impl NoiseGroups {
    /// No groups.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a group and returns its id.
    pub fn add_group(&mut self, name: impl Into<String>) -> GroupId {
        self.names.push(name.into());
        GroupId(self.names.len() - 1)
    }

    /// Puts every row of factor `factor` into `group`.
    pub fn assign(&mut self, factor: usize, group: GroupId) {
        self.assignments.push(RowAssignment { factor, rows: None, group });
    }

    /// Puts the whitened rows `rows` of factor `factor` into `group` (e.g. `0..3`, the rotation
    /// rows of a pose factor).
    pub fn assign_rows(&mut self, factor: usize, rows: Range<usize>, group: GroupId) {
        self.assignments.push(RowAssignment { factor, rows: Some(rows), group });
    }

    /// Number of groups.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// `true` if no group was added.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The group names, in id order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The assignments, in the order they were made.
    pub fn assignments(&self) -> &[RowAssignment] {
        &self.assignments
    }

    /// The group of every row of every factor of `graph`, checked: known factors and groups,
    /// non-empty ranges inside the residual, no row twice, no group without rows.
    fn layout(&self, graph: &FactorGraph) -> Result<Layout, VarianceComponentError> {
        if self.names.is_empty() {
            return Err(VarianceComponentError::NoGroups);
        }
        let mut row_group: Vec<Vec<Option<usize>>> =
            graph.factors().iter().map(|f| vec![None; f.residual_dim()]).collect();
        for a in &self.assignments {
            let len = graph.len();
            let dim = row_group
                .get(a.factor)
                .map(|r| r.len())
                .ok_or(VarianceComponentError::UnknownFactor { factor: a.factor, len })?;
            if a.group.0 >= self.names.len() {
                return Err(VarianceComponentError::UnknownGroup {
                    factor: a.factor,
                    group: a.group.0,
                    groups: self.names.len(),
                });
            }
            let rows = a.rows.clone().unwrap_or(0..dim);
            if rows.start >= rows.end || rows.end > dim {
                return Err(VarianceComponentError::BadRows {
                    factor: a.factor,
                    start: rows.start,
                    end: rows.end,
                    dim,
                });
            }
            for row in rows {
                let slot = &mut row_group[a.factor][row];
                if let Some(first) = *slot {
                    return Err(VarianceComponentError::OverlappingRows {
                        factor: a.factor,
                        row,
                        first,
                        second: a.group.0,
                    });
                }
                *slot = Some(a.group.0);
            }
        }
        let mut rows = vec![0usize; self.names.len()];
        for g in row_group.iter().flatten().flatten() {
            rows[*g] += 1;
        }
        if let Some(g) = rows.iter().position(|&n| n == 0) {
            return Err(VarianceComponentError::EmptyGroup { group: g, name: self.names[g].clone() });
        }
        Ok(Layout { row_group, rows })
    }
}

/// The checked group of every row.
struct Layout {
    /// Per factor, per whitened row: its group.
    row_group: Vec<Vec<Option<usize>>>,
    /// Rows per group.
    rows: Vec<usize>,
}

/// Which update of the variance factors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VarianceEstimator {
    /// Förstner's iterative estimate `σ²_g ← q_g / red_g` (the default; for a linear model
    /// `E[q_g] = σ²_g red_g` when the weights in use are the true ones).
    #[default]
    Redundancy,
    /// Maximum likelihood `σ²_g ← q_g / n_g` (biased low by `red_g / n_g`).
    MaximumLikelihood,
}

/// Options of [`estimate_variance_components`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VarianceComponentOptions {
    /// Options of every (re-)solve.
    pub solver: SolverOptions,
    /// The update rule.
    pub estimator: VarianceEstimator,
    /// Maximum number of updates of the variance factors.
    pub max_iterations: usize,
    /// Stop when every estimated factor changes by less than this fraction in one update.
    pub tolerance: f64,
    /// A group with less redundancy than this is not estimable (its factor is kept).
    pub min_redundancy: f64,
    /// Lower and upper bound of an estimated variance factor.
    pub variance_factor_bounds: (f64, f64),
    /// Starting variance factors, one per group (`None`: all 1, the nominal noise).
    pub initial_variance_factors: Option<Vec<f64>>,
}

impl Default for VarianceComponentOptions {
    fn default() -> Self {
        Self {
            solver: SolverOptions::default(),
            estimator: VarianceEstimator::Redundancy,
            max_iterations: 50,
            tolerance: 1e-6,
            min_redundancy: 1e-2,
            variance_factor_bounds: (1e-12, 1e12),
            initial_variance_factors: None,
        }
    }
}

/// The estimate of one group.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GroupEstimate {
    /// The group's name.
    pub name: String,
    /// `σ²_g`: the factor multiplying the nominal covariance of the group's rows (1: the
    /// nominal noise was right). Kept at its initial value if the group is not estimable.
    pub variance_factor: f64,
    /// `red_g = n_g − tr(J̃_g H⁻¹ J̃_gᵀ)` at the final solution.
    pub redundancy: f64,
    /// `n_g`, the number of residual rows of the group.
    pub rows: usize,
    /// `q_g = Σ e_i²`: the χ² of the group whitened with its nominal noise (robust weights
    /// included), at the final solution.
    pub chi2_nominal: f64,
    /// `q_g / σ²_g`: the χ² whitened with the estimated noise (= `redundancy` at convergence
    /// without robust kernels; with kernels, its expected value, see the module documentation).
    pub chi2: f64,
    /// `false` if the redundancy is below `min_redundancy`: the data cannot tell this group's
    /// noise, `variance_factor` is not an estimate.
    pub estimable: bool,
    /// `true` if the last update hit `variance_factor_bounds`.
    pub clamped: bool,
}

/// The result of [`estimate_variance_components`].
#[derive(Debug)]
pub struct VarianceComponents {
    /// One estimate per group, in id order.
    pub groups: Vec<GroupEstimate>,
    /// Number of updates of the variance factors made.
    pub iterations: usize,
    /// `true` if the last update changed every estimated factor by less than the tolerance.
    pub converged: bool,
    /// The variance factors after each update (`history[0]` are the initial ones).
    pub history: Vec<Vec<f64>>,
    /// Number of residual rows of the graph (grouped or not).
    pub total_rows: usize,
    /// Number of free scalar parameters.
    pub free_parameters: usize,
    /// `total_rows − free_parameters`: the redundancy of the whole problem.
    pub total_redundancy: f64,
    /// The redundancy of the rows of no group (`total_redundancy − Σ_g red_g`).
    pub ungrouped_redundancy: f64,
    /// The solution with the estimated noise.
    pub values: Values,
    /// Summary of the final solve.
    pub summary: Summary,
    /// Seconds spent in the solves.
    pub solve_seconds: f64,
    /// Seconds spent computing redundancies (selected inverses).
    pub redundancy_seconds: f64,
    graph: FactorGraph,
    fixed: Vec<Key>,
    solver: SolverOptions,
}

impl VarianceComponents {
    /// The estimate of a group.
    pub fn group(&self, id: GroupId) -> Option<&GroupEstimate> {
        self.groups.get(id.0)
    }

    /// The estimated variance factors, in id order.
    pub fn variance_factors(&self) -> Vec<f64> {
        self.groups.iter().map(|g| g.variance_factor).collect()
    }

    /// The graph with the estimated noise: every factor of the input graph, its rows
    /// re-weighted by `1/σ_g` (robust kernels kept). Solve or analyse it like any graph.
    pub fn reweighted_graph(&self) -> &FactorGraph {
        &self.graph
    }

    /// The joint marginal covariance of `keys` at the solution, with the estimated noise (it
    /// shrinks where the data are cleaner than the nominal noise and grows where they are
    /// noisier). Same conventions as [`Optimizer::marginal_covariance`].
    pub fn marginal_covariance(&self, keys: &[Key]) -> Result<MarginalCovariance, EngineError> {
        let mut opt = Optimizer::new(&self.graph, &self.values, &self.fixed, self.solver.clone())?;
        opt.marginal_covariance(keys)
    }
}

/// Per-group sums at one solution.
struct GroupStats {
    /// `Σ (1 − h_i)` over the group's rows.
    redundancy: Vec<f64>,
    /// `Σ κ_f (1 − h_i)`: the expected weighted χ² per unit variance (= `redundancy` without
    /// robust kernels).
    expected: Vec<f64>,
    /// `Σ e_i²` with nominal whitening (robust weights included).
    chi2_nominal: Vec<f64>,
    total_rows: usize,
    free_parameters: usize,
}

/// Estimates one variance factor per noise group (module documentation), re-weighting and
/// re-solving until the factors converge.
///
/// `graph` is shared, not copied: the re-weighted graphs wrap its factors
/// ([`RowScaledFactor`]). `initial`, `fixed` and `options.solver` are as for
/// [`Optimizer::new`]. Errors: a bad grouping ([`VarianceComponentError`]), bad options, or an
/// engine failure (e.g. singular normal equations at the solution).
pub fn estimate_variance_components(
    graph: &Arc<FactorGraph>,
    initial: &Values,
    fixed: &[Key],
    groups: &NoiseGroups,
    options: &VarianceComponentOptions,
) -> Result<VarianceComponents, VarianceComponentError> {
    let layout = groups.layout(graph)?;
    let ng = groups.len();
    check_options(options, ng)?;
    let (lo, hi) = options.variance_factor_bounds;
    let mut sigma2 = options.initial_variance_factors.clone().unwrap_or_else(|| vec![1.0; ng]);
    let mut history = vec![sigma2.clone()];
    let mut values = initial.clone();
    let mut estimable = vec![true; ng];
    let mut clamped = vec![false; ng];
    let (mut iterations, mut converged) = (0, false);
    let (mut solve_seconds, mut redundancy_seconds) = (0.0, 0.0);
    loop {
        let t = Instant::now();
        let solve_graph = reweighted(graph, &layout, &sigma2, None)?;
        let summary = {
            let mut opt = Optimizer::new(&solve_graph, &values, fixed, options.solver.clone())?;
            let summary = opt.run()?.clone();
            opt.update_values(&mut values);
            summary
        };
        solve_seconds += t.elapsed().as_secs_f64();
        let t = Instant::now();
        let stats = group_statistics(graph, &layout, &sigma2, &values, fixed, &options.solver)?;
        redundancy_seconds += t.elapsed().as_secs_f64();
        for (e, (red, q)) in estimable.iter_mut().zip(stats.redundancy.iter().zip(&stats.chi2_nominal)) {
            *e = *red >= options.min_redundancy && q.is_finite();
        }
        if converged || iterations >= options.max_iterations {
            let total_redundancy = stats.total_rows as f64 - stats.free_parameters as f64;
            let grouped: f64 = stats.redundancy.iter().sum();
            let estimates = (0..ng)
                .map(|g| GroupEstimate {
                    name: groups.names()[g].clone(),
                    variance_factor: sigma2[g],
                    redundancy: stats.redundancy[g],
                    rows: layout.rows[g],
                    chi2_nominal: stats.chi2_nominal[g],
                    chi2: stats.chi2_nominal[g] / sigma2[g],
                    estimable: estimable[g],
                    clamped: clamped[g],
                })
                .collect();
            return Ok(VarianceComponents {
                groups: estimates,
                iterations,
                converged,
                history,
                total_rows: stats.total_rows,
                free_parameters: stats.free_parameters,
                total_redundancy,
                ungrouped_redundancy: total_redundancy - grouped,
                values,
                summary,
                solve_seconds,
                redundancy_seconds,
                graph: solve_graph,
                fixed: fixed.to_vec(),
                solver: options.solver.clone(),
            });
        }
        // One update of the factors of the estimable groups.
        let mut change = 0.0f64;
        for g in 0..ng {
            clamped[g] = false;
            if !estimable[g] {
                continue;
            }
            let denominator = match options.estimator {
                VarianceEstimator::Redundancy => stats.expected[g],
                VarianceEstimator::MaximumLikelihood => stats.expected[g] / stats.redundancy[g] * layout.rows[g] as f64,
            };
            let raw = stats.chi2_nominal[g] / denominator;
            let new = if raw.is_finite() { raw.clamp(lo, hi) } else { hi };
            clamped[g] = new != raw;
            change = change.max((new / sigma2[g] - 1.0).abs());
            sigma2[g] = new;
        }
        iterations += 1;
        history.push(sigma2.clone());
        converged = change < options.tolerance;
    }
}

fn check_options(o: &VarianceComponentOptions, groups: usize) -> Result<(), VarianceComponentError> {
    let bad = |m: String| Err(VarianceComponentError::BadOptions(m));
    let (lo, hi) = o.variance_factor_bounds;
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
        return bad(format!("variance_factor_bounds ({lo}, {hi}): expected finite 0 < lower ≤ upper"));
    }
    if !(o.tolerance.is_finite() && o.tolerance > 0.0) {
        return bad(format!("tolerance {}: expected a finite value > 0", o.tolerance));
    }
    if !(o.min_redundancy.is_finite() && o.min_redundancy > 0.0) {
        return bad(format!("min_redundancy {}: expected a finite value > 0", o.min_redundancy));
    }
    if let Some(v) = &o.initial_variance_factors {
        if v.len() != groups {
            return bad(format!("{} initial variance factors for {groups} groups", v.len()));
        }
        if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x > 0.0)) {
            return bad(format!("initial variance factor {x}: expected a finite value > 0"));
        }
    }
    Ok(())
}

/// The graph of `graph`'s factors with row `i` of group `g` scaled by `1/σ_g` (and, if
/// `weights` is given, by `√w_f` with the kernel dropped).
fn reweighted(
    graph: &Arc<FactorGraph>,
    layout: &Layout,
    sigma2: &[f64],
    weights: Option<&[f64]>,
) -> Result<FactorGraph, EngineError> {
    let mut out = FactorGraph::new();
    for (fi, rows) in layout.row_group.iter().enumerate() {
        let w = weights.map_or(1.0, |w| w[fi].max(ROBUST_WEIGHT_FLOOR).sqrt());
        let scale: Vec<f64> = rows.iter().map(|g| w / g.map_or(1.0, |g| sigma2[g].sqrt())).collect();
        let f = RowScaledFactor::new(graph.clone(), fi, scale, weights.is_none())
            .map_err(|e| EngineError::BadFactor { factor: fi, message: e.to_string() })?;
        out.add(f);
    }
    Ok(out)
}

/// Robust weights are floored at this value in the weighted model of the estimate.
const ROBUST_WEIGHT_FLOOR: f64 = 1e-12;

/// Redundancy and nominal χ² of every group at `values`, with the factors `sigma2` applied
/// (module documentation, "Computing the redundancies").
fn group_statistics(
    graph: &Arc<FactorGraph>,
    layout: &Layout,
    sigma2: &[f64],
    values: &Values,
    fixed: &[Key],
    solver: &SolverOptions,
) -> Result<GroupStats, EngineError> {
    // Robust weights at the solution, with the current factors.
    let mut weights = vec![1.0; graph.len()];
    let mut kappa = vec![1.0; graph.len()];
    let mut kappa_cache: Vec<(RobustKernel, usize, f64)> = Vec::new();
    let mut any_kernel = false;
    for (fi, f) in graph.factors().iter().enumerate() {
        let Some(kernel) = f.robust_kernel() else { continue };
        any_kernel = true;
        let vars = factor_variables(graph, fi, values)?;
        let mut r = vec![0.0; f.residual_dim()];
        f.evaluate(&vars, &mut r, None).map_err(|e| EngineError::BadFactor { factor: fi, message: e.to_string() })?;
        f.noise_model().whiten(&mut r);
        let s: f64 = r.iter().zip(&layout.row_group[fi]).map(|(x, g)| x * x / g.map_or(1.0, |g| sigma2[g])).sum();
        weights[fi] = kernel.evaluate(s)[1];
        let m = f.residual_dim();
        kappa[fi] = match kappa_cache.iter().find(|(k, d, _)| k == kernel && *d == m) {
            Some(c) => c.2,
            None => {
                let c = consistency_factor(kernel, m);
                kappa_cache.push((*kernel, m, c));
                c
            }
        };
    }
    let weighted = reweighted(graph, layout, sigma2, if any_kernel { Some(&weights) } else { None })?;
    let opt = Optimizer::new(&weighted, values, fixed, solver.clone())?;
    let st = &opt.structure;
    // Block, scalar offset and dimension of every free variable of the problem.
    let mut blocks_of: HashMap<Key, usize> = HashMap::new();
    let mut key_of_block = vec![Key(0); st.block_dims.len()];
    for (i, k) in opt.keys.iter().enumerate() {
        if let Some(b) = opt.var_block[i] {
            blocks_of.insert(*k, b as usize);
            key_of_block[b as usize] = *k;
        }
    }
    // Whitened residual and free-column Jacobian of every factor; H = Σ J̃ᵀ J̃ by blocks.
    let mut linear: Vec<FactorLinearization> = Vec::with_capacity(weighted.len());
    let mut h: HashMap<(usize, usize), DMatrix<f64>> = HashMap::new();
    for (fi, f) in weighted.factors().iter().enumerate() {
        let vars = factor_variables(&weighted, fi, values)?;
        let m = f.residual_dim();
        let width: usize = vars.iter().map(|v| v.dim()).sum();
        let mut r = vec![0.0; m];
        let mut jac = DMatrix::<f64>::zeros(m, width);
        f.evaluate(&vars, &mut r, Some(jac.as_view_mut()))
            .map_err(|e| EngineError::BadFactor { factor: fi, message: e.to_string() })?;
        f.noise_model().whiten(&mut r);
        f.noise_model().whiten_jacobian(jac.as_view_mut());
        // (block, column in `jf`) of each free variable; `jf` keeps the free columns only.
        let mut free = Vec::new();
        let mut keep = Vec::with_capacity(width);
        let mut local = 0;
        for (k, v) in f.keys().iter().zip(&vars) {
            if let Some(&b) = blocks_of.get(k) {
                free.push((b, keep.len()));
                keep.extend(local..local + v.dim());
            }
            local += v.dim();
        }
        let jf = DMatrix::from_fn(m, keep.len(), |i, c| jac[(i, keep[c])]);
        if jf.iter().chain(&r).any(|x| !x.is_finite()) {
            return Err(EngineError::BadFactor {
                factor: fi,
                message: format!("{}: residual or Jacobian not finite at the solution", f.type_name()),
            });
        }
        for &(ba, oa) in &free {
            for &(bb, ob) in &free {
                if ba <= bb {
                    let (da, db) = (st.block_dims[ba], st.block_dims[bb]);
                    let prod = jf.columns(oa, da).transpose() * jf.columns(ob, db);
                    *h.entry((ba, bb)).or_insert_with(|| DMatrix::zeros(da, db)) += prod;
                }
            }
        }
        linear.push((r, jf, free));
    }
    let z = SelectedInverse::new(&st.block_dims, &st.block_col_ptr, &st.block_rows, &h)
        .map_err(|b| EngineError::Indeterminate { keys: vec![key_of_block[b]] })?;
    let ng = sigma2.len();
    let mut stats = GroupStats {
        redundancy: vec![0.0; ng],
        expected: vec![0.0; ng],
        chi2_nominal: vec![0.0; ng],
        total_rows: layout.row_group.iter().map(|r| r.len()).sum(),
        free_parameters: st.n,
    };
    for (fi, (r, jf, free)) in linear.iter().enumerate() {
        if !grouped(&layout.row_group[fi]) {
            continue;
        }
        // Σ_f: the joint covariance of the factor's free variables.
        let mut sigma_f = DMatrix::<f64>::zeros(jf.ncols(), jf.ncols());
        for &(ba, oa) in free {
            for &(bb, ob) in free {
                let block =
                    z.block(ba, bb).ok_or_else(|| EngineError::Linear("selected inverse lacks a block".into()))?;
                sigma_f.view_mut((oa, ob), (block.nrows(), block.ncols())).copy_from(&block);
            }
        }
        let js = jf * &sigma_f;
        for (i, g) in layout.row_group[fi].iter().enumerate() {
            let Some(g) = *g else { continue };
            let hi = js.row(i).dot(&jf.row(i));
            stats.redundancy[g] += 1.0 - hi;
            stats.expected[g] += kappa[fi] * (1.0 - hi);
            // r is whitened by √w W / σ_g: the nominal χ² is σ_g² times its square.
            stats.chi2_nominal[g] += r[i] * r[i] * sigma2[g];
        }
    }
    if stats.redundancy.iter().chain(&stats.expected).chain(&stats.chi2_nominal).any(|x| !x.is_finite()) {
        return Err(EngineError::Linear("redundancy numbers are not finite".into()));
    }
    Ok(stats)
}

/// The variables of factor `fi` of `graph` in `values`.
fn factor_variables<'v>(
    graph: &FactorGraph,
    fi: usize,
    values: &'v Values,
) -> Result<Vec<&'v dyn Variable>, EngineError> {
    let f = &graph.factors()[fi];
    f.keys()
        .iter()
        .map(|k| {
            values.get_dyn(*k).ok_or_else(|| EngineError::MissingVariable {
                factor: fi,
                type_name: f.type_name().to_string(),
                key: *k,
            })
        })
        .collect()
}

/// `κ = E[ρ'(s) s] / m` for `s ~ χ²_m`: the expected weighted squared norm per row of an
/// `m`-row factor whose whitened residual is standard normal (1 without a kernel). The χ²
/// density's normalization cancels in the ratio of two integrals over `t = √s`, done by
/// Simpson's rule on `[0, √m + 12]`.
fn consistency_factor(kernel: &RobustKernel, m: usize) -> f64 {
    const N: usize = 4000;
    let top = (m as f64).sqrt() + 12.0;
    let step = top / N as f64;
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..=N {
        let t = i as f64 * step;
        let w = if i == 0 || i == N {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let density = t.powi(m as i32 - 1) * (-0.5 * t * t).exp();
        let s = t * t;
        num += w * density * kernel.evaluate(s)[1] * s;
        den += w * density;
    }
    let k = num / (den * m as f64);
    if k.is_finite() && k > 0.0 {
        k
    } else {
        1.0
    }
}

/// A factor at the solution: whitened residual, Jacobian of its free variables, and
/// `(block, first column)` of each free variable in it.
type FactorLinearization = (Vec<f64>, DMatrix<f64>, Vec<(usize, usize)>);

/// `true` if some row of the factor is in a group.
fn grouped(rows: &[Option<usize>]) -> bool {
    rows.iter().any(|g| g.is_some())
}
