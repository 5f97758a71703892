//! Central-difference Jacobians on manifolds, and a Jacobian checker for factor tests.
//!
//! For variable `x_i` of dimension `d_i` and step `h`, column `c` of block `i` is
//!
//! ```text
//! J[:, c] ≈ ( r(.., x_i ⊕ h e_c, ..) − r(.., x_i ⊕ (−h e_c), ..) ) / (2h)
//! ```
//!
//! with the same right-perturbation retraction the solver uses, so an analytic Jacobian that
//! matches these columns is the one the solver needs. Error is `O(h²)`.

use crate::factor::{Factor, FactorError};
use crate::variable::Variable;
use nalgebra::{DMatrix, DMatrixViewMut};

/// Fills `jacobian` (`residual_dim × Σ dim`) by central differences of `residual_fn`, perturbing
/// each variable by `±h` along each tangent direction.
pub fn central_difference_jacobian<F>(
    vars: &[&dyn Variable],
    residual_dim: usize,
    h: f64,
    mut jacobian: DMatrixViewMut<'_, f64>,
    mut residual_fn: F,
) -> Result<(), FactorError>
where
    F: FnMut(&[&dyn Variable], &mut [f64]) -> Result<(), FactorError>,
{
    let mut plus = vec![0.0; residual_dim];
    let mut minus = vec![0.0; residual_dim];
    let mut col = 0;
    for i in 0..vars.len() {
        let d = vars[i].dim();
        for c in 0..d {
            let mut delta = vec![0.0; d];
            let mut perturbed = vars[i].clone_box();
            delta[c] = h;
            perturbed.retract(&delta);
            let mut vp: Vec<&dyn Variable> = vars.to_vec();
            vp[i] = perturbed.as_ref();
            residual_fn(&vp, &mut plus)?;
            let mut perturbed_m = vars[i].clone_box();
            delta[c] = -h;
            perturbed_m.retract(&delta);
            vp[i] = perturbed_m.as_ref();
            residual_fn(&vp, &mut minus)?;
            for r in 0..residual_dim {
                jacobian[(r, col)] = (plus[r] - minus[r]) / (2.0 * h);
            }
            col += 1;
        }
    }
    Ok(())
}

/// The analytic Jacobian of a factor and its central-difference estimate at `vars`.
pub fn jacobians(
    factor: &dyn Factor,
    vars: &[&dyn Variable],
    h: f64,
) -> Result<(DMatrix<f64>, DMatrix<f64>), FactorError> {
    let m = factor.residual_dim();
    let n: usize = vars.iter().map(|v| v.dim()).sum();
    let mut r = vec![0.0; m];
    let mut analytic = DMatrix::zeros(m, n);
    factor.evaluate(vars, &mut r, Some(analytic.as_view_mut()))?;
    let mut numeric = DMatrix::zeros(m, n);
    central_difference_jacobian(vars, m, h, numeric.as_view_mut(), |v, out| factor.evaluate(v, out, None))?;
    Ok((analytic, numeric))
}

/// A factor failed [`check_jacobians`].
#[derive(Debug, thiserror::Error)]
pub enum JacobianCheckError {
    /// The factor could not be evaluated.
    #[error(transparent)]
    Factor(#[from] FactorError),
    /// Evaluating with and without Jacobians gave different residuals.
    #[error("{factor}: residual differs with and without Jacobians: {without:?} vs {with:?}")]
    ResidualDiffers {
        /// The factor's type name.
        factor: &'static str,
        /// The residual evaluated without Jacobians.
        without: Vec<f64>,
        /// The residual evaluated with Jacobians.
        with: Vec<f64>,
    },
    /// An analytic Jacobian entry is off its central-difference estimate.
    #[error(
        "{factor}: Jacobian entry ({row},{col}) analytic {analytic_entry:.9e} vs numeric {numeric_entry:.9e} (rel. error {relative_error:.3e} > {tol:.1e})\nanalytic:{analytic:.6}\nnumeric:{numeric:.6}"
    )]
    Mismatch {
        /// The factor's type name.
        factor: &'static str,
        /// Row of the worst entry.
        row: usize,
        /// Column of the worst entry.
        col: usize,
        /// The worst entry of the analytic Jacobian.
        analytic_entry: f64,
        /// The same entry of the central-difference Jacobian.
        numeric_entry: f64,
        /// Its relative error `|J − J_num| / max(1, |J_num|)`.
        relative_error: f64,
        /// The tolerance it exceeds.
        tol: f64,
        /// The analytic Jacobian.
        analytic: Box<DMatrix<f64>>,
        /// The central-difference Jacobian.
        numeric: Box<DMatrix<f64>>,
    },
}

/// Checks a factor's analytic Jacobian against central differences; `Err` describes the
/// worst entry if `|J − J_num| > tol · max(1, |J_num|)` anywhere, and also checks that
/// evaluating with and without Jacobians gives the same residual.
pub fn check_jacobians(
    factor: &dyn Factor,
    vars: &[&dyn Variable],
    h: f64,
    tol: f64,
) -> Result<(), JacobianCheckError> {
    let (a, n) = jacobians(factor, vars, h)?;
    let m = factor.residual_dim();
    let mut r1 = vec![0.0; m];
    let mut r2 = vec![0.0; m];
    let mut scratch = DMatrix::zeros(a.nrows(), a.ncols());
    factor.evaluate(vars, &mut r1, None)?;
    factor.evaluate(vars, &mut r2, Some(scratch.as_view_mut()))?;
    if r1 != r2 {
        return Err(JacobianCheckError::ResidualDiffers { factor: factor.type_name(), without: r1, with: r2 });
    }
    let mut worst = (0.0, 0, 0);
    for r in 0..a.nrows() {
        for c in 0..a.ncols() {
            let err = (a[(r, c)] - n[(r, c)]).abs() / n[(r, c)].abs().max(1.0);
            if err > worst.0 {
                worst = (err, r, c);
            }
        }
    }
    if worst.0 > tol || !worst.0.is_finite() {
        let (relative_error, row, col) = worst;
        return Err(JacobianCheckError::Mismatch {
            factor: factor.type_name(),
            row,
            col,
            analytic_entry: a[(row, col)],
            numeric_entry: n[(row, col)],
            relative_error,
            tol,
            analytic: Box::new(a),
            numeric: Box::new(n),
        });
    }
    Ok(())
}
