//! `rigcal solve`: optimize a pose graph (g2o) or a bundle-adjustment problem (BAL) and report
//! what the solver did.
//!
//! The format is chosen by the extension (`.g2o`, `.bal`), else by the content (a BAL file
//! starts with three integers). Pose graphs hold their `FIX` vertices (or else the first
//! vertex) fixed; BAL problems are solved with the gauge free, as Ceres's bundle adjuster.

use rigcal_engine::{EngineError, FactorGraph, Key, Optimizer, SolverOptions, Summary, Values};
use rigcal_factors::bal::{self, BalError, BalProblem};
use rigcal_factors::g2o::{self, G2oError, NonPositiveDefinite};
use rigcal_solvers::chordal_initialization::chordal_initialization_interruptible;
use serde::Serialize;
use std::path::Path;
use thiserror::Error;

/// Failures of a solve run. `Input` errors mean the file is at fault (exit code 2).
#[derive(Debug, Error)]
pub enum SolveError {
    /// The input file is unreadable or malformed (g2o).
    #[error(transparent)]
    Input(#[from] G2oError),
    /// The input file is unreadable or malformed (BAL).
    #[error(transparent)]
    BalInput(#[from] BalError),
    /// The problem could not be solved.
    #[error(transparent)]
    Engine(#[from] EngineError),
    /// Ctrl-C stopped the solve (exit code 130; nothing is written).
    #[error(transparent)]
    Interrupted(#[from] crate::interrupt::Interrupted),
}

impl SolveError {
    /// `true` if the input file is at fault (exit code 2).
    pub fn is_input_error(&self) -> bool {
        matches!(self, SolveError::Input(_) | SolveError::BalInput(_))
    }
}

/// A problem read from a file.
#[derive(Debug)]
pub enum Problem {
    /// A g2o pose graph.
    PoseGraph(g2o::G2oGraph),
    /// A BAL bundle-adjustment problem.
    Bundle(BalProblem),
}

impl Problem {
    /// The factors.
    pub fn graph(&self) -> &FactorGraph {
        match self {
            Problem::PoseGraph(g) => &g.graph,
            Problem::Bundle(b) => &b.graph,
        }
    }
    /// The values as read.
    pub fn values(&self) -> &Values {
        match self {
            Problem::PoseGraph(g) => &g.values,
            Problem::Bundle(b) => &b.values,
        }
    }
    /// Edges whose information matrix was projected (pose graphs only).
    pub fn projected_edges(&self) -> usize {
        match self {
            Problem::PoseGraph(g) => g.projected_edges,
            Problem::Bundle(_) => 0,
        }
    }
    /// `true` for a 3D pose graph (the chordal initialization applies).
    pub fn is_3d_pose_graph(&self) -> bool {
        matches!(self, Problem::PoseGraph(g) if g.is_3d)
    }
    /// The problem with `values` in its own file format.
    pub fn to_file_string(&self, values: &Values, fixed: &[Key]) -> Result<String, String> {
        match self {
            Problem::PoseGraph(g) => g2o::to_string(&g.graph, values, fixed),
            Problem::Bundle(b) => bal::to_string(b, values).map_err(|e| e.to_string()),
        }
    }
}

/// Reads a g2o or BAL file (see the module documentation for how the format is chosen).
pub fn read_problem(path: &Path, policy: NonPositiveDefinite) -> Result<Problem, SolveError> {
    let text = std::fs::read_to_string(path).map_err(|error| G2oError::Io { path: path.to_path_buf(), error })?;
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
    let is_bal = match ext.as_deref() {
        Some("g2o") => false,
        Some("bal") => true,
        _ => bal::looks_like_bal(&text),
    };
    Ok(if is_bal {
        Problem::Bundle(bal::parse(&text, path)?)
    } else {
        Problem::PoseGraph(g2o::parse(&text, path, policy)?)
    })
}

/// The result of a solve: its summary and the optimized values.
pub struct SolveOutcome {
    /// The solver summary.
    pub summary: Summary,
    /// The optimized values.
    pub values: Values,
    /// The problem as read.
    pub problem: Problem,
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

/// LM's initial damping for bundle adjustment: Ceres's default initial trust region (1e4).
pub const BUNDLE_ADJUSTMENT_INITIAL_DAMPING: f64 = 1e-4;

/// Reads `path`; for a pose graph fixes the `FIX` vertices (or else the first vertex) and
/// optionally re-initializes; solves.
pub fn solve_file(
    path: &Path,
    policy: NonPositiveDefinite,
    init: Initialization,
    mut options: SolverOptions,
    initial_damping: Option<f64>,
) -> Result<SolveOutcome, SolveError> {
    let problem = read_problem(path, policy)?;
    crate::interrupt::check()?;
    options.initial_damping = initial_damping.unwrap_or(match problem {
        Problem::PoseGraph(_) => SolverOptions::default().initial_damping,
        Problem::Bundle(_) => BUNDLE_ADJUSTMENT_INITIAL_DAMPING,
    });
    let fixed = match &problem {
        Problem::PoseGraph(g) if g.fixed.is_empty() => g.values.keys().take(1).collect(),
        Problem::PoseGraph(g) => g.fixed.clone(),
        Problem::Bundle(_) => Vec::new(),
    };
    let (graph, values) = (problem.graph(), problem.values());
    let started = std::time::Instant::now();
    let file_cost = graph.cost(values)?;
    // Ctrl-C is polled between the chordal initialization's linear solves.
    let chordal_initialization = |graph, values, fixed: &[Key]| {
        chordal_initialization_interruptible(graph, values, fixed, &crate::interrupt::requested).map_err(|e| match e {
            EngineError::Interrupted => SolveError::Interrupted(crate::interrupt::Interrupted),
            e => SolveError::Engine(e),
        })
    };
    let start = match init {
        Initialization::Chordal if problem.is_3d_pose_graph() => chordal_initialization(graph, values, &fixed)?,
        Initialization::Auto if problem.is_3d_pose_graph() => {
            let chordal = chordal_initialization(graph, values, &fixed)?;
            if graph.cost(&chordal)? < file_cost {
                chordal
            } else {
                values.clone()
            }
        }
        _ => values.clone(),
    };
    let init_seconds = started.elapsed().as_secs_f64();
    crate::interrupt::check()?;
    let mut opt = Optimizer::new(graph, &start, &fixed, options)?;
    let interrupted = crate::interrupt::requested;
    opt.set_interrupt(&interrupted);
    let summary = opt.run()?.clone();
    crate::interrupt::check()?;
    let mut values = start;
    opt.update_values(&mut values);
    drop(opt);
    Ok(SolveOutcome { summary, values, problem, fixed, init_seconds, file_cost })
}
