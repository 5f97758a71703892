//! # rigcal-engine
//!
//! The factor-graph engine of rigcal: sparse nonlinear least squares on Lie-group manifolds.
//!
//! What it is for: minimizing `F(x) = 0.5 Σ_i ρ_i(‖W_i r_i(x)‖²)` over variables that live on
//! manifolds (SO(3), SE(3), Sim(3), SE(2), R^n), where every `r_i` is a [`Factor`] touching a few
//! variables, `W_i` its noise model's square-root information and `ρ_i` an optional robust kernel.
//! It provides the Lie groups, the [`Variable`] / [`Values`] containers, the object-safe,
//! serializable [`Factor`] trait and the [`FactorCore`] (keys, noise model, robust kernel) its
//! implementations share, noise models, robust kernels, the block-sparse normal equations
//! with a sparse Cholesky (faer) whose symbolic analysis is done once per problem, the
//! Levenberg-Marquardt, Gauss-Newton and Powell-dogleg minimizers, marginal covariances, and
//! the estimation of noise variance factors per group of factors from the data
//! ([`variance_components`]) and of additive covariance components from residuals
//! ([`covariance_components`]: white jitter against random walk, say).
//!
//! What it is not for: it knows nothing of sensors, file formats or calibration; those live in
//! `rigcal-factors`, `rigcal-sensors` and `rigcal`.
//!
//! Conventions (shared by the whole project): tangent vectors are rotation first (`[ω; v]`),
//! perturbations act on the right (`x ⊕ δ = x · Exp(δ)`), `x.local(y) = Log(x⁻¹ y)` so that
//! `x ⊕ x.local(y) = y`, and the cost is GTSAM's `error`: `0.5 Σ ρ(‖whitened residual‖²)`.

pub mod covariance;
pub mod covariance_components;
pub mod error;
pub mod factor;
pub mod factor_core;
pub mod graph;
pub mod key;
pub mod lie;
pub mod linear;
pub mod marginalization;
pub mod noise;
pub mod numeric;
pub mod optimizer;
pub mod prior;
pub mod robust;
pub mod row_scaled;
pub mod selected_inverse;
pub mod values;
pub mod variable;
pub mod variance_components;

pub use covariance::MarginalCovariance;
pub use covariance_components::{
    estimate_covariance_components, ComponentEstimate, ComponentObservation, CovarianceComponentError,
    CovarianceComponentOptions,
};
pub use error::EngineError;
pub use factor::{Factor, FactorError};
pub use factor_core::FactorCore;
pub use graph::FactorGraph;
pub use key::Key;
pub use lie::{Sim3, SE2, SE3, SO3};
pub use linear::solver::LinearSolverKind;
pub use marginalization::{marginalize, MarginalPrior, Marginalization};
pub use noise::{NoiseError, NoiseModel};
pub use optimizer::{Optimizer, SolverKind, SolverOptions, Summary, Termination};
pub use prior::VariablePrior;
pub use robust::RobustKernel;
pub use row_scaled::{RowScaleError, RowScaledFactor};
pub use values::Values;
pub use variable::{downcast, Point3, Variable, VectorVariable};
pub use variance_components::{
    estimate_variance_components, GroupEstimate, GroupId, NoiseGroups, VarianceComponentError,
    VarianceComponentOptions, VarianceComponents, VarianceEstimator,
};
