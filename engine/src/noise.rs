//! Gaussian noise models: how a factor's residual is whitened.
//!
//! A residual `r ∈ R^m` with covariance `Σ` (information `Λ = Σ⁻¹`) is whitened to
//! `W r` with `Wᵀ W = Λ`, so that `‖W r‖² = rᵀ Λ r` is a Mahalanobis distance and the cost is
//! `0.5 ‖W r‖²` (GTSAM's `error`). The Jacobians are whitened by the same `W`.
//!
//! * [`NoiseModel::Unit`]: `W = I`.
//! * [`NoiseModel::Isotropic`]: `Σ = σ² I`, `W = I / σ`.
//! * [`NoiseModel::Diagonal`]: `Σ = diag(σ_i²)`, `W = diag(1/σ_i)`.
//! * [`NoiseModel::Gaussian`]: a full matrix; `W = R` is the upper-triangular Cholesky factor of
//!   the information (`Λ = Rᵀ R`), as GTSAM's `noiseModel::Gaussian::Information`. A covariance
//!   is inverted first (`Σ = Lᴸ Lᵀ`, `W = L⁻¹`).
//!
//! An information or covariance matrix that is not symmetric positive definite is an error
//! ([`NoiseError::NotPositiveDefinite`]): a whitening of such a matrix would be meaningless.
//! [`NoiseModel::from_information_projected`] offers the documented alternative: the nearest
//! (in Frobenius norm) symmetric matrix whose eigenvalues are at least `ε · λ_max`.

use nalgebra::{DMatrix, DMatrixViewMut, SymmetricEigen};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Problems with noise parameters.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum NoiseError {
    /// A standard deviation is zero, negative or not finite.
    #[error("standard deviation {index} is {value}; expected a finite value > 0")]
    BadSigma {
        /// Which entry.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The matrix is not square, not finite or not symmetric.
    #[error("{0}")]
    BadMatrix(String),
    /// The matrix is symmetric but not positive definite.
    #[error("matrix is not positive definite (smallest eigenvalue {min_eigenvalue:.6e})")]
    NotPositiveDefinite {
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
}

/// How a residual is whitened. See the module documentation for the math.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum NoiseModel {
    /// No whitening.
    Unit {
        /// Residual dimension.
        dim: usize,
    },
    /// The same standard deviation on every component.
    Isotropic {
        /// Residual dimension.
        dim: usize,
        /// Standard deviation.
        sigma: f64,
    },
    /// Independent components.
    Diagonal {
        /// One standard deviation per component.
        sigmas: Vec<f64>,
    },
    /// Correlated components, stored as the upper-triangular square-root information `R`.
    Gaussian {
        /// `R` with `Rᵀ R = Λ`.
        sqrt_information: DMatrix<f64>,
    },
}

impl NoiseModel {
    /// `W = I` for a residual of dimension `dim`.
    pub fn unit(dim: usize) -> Self {
        NoiseModel::Unit { dim }
    }

    /// `Σ = σ² I`.
    pub fn isotropic(dim: usize, sigma: f64) -> Result<Self, NoiseError> {
        check_sigma(0, sigma)?;
        Ok(NoiseModel::Isotropic { dim, sigma })
    }

    /// `Σ = diag(σ_i²)`.
    pub fn diagonal(sigmas: &[f64]) -> Result<Self, NoiseError> {
        for (i, &s) in sigmas.iter().enumerate() {
            check_sigma(i, s)?;
        }
        Ok(NoiseModel::Diagonal { sigmas: sigmas.to_vec() })
    }

    /// From a full information matrix `Λ` (must be symmetric positive definite).
    pub fn from_information(information: &DMatrix<f64>) -> Result<Self, NoiseError> {
        check_symmetric(information)?;
        let sym = symmetrize(information);
        match sym.clone().cholesky() {
            Some(ch) => Ok(NoiseModel::Gaussian { sqrt_information: ch.l().transpose() }),
            None => Err(NoiseError::NotPositiveDefinite { min_eigenvalue: min_eigenvalue(&sym) }),
        }
    }

    /// From a full covariance matrix `Σ` (must be symmetric positive definite).
    ///
    /// `W` is the upper-triangular `R` with `Rᵀ R = Σ⁻¹`, found without forming `Σ⁻¹`: with `P`
    /// the exchange matrix (reversed order), the Cholesky factor `L̃` of `P Σ P` gives the
    /// upper-triangular `U = P L̃ P` with `Σ = U Uᵀ`, so `Σ⁻¹ = U⁻ᵀ U⁻¹` and `R = U⁻¹` (upper
    /// triangular with a positive diagonal: the unique Cholesky factor of the information).
    pub fn from_covariance(covariance: &DMatrix<f64>) -> Result<Self, NoiseError> {
        check_symmetric(covariance)?;
        let sym = symmetrize(covariance);
        let n = sym.nrows();
        let reversed = DMatrix::from_fn(n, n, |i, j| sym[(n - 1 - i, n - 1 - j)]);
        let ch = reversed
            .cholesky()
            .ok_or_else(|| NoiseError::NotPositiveDefinite { min_eigenvalue: min_eigenvalue(&sym) })?;
        let l = ch.l_dirty();
        let u = DMatrix::from_fn(n, n, |i, j| if i <= j { l[(n - 1 - i, n - 1 - j)] } else { 0.0 });
        match u.solve_upper_triangular(&DMatrix::identity(n, n)) {
            Some(r) if r.iter().all(|v| v.is_finite()) => Ok(NoiseModel::Gaussian { sqrt_information: r }),
            _ => Err(NoiseError::NotPositiveDefinite { min_eigenvalue: min_eigenvalue(&sym) }),
        }
    }

    /// From an information matrix that may be indefinite: the nearest symmetric matrix with
    /// eigenvalues clipped to at least `eps · max(λ_max, 1e-300)`. Returns the model and whether
    /// the matrix had to be changed.
    pub fn from_information_projected(information: &DMatrix<f64>, eps: f64) -> Result<(Self, bool), NoiseError> {
        check_symmetric(information)?;
        let sym = symmetrize(information);
        if let Some(ch) = sym.clone().cholesky() {
            return Ok((NoiseModel::Gaussian { sqrt_information: ch.l().transpose() }, false));
        }
        let eig = SymmetricEigen::new(sym);
        let lmax = eig.eigenvalues.max().max(1e-300);
        let floor = eps * lmax;
        let clipped = eig.eigenvalues.map(|l| l.max(floor));
        let projected = &eig.eigenvectors * DMatrix::from_diagonal(&clipped) * eig.eigenvectors.transpose();
        let model = Self::from_information(&symmetrize(&projected))?;
        Ok((model, true))
    }

    /// Residual dimension.
    pub fn dim(&self) -> usize {
        match self {
            NoiseModel::Unit { dim } | NoiseModel::Isotropic { dim, .. } => *dim,
            NoiseModel::Diagonal { sigmas } => sigmas.len(),
            NoiseModel::Gaussian { sqrt_information } => sqrt_information.nrows(),
        }
    }

    /// `r ← W r`.
    pub fn whiten(&self, r: &mut [f64]) {
        match self {
            NoiseModel::Unit { .. } => {}
            NoiseModel::Isotropic { sigma, .. } => {
                let inv = 1.0 / sigma;
                r.iter_mut().for_each(|x| *x *= inv);
            }
            NoiseModel::Diagonal { sigmas } => {
                r.iter_mut().zip(sigmas).for_each(|(x, s)| *x /= s);
            }
            NoiseModel::Gaussian { sqrt_information: w } => {
                // Upper triangular: row i uses entries i.. of r, so go top-down in place.
                let m = r.len();
                for i in 0..m {
                    let mut acc = 0.0;
                    for j in i..m {
                        acc += w[(i, j)] * r[j];
                    }
                    r[i] = acc;
                }
            }
        }
    }

    /// `J ← W J` for a Jacobian with as many rows as the residual.
    pub fn whiten_jacobian(&self, mut jac: DMatrixViewMut<'_, f64>) {
        match self {
            NoiseModel::Unit { .. } => {}
            NoiseModel::Isotropic { sigma, .. } => jac.scale_mut(1.0 / sigma),
            NoiseModel::Diagonal { sigmas } => {
                for (i, s) in sigmas.iter().enumerate() {
                    jac.row_mut(i).scale_mut(1.0 / s);
                }
            }
            NoiseModel::Gaussian { sqrt_information: w } => {
                let m = jac.nrows();
                for c in 0..jac.ncols() {
                    let mut col = jac.column_mut(c);
                    for i in 0..m {
                        let mut acc = 0.0;
                        for j in i..m {
                            acc += w[(i, j)] * col[j];
                        }
                        col[i] = acc;
                    }
                }
            }
        }
    }

    /// The information matrix `Λ = Wᵀ W`.
    pub fn information(&self) -> DMatrix<f64> {
        let w = self.sqrt_information();
        w.transpose() * w
    }

    /// The covariance matrix `Σ = Λ⁻¹`.
    pub fn covariance(&self) -> DMatrix<f64> {
        let w = self.sqrt_information();
        let winv = w.clone().try_inverse().unwrap_or_else(|| DMatrix::zeros(w.nrows(), w.ncols()));
        &winv * winv.transpose()
    }

    /// The square-root information `W` as a dense matrix.
    pub fn sqrt_information(&self) -> DMatrix<f64> {
        match self {
            NoiseModel::Unit { dim } => DMatrix::identity(*dim, *dim),
            NoiseModel::Isotropic { dim, sigma } => DMatrix::identity(*dim, *dim) / *sigma,
            NoiseModel::Diagonal { sigmas } => {
                DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(sigmas.len(), sigmas.iter().map(|s| 1.0 / s)))
            }
            NoiseModel::Gaussian { sqrt_information } => sqrt_information.clone(),
        }
    }
}

fn check_sigma(index: usize, value: f64) -> Result<(), NoiseError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(NoiseError::BadSigma { index, value })
    }
}

fn check_symmetric(m: &DMatrix<f64>) -> Result<(), NoiseError> {
    if m.nrows() != m.ncols() {
        return Err(NoiseError::BadMatrix(format!("matrix is {}x{}, expected square", m.nrows(), m.ncols())));
    }
    if m.iter().any(|x| !x.is_finite()) {
        return Err(NoiseError::BadMatrix("matrix has non-finite entries".into()));
    }
    let scale = m.amax().max(1e-300);
    for i in 0..m.nrows() {
        for j in 0..i {
            if (m[(i, j)] - m[(j, i)]).abs() > 1e-9 * scale {
                return Err(NoiseError::BadMatrix(format!(
                    "matrix is not symmetric: entry ({i},{j}) = {} but ({j},{i}) = {}",
                    m[(i, j)],
                    m[(j, i)]
                )));
            }
        }
    }
    Ok(())
}

fn symmetrize(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

fn min_eigenvalue(m: &DMatrix<f64>) -> f64 {
    SymmetricEigen::new(m.clone()).eigenvalues.min()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    fn spd(n: usize, seed: u64) -> DMatrix<f64> {
        let mut s = seed;
        let a = DMatrix::from_fn(n, n, |_, _| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        });
        &a * a.transpose() + DMatrix::identity(n, n) * 0.1
    }

    #[test]
    fn whitening_gives_the_mahalanobis_norm() {
        let info = spd(6, 3);
        let r = DVector::from_vec(vec![0.3, -1.0, 2.0, 0.5, 0.1, -0.7]);
        let expected = (r.transpose() * &info * &r)[0];
        for model in [
            NoiseModel::from_information(&info).unwrap(),
            NoiseModel::from_covariance(&info.clone().try_inverse().unwrap()).unwrap(),
        ] {
            let mut w = r.as_slice().to_vec();
            model.whiten(&mut w);
            let got: f64 = w.iter().map(|x| x * x).sum();
            assert!((got - expected).abs() < 1e-9 * expected);
            let mut jac = DMatrix::from_column_slice(6, 1, r.as_slice());
            model.whiten_jacobian(jac.as_view_mut());
            assert!((jac.norm_squared() - expected).abs() < 1e-9 * expected);
            assert!((model.information() - &info).amax() < 1e-9);
        }
        let d = NoiseModel::diagonal(&[0.5, 2.0]).unwrap();
        let mut x = [1.0, 1.0];
        d.whiten(&mut x);
        assert_eq!(x, [2.0, 0.5]);
        let i = NoiseModel::isotropic(2, 0.25).unwrap();
        let mut x = [1.0, -1.0];
        i.whiten(&mut x);
        assert_eq!(x, [4.0, -4.0]);
    }

    #[test]
    fn the_covariance_route_gives_the_cholesky_factor_of_the_information() {
        // R from Σ must be the unique upper-triangular, positive-diagonal R with RᵀR = Σ⁻¹: the
        // one `from_information` computes.
        for (n, seed) in [(1, 1), (3, 5), (6, 9), (15, 2)] {
            let cov = spd(n, seed);
            let info = cov.clone().try_inverse().unwrap();
            let a = NoiseModel::from_covariance(&cov).unwrap().sqrt_information();
            let b = NoiseModel::from_information(&info).unwrap().sqrt_information();
            assert!((0..n).all(|i| (0..i).all(|j| a[(i, j)] == 0.0)), "n = {n}: not upper triangular");
            assert!((0..n).all(|i| a[(i, i)] > 0.0));
            assert!((&a - &b).amax() < 1e-9 * b.amax(), "n = {n}: {a} vs {b}");
        }
        let mut m = DMatrix::identity(3, 3);
        m[(2, 2)] = -1.0;
        assert!(matches!(NoiseModel::from_covariance(&m), Err(NoiseError::NotPositiveDefinite { .. })));
    }

    #[test]
    fn bad_noise_is_rejected() {
        assert!(NoiseModel::isotropic(3, 0.0).is_err());
        assert!(NoiseModel::diagonal(&[1.0, f64::NAN]).is_err());
        let mut m = DMatrix::identity(3, 3);
        m[(0, 0)] = -1.0;
        assert!(matches!(NoiseModel::from_information(&m), Err(NoiseError::NotPositiveDefinite { .. })));
        m[(0, 1)] = 5.0;
        assert!(matches!(NoiseModel::from_information(&m), Err(NoiseError::BadMatrix(_))));
    }

    #[test]
    fn projection_to_positive_definite() {
        let mut m = DMatrix::identity(3, 3) * 4.0;
        m[(0, 1)] = 10.0;
        m[(1, 0)] = 10.0;
        let (model, changed) = NoiseModel::from_information_projected(&m, 1e-6).unwrap();
        assert!(changed);
        let proj = model.information();
        let eig = SymmetricEigen::new(proj.clone()).eigenvalues;
        assert!(eig.min() > 0.0);
        // The positive part of the spectrum is kept.
        assert!((eig.max() - 14.0).abs() < 1e-6);
        let (_, changed) = NoiseModel::from_information_projected(&spd(3, 1), 1e-6).unwrap();
        assert!(!changed);
    }
}
