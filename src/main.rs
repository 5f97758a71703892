//! The `rigcal` command line.

use anyhow::Context;
use clap::{Parser, Subcommand};
use rigcal::solve::{solve_file, Initialization, SolveError, SolveReport};
use rigcal_engine::{SolverKind, SolverOptions};
use rigcal_factors::g2o::{self, NonPositiveDefinite};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "rigcal", version, about = "Calibrate LiDAR / camera / IMU rigs on one factor-graph engine")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Optimize a pose graph (g2o: VERTEX_SE3:QUAT / EDGE_SE3:QUAT / VERTEX_SE2 / EDGE_SE2 / FIX).
    /// The FIX vertices, or else the first vertex, are held fixed.
    Solve {
        /// The g2o file.
        file: PathBuf,
        /// Minimizer: lm (Levenberg-Marquardt), gn (Gauss-Newton) or dogleg.
        #[arg(long, default_value = "lm")]
        solver: SolverKind,
        /// Maximum number of iterations.
        #[arg(long, default_value_t = 100)]
        max_iterations: usize,
        /// Threads for linearization and factorization (0 = all cores).
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Relative cost decrease below which the solve stops.
        #[arg(long, default_value_t = 1e-6)]
        function_tolerance: f64,
        /// Start from the file's values (none), from the chordal initialization of a 3D graph
        /// (chordal), or from whichever of the two has the lower cost (auto).
        #[arg(long, default_value = "auto")]
        init: Initialization,
        /// Print one JSON object instead of the human summary.
        #[arg(long)]
        json: bool,
        /// Print the per-iteration log (cost, damping, step norm).
        #[arg(long)]
        verbose: bool,
        /// Write the optimized graph to this g2o file (atomically).
        #[arg(long)]
        output: Option<PathBuf>,
        /// Replace information matrices that are not positive definite by the nearest
        /// positive-definite matrix (default: reject the file).
        #[arg(long)]
        project_information: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            let input_error = e.chain().any(|c| matches!(c.downcast_ref::<SolveError>(), Some(SolveError::Input(_))));
            ExitCode::from(if input_error { 2 } else { 1 })
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Solve {
            file,
            solver,
            max_iterations,
            threads,
            function_tolerance,
            init,
            json,
            verbose,
            output,
            project_information,
        } => {
            let options = SolverOptions {
                solver,
                max_iterations,
                threads,
                function_tolerance,
                record_iterations: verbose,
                ..SolverOptions::default()
            };
            let policy = if project_information { NonPositiveDefinite::Project } else { NonPositiveDefinite::Error };
            let outcome = solve_file(&file, policy, init, options)?;
            let (init_seconds, file_cost) = (outcome.init_seconds, outcome.file_cost);
            let s = &outcome.summary;
            if let Some(out) = &output {
                let text = g2o::to_string(&outcome.graph.graph, &outcome.values, &outcome.fixed)
                    .map_err(anyhow::Error::msg)?;
                rigcal::output::write_atomic(out, text.as_bytes())
                    .with_context(|| format!("writing {}", out.display()))?;
            }
            if json {
                let report = SolveReport {
                    file: file.display().to_string(),
                    initial_cost: s.initial_cost,
                    final_cost: s.final_cost,
                    iterations: s.iterations,
                    converged: s.converged,
                    termination: s.termination,
                    solve_seconds: s.total_seconds + init_seconds,
                    init_seconds,
                    file_cost,
                    variables: s.variables,
                    factors: s.factors,
                    projected_information_matrices: outcome.graph.projected_edges,
                    summary: s,
                };
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!(
                    "{}: {} variables ({} fixed), {} factors",
                    file.display(),
                    s.variables,
                    s.fixed_variables,
                    s.factors
                );
                for r in &s.log {
                    println!(
                        "  iter {:3}  cost {:.9e}  damping {:.2e}  |step| {:.3e}  tries {}",
                        r.iteration, r.cost, r.damping, r.step_norm, r.tries
                    );
                }
                if outcome.graph.projected_edges > 0 {
                    println!(
                        "warning: {} information matrices were not positive definite and were projected",
                        outcome.graph.projected_edges
                    );
                }
                println!(
                    "solver {:?}: cost {:.6e} -> {:.6e} (chi2 {:.6e}) in {} iterations, {} linear solves",
                    s.solver,
                    s.initial_cost,
                    s.final_cost,
                    2.0 * s.final_cost,
                    s.iterations,
                    s.linear_solves
                );
                if init != Initialization::None && outcome.graph.is_3d {
                    println!(
                        "initialization {init:?}: {init_seconds:.3} s (cost at the file's values {file_cost:.6e})"
                    );
                }
                println!(
                    "termination: {:?} ({})",
                    s.termination,
                    if s.converged { "converged" } else { "NOT converged" }
                );
                println!(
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
                if let Some(out) = &output {
                    println!("wrote {}", out.display());
                }
            }
            Ok(())
        }
    }
}
