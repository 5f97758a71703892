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

/// Checks a factor's analytic Jacobian against central differences; `Err` describes the
/// worst entry if `|J − J_num| > tol · max(1, |J_num|)` anywhere, and also checks that
/// evaluating with and without Jacobians gives the same residual.
pub fn check_jacobians(factor: &dyn Factor, vars: &[&dyn Variable], h: f64, tol: f64) -> Result<(), String> {
    let (a, n) = jacobians(factor, vars, h).map_err(|e| e.to_string())?;
    let m = factor.residual_dim();
    let mut r1 = vec![0.0; m];
    let mut r2 = vec![0.0; m];
    let mut scratch = DMatrix::zeros(a.nrows(), a.ncols());
    factor.evaluate(vars, &mut r1, None).map_err(|e| e.to_string())?;
    factor.evaluate(vars, &mut r2, Some(scratch.as_view_mut())).map_err(|e| e.to_string())?;
    if r1 != r2 {
        return Err(format!("{}: residual differs with and without Jacobians: {r1:?} vs {r2:?}", factor.type_name()));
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
        let (_, r, c) = worst;
        return Err(format!(
            "{}: Jacobian entry ({r},{c}) analytic {:.9e} vs numeric {:.9e} (rel. error {:.3e} > {tol:.1e})\nanalytic:{a:.6}\nnumeric:{n:.6}",
            factor.type_name(),
            a[(r, c)],
            n[(r, c)],
            worst.0
        ));
    }
    Ok(())
}
