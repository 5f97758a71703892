//! The linear solver of the Gauss-Newton step `H δ = r`: the sparse Cholesky of the whole
//! system, or the Schur complement that eliminates landmark blocks first and factorizes the
//! reduced camera system dense or sparse.
//!
//! Which one runs is [`LinearSolverKind`] in the solver options. `Auto` eliminates the free
//! [`crate::variable::Point3`] variables when there are at least [`AUTO_SCHUR_MIN_BLOCKS`] of
//! them that no factor couples pairwise and they hold at least half of the unknowns (bundle
//! adjustment); the reduced system is then dense up to [`AUTO_DENSE_MAX_DIM`] unknowns and
//! sparse above. Every other problem uses the sparse Cholesky of the whole system.

use super::cholesky::SparseCholesky;
use super::schur::{ReducedSystemKind, SchurComplement};
use super::structure::BlockStructure;
use crate::error::EngineError;
use serde::{Deserialize, Serialize};

/// `Auto` uses the Schur complement from this many eliminable landmark blocks on.
pub const AUTO_SCHUR_MIN_BLOCKS: usize = 32;
/// `Auto` factorizes the reduced system dense up to this dimension.
pub const AUTO_DENSE_MAX_DIM: usize = 1000;

/// Choice of linear solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LinearSolverKind {
    /// Schur complement for bundle-adjustment-like problems, sparse Cholesky otherwise.
    #[default]
    Auto,
    /// Sparse Cholesky of the whole system.
    SparseCholesky,
    /// Eliminate the landmarks, sparse Cholesky of the reduced system.
    SparseSchur,
    /// Eliminate the landmarks, dense Cholesky of the reduced system.
    DenseSchur,
}

/// A linear solver name that is none of `auto`, `sparse_cholesky`, `sparse_schur`,
/// `dense_schur` (the name as compared: lower case, `-` read as `_`).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown linear solver '{0}': expected auto, sparse_cholesky, sparse_schur or dense_schur")]
pub struct UnknownLinearSolver(pub String);

impl std::str::FromStr for LinearSolverKind {
    type Err = UnknownLinearSolver;
    fn from_str(s: &str) -> Result<Self, UnknownLinearSolver> {
        match s.to_ascii_lowercase().replace('-', "_").as_str() {
            "auto" => Ok(LinearSolverKind::Auto),
            "sparse_cholesky" | "cholesky" => Ok(LinearSolverKind::SparseCholesky),
            "sparse_schur" => Ok(LinearSolverKind::SparseSchur),
            "dense_schur" => Ok(LinearSolverKind::DenseSchur),
            other => Err(UnknownLinearSolver(other.to_string())),
        }
    }
}

impl std::fmt::Display for LinearSolverKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            LinearSolverKind::Auto => "auto",
            LinearSolverKind::SparseCholesky => "sparse_cholesky",
            LinearSolverKind::SparseSchur => "sparse_schur",
            LinearSolverKind::DenseSchur => "dense_schur",
        })
    }
}

/// A prepared linear solver for one pattern.
pub enum LinearSolver {
    /// Sparse Cholesky of `H`.
    Cholesky(Box<SparseCholesky>),
    /// Schur complement of the landmark blocks.
    Schur(Box<SchurComplement>),
}

impl LinearSolver {
    /// Prepares the solver `kind` for `structure`; `eliminable[b]` flags the landmark blocks
    /// (pairwise uncoupled) a Schur complement may eliminate.
    pub fn new(structure: &BlockStructure, kind: LinearSolverKind, eliminable: &[bool]) -> Result<Self, EngineError> {
        let count = eliminable.iter().filter(|&&e| e).count();
        let elim_dim: usize = eliminable.iter().zip(&structure.block_dims).filter(|(e, _)| **e).map(|(_, d)| d).sum();
        let reduced = structure.n - elim_dim;
        let kind = match kind {
            LinearSolverKind::Auto if count >= AUTO_SCHUR_MIN_BLOCKS && 2 * elim_dim >= structure.n => {
                if reduced <= AUTO_DENSE_MAX_DIM {
                    LinearSolverKind::DenseSchur
                } else {
                    LinearSolverKind::SparseSchur
                }
            }
            LinearSolverKind::Auto => LinearSolverKind::SparseCholesky,
            k => k,
        };
        match kind {
            LinearSolverKind::SparseSchur | LinearSolverKind::DenseSchur if count == 0 => Err(EngineError::Linear(
                format!("{kind} asked for, but the problem has no landmark (Point3) variables to eliminate"),
            )),
            LinearSolverKind::SparseSchur => Ok(LinearSolver::Schur(Box::new(SchurComplement::new(
                structure,
                eliminable,
                ReducedSystemKind::Sparse,
            )?))),
            LinearSolverKind::DenseSchur => Ok(LinearSolver::Schur(Box::new(SchurComplement::new(
                structure,
                eliminable,
                ReducedSystemKind::Dense,
            )?))),
            _ => Ok(LinearSolver::Cholesky(Box::new(SparseCholesky::new(structure)?))),
        }
    }

    /// The solver actually used.
    pub fn kind(&self) -> LinearSolverKind {
        match self {
            LinearSolver::Cholesky(_) => LinearSolverKind::SparseCholesky,
            LinearSolver::Schur(s) => match s.kind() {
                ReducedSystemKind::Dense => LinearSolverKind::DenseSchur,
                ReducedSystemKind::Sparse => LinearSolverKind::SparseSchur,
            },
        }
    }

    /// Dimension of the system actually factorized.
    pub fn factorized_dimension(&self, structure: &BlockStructure) -> usize {
        match self {
            LinearSolver::Cholesky(_) => structure.n,
            LinearSolver::Schur(s) => s.reduced_dimension(),
        }
    }

    /// Stored values of the factor.
    pub fn factor_nnz(&self) -> usize {
        match self {
            LinearSolver::Cholesky(c) => c.factor_nnz(),
            LinearSolver::Schur(s) => s.factor_nnz(),
        }
    }

    /// `true` if a supernodal sparse factorization is used.
    pub fn supernodal(&self) -> bool {
        match self {
            LinearSolver::Cholesky(c) => c.supernodal,
            LinearSolver::Schur(_) => false,
        }
    }

    /// Factorizes the matrix with `structure`'s pattern and values `h`; `Err(column)` names
    /// a scalar column of the full system where positive definiteness failed.
    pub fn factorize(&mut self, structure: &BlockStructure, h: &[f64]) -> Result<(), usize> {
        match self {
            LinearSolver::Cholesky(c) => c.factorize(structure, h),
            LinearSolver::Schur(s) => s.factorize(structure, h),
        }
    }

    /// Solves `H x = rhs` in place.
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        match self {
            LinearSolver::Cholesky(c) => c.solve_in_place(rhs),
            LinearSolver::Schur(s) => s.solve_in_place(rhs),
        }
    }

    /// Solves for `k` right-hand sides stored column-major (`n × k`).
    pub fn solve_many_in_place(&mut self, rhs: &mut [f64], k: usize) {
        match self {
            LinearSolver::Cholesky(c) => c.solve_many_in_place(rhs, k),
            LinearSolver::Schur(s) => s.solve_many_in_place(rhs, k),
        }
    }
}
