//! Additive covariance components estimated from residuals: the noise of a measurement is a
//! known part plus a non-negative combination of known shapes, and the combination's weights
//! are estimated from the data.
//!
//! # Model
//!
//! Observation `i` has a residual `r_i ∈ ℝ^{m_i}` (evaluated at the least-squares solution of
//! some parameters `p`, with Jacobian `J_i = ∂r_i/∂p`) whose covariance is
//!
//! ```text
//! Σ_i(θ) = F_i + Σ_k θ_k Q_ik,      θ_k ≥ 0
//! ```
//!
//! with `F_i` known (may be zero) and `Q_ik` the unit-variance shape of component `k` in
//! observation `i` (zero when `k` does not act on `i`). Example: the hand-eye residual of a
//! motion pair over `T` seconds under a trajectory noise model with per-pose jitter and a random
//! walk, where `Q_i,jitter` is the jitter of both poses propagated into the residual and
//! `Q_i,walk` the walk over `T`, so that pairs of different lengths tell the two apart.
//! Observations are assumed independent; where they are not (overlapping pairs), the estimate is
//! a composite-likelihood one: still consistent (each term's marginal is right), with standard
//! errors that are too small by the overlap.
//!
//! # Estimator (REML score equations: a multiplicative fixed point, accelerated)
//!
//! The restricted log-likelihood's score for `θ_k` vanishes when
//!
//! ```text
//! Σ_i r_iᵀ W_i Q_ik W_i r_i  =  Σ_i tr(W_i Q_ik) − tr(H⁻¹ Σ_i J_iᵀ W_i Q_ik W_i J_i)
//!        (num_k)                            (den_k: the redundancy of component k)
//! W_i = Σ_i(θ)⁻¹,   H = Σ_i J_iᵀ W_i J_i
//! ```
//!
//! (Koch 1999, ch. 3.6; the second term of `den_k` is the share of component `k` the fitted
//! parameters absorb; without Jacobians it is left out, which is the maximum-likelihood
//! equation). The update `θ_k ← θ_k · num_k / den_k` keeps every `θ_k` positive, has the score
//! equations as its fixed point and, with one component, `F = 0` and `Q_i = I`, gives in one
//! step the classical a-posteriori variance factor `rᵀr / (m − u)`. Alone it converges slowly
//! where components are nearly confounded or head for zero, so every two updates are
//! extrapolated in `log θ` (SQUAREM, Varadhan & Roland 2008), and the extrapolation is kept
//! where it raises the (restricted) log-likelihood `−½ (Σ log det Σ_i + Σ r_iᵀ W_i r_i + log det H)`.
//!
//! It stops when every relative change is below `tolerance`, or when an update changes the
//! likelihood by less than `likelihood_tolerance` nats (one standard error of a component is
//! ½ nat). Each `θ_k` is kept at or above `floors[k]` (a component that explains nothing would
//! otherwise go to 0 only asymptotically, and an exact fit would make `Σ_i` singular).
//! Six-row residuals are handled in fixed-size (stack) matrices.
//!
//! # What the data determine
//!
//! The (expected) Fisher information of `θ` is `I_kl = ½ Σ_i tr(W_i Q_ik W_i Q_il)`; its
//! (pseudo-)inverse gives the standard errors of the components and of their combinations
//! ([`ComponentEstimate::standard_error_of`]). Components whose shapes are (nearly)
//! proportional in every observation (LiDAR against camera jitter when both enter a residual the
//! same way) are not determined separately: the information is singular along their
//! difference, their split stays near the initial ratio, while their sum is determined. A
//! combination `cᵀθ` is estimable when `c` lies in the range of the information (singular
//! values below `1e-9` of the largest count as zero); it is reported as **determined** when it
//! is estimable and its standard error is below half its value. Components at their floor are
//! left out of the information (they are not estimated).

use nalgebra::allocator::Allocator;
use nalgebra::{Const, DMatrix, DVector, DefaultAllocator, Dim, Dyn, OMatrix, OVector, U6};

/// One observation of [`estimate_covariance_components`].
#[derive(Clone, Debug)]
pub struct ComponentObservation {
    /// The residual `r_i` at the solution.
    pub residual: DVector<f64>,
    /// The known part `F_i` of its covariance (`None`: zero).
    pub known: Option<DMatrix<f64>>,
    /// `(k, Q_ik)`: the unit shape of each component acting on this observation.
    pub components: Vec<(usize, DMatrix<f64>)>,
    /// `J_i = ∂r_i/∂p` for the redundancy correction (`None`: not corrected).
    pub jacobian: Option<DMatrix<f64>>,
}

/// Settings of [`estimate_covariance_components`].
#[derive(Clone, Debug, PartialEq)]
pub struct CovarianceComponentOptions {
    /// Most fixed-point updates.
    pub max_iterations: usize,
    /// Stop when every `|θ_new / θ_old − 1|` is below this.
    pub tolerance: f64,
    /// Or when one update changes the (restricted) log-likelihood by less than this, in nats.
    /// Components the data do not tell apart creep along a ridge of the likelihood without
    /// meeting `tolerance`; this stops them once nothing the data see changes.
    pub likelihood_tolerance: f64,
}

impl Default for CovarianceComponentOptions {
    fn default() -> Self {
        Self { max_iterations: 200, tolerance: 1e-6, likelihood_tolerance: 1e-7 }
    }
}

/// The estimated components.
#[derive(Clone, Debug, PartialEq)]
pub struct ComponentEstimate {
    /// `θ_k`, in the units of the shapes (variances when the shapes are unit covariances).
    pub variances: Vec<f64>,
    /// Standard error of each `θ_k` from the Fisher information (∞ where it is singular).
    pub standard_errors: Vec<f64>,
    /// Whether the data determine `θ_k` (module documentation).
    pub determined: Vec<bool>,
    /// Components held at their floor at the end.
    pub at_floor: Vec<bool>,
    /// `θ_k den_k`: the redundancy of each component at the solution (rows' worth of χ² it
    /// is expected to explain; `m − u` for a single component).
    pub redundancy: Vec<f64>,
    /// The pseudo-inverse of the Fisher information of the components not at their floor
    /// (zero rows and columns for those at it), and the projector onto its range.
    inverse_information: DMatrix<f64>,
    range_projector: DMatrix<f64>,
    /// The (restricted) log-likelihood at the estimate, up to a constant:
    /// `−½ (Σ_i log det Σ_i + Σ_i r_iᵀ W_i r_i + log det H)` (`H` only with Jacobians).
    pub log_likelihood: f64,
    /// Fixed-point updates made.
    pub iterations: usize,
    /// Whether the tolerance was reached.
    pub converged: bool,
}

/// Why the components could not be estimated.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CovarianceComponentError {
    /// The inputs disagree in size or are not finite.
    #[error("covariance components: observation {observation}: {message}")]
    BadObservation {
        /// The observation.
        observation: usize,
        /// What is wrong.
        message: String,
    },
    /// The initial values or floors are unusable.
    #[error("covariance components: {0}")]
    BadSettings(String),
    /// A covariance `Σ_i(θ)` is not positive definite.
    #[error("covariance components: the covariance of observation {0} is not positive definite")]
    Singular(usize),
}

fn check(obs: &[ComponentObservation], n: usize) -> Result<Option<usize>, CovarianceComponentError> {
    let mut params = None;
    for (i, o) in obs.iter().enumerate() {
        let bad = |message: String| CovarianceComponentError::BadObservation { observation: i, message };
        let m = o.residual.len();
        if o.residual.iter().any(|v| !v.is_finite()) {
            return Err(bad("the residual is not finite".into()));
        }
        if let Some(f) = &o.known {
            if f.shape() != (m, m) || f.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!("the known covariance must be a finite {m}×{m} matrix")));
            }
        }
        for (k, q) in &o.components {
            if *k >= n {
                return Err(bad(format!("component {k}, but only {n} are estimated")));
            }
            if q.shape() != (m, m) || q.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!("the shape of component {k} must be a finite {m}×{m} matrix")));
            }
        }
        if let Some(j) = &o.jacobian {
            if j.nrows() != m || j.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!("the Jacobian must be a finite matrix with {m} rows")));
            }
            match params {
                None => params = Some(j.ncols()),
                Some(u) if u != j.ncols() => {
                    return Err(bad(format!("the Jacobian has {} columns, the others {u}", j.ncols())))
                }
                Some(_) => {}
            }
        }
    }
    Ok(params)
}

/// An observation with its matrices in `D × D` storage (stack-allocated for a fixed `D`).
struct Sized<D: Dim>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D> + Allocator<D, Dyn>,
{
    residual: OVector<f64, D>,
    known: OMatrix<f64, D, D>,
    components: Vec<(usize, OMatrix<f64, D, D>)>,
    jacobian: Option<OMatrix<f64, D, Dyn>>,
}

fn sized<D: Dim>(o: &ComponentObservation) -> Sized<D>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D> + Allocator<D, Dyn>,
{
    let m = o.residual.len();
    let d = D::from_usize(m);
    let square = |a: &DMatrix<f64>| OMatrix::<f64, D, D>::from_iterator_generic(d, d, a.iter().copied());
    Sized {
        residual: OVector::<f64, D>::from_iterator_generic(d, Const::<1>, o.residual.iter().copied()),
        known: o.known.as_ref().map(square).unwrap_or_else(|| OMatrix::<f64, D, D>::zeros_generic(d, d)),
        components: o.components.iter().map(|(k, q)| (*k, square(q))).collect(),
        jacobian: o
            .jacobian
            .as_ref()
            .map(|j| OMatrix::<f64, D, Dyn>::from_iterator_generic(d, Dyn(j.ncols()), j.iter().copied())),
    }
}

/// `log det A` from the Cholesky factor of `A`.
fn log_determinant<R: Dim>(c: &nalgebra::Cholesky<f64, R>) -> f64
where
    DefaultAllocator: Allocator<R, R> + Allocator<R>,
{
    c.l_dirty().diagonal().iter().map(|l| 2.0 * l.ln()).sum()
}

/// The weights `W_i` of every observation and `Σ_i log det Σ_i(θ)`.
type Weights<D> = (Vec<OMatrix<f64, D, D>>, f64);

/// `W_i = Σ_i(θ)⁻¹` of every observation and `Σ_i log det Σ_i(θ)`.
fn weights<D: Dim>(obs: &[Sized<D>], theta: &[f64]) -> Result<Weights<D>, CovarianceComponentError>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D> + Allocator<D, Dyn>,
{
    let mut log_det = 0.0;
    let w = obs
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let mut s = o.known.clone();
            for (k, q) in &o.components {
                s += q * theta[*k];
            }
            let s = (&s + s.transpose()) * 0.5;
            let c = s.cholesky().ok_or(CovarianceComponentError::Singular(i))?;
            log_det += log_determinant(&c);
            Ok(c.inverse())
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((w, log_det))
}

/// `tr(A B)` of two matrices of the same shape, `A` symmetric, without forming the product.
fn trace_of_product<D: Dim>(a: &OMatrix<f64, D, D>, b: &OMatrix<f64, D, D>) -> f64
where
    DefaultAllocator: Allocator<D, D>,
{
    a.component_mul(b).sum()
}

/// Estimates `θ` from `observations`, starting at `initial` (> 0) and kept at or above
/// `floors` (≥ 0, one per component); see the module documentation.
pub fn estimate_covariance_components(
    observations: &[ComponentObservation],
    initial: &[f64],
    floors: &[f64],
    options: &CovarianceComponentOptions,
) -> Result<ComponentEstimate, CovarianceComponentError> {
    let n = initial.len();
    if n == 0 || floors.len() != n {
        return Err(CovarianceComponentError::BadSettings(format!(
            "{n} initial values and {} floors: expected one of each per component, at least one",
            floors.len()
        )));
    }
    if let Some(k) = (0..n).find(|&k| !(initial[k].is_finite() && initial[k] > 0.0)) {
        return Err(CovarianceComponentError::BadSettings(format!(
            "initial value of component {k} is {}: expected a finite value > 0",
            initial[k]
        )));
    }
    if let Some(k) = (0..n).find(|&k| !(floors[k].is_finite() && floors[k] >= 0.0)) {
        return Err(CovarianceComponentError::BadSettings(format!(
            "floor of component {k} is {}: expected a finite value ≥ 0",
            floors[k]
        )));
    }
    let params = check(observations, n)?.unwrap_or(0);
    // Six-row residuals (poses, motions) are the common case: their matrices live on the stack.
    if observations.iter().all(|o| o.residual.len() == 6) {
        let obs: Vec<Sized<U6>> = observations.iter().map(sized).collect();
        estimate_sized(&obs, initial, floors, params, options)
    } else {
        let obs: Vec<Sized<Dyn>> = observations.iter().map(sized).collect();
        estimate_sized(&obs, initial, floors, params, options)
    }
}

/// The sums of one evaluation at `θ`: the score equations' two sides and the likelihood.
struct Evaluation {
    /// `num_k = Σ_i r_iᵀ W_i Q_ik W_i r_i`.
    num: Vec<f64>,
    /// `den_k = Σ_i tr(W_i Q_ik) − tr(H⁻¹ Σ_i J_iᵀ W_i Q_ik W_i J_i)`.
    den: Vec<f64>,
    /// The (restricted) log-likelihood up to a constant.
    log_likelihood: f64,
}

fn evaluate<D: Dim>(observations: &[Sized<D>], theta: &[f64], u: usize) -> Result<Evaluation, CovarianceComponentError>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D> + Allocator<D, Dyn> + Allocator<Dyn, D>,
{
    let n = theta.len();
    let (w, log_det) = weights(observations, theta)?;
    let mut num = vec![0.0; n];
    let mut den = vec![0.0; n];
    let mut quadratic = 0.0;
    // Σ_i J_iᵀ W_i J_i and, per component, Σ_i J_iᵀ W_i Q_ik W_i J_i.
    let mut h = DMatrix::zeros(u, u);
    let mut g: Vec<DMatrix<f64>> = vec![DMatrix::zeros(u, u); if u > 0 { n } else { 0 }];
    for (o, wi) in observations.iter().zip(&w) {
        let wr = wi * &o.residual;
        quadratic += wr.dot(&o.residual);
        let wj = o.jacobian.as_ref().map(|j| wi * j);
        if let (Some(j), Some(wj)) = (&o.jacobian, &wj) {
            h += j.transpose() * wj;
        }
        for (k, q) in &o.components {
            num[*k] += wr.dot(&(q * &wr));
            // tr(W Q) without forming the product (both symmetric).
            den[*k] += trace_of_product(wi, q);
            if let Some(wj) = &wj {
                g[*k] += wj.transpose() * q * wj;
            }
        }
    }
    let mut restricted = 0.0;
    if u > 0 {
        if let Some(c) = h.cholesky() {
            restricted = log_determinant::<Dyn>(&c);
            let hinv = c.inverse();
            for k in 0..n {
                den[k] -= (&hinv * &g[k]).trace();
            }
        }
    }
    Ok(Evaluation { num, den, log_likelihood: -0.5 * (log_det + quadratic + restricted) })
}

/// The (maximum-likelihood) Fisher information of `θ`, `I_kl = ½ Σ_i tr(W_i Q_ik W_i Q_il)`.
fn fisher_information<D: Dim>(
    observations: &[Sized<D>],
    theta: &[f64],
) -> Result<DMatrix<f64>, CovarianceComponentError>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D> + Allocator<D, Dyn>,
{
    let n = theta.len();
    let (w, _) = weights(observations, theta)?;
    let mut fisher = DMatrix::zeros(n, n);
    for (o, wi) in observations.iter().zip(&w) {
        let wq: Vec<(usize, OMatrix<f64, D, D>)> = o.components.iter().map(|(k, q)| (*k, wi * q)).collect();
        for (k, wqk) in &wq {
            for (l, wql) in &wq {
                // tr(W Q_k W Q_l) = Σ (W Q_k) ∘ (W Q_l)ᵀ.
                fisher[(*k, *l)] += 0.5 * wqk.component_mul(&wql.transpose()).sum();
            }
        }
    }
    Ok(fisher)
}

/// One multiplicative update `θ_k ← θ_k num_k / den_k` (kept at the floors; a component without
/// redundancy left stays).
fn multiplicative_update(e: &Evaluation, theta: &[f64], floors: &[f64]) -> Vec<f64> {
    (0..theta.len())
        .map(|k| {
            if e.den[k] > 1e-12 * (1.0 + e.num[k].abs()) {
                (theta[k] * e.num[k] / e.den[k]).max(floors[k])
            } else {
                theta[k]
            }
        })
        .collect()
}

/// The squared extrapolation of two updates from `t0` (SQUAREM, Varadhan & Roland 2008,
/// scheme S3) in `φ = log θ`: `r = φ1 − φ0`, `v = φ2 − 2φ1 + φ0`, `α = −‖r‖ / ‖v‖` where that is below −1,
/// `φ' = φ0 − 2α r + α² v`, kept at the floors and within `e⁵` of `t0`. `None` when it would
/// be the second update itself (`α = −1`) or the updates did not move.
fn squared_extrapolation(t0: &[f64], t1: &[f64], t2: &[f64], floors: &[f64]) -> Option<Vec<f64>> {
    let n = t0.len();
    let r: Vec<f64> = (0..n).map(|k| (t1[k] / t0[k]).ln()).collect();
    let v: Vec<f64> = (0..n).map(|k| (t2[k] / t1[k]).ln() - r[k]).collect();
    let (rn, vn) = (r.iter().map(|x| x * x).sum::<f64>().sqrt(), v.iter().map(|x| x * x).sum::<f64>().sqrt());
    if !(rn.is_finite() && vn.is_finite()) || vn == 0.0 {
        return None;
    }
    if rn <= vn {
        // α = −1: the extrapolation is the second update itself.
        return None;
    }
    let alpha = -rn / vn;
    let out: Vec<f64> = (0..n)
        .map(|k| {
            let step = (-2.0 * alpha * r[k] + alpha * alpha * v[k]).clamp(-5.0, 5.0);
            (t0[k] * step.exp()).max(floors[k])
        })
        .collect();
    out.iter().all(|t| t.is_finite() && *t > 0.0).then_some(out)
}

fn estimate_sized<D: Dim>(
    observations: &[Sized<D>],
    initial: &[f64],
    floors: &[f64],
    u: usize,
    options: &CovarianceComponentOptions,
) -> Result<ComponentEstimate, CovarianceComponentError>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D> + Allocator<D, Dyn> + Allocator<Dyn, D>,
{
    let n = initial.len();
    let mut theta: Vec<f64> = initial.iter().zip(floors).map(|(t, f)| t.max(*f)).collect();
    let mut iterations = 0;
    let mut converged = false;
    let mut e = evaluate(observations, &theta, u)?;
    // Cycles of two multiplicative updates and their squared extrapolation, which is kept where
    // it gives the higher likelihood (SQUAREM); `iterations` counts the updates and
    // extrapolations evaluated.
    let settled = |from: &[f64], to: &[f64], gain: f64| {
        let change = (0..n).map(|k| (to[k] / from[k] - 1.0).abs()).filter(|c| c.is_finite()).fold(0.0f64, f64::max);
        change < options.tolerance || gain.abs() < options.likelihood_tolerance
    };
    'cycles: while iterations < options.max_iterations {
        let mut path = vec![theta.clone()];
        for _ in 0..2 {
            let t = multiplicative_update(&e, &theta, floors);
            let et = evaluate(observations, &t, u)?;
            iterations += 1;
            let done = settled(&theta, &t, et.log_likelihood - e.log_likelihood);
            (theta, e) = (t, et);
            if done {
                converged = true;
                break 'cycles;
            }
            path.push(theta.clone());
        }
        if let Some(t3) = squared_extrapolation(&path[0], &path[1], &path[2], floors) {
            iterations += 1;
            if let Ok(e3) = evaluate(observations, &t3, u) {
                if e3.log_likelihood.is_finite() && e3.log_likelihood > e.log_likelihood {
                    (theta, e) = (t3, e3);
                }
            }
        }
    }
    let log_likelihood = e.log_likelihood;
    // The redundancy of each component at the estimate (`den_k θ_k`: the expected χ² share, in
    // rows).
    let den: Vec<f64> = (0..n).map(|k| e.den[k] * theta[k]).collect();
    let fisher = fisher_information(observations, &theta)?;
    let at_floor: Vec<bool> = (0..n).map(|k| theta[k] <= floors[k] * (1.0 + 1e-9)).collect();
    // The information of the components not at their floor, its pseudo-inverse and range.
    let free: Vec<usize> = (0..n).filter(|&k| !at_floor[k]).collect();
    let sub: DMatrix<f64> = DMatrix::from_fn(free.len(), free.len(), |a, b| fisher[(free[a], free[b])]);
    let mut inverse_information = DMatrix::zeros(n, n);
    let mut range_projector = DMatrix::zeros(n, n);
    if !free.is_empty() && sub.iter().all(|v| v.is_finite()) {
        let svd = sub.svd(true, true);
        if let (Some(u), Some(_)) = (&svd.u, &svd.v_t) {
            let largest = svd.singular_values.max();
            for (c, &s) in svd.singular_values.iter().enumerate() {
                if s > 1e-9 * largest && s > 0.0 {
                    let uc = u.column(c);
                    for (a, &ka) in free.iter().enumerate() {
                        for (b, &kb) in free.iter().enumerate() {
                            inverse_information[(ka, kb)] += uc[a] * uc[b] / s;
                            range_projector[(ka, kb)] += uc[a] * uc[b];
                        }
                    }
                }
            }
        }
    }
    let mut estimate = ComponentEstimate {
        variances: theta,
        standard_errors: vec![f64::INFINITY; n],
        determined: vec![false; n],
        at_floor,
        redundancy: den,
        inverse_information,
        range_projector,
        log_likelihood,
        iterations,
        converged,
    };
    for k in 0..n {
        let mut unit = vec![0.0; n];
        unit[k] = 1.0;
        if let Some(se) = estimate.standard_error_of(&unit) {
            estimate.standard_errors[k] = se;
            estimate.determined[k] = se < 0.5 * estimate.variances[k];
        }
    }
    Ok(estimate)
}

impl ComponentEstimate {
    /// The standard error of `Σ_k c_k θ_k` (components at their floor count as known), or
    /// `None` when the data do not determine that combination (it has a part outside the range
    /// of the information) or `c` has the wrong length.
    pub fn standard_error_of(&self, c: &[f64]) -> Option<f64> {
        let n = self.variances.len();
        if c.len() != n {
            return None;
        }
        let c: DVector<f64> = DVector::from_iterator(n, (0..n).map(|k| if self.at_floor[k] { 0.0 } else { c[k] }));
        if c.norm() == 0.0 {
            return Some(0.0);
        }
        if (&self.range_projector * &c - &c).norm() > 1e-6 * c.norm() {
            return None;
        }
        let v = c.dot(&(&self.inverse_information * &c));
        (v.is_finite() && v >= 0.0).then(|| v.sqrt())
    }
}
