//! Minimizers of `F(x) = 0.5 Σ_f ρ_f(‖W_f r_f(x)‖²)`: Levenberg-Marquardt, Gauss-Newton and
//! Powell's dogleg, on one shared linearization machinery.
//!
//! The minimizers receive the cost of the linearization [`Optimizer::run`] made at the start
//! and relinearize only after an accepted step.
//!
//! Every iteration linearizes all factors at `x` (in parallel; each factor writes its own
//! buffers, which are then added into `H = Σ J̃ᵀ J̃` and `g = Σ J̃ᵀ r̃` in factor order, so the
//! result is bit-identical for any thread count), then the chosen method computes a step `δ`
//! from `H`, `g`, tries `x ⊕ δ` and accepts or rejects it. Variables held fixed have no columns.
//! `J̃, r̃` are the whitened and robust-corrected Jacobian and residual
//! (see [`crate::robust`]).
//!
//! Stopping criteria (each named in [`Termination`]):
//! * relative cost decrease of an accepted step `(F_k − F_{k+1}) / F_k < function_tolerance`,
//! * gradient `‖g‖_∞ < gradient_tolerance`,
//! * step `‖δ‖ ≤ step_tolerance · (‖δ‖-scale of x)` (here `‖δ‖₂ ≤ step_tolerance · (1 + ‖x‖)`,
//!   with `‖x‖` the norm of the Euclidean parts, as Ceres's parameter tolerance),
//! * the cost reaching `absolute_cost_tolerance`,
//! * iteration limit, or the damping / trust region reaching its limit.

mod dogleg;
mod gauss_newton;
mod levenberg_marquardt;
mod linearization;

use crate::error::EngineError;
use crate::graph::FactorGraph;
use crate::key::Key;
use crate::linear::solver::{LinearSolver, LinearSolverKind};
use crate::linear::structure::BlockStructure;
use crate::values::Values;
use crate::variable::Variable;
use linearization::Linearization;
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use std::time::Instant;

/// Which minimizer to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SolverKind {
    /// Levenberg-Marquardt with Nielsen's damping update (default).
    #[default]
    LevenbergMarquardt,
    /// Undamped Gauss-Newton; stops (without accepting) at the first step that raises the cost.
    GaussNewton,
    /// Powell's dogleg trust region.
    Dogleg,
}

/// A minimizer name that is none of `lm` / `levenberg-marquardt`, `gn` / `gauss-newton`,
/// `dogleg` / `dl` (the name as compared: lower case).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown solver '{0}': expected lm, gn or dogleg")]
pub struct UnknownSolver(pub String);

impl std::str::FromStr for SolverKind {
    type Err = UnknownSolver;
    fn from_str(s: &str) -> Result<Self, UnknownSolver> {
        match s.to_ascii_lowercase().as_str() {
            "lm" | "levenberg-marquardt" | "levenberg_marquardt" => Ok(SolverKind::LevenbergMarquardt),
            "gn" | "gauss-newton" | "gauss_newton" => Ok(SolverKind::GaussNewton),
            "dogleg" | "dl" => Ok(SolverKind::Dogleg),
            other => Err(UnknownSolver(other.to_string())),
        }
    }
}

/// Options of a solve.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverOptions {
    /// The minimizer.
    pub solver: SolverKind,
    /// The linear solver of each step (Schur complement for bundle adjustment under `auto`).
    pub linear_solver: LinearSolverKind,
    /// Maximum number of iterations (accepted or final steps).
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub function_tolerance: f64,
    /// Stop when `‖g‖_∞` falls below this.
    pub gradient_tolerance: f64,
    /// Stop when `‖δ‖ ≤ step_tolerance (1 + ‖x‖)`.
    pub step_tolerance: f64,
    /// Stop when the cost falls below this.
    pub absolute_cost_tolerance: f64,
    /// LM: initial damping `μ` (relative to `diag(H)`).
    pub initial_damping: f64,
    /// LM: the smallest factor by which a very successful step lowers `μ` (Nielsen's rule
    /// `max(1/3, 1 − (2ϱ − 1)³)` uses 1/3; 0.1 reaches Gauss-Newton's quadratic convergence
    /// sooner on pose graphs, while rejected steps still raise `μ` as usual).
    pub min_damping_decrease: f64,
    /// LM: give up when `μ` exceeds this.
    pub max_damping: f64,
    /// LM: lower clamp of `diag(H)` used for damping.
    pub min_diagonal: f64,
    /// Dogleg: initial trust-region radius.
    pub initial_trust_radius: f64,
    /// Threads for linearization and factorization (1 = sequential; 0 = all cores).
    pub threads: usize,
    /// Keep a per-iteration log in the summary.
    pub record_iterations: bool,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            solver: SolverKind::LevenbergMarquardt,
            linear_solver: LinearSolverKind::Auto,
            max_iterations: 100,
            function_tolerance: 1e-6,
            gradient_tolerance: 1e-10,
            step_tolerance: 1e-10,
            absolute_cost_tolerance: 0.0,
            initial_damping: 1e-8,
            min_damping_decrease: 0.1,
            max_damping: 1e32,
            min_diagonal: 1e-6,
            initial_trust_radius: 1.0,
            threads: 1,
            record_iterations: false,
        }
    }
}

/// Why a solve stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The relative cost decrease fell below `function_tolerance`.
    FunctionTolerance,
    /// The gradient fell below `gradient_tolerance`.
    GradientTolerance,
    /// The step fell below `step_tolerance`.
    StepTolerance,
    /// The cost fell below `absolute_cost_tolerance`.
    CostTolerance,
    /// `max_iterations` reached.
    MaxIterations,
    /// LM damping exceeded `max_damping` / dogleg radius collapsed: no step lowers the cost.
    DampingLimit,
    /// Gauss-Newton: the undamped step raised the cost (it was not taken).
    CostIncreased,
    /// Gauss-Newton: the normal equations were singular.
    SingularSystem,
    /// The run was interrupted by the caller.
    Interrupted,
}

impl Termination {
    /// One sentence saying which criterion ended the run.
    pub fn description(self) -> &'static str {
        match self {
            Termination::FunctionTolerance => "the relative cost decrease fell below function_tolerance",
            Termination::GradientTolerance => "the gradient fell below gradient_tolerance",
            Termination::StepTolerance => "the step fell below step_tolerance",
            Termination::CostTolerance => "the cost fell below absolute_cost_tolerance",
            Termination::MaxIterations => "the iteration limit (max_iterations) was reached",
            Termination::DampingLimit => "no step lowered the cost up to the damping / trust-region limit",
            Termination::CostIncreased => "the undamped Gauss-Newton step raised the cost (not taken)",
            Termination::SingularSystem => "the normal equations were singular",
            Termination::Interrupted => "the run was interrupted",
        }
    }
}

impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.description())
    }
}

impl Termination {
    /// `true` for the criteria that mean "converged".
    pub fn converged(self) -> bool {
        matches!(
            self,
            Termination::FunctionTolerance
                | Termination::GradientTolerance
                | Termination::StepTolerance
                | Termination::CostTolerance
        )
    }
}

/// One iteration of the log.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct IterationRecord {
    /// Iteration number (1-based).
    pub iteration: usize,
    /// Cost after the iteration.
    pub cost: f64,
    /// LM damping or dogleg radius used for the accepted step.
    pub damping: f64,
    /// Norm of the accepted step.
    pub step_norm: f64,
    /// Linear solves tried in this iteration (rejected steps + 1).
    pub tries: usize,
}

/// What a solve did.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    /// The minimizer.
    pub solver: SolverKind,
    /// Cost at the initial values.
    pub initial_cost: f64,
    /// Cost at the returned values.
    pub final_cost: f64,
    /// Iterations (outer iterations; each accepted step is one).
    pub iterations: usize,
    /// Linear systems solved (accepted + rejected steps).
    pub linear_solves: usize,
    /// Why it stopped.
    pub termination: Termination,
    /// `termination.converged()`.
    pub converged: bool,
    /// Number of variables (free + fixed).
    pub variables: usize,
    /// Number of fixed variables.
    pub fixed_variables: usize,
    /// Number of factors.
    pub factors: usize,
    /// Scalar dimension of the normal equations.
    pub dimension: usize,
    /// The linear solver used.
    pub linear_solver: LinearSolverKind,
    /// Dimension of the system factorized (the reduced camera system under Schur).
    pub factorized_dimension: usize,
    /// Number of landmark blocks eliminated by the Schur complement (0 without).
    pub eliminated_blocks: usize,
    /// Non-zeros of the upper triangle of `H`.
    pub hessian_nnz: usize,
    /// Non-zeros of the Cholesky factor.
    pub factor_nnz: usize,
    /// `true` if the supernodal factorization was chosen.
    pub supernodal: bool,
    /// Threads used.
    pub threads: usize,
    /// Seconds spent building the structure and the symbolic factorization.
    pub setup_seconds: f64,
    /// Seconds spent linearizing and assembling.
    pub linearize_seconds: f64,
    /// Seconds spent evaluating costs of trial points.
    pub evaluate_seconds: f64,
    /// Seconds spent in numeric factorizations.
    pub factorize_seconds: f64,
    /// Seconds spent in triangular solves.
    pub solve_seconds: f64,
    /// Wall-clock seconds of the whole solve (setup included).
    pub total_seconds: f64,
    /// Per-iteration log (if requested).
    pub log: Vec<IterationRecord>,
    /// Trial steps rejected because a residual or Jacobian was not finite there (the run went
    /// on from the last good point with more damping / a smaller trust region).
    #[serde(default)]
    pub non_finite_steps: usize,
    /// When the normal equations could not be factorized (singular / indefinite even with
    /// the largest damping): the variables whose columns failed, as far as they were located.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub singular_variables: Vec<Key>,
}

/// A prepared problem: structure, symbolic factorization and buffers, built once.
pub struct Optimizer<'g> {
    graph: &'g FactorGraph,
    options: SolverOptions,
    pub(crate) keys: Vec<Key>,
    vars: Vec<Box<dyn Variable>>,
    candidate: Vec<Box<dyn Variable>>,
    /// Block of each variable, `None` if fixed.
    pub(crate) var_block: Vec<Option<u32>>,
    fixed_count: usize,
    lin: Linearization,
    pub(crate) structure: BlockStructure,
    pub(crate) linear: LinearSolver,
    pool: rayon::ThreadPool,
    threads: usize,
    summary: Summary,
    started: Instant,
    interrupt: Option<&'g (dyn Fn() -> bool + Sync)>,
}

impl<'g> Optimizer<'g> {
    /// Prepares a problem: the initial values of every variable the factors use, and the keys
    /// held fixed (gauge). Checks that every key has a value of a suitable dimension.
    pub fn new(
        graph: &'g FactorGraph,
        initial: &Values,
        fixed: &[Key],
        options: SolverOptions,
    ) -> Result<Self, EngineError> {
        let started = Instant::now();
        let fixed_set: HashSet<Key> = fixed.iter().copied().collect();
        for k in &fixed_set {
            if !initial.contains(*k) {
                return Err(EngineError::UnknownFixedKey(*k));
            }
        }
        // Variables in the order of `initial`, restricted to the ones the factors use.
        let used: HashSet<Key> = graph.factors().iter().flat_map(|f| f.keys().iter().copied()).collect();
        let mut keys = Vec::new();
        let mut vars: Vec<Box<dyn Variable>> = Vec::new();
        let mut index: HashMap<Key, usize> = HashMap::new();
        for (k, v) in initial.iter() {
            if used.contains(&k) {
                index.insert(k, keys.len());
                keys.push(k);
                vars.push(v.clone_box());
            }
        }
        let mut var_block = Vec::with_capacity(keys.len());
        let mut block_dims = Vec::new();
        for (k, v) in keys.iter().zip(&vars) {
            if fixed_set.contains(k) {
                var_block.push(None);
            } else {
                var_block.push(Some(block_dims.len() as u32));
                block_dims.push(v.dim());
            }
        }
        let mut factor_vars = Vec::with_capacity(graph.len());
        let mut factor_blocks = Vec::with_capacity(graph.len());
        let mut factor_dims = Vec::with_capacity(graph.len());
        for (fi, f) in graph.factors().iter().enumerate() {
            let mut idx = Vec::with_capacity(f.keys().len());
            for (pos, k) in f.keys().iter().enumerate() {
                let Some(&i) = index.get(k) else {
                    return Err(EngineError::MissingVariable {
                        factor: fi,
                        type_name: f.type_name().to_string(),
                        key: *k,
                    });
                };
                if f.keys()[..pos].contains(k) {
                    return Err(EngineError::BadFactor {
                        factor: fi,
                        message: format!("variable {k} appears twice in the factor"),
                    });
                }
                idx.push(i);
            }
            if f.noise_model().dim() != f.residual_dim() {
                return Err(EngineError::BadFactor {
                    factor: fi,
                    message: format!(
                        "{}: noise model has dimension {}, residual {}",
                        f.type_name(),
                        f.noise_model().dim(),
                        f.residual_dim()
                    ),
                });
            }
            factor_blocks.push(idx.iter().map(|&i| var_block[i]).collect::<Vec<_>>());
            factor_dims.push(idx.iter().map(|&i| vars[i].dim()).collect::<Vec<_>>());
            factor_vars.push(idx);
        }
        let (structure, slots) = BlockStructure::new(block_dims, &factor_blocks, &factor_dims);
        let threads = if options.threads == 0 { rayon::current_num_threads() } else { options.threads };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| EngineError::Linear(format!("thread pool: {e}")))?;
        // Landmark blocks a Schur complement may eliminate: free Point3 variables, greedily,
        // such that no factor couples two of them.
        let mut eliminable = vec![false; structure.block_dims.len()];
        if options.linear_solver != LinearSolverKind::SparseCholesky {
            let mut dropped = vec![false; structure.block_dims.len()];
            for (vi, v) in vars.iter().enumerate() {
                let Some(b) = var_block[vi] else { continue };
                if crate::variable::downcast::<crate::variable::Point3>(v.as_ref()).is_some() {
                    eliminable[b as usize] = true;
                }
            }
            for blocks in &factor_blocks {
                let mut seen = false;
                for b in blocks.iter().flatten() {
                    if eliminable[*b as usize] && !dropped[*b as usize] {
                        if seen {
                            dropped[*b as usize] = true;
                        }
                        seen = true;
                    }
                }
            }
            // A landmark dropped to another keeps its block (it is solved with the cameras).
            for (e, c) in eliminable.iter_mut().zip(&dropped) {
                *e &= !c;
            }
        }
        let linear = LinearSolver::new(&structure, options.linear_solver, &eliminable)?;
        let eliminated_blocks = if linear.kind() == LinearSolverKind::SparseCholesky {
            0
        } else {
            eliminable.iter().filter(|&&e| e).count()
        };
        let lin = Linearization::new(graph, factor_vars, slots, &structure);
        let fixed_count = var_block.iter().filter(|b| b.is_none()).count();
        let summary = Summary {
            solver: options.solver,
            initial_cost: f64::NAN,
            final_cost: f64::NAN,
            iterations: 0,
            linear_solves: 0,
            termination: Termination::MaxIterations,
            converged: false,
            variables: keys.len(),
            fixed_variables: fixed_count,
            factors: graph.len(),
            dimension: structure.n,
            linear_solver: linear.kind(),
            factorized_dimension: linear.factorized_dimension(&structure),
            eliminated_blocks,
            hessian_nnz: structure.nnz(),
            factor_nnz: linear.factor_nnz(),
            supernodal: linear.supernodal(),
            threads,
            setup_seconds: started.elapsed().as_secs_f64(),
            linearize_seconds: 0.0,
            evaluate_seconds: 0.0,
            factorize_seconds: 0.0,
            solve_seconds: 0.0,
            total_seconds: 0.0,
            log: Vec::new(),
            non_finite_steps: 0,
            singular_variables: Vec::new(),
        };
        let candidate = vars.clone();
        Ok(Self {
            graph,
            options,
            keys,
            vars,
            candidate,
            var_block,
            fixed_count,
            lin,
            structure,
            linear,
            pool,
            threads,
            summary,
            started,
            interrupt: None,
        })
    }

    /// A callback polled once per iteration; when it returns `true` the solve stops with
    /// [`Termination::Interrupted`] at the last accepted point.
    pub fn set_interrupt(&mut self, f: &'g (dyn Fn() -> bool + Sync)) {
        self.interrupt = Some(f);
    }

    /// Replaces the current values of the problem's variables by those in `values` (same
    /// keys and types; keys of `values` the problem does not use are ignored), keeping the
    /// structure and the symbolic factorization: a problem with the same factors is re-solved
    /// from another point, or a linear problem with other constants, at no setup cost.
    pub fn set_values(&mut self, values: &Values) -> Result<(), EngineError> {
        for (k, x) in self.keys.iter().zip(self.vars.iter_mut()) {
            let v = values.get_dyn(*k).ok_or(EngineError::MissingValue(*k))?;
            if !x.assign(v) {
                return Err(EngineError::MissingValue(*k));
            }
        }
        Ok(())
    }

    /// Runs the configured minimizer from the current values. Counters and times of the
    /// summary are those of this run (setup time excepted).
    pub fn run(&mut self) -> Result<&Summary, EngineError> {
        let s = &mut self.summary;
        (s.iterations, s.linear_solves) = (0, 0);
        (s.linearize_seconds, s.evaluate_seconds, s.factorize_seconds, s.solve_seconds) = (0.0, 0.0, 0.0, 0.0);
        s.log.clear();
        s.non_finite_steps = 0;
        s.singular_variables.clear();
        let setup = std::time::Duration::from_secs_f64(s.setup_seconds);
        self.started = Instant::now().checked_sub(setup).unwrap_or_else(Instant::now);
        // The first linearization also gives the initial cost: no separate evaluation.
        let cost = self.linearize();
        if !cost.is_finite() {
            let factor = self.lin.first_non_finite().unwrap_or(0);
            return Err(EngineError::NonFiniteInitialCost {
                factor,
                type_name: self.graph.factors()[factor].type_name().to_string(),
            });
        }
        self.summary.initial_cost = cost;
        let (termination, final_cost) = match self.options.solver {
            SolverKind::LevenbergMarquardt => levenberg_marquardt::run(self, cost)?,
            SolverKind::GaussNewton => gauss_newton::run(self, cost)?,
            SolverKind::Dogleg => dogleg::run(self, cost)?,
        };
        self.summary.termination = termination;
        self.summary.converged = termination.converged();
        self.summary.final_cost = final_cost;
        self.summary.total_seconds = self.started.elapsed().as_secs_f64();
        Ok(&self.summary)
    }

    /// The summary of the last run.
    pub fn summary(&self) -> &Summary {
        &self.summary
    }

    /// The current values (the optimum after [`Optimizer::run`]), in the order of the
    /// initial values, restricted to the variables the factors use.
    pub fn values(&self) -> Values {
        let mut v = Values::new();
        for (k, x) in self.keys.iter().zip(&self.vars) {
            v.insert_or_assign_boxed(*k, x.clone_box());
        }
        v
    }

    /// Writes the current values into `values` (replacing the entries of the optimized keys).
    pub fn update_values(&self, values: &mut Values) {
        for (k, x) in self.keys.iter().zip(&self.vars) {
            match values.get_mut_boxed(*k) {
                Some(slot) => {
                    if !slot.assign(x.as_ref()) {
                        *slot = x.clone_box();
                    }
                }
                None => values.insert_or_assign_boxed(*k, x.clone_box()),
            }
        }
    }

    /// The cost `0.5 Σ ρ(‖W r‖²)` at the current values.
    pub fn cost_at_current(&mut self) -> Result<f64, EngineError> {
        let (graph, vars) = (self.graph, &self.vars);
        let costs = self.pool.install(|| self.lin.costs(graph, vars));
        let mut total = 0.0;
        for (fi, c) in costs.iter().enumerate() {
            if !c.is_finite() {
                return Err(EngineError::NonFiniteInitialCost {
                    factor: fi,
                    type_name: graph.factors()[fi].type_name().to_string(),
                });
            }
            total += c;
        }
        Ok(total)
    }

    // ---- shared steps used by the minimizers ----

    /// Linearizes at the current values and assembles `H`, `g`. Returns the cost.
    pub(crate) fn linearize(&mut self) -> f64 {
        let t = Instant::now();
        let (graph, vars, structure) = (self.graph, &self.vars, &self.structure);
        let lin = &mut self.lin;
        self.pool.install(|| lin.linearize(graph, vars));
        let cost = self.lin.assemble(structure);
        self.summary.linearize_seconds += t.elapsed().as_secs_f64();
        cost
    }

    /// Cost at `x ⊕ δ` (into the candidate buffer); `+∞` if not finite or undefined, or if
    /// `δ` itself is not finite (an ill-conditioned factorization).
    fn cost_at_step(&mut self, delta: &[f64]) -> f64 {
        if delta.iter().any(|d| !d.is_finite()) {
            self.summary.non_finite_steps += 1;
            return f64::INFINITY;
        }
        let t = Instant::now();
        for (i, (c, x)) in self.candidate.iter_mut().zip(&self.vars).enumerate() {
            c.assign(x.as_ref());
            if let Some(b) = self.var_block[i] {
                let o = self.structure.block_offsets[b as usize];
                let d = self.structure.block_dims[b as usize];
                c.retract(&delta[o..o + d]);
            }
        }
        let (graph, cand) = (self.graph, &self.candidate);
        let costs = self.pool.install(|| self.lin.costs(graph, cand));
        let mut total = 0.0;
        for c in costs {
            total += c;
        }
        self.summary.evaluate_seconds += t.elapsed().as_secs_f64();
        if total.is_finite() {
            total
        } else {
            self.summary.non_finite_steps += 1;
            f64::INFINITY
        }
    }

    /// Makes the last candidate the current point.
    fn accept_candidate(&mut self) {
        std::mem::swap(&mut self.vars, &mut self.candidate);
    }

    /// Makes the last candidate the current point and linearizes there; returns the cost.
    /// If a residual or Jacobian is not finite at the candidate (a factor whose derivative is
    /// undefined there, although its cost was finite) the step is taken back: the previous
    /// point and its linearization are restored, the step is counted in
    /// [`Summary::non_finite_steps`] and `None` is returned (the caller rejects the step).
    fn accept_candidate_and_linearize(&mut self) -> Option<f64> {
        std::mem::swap(&mut self.vars, &mut self.candidate);
        let cost = self.linearize();
        if cost.is_finite() {
            return Some(cost);
        }
        std::mem::swap(&mut self.vars, &mut self.candidate);
        self.linearize();
        self.summary.non_finite_steps += 1;
        None
    }

    /// Records the variables of a failed factorization (see [`Summary::singular_variables`]):
    /// those with a column that no factor constrains (a zero diagonal of `H`), or else the
    /// variable of the column where the factorization failed (the pivot a sparse supernodal
    /// factorization reports can lie past the deficient column, so the diagonal is looked at
    /// first).
    fn record_singular(&mut self, column: usize) {
        let unconstrained = self.lin.unconstrained_columns();
        let columns = if unconstrained.is_empty() { vec![column] } else { unconstrained };
        self.summary.singular_variables = self.keys_of_columns(&columns);
    }

    /// Factorizes `H + μ diag(D)` (μ = 0: `H`), with `D = clamp(diag H, min_diagonal, 1e32)`.
    pub(crate) fn factorize_damped(&mut self, mu: f64) -> Result<(), usize> {
        let t = Instant::now();
        let min_diag = self.options.min_diagonal;
        self.lin.apply_damping(&self.structure, mu, min_diag);
        let (linear, structure, hessian) = (&mut self.linear, &self.structure, &self.lin.hessian);
        let r = self.pool.install(|| linear.factorize(structure, hessian));
        self.summary.factorize_seconds += t.elapsed().as_secs_f64();
        self.summary.linear_solves += 1;
        r
    }

    /// `δ = −(H + μD)⁻¹ g` with the last factorization, into `out`.
    fn solve_step(&mut self, out: &mut [f64]) {
        let t = Instant::now();
        for (o, g) in out.iter_mut().zip(&self.lin.gradient) {
            *o = -g;
        }
        self.linear.solve_in_place(out);
        self.summary.solve_seconds += t.elapsed().as_secs_f64();
    }

    /// `‖x‖₂` over the Euclidean parts of the free variables (for the step tolerance).
    fn parameter_norm(&self) -> f64 {
        let mut s = 0.0;
        for (i, x) in self.vars.iter().enumerate() {
            if self.var_block[i].is_some() {
                if let Some(v) = crate::variable::downcast::<crate::variable::VectorVariable>(x.as_ref()) {
                    s += v.0.norm_squared();
                } else if let Some(p) = crate::variable::downcast::<crate::lie::SE3>(x.as_ref()) {
                    s += p.translation.norm_squared();
                } else if let Some(p) = crate::variable::downcast::<crate::lie::SE2>(x.as_ref()) {
                    s += p.translation.norm_squared();
                }
            }
        }
        s.sqrt()
    }

    fn interrupted(&self) -> bool {
        self.interrupt.is_some_and(|f| f())
    }

    fn record(&mut self, cost: f64, damping: f64, step_norm: f64, tries: usize) {
        self.summary.iterations += 1;
        if self.options.record_iterations {
            self.summary.log.push(IterationRecord {
                iteration: self.summary.iterations,
                cost,
                damping,
                step_norm,
                tries,
            });
        }
    }

    /// Keys of the variables whose blocks contain the given scalar columns.
    pub(crate) fn keys_of_columns(&self, columns: &[usize]) -> Vec<Key> {
        let mut out = Vec::new();
        for &c in columns {
            let b = self.structure.block_offsets.partition_point(|&o| o <= c).saturating_sub(1);
            if let Some(i) = self.var_block.iter().position(|x| *x == Some(b as u32)) {
                if !out.contains(&self.keys[i]) {
                    out.push(self.keys[i]);
                }
            }
        }
        out
    }

    /// Number of fixed variables.
    pub fn fixed_count(&self) -> usize {
        self.fixed_count
    }

    /// Threads in use.
    pub fn threads(&self) -> usize {
        self.threads
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}
