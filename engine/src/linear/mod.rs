//! Linear algebra of the Gauss-Newton step: the block-sparse normal equations
//! ([`structure::BlockStructure`]) and their sparse Cholesky factorization
//! ([`cholesky::SparseCholesky`]).

pub mod cholesky;
pub mod structure;
