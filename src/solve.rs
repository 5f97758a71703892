//! `rigcal solve`: optimize a pose graph (g2o) and report what the solver did.

use rigcal_engine::{EngineError, Key, Optimizer, SolverOptions, Summary, Values};
use rigcal_factors::g2o::{self, G2oError, NonPositiveDefinite};
use serde::Serialize;
use std::path::Path;
use thiserror::Error;

/// Failures of a solve run. `Input` errors mean the file is at fault (exit code 2).
#[derive(Debug, Error)]
pub enum SolveError {
    /// The input file is unreadable or malformed.
    #[error(transparent)]
    Input(#[from] G2oError),
    /// The problem could not be solved.
    #[error(transparent)]
    Engine(#[from] EngineError),
}

/// The result of a solve: its summary and the optimized values.
pub struct SolveOutcome {
    /// The solver summary.
    pub summary: Summary,
    /// The optimized values.
    pub values: Values,
    /// The graph as read.
    pub graph: g2o::G2oGraph,
    /// The keys held fixed.
    pub fixed: Vec<Key>,
}

/// The JSON report of `rigcal solve --json`.
#[derive(Serialize)]
pub struct SolveReport<'a> {
    /// Input file.
    pub file: String,
    /// Cost at the initial values (0.5 Σ‖whitened r‖²).
    pub initial_cost: f64,
    /// Cost at the optimum.
    pub final_cost: f64,
    /// Outer iterations.
    pub iterations: usize,
    /// Whether a convergence criterion ended the run.
    pub converged: bool,
    /// Why it stopped.
    pub termination: rigcal_engine::Termination,
    /// Wall-clock seconds of the solve (structure, symbolic analysis and iterations; parsing excluded).
    pub solve_seconds: f64,
    /// Number of variables.
    pub variables: usize,
    /// Number of factors.
    pub factors: usize,
    /// Edges whose information matrix was projected to positive definite.
    pub projected_information_matrices: usize,
    /// The full solver summary.
    pub summary: &'a Summary,
}

/// Reads `path`, fixes the `FIX` vertices (or else the first vertex), and solves.
pub fn solve_file(
    path: &Path,
    policy: NonPositiveDefinite,
    options: SolverOptions,
) -> Result<SolveOutcome, SolveError> {
    let graph = g2o::read(path, policy)?;
    let fixed = if graph.fixed.is_empty() { graph.values.keys().take(1).collect() } else { graph.fixed.clone() };
    let mut opt = Optimizer::new(&graph.graph, &graph.values, &fixed, options)?;
    let summary = opt.run()?.clone();
    let mut values = graph.values.clone();
    opt.update_values(&mut values);
    drop(opt);
    Ok(SolveOutcome { summary, values, graph, fixed })
}
