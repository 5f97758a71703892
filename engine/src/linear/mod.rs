//! Linear algebra of the Gauss-Newton step: the block-sparse normal equations
//! ([`structure::BlockStructure`]), their sparse Cholesky factorization
//! ([`cholesky::SparseCholesky`]), the Schur complement of landmark blocks
//! ([`schur::SchurComplement`]) and the choice between them ([`solver::LinearSolver`]).

pub mod cholesky;
pub mod schur;
pub mod solver;
pub mod structure;
