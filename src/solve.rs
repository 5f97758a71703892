//! `rigcal solve`: optimize a pose graph (g2o) and report what the solver did.

use rigcal_engine::{EngineError, Key, Optimizer, SolverOptions, Summary, Values};
use rigcal_factors::chordal_initialization::chordal_initialization;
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
    /// Seconds spent on the initialization.
    pub init_seconds: f64,
    /// Cost at the file's values (the start unless an initialization replaced it).
    pub file_cost: f64,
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
    /// Wall-clock seconds of the solve (initialization, structure, symbolic analysis and
    /// iterations; parsing excluded).
    pub solve_seconds: f64,
    /// Of which initialization.
    pub init_seconds: f64,
    /// Cost at the file's values (before any initialization).
    pub file_cost: f64,
    /// Number of variables.
    pub variables: usize,
    /// Number of factors.
    pub factors: usize,
    /// Edges whose information matrix was projected to positive definite.
    pub projected_information_matrices: usize,
    /// The full solver summary.
    pub summary: &'a Summary,
}

/// How the solve starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Initialization {
    /// Chordal for 3D graphs when it gives a lower initial cost than the file's values
    /// (the default), else the file's values.
    #[default]
    Auto,
    /// From the values in the file.
    None,
    /// From the chordal relaxation of the rotations, then linear translations (3D graphs; 2D
    /// graphs start from the file).
    Chordal,
}

impl std::str::FromStr for Initialization {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Initialization::Auto),
            "none" => Ok(Initialization::None),
            "chordal" => Ok(Initialization::Chordal),
            other => Err(format!("unknown initialization '{other}': expected auto, none or chordal")),
        }
    }
}

/// Reads `path`, fixes the `FIX` vertices (or else the first vertex), optionally
/// re-initializes, and solves.
pub fn solve_file(
    path: &Path,
    policy: NonPositiveDefinite,
    init: Initialization,
    options: SolverOptions,
) -> Result<SolveOutcome, SolveError> {
    let graph = g2o::read(path, policy)?;
    let fixed = if graph.fixed.is_empty() { graph.values.keys().take(1).collect() } else { graph.fixed.clone() };
    let started = std::time::Instant::now();
    let file_cost = graph.graph.cost(&graph.values)?;
    let start = match init {
        Initialization::Chordal if graph.is_3d => chordal_initialization(&graph.graph, &graph.values, &fixed)?,
        Initialization::Auto if graph.is_3d => {
            let chordal = chordal_initialization(&graph.graph, &graph.values, &fixed)?;
            if graph.graph.cost(&chordal)? < file_cost {
                chordal
            } else {
                graph.values.clone()
            }
        }
        _ => graph.values.clone(),
    };
    let init_seconds = started.elapsed().as_secs_f64();
    let mut opt = Optimizer::new(&graph.graph, &start, &fixed, options)?;
    let summary = opt.run()?.clone();
    let mut values = start;
    opt.update_values(&mut values);
    drop(opt);
    Ok(SolveOutcome { summary, values, graph, fixed, init_seconds, file_cost })
}
