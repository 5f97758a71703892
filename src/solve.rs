//! `rigcal solve`: optimize a pose graph (g2o) or a bundle-adjustment problem (BAL) and report
//! what the solver did.
//!
//! The format is chosen by the extension (`.g2o`, `.bal`), else by the content (a BAL file
//! starts with three integers). Pose graphs hold their `FIX` vertices (or else the first
//! vertex) fixed; BAL problems are solved with the gauge free, as Ceres's bundle adjuster.

use anyhow::Context;
use rigcal_engine::{EngineError, FactorGraph, Key, Optimizer, SolverOptions, Summary, Values};
use rigcal_io::graph::bal::{self, BalError, BalProblem};
use rigcal_io::graph::g2o::{self, G2oError, NonPositiveDefinite};
use rigcal_solvers::chordal_initialization::chordal_initialization_interruptible;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The arguments of `rigcal solve`.
#[derive(Clone, Debug, clap::Args)]
pub struct Args {
    /// The g2o or BAL file (by extension .g2o / .bal, else by content).
    pub file: PathBuf,
    /// Minimizer: lm (Levenberg-Marquardt), gn (Gauss-Newton) or dogleg.
    #[arg(long, default_value = "lm")]
    pub solver: rigcal_engine::SolverKind,
    /// Linear solver: auto (Schur complement of the landmarks for bundle adjustment,
    /// sparse Cholesky otherwise), sparse_cholesky, sparse_schur or dense_schur.
    #[arg(long, default_value = "auto")]
    pub linear_solver: rigcal_engine::LinearSolverKind,
    /// Maximum number of iterations.
    #[arg(long, default_value_t = 100)]
    pub max_iterations: usize,
    /// Threads for linearization and factorization (0 = all cores).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// LM's initial damping relative to diag(H) (default: 1e-8 for pose graphs, whose
    /// first Gauss-Newton steps are good; 1e-4 for bundle adjustment, Ceres's default
    /// initial trust region of 1e4).
    #[arg(long)]
    pub initial_damping: Option<f64>,
    /// Relative cost decrease below which the solve stops.
    #[arg(long, default_value_t = 1e-6)]
    pub function_tolerance: f64,
    /// Start from the file's values (none), from the chordal initialization of a 3D graph
    /// (chordal), or from whichever of the two has the lower cost (auto).
    #[arg(long, default_value = "auto")]
    pub init: Initialization,
    /// Print one JSON object instead of the human summary.
    #[arg(long)]
    pub json: bool,
    /// Print the per-iteration log (cost, damping, step norm).
    #[arg(long)]
    pub verbose: bool,
    /// Write the optimized problem to this file, in the input's format (atomically).
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Replace information matrices that are not positive definite by the nearest
    /// positive-definite matrix (default: reject the file).
    #[arg(long)]
    pub project_information: bool,
}

/// Runs `rigcal solve`: solves the file, writes `--output` and prints the summary (or the JSON
/// report). The errors of the solve are [`SolveError`]s in the chain.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let options = SolverOptions {
        solver: args.solver,
        linear_solver: args.linear_solver,
        max_iterations: args.max_iterations,
        threads: args.threads,
        function_tolerance: args.function_tolerance,
        record_iterations: args.verbose,
        ..SolverOptions::default()
    };
    let policy = if args.project_information { NonPositiveDefinite::Project } else { NonPositiveDefinite::Error };
    if let Some(d) = args.initial_damping {
        anyhow::ensure!(d.is_finite() && d > 0.0, "--initial-damping must be a positive number, got {d}");
    }
    let outcome = solve_file(&args.file, policy, args.init, options, args.initial_damping)?;
    if let Some(out) = &args.output {
        let text = outcome.problem.to_file_string(&outcome.values, &outcome.fixed)?;
        crate::output::write_atomic(out, text.as_bytes()).with_context(|| format!("writing {}", out.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&outcome.report(&args.file))?);
    } else {
        print!("{}", outcome.text(&args.file, args.init, args.output.as_deref()));
    }
    Ok(())
}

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

/// The optimized problem could not be written in its file format.
#[derive(Debug, Error)]
pub enum WriteError {
    /// A g2o pose graph (a value of a type g2o has no vertex for).
    #[error(transparent)]
    PoseGraph(g2o::G2oWriteError),
    /// A BAL problem.
    #[error(transparent)]
    Bundle(BalError),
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
    pub fn to_file_string(&self, values: &Values, fixed: &[Key]) -> Result<String, WriteError> {
        match self {
            Problem::PoseGraph(g) => g2o::to_string(&g.graph, values, fixed).map_err(WriteError::PoseGraph),
            Problem::Bundle(b) => bal::to_string(b, values).map_err(WriteError::Bundle),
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

impl SolveOutcome {
    /// The JSON report of `rigcal solve --json` for the solve of `file`.
    pub fn report(&self, file: &Path) -> SolveReport<'_> {
        let s = &self.summary;
        SolveReport {
            file: file.display().to_string(),
            initial_cost: s.initial_cost,
            final_cost: s.final_cost,
            iterations: s.iterations,
            converged: s.converged,
            termination: s.termination,
            solve_seconds: s.total_seconds + self.init_seconds,
            init_seconds: self.init_seconds,
            file_cost: self.file_cost,
            variables: s.variables,
            factors: s.factors,
            projected_information_matrices: self.problem.projected_edges(),
            summary: s,
        }
    }

    /// The human summary `rigcal solve` prints for the solve of `file` started by `init`, with
    /// `output` the file the result was written to.
    pub fn text(&self, file: &Path, init: Initialization, output: Option<&Path>) -> String {
        let s = &self.summary;
        let (init_seconds, file_cost) = (self.init_seconds, self.file_cost);
        let mut o = String::new();
        let _ = writeln!(
            o,
            "{}: {} variables ({} fixed), {} factors",
            file.display(),
            s.variables,
            s.fixed_variables,
            s.factors
        );
        for r in &s.log {
            let _ = writeln!(
                o,
                "  iter {:3}  cost {:.9e}  damping {:.2e}  |step| {:.3e}  tries {}",
                r.iteration, r.cost, r.damping, r.step_norm, r.tries
            );
        }
        if self.problem.projected_edges() > 0 {
            let _ = writeln!(
                o,
                "warning: {} information matrices were not positive definite and were projected",
                self.problem.projected_edges()
            );
        }
        let _ = writeln!(
            o,
            "solver {:?}: cost {:.6e} -> {:.6e} (chi2 {:.6e}) in {} iterations, {} linear solves",
            s.solver,
            s.initial_cost,
            s.final_cost,
            2.0 * s.final_cost,
            s.iterations,
            s.linear_solves
        );
        if init != Initialization::None && self.problem.is_3d_pose_graph() {
            let _ =
                writeln!(o, "initialization {init:?}: {init_seconds:.3} s (cost at the file's values {file_cost:.6e})");
        }
        let _ = writeln!(
            o,
            "termination: {:?} ({}: {})",
            s.termination,
            if s.converged { "converged" } else { "NOT converged" },
            s.termination.description()
        );
        if s.non_finite_steps > 0 {
            let _ = writeln!(
                o,
                "note: {} trial steps were rejected because a residual or Jacobian was not finite there",
                s.non_finite_steps
            );
        }
        if !s.singular_variables.is_empty() {
            let keys: Vec<String> = s.singular_variables.iter().map(|k| k.to_string()).collect();
            let _ = writeln!(o, "warning: the normal equations were singular at variable(s) {}", keys.join(", "));
        }
        let _ = writeln!(
            o,
            "linear solver {}: {} of {} unknowns factorized ({} landmark blocks eliminated)",
            s.linear_solver, s.factorized_dimension, s.dimension, s.eliminated_blocks
        );
        let _ = writeln!(
            o,
            "time: {:.3} s total = setup {:.3} + linearize {:.3} + evaluate {:.3} + factorize {:.3} + solve {:.3} (threads {}, {} factorization, nnz(L) = {})",
            s.total_seconds,
            s.setup_seconds,
            s.linearize_seconds,
            s.evaluate_seconds,
            s.factorize_seconds,
            s.solve_seconds,
            s.threads,
            if s.supernodal { "supernodal" } else { "simplicial" },
            s.factor_nnz
        );
        if let Some(out) = output {
            let _ = writeln!(o, "wrote {}", out.display());
        }
        o
    }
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

/// A `--init` value that is not `auto`, `none` or `chordal`.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error("unknown initialization '{0}': expected auto, none or chordal")]
pub struct UnknownInitialization(pub String);

impl std::str::FromStr for Initialization {
    type Err = UnknownInitialization;
    fn from_str(s: &str) -> Result<Self, UnknownInitialization> {
        match s {
            "auto" => Ok(Initialization::Auto),
            "none" => Ok(Initialization::None),
            "chordal" => Ok(Initialization::Chordal),
            other => Err(UnknownInitialization(other.to_string())),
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
