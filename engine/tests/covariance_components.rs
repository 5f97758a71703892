//! Additive covariance components against closed forms and simulated truths: the classical
//! variance factor in one step, white jitter told apart from a random walk by observations of
//! different lengths, confounded components reported as not determined, bad input refused.

use nalgebra::{DMatrix, DVector};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rigcal_engine::{estimate_covariance_components, ComponentObservation, CovarianceComponentOptions};

fn gauss(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Least-squares residuals `r = y − J p̂` of `y = J p + e` (stacked observations of `m` rows).
fn residuals(j: &[DMatrix<f64>], y: &[DVector<f64>], w: &[DMatrix<f64>]) -> Vec<DVector<f64>> {
    let u = j[0].ncols();
    let mut h = DMatrix::zeros(u, u);
    let mut b = DVector::zeros(u);
    for ((ji, yi), wi) in j.iter().zip(y).zip(w) {
        h += ji.transpose() * wi * ji;
        b += ji.transpose() * wi * yi;
    }
    let p = h.cholesky().unwrap().solve(&b);
    j.iter().zip(y).map(|(ji, yi)| yi - ji * &p).collect()
}

#[test]
fn one_component_is_the_classical_variance_factor() {
    let mut rng = StdRng::seed_from_u64(1);
    let (n, m, u) = (60, 3, 4);
    let j: Vec<DMatrix<f64>> = (0..n).map(|_| DMatrix::from_fn(m, u, |_, _| gauss(&mut rng))).collect();
    let y: Vec<DVector<f64>> = (0..n).map(|_| DVector::from_fn(m, |_, _| 0.3 * gauss(&mut rng))).collect();
    let eye = vec![DMatrix::identity(m, m); n];
    let r = residuals(&j, &y, &eye);
    let obs: Vec<ComponentObservation> = r
        .iter()
        .zip(&j)
        .map(|(ri, ji)| ComponentObservation {
            residual: ri.clone(),
            known: None,
            components: vec![(0, DMatrix::identity(m, m))],
            jacobian: Some(ji.clone()),
        })
        .collect();
    let closed = r.iter().map(|ri| ri.norm_squared()).sum::<f64>() / (n * m - u) as f64;
    let e = estimate_covariance_components(&obs, &[1.0], &[0.0], &CovarianceComponentOptions::default()).unwrap();
    assert!((e.variances[0] / closed - 1.0).abs() < 1e-9, "{} vs {closed}", e.variances[0]);
    assert!(e.converged && e.iterations <= 3, "{e:?}");
    assert!((e.redundancy[0] - (n * m - u) as f64).abs() < 1e-6, "{:?}", e.redundancy);
    // Without the Jacobians it is the maximum-likelihood rᵀr / m.
    let ml: Vec<ComponentObservation> =
        obs.iter().cloned().map(|o| ComponentObservation { jacobian: None, ..o }).collect();
    let e = estimate_covariance_components(&ml, &[1.0], &[0.0], &CovarianceComponentOptions::default()).unwrap();
    let closed_ml = r.iter().map(|ri| ri.norm_squared()).sum::<f64>() / (n * m) as f64;
    assert!((e.variances[0] / closed_ml - 1.0).abs() < 1e-9);
}

/// Jitter (`2 σ_j² I`, as two poses' noise in a difference) and a walk (`q² T I`) over pairs
/// of lengths 0.25–4 s, with a known part.
#[test]
fn white_jitter_and_random_walk_are_told_apart_by_the_lengths() {
    let mut rng = StdRng::seed_from_u64(7);
    let (jitter, walk, known) = (0.02f64, 0.005f64, 0.001f64);
    let lengths = [0.25, 0.5, 1.0, 2.0, 4.0];
    let m = 3;
    let mut obs = Vec::new();
    let mut j = Vec::new();
    let mut y = Vec::new();
    let mut w = Vec::new();
    for i in 0..3000 {
        let t = lengths[i % lengths.len()];
        let var = 2.0 * jitter + walk * t + known;
        j.push(DMatrix::from_fn(m, 2, |r, c| if r == c { 1.0 } else { 0.1 * (r + c) as f64 }));
        y.push(DVector::from_fn(m, |_, _| var.sqrt() * gauss(&mut rng)));
        w.push(DMatrix::identity(m, m) / var);
    }
    let r = residuals(&j, &y, &w);
    for (i, (ri, ji)) in r.iter().zip(&j).enumerate() {
        let t = lengths[i % lengths.len()];
        obs.push(ComponentObservation {
            residual: ri.clone(),
            known: Some(DMatrix::identity(m, m) * known),
            components: vec![(0, DMatrix::identity(m, m) * 2.0), (1, DMatrix::identity(m, m) * t)],
            jacobian: Some(ji.clone()),
        });
    }
    // Started a decade off in both directions.
    let e =
        estimate_covariance_components(&obs, &[0.2, 0.0005], &[1e-12, 1e-12], &CovarianceComponentOptions::default())
            .unwrap();
    assert!(e.converged, "{e:?}");
    for (k, truth) in [(0, jitter), (1, walk)] {
        let est = e.variances[k];
        // Within 4 standard errors (and the standard error itself is small).
        assert!((est - truth).abs() < 4.0 * e.standard_errors[k], "{k}: {est} vs {truth} ± {}", e.standard_errors[k]);
        assert!(e.standard_errors[k] < 0.15 * truth && e.determined[k], "{k}: {e:?}");
    }
}

#[test]
fn proportional_components_are_not_determined_but_their_sum_is() {
    let mut rng = StdRng::seed_from_u64(3);
    let m = 2;
    let obs: Vec<ComponentObservation> = (0..2000)
        .map(|_| ComponentObservation {
            residual: DVector::from_fn(m, |_, _| 0.5 * gauss(&mut rng)),
            known: None,
            components: vec![(0, DMatrix::identity(m, m)), (1, DMatrix::identity(m, m) * 2.0)],
            jacobian: None,
        })
        .collect();
    let e =
        estimate_covariance_components(&obs, &[0.1, 0.1], &[0.0, 0.0], &CovarianceComponentOptions::default()).unwrap();
    let total = e.variances[0] + 2.0 * e.variances[1];
    assert!((total / 0.25 - 1.0).abs() < 0.05, "{total}");
    assert!(!e.determined[0] && !e.determined[1], "{e:?}");
    // Their sum, as it enters the covariance, is determined; their difference is not.
    let se = e.standard_error_of(&[1.0, 2.0]).unwrap();
    assert!(se < 0.05 * total, "{se}");
    assert_eq!(e.standard_error_of(&[1.0, -1.0]), None);
    // A component that explains nothing ends at its floor and is said to.
    let obs: Vec<ComponentObservation> = (0..500)
        .map(|i| ComponentObservation {
            residual: DVector::from_fn(m, |_, _| 0.5 * gauss(&mut rng)),
            known: None,
            components: vec![(0, DMatrix::identity(m, m)), (1, DMatrix::identity(m, m) * (i % 7) as f64)],
            jacobian: None,
        })
        .collect();
    let options = CovarianceComponentOptions { max_iterations: 2000, ..CovarianceComponentOptions::default() };
    let e = estimate_covariance_components(&obs, &[0.1, 0.1], &[1e-8, 1e-8], &options).unwrap();
    assert!((e.variances[0] / 0.25 - 1.0).abs() < 0.1, "{e:?}");
    assert!(e.variances[1] < 2e-3, "{e:?}");
}

#[test]
fn bad_input_is_refused_with_the_observation_named() {
    let ok = ComponentObservation {
        residual: DVector::from_element(2, 0.1),
        known: None,
        components: vec![(0, DMatrix::identity(2, 2))],
        jacobian: None,
    };
    let options = CovarianceComponentOptions::default();
    let mut bad = ok.clone();
    bad.components = vec![(0, DMatrix::identity(3, 3))];
    let e = estimate_covariance_components(&[ok.clone(), bad], &[1.0], &[0.0], &options).unwrap_err();
    assert!(e.to_string().contains("observation 1") && e.to_string().contains("2×2"), "{e}");
    let mut nan = ok.clone();
    nan.residual[0] = f64::NAN;
    assert!(estimate_covariance_components(&[nan], &[1.0], &[0.0], &options).is_err());
    let mut beyond = ok.clone();
    beyond.components = vec![(1, DMatrix::identity(2, 2))];
    assert!(estimate_covariance_components(&[beyond], &[1.0], &[0.0], &options).is_err());
    assert!(estimate_covariance_components(std::slice::from_ref(&ok), &[0.0], &[0.0], &options).is_err());
    assert!(estimate_covariance_components(std::slice::from_ref(&ok), &[1.0], &[], &options).is_err());
    // All-zero shapes leave the covariance singular: an error, not NaN.
    let mut zero = ok;
    zero.components = vec![(0, DMatrix::zeros(2, 2))];
    assert!(estimate_covariance_components(&[zero], &[1.0], &[0.0], &options).is_err());
}

/// Six-row residuals take the fixed-size path; the same observations with an inert seventh row
/// (known variance 1, residual 0, no component on it) take the general one. Both give the same
/// components, errors and redundancies, and the likelihoods differ by the seventh rows' constant.
#[test]
fn six_row_observations_give_the_same_estimate_as_the_general_path() {
    let mut rng = StdRng::seed_from_u64(11);
    let (jitter, walk) = (0.01f64, 0.004f64);
    let shape = |m: usize, scale: f64, t: f64| {
        DMatrix::from_fn(m, m, |r, c| {
            if r >= 6 || c >= 6 {
                0.0
            } else if r == c {
                scale * (1.0 + t)
            } else {
                0.0
            }
        })
    };
    let mut six = Vec::new();
    let mut seven = Vec::new();
    for i in 0..400 {
        let t = [0.3, 1.0, 3.0][i % 3];
        let var = 2.0 * jitter + walk * t;
        let residual = DVector::from_fn(6, |_, _| var.sqrt() * gauss(&mut rng));
        let jac = DMatrix::from_fn(6, 2, |r, c| ((r + 2 * c) % 5) as f64 * 0.1 + if r == c { 1.0 } else { 0.0 });
        six.push(ComponentObservation {
            residual: residual.clone(),
            known: None,
            components: vec![(0, shape(6, 2.0, 0.0)), (1, DMatrix::identity(6, 6) * t)],
            jacobian: Some(jac.clone()),
        });
        let mut known = DMatrix::zeros(7, 7);
        known[(6, 6)] = 1.0;
        let mut walk_shape = DMatrix::identity(7, 7) * t;
        walk_shape[(6, 6)] = 0.0;
        seven.push(ComponentObservation {
            residual: residual.clone().insert_row(6, 0.0),
            known: Some(known),
            components: vec![(0, shape(7, 2.0, 0.0)), (1, walk_shape)],
            jacobian: Some(jac.insert_row(6, 0.0)),
        });
    }
    let options = CovarianceComponentOptions::default();
    let a = estimate_covariance_components(&six, &[0.1, 0.1], &[1e-12, 1e-12], &options).unwrap();
    let b = estimate_covariance_components(&seven, &[0.1, 0.1], &[1e-12, 1e-12], &options).unwrap();
    assert!(a.converged && b.converged, "{a:?} {b:?}");
    assert_eq!(a.iterations, b.iterations);
    for k in 0..2 {
        assert!((a.variances[k] / b.variances[k] - 1.0).abs() < 1e-9, "{a:?} {b:?}");
        assert!((a.standard_errors[k] / b.standard_errors[k] - 1.0).abs() < 1e-9);
        assert!((a.redundancy[k] - b.redundancy[k]).abs() < 1e-6);
    }
    // The seventh rows add log det 1 = 0 and 0ᵀ 1 0 = 0 to the likelihood.
    assert!((a.log_likelihood - b.log_likelihood).abs() < 1e-6 * a.log_likelihood.abs(), "{a:?} {b:?}");
    // And the estimate is the truth within its standard errors.
    assert!((a.variances[0] - jitter).abs() < 4.0 * a.standard_errors[0], "{a:?}");
    assert!((a.variances[1] - walk).abs() < 4.0 * a.standard_errors[1], "{a:?}");
}

/// Two nearly proportional components (their split hardly determined, on a flat ridge of the
/// likelihood): the estimate meets the score equations `num_k = den_k` (computed here in closed
/// form for diagonal covariances) in a few dozen updates, where the multiplicative fixed point
/// alone creeps along the ridge.
#[test]
fn a_weakly_determined_split_meets_the_score_equations_in_few_updates() {
    let mut rng = StdRng::seed_from_u64(5);
    let q1 = [3.0, 3.0, 3.03];
    let obs: Vec<ComponentObservation> = (0..1000)
        .map(|_| ComponentObservation {
            residual: DVector::from_fn(3, |_, _| 0.2 * gauss(&mut rng)),
            known: None,
            components: vec![
                (0, DMatrix::identity(3, 3)),
                (1, DMatrix::from_diagonal(&DVector::from_vec(q1.to_vec()))),
            ],
            jacobian: None,
        })
        .collect();
    let e = estimate_covariance_components(&obs, &[0.5, 0.001], &[0.0, 0.0], &CovarianceComponentOptions::default())
        .unwrap();
    assert!(e.converged && e.iterations < 60, "{e:?}");
    let (mut num, mut den) = ([0.0; 2], [0.0; 2]);
    for o in &obs {
        for (d, q) in q1.iter().enumerate() {
            let shape = [1.0, *q];
            let var = e.variances[0] + e.variances[1] * q;
            for k in 0..2 {
                num[k] += o.residual[d] * o.residual[d] * shape[k] / (var * var);
                den[k] += shape[k] / var;
            }
        }
    }
    for k in 0..2 {
        assert!((num[k] / den[k] - 1.0).abs() < 1e-3, "{k}: {num:?} {den:?} {e:?}");
    }
    assert!((e.variances[0] + 3.0 * e.variances[1] - 0.04).abs() < 0.004, "{e:?}");
}
