//! Variance component estimation: the estimated variance factors of noise groups.
//!
//! * A linear Gauss-Markov model (two instruments of different true noise, some factors with
//!   one row of each): the engine's estimates, redundancies, solution and covariance equal an
//!   independent dense computation of the Förstner iteration with nalgebra, and the estimates
//!   are close to the true variance factors.
//! * The redundancies of the groups add up to `rows − free parameters` (fixed keys excluded),
//!   on a small and a larger loopy chain (the latter solved with the supernodal factorization).
//! * An SE(3) pose graph whose rotation and translation noise are 5 and 1/5 times the nominal
//!   ones, the rotation and translation rows of every factor in two groups: the estimates
//!   recover the true factors and the re-weighted covariance of the poses is consistent
//!   (NEES over Monte-Carlo runs ≈ 6), while the nominal one is not.
//! * A group absorbed by the parameters only it measures is reported not estimable, without
//!   NaN; bad groupings and options are errors.

mod common;

use common::{LinearFactor, NumericBetween};
use nalgebra::{DMatrix, DMatrixViewMut, DVector, Vector6};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rigcal_engine::{
    estimate_variance_components, Factor, FactorError, FactorGraph, Key, NoiseGroups, NoiseModel, Optimizer,
    RobustKernel, SolverOptions, Values, Variable, VariablePrior, VarianceComponentError, VarianceComponentOptions,
    VarianceEstimator, VectorVariable, SE3,
};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

fn normal(rng: &mut StdRng) -> f64 {
    // Box-Muller.
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn tight() -> VarianceComponentOptions {
    VarianceComponentOptions {
        tolerance: 1e-12,
        max_iterations: 500,
        solver: SolverOptions { function_tolerance: 1e-15, ..Default::default() },
        ..Default::default()
    }
}

// ---------------------------------------------------------------------------------------------
// Linear model
// ---------------------------------------------------------------------------------------------

/// A linear problem in `x1 ∈ R^3` (key 0) and `x2 ∈ R^2` (key 1): every row `i` is
/// `a_iᵀ [x1; x2] − z_i` with nominal σ `s_i` and group `g_i` (0 = instrument A, 1 = B).
struct LinearProblem {
    graph: Arc<FactorGraph>,
    groups: NoiseGroups,
    initial: Values,
    /// Rows: whitened design matrix (`a_i / s_i`), whitened observations, group.
    a: DMatrix<f64>,
    z: DVector<f64>,
    group: Vec<usize>,
}

/// `true_k`: true σ = `true_k[g]` × nominal σ.
fn linear_problem(seed: u64, true_k: [f64; 2]) -> LinearProblem {
    let mut rng = StdRng::seed_from_u64(seed);
    let x_true = DVector::from_vec(vec![1.0, -2.0, 0.5, 3.0, -1.0]);
    let mut graph = FactorGraph::new();
    let mut groups = NoiseGroups::new();
    let ga = groups.add_group("instrument A");
    let gb = groups.add_group("instrument B");
    let (mut rows_a, mut rows_z, mut rows_g) = (Vec::new(), Vec::new(), Vec::new());
    // (kind, count): 0 = one A row on both keys, 1 = an A row and a B row, 2 = one B row on x2.
    for (kind, count) in [(0, 150), (1, 80), (2, 60)] {
        for _ in 0..count {
            let m = if kind == 1 { 2 } else { 1 };
            let nominal: Vec<f64> = (0..m).map(|_| if rng.random::<bool>() { 0.5 } else { 1.0 }).collect();
            let full = DMatrix::from_fn(m, 5, |_, c| if kind == 2 && c < 3 { 0.0 } else { normal(&mut rng) });
            let mut z = &full * &x_true;
            for r in 0..m {
                let g = if kind == 2 || r == 1 { 1 } else { 0 };
                z[r] += true_k[g] * nominal[r] * normal(&mut rng);
                rows_a.push(full.row(r).map(|x| x / nominal[r]));
                rows_z.push(z[r] / nominal[r]);
                rows_g.push(g);
            }
            let fi = graph.len();
            let (keys, a) = if kind == 2 {
                (vec![Key(1)], vec![full.columns(3, 2).into_owned()])
            } else {
                (vec![Key(0), Key(1)], vec![full.columns(0, 3).into_owned(), full.columns(3, 2).into_owned()])
            };
            graph.add(LinearFactor { keys, a, z, noise: NoiseModel::diagonal(&nominal).unwrap() });
            match kind {
                0 => groups.assign(fi, ga),
                1 => {
                    groups.assign_rows(fi, 0..1, ga);
                    groups.assign_rows(fi, 1..2, gb);
                }
                _ => groups.assign(fi, gb),
            }
        }
    }
    let mut initial = Values::new();
    initial.insert(Key(0), VectorVariable::from_slice(&[0.0; 3])).unwrap();
    initial.insert(Key(1), VectorVariable::from_slice(&[0.0; 2])).unwrap();
    LinearProblem {
        graph: Arc::new(graph),
        groups,
        initial,
        a: DMatrix::from_rows(&rows_a),
        z: DVector::from_vec(rows_z),
        group: rows_g,
    }
}

/// The Förstner iteration on the dense model: `(σ², redundancies, x̂, N⁻¹)` at the fixed point.
fn dense_reference(p: &LinearProblem) -> (Vec<f64>, Vec<f64>, DVector<f64>, DMatrix<f64>) {
    let m = p.a.nrows();
    let mut s2 = vec![1.0, 1.0];
    for _ in 0..10_000 {
        let w = DVector::from_fn(m, |i, _| 1.0 / s2[p.group[i]]);
        let aw = DMatrix::from_fn(m, p.a.ncols(), |i, j| p.a[(i, j)] * w[i]);
        let n_inv = (p.a.transpose() * &aw).try_inverse().unwrap();
        let x = &n_inv * (aw.transpose() * &p.z);
        let v = &p.a * &x - &p.z;
        let mut red = [0.0; 2];
        let mut q = [0.0; 2];
        for i in 0..m {
            let h = w[i] * (p.a.row(i) * &n_inv * p.a.row(i).transpose())[0];
            red[p.group[i]] += 1.0 - h;
            q[p.group[i]] += v[i] * v[i];
        }
        let new = vec![q[0] / red[0], q[1] / red[1]];
        let change = (0..2).map(|g| (new[g] / s2[g] - 1.0).abs()).fold(0.0, f64::max);
        s2 = new;
        if change < 1e-15 {
            return (s2, red.to_vec(), x, n_inv);
        }
    }
    panic!("the dense reference did not converge");
}

#[test]
fn linear_model_matches_the_dense_forstner_iteration() {
    let true_k = [0.5, 2.0];
    let p = linear_problem(7, true_k);
    let res = estimate_variance_components(&p.graph, &p.initial, &[], &p.groups, &tight()).unwrap();
    let (s2, red, x, n_inv) = dense_reference(&p);
    assert!(res.converged, "{:?}", res.history);
    for g in 0..2 {
        let e = &res.groups[g];
        println!(
            "{}: σ² = {:.6} (dense {:.6}, true {:.4}), redundancy {:.6} (dense {:.6}) of {} rows, χ² {:.4}, {} iterations",
            e.name, e.variance_factor, s2[g], true_k[g] * true_k[g], e.redundancy, red[g], e.rows, e.chi2, res.iterations
        );
        assert!((e.variance_factor / s2[g] - 1.0).abs() < 1e-9, "group {g}: {} vs {}", e.variance_factor, s2[g]);
        assert!((e.redundancy - red[g]).abs() < 1e-8, "group {g}: {} vs {}", e.redundancy, red[g]);
        assert!((e.chi2 - e.redundancy).abs() < 1e-8 * e.redundancy, "at the fixed point χ² = redundancy");
        assert!(e.estimable && !e.clamped);
        // Statistically: ~180 and ~130 degrees of freedom, relative standard deviations ~11%, 13%.
        let truth = true_k[g] * true_k[g];
        assert!((e.variance_factor / truth - 1.0).abs() < 0.35, "group {g}: {} vs true {truth}", e.variance_factor);
    }
    let x1 = &res.values.get::<VectorVariable>(Key(0)).unwrap().0;
    let x2 = &res.values.get::<VectorVariable>(Key(1)).unwrap().0;
    let xe = DVector::from_iterator(5, x1.iter().chain(x2.iter()).copied());
    assert!((&xe - &x).amax() < 1e-9, "{xe} vs {x}");
    assert!((res.groups[0].redundancy + res.groups[1].redundancy - (p.a.nrows() - 5) as f64).abs() < 1e-9);
    // The covariance with the estimated weights is the dense N⁻¹ at the fixed point.
    let cov = res.marginal_covariance(&[Key(0), Key(1)]).unwrap();
    assert!((&cov.matrix - &n_inv).amax() < 1e-9 * n_inv.amax(), "{} vs {n_inv}", cov.matrix);
    // ... and differs from the nominal one (which would have σ² = 1 for both groups).
    let mut nominal = Optimizer::new(&p.graph, &p.initial, &[], SolverOptions::default()).unwrap();
    nominal.run().unwrap();
    let cov0 = nominal.marginal_covariance(&[Key(0), Key(1)]).unwrap();
    assert!((&cov0.matrix - &n_inv).amax() > 0.1 * n_inv.amax());
}

#[test]
fn maximum_likelihood_divides_by_the_rows() {
    let p = linear_problem(11, [0.5, 2.0]);
    let reml = estimate_variance_components(&p.graph, &p.initial, &[], &p.groups, &tight()).unwrap();
    let options = VarianceComponentOptions { estimator: VarianceEstimator::MaximumLikelihood, ..tight() };
    let ml = estimate_variance_components(&p.graph, &p.initial, &[], &p.groups, &options).unwrap();
    assert!(ml.converged);
    for g in 0..2 {
        let e = &ml.groups[g];
        assert!((e.variance_factor - e.chi2_nominal / e.rows as f64).abs() < 1e-9 * e.variance_factor);
        assert!(e.variance_factor < reml.groups[g].variance_factor, "ML is biased low");
    }
}

#[test]
fn a_robust_kernel_that_never_triggers_changes_nothing() {
    let p = linear_problem(3, [0.5, 2.0]);
    let plain = estimate_variance_components(&p.graph, &p.initial, &[], &p.groups, &tight()).unwrap();
    // The same factors behind a Huber kernel far beyond every residual.
    let mut g = FactorGraph::new();
    for f in p.graph.factors() {
        let lf = rigcal_engine::factor::factor_as::<LinearFactor>(f.as_ref()).unwrap().clone();
        g.add(Robust { inner: lf, kernel: RobustKernel::Huber(1e6) });
    }
    let robust = estimate_variance_components(&Arc::new(g), &p.initial, &[], &p.groups, &tight()).unwrap();
    for gi in 0..2 {
        let (a, b) = (&plain.groups[gi], &robust.groups[gi]);
        assert!((a.variance_factor / b.variance_factor - 1.0).abs() < 1e-9);
        assert!((a.redundancy - b.redundancy).abs() < 1e-9);
    }
}

/// A [`LinearFactor`] with a robust kernel.
#[derive(Debug, Serialize, Deserialize)]
struct Robust {
    inner: LinearFactor,
    kernel: RobustKernel,
}

#[typetag::serde(name = "VceTestRobustLinear")]
impl Factor for Robust {
    fn keys(&self) -> &[Key] {
        self.inner.keys()
    }
    fn residual_dim(&self) -> usize {
        self.inner.residual_dim()
    }
    fn noise_model(&self) -> &NoiseModel {
        self.inner.noise_model()
    }
    fn robust_kernel(&self) -> Option<&RobustKernel> {
        Some(&self.kernel)
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        self.inner.evaluate(vars, residual, jacobian)
    }
}

// ---------------------------------------------------------------------------------------------
// Redundancy sums
// ---------------------------------------------------------------------------------------------

/// A loopy chain of `n` 3-vectors, key 0 fixed: odometry `i → i+1` (group 0), loop closures
/// `i → i+5` with rows 0..2 in group 1 and row 2 in group 2 (no gauge of its own).
fn chain(n: u64, seed: u64) -> (Arc<FactorGraph>, NoiseGroups, Values) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut g = FactorGraph::new();
    let mut groups = NoiseGroups::new();
    let odo = groups.add_group("odometry");
    let loop_xy = groups.add_group("loop xy");
    let loop_z = groups.add_group("loop z");
    for i in 0..n {
        for (j, sigma) in [(i + 1, 0.1), (i + 5, 0.3)] {
            if j < n {
                let fi = g.len();
                let z = normal(&mut rng) * sigma;
                g.add(LinearFactor::coordinate_difference(&[Key(i), Key(j)], &[3, 3], &[0, 1, 2], z, sigma));
                if j == i + 1 {
                    groups.assign(fi, odo);
                } else {
                    groups.assign_rows(fi, 0..2, loop_xy);
                    groups.assign_rows(fi, 2..3, loop_z);
                }
            }
        }
    }
    let mut v = Values::new();
    for i in 0..n {
        v.insert(Key(i), VectorVariable::from_slice(&[0.1 * i as f64, 0.0, 0.0])).unwrap();
    }
    (Arc::new(g), groups, v)
}

#[test]
fn redundancies_add_up_to_rows_minus_free_parameters() {
    for (n, supernodal) in [(30, false), (150, true)] {
        let (g, groups, v) = chain(n, 5);
        let rows: usize = g.factors().iter().map(|f| f.residual_dim()).sum();
        let free = 3 * (n as usize - 1);
        {
            let opt = Optimizer::new(&g, &v, &[Key(0)], SolverOptions::default()).unwrap();
            assert_eq!(opt.summary().supernodal, supernodal, "n = {n}: not the factorization meant");
        }
        let options = VarianceComponentOptions { max_iterations: 3, ..Default::default() };
        let res = estimate_variance_components(&g, &v, &[Key(0)], &groups, &options).unwrap();
        let sum: f64 = res.groups.iter().map(|e| e.redundancy).sum();
        println!(
            "n = {n}: redundancies {:?}, sum {sum:.12}, rows {rows} − free {free} = {}",
            res.groups.iter().map(|e| e.redundancy).collect::<Vec<_>>(),
            rows - free
        );
        assert_eq!(res.total_rows, rows);
        assert_eq!(res.free_parameters, free);
        assert!((sum - (rows - free) as f64).abs() < 1e-9, "n = {n}: {sum} vs {}", rows - free);
        assert!(res.ungrouped_redundancy.abs() < 1e-9);
        assert!(res.groups.iter().all(|e| e.estimable && e.redundancy > 0.0 && e.redundancy < e.rows as f64));
    }
}

// ---------------------------------------------------------------------------------------------
// Nonlinear: SE(3) pose graph
// ---------------------------------------------------------------------------------------------

const SIGMA_R_NOMINAL: f64 = 0.01;
const SIGMA_T_NOMINAL: f64 = 0.05;

struct PoseGraph {
    graph: Arc<FactorGraph>,
    groups: NoiseGroups,
    initial: Values,
    truth: Vec<SE3>,
}

/// `n` poses on a winding path; an absolute measurement of every pose and a relative one of
/// consecutive poses, all with noise `(σ_r, σ_t) = (k_r σ_r,nominal, k_t σ_t,nominal)` but
/// nominal noise models; rows 0..3 (rotation) of every factor in group 0, rows 3..6 in group 1.
fn pose_graph(n: usize, seed: u64, k_r: f64, k_t: f64) -> PoseGraph {
    let mut rng = StdRng::seed_from_u64(seed);
    let (sr, st) = (k_r * SIGMA_R_NOMINAL, k_t * SIGMA_T_NOMINAL);
    let noise = |rng: &mut StdRng| {
        let v: Vec<f64> = (0..6).map(|i| normal(rng) * if i < 3 { sr } else { st }).collect();
        SE3::exp(&Vector6::from_column_slice(&v))
    };
    let mut truth = vec![SE3::identity()];
    for k in 1..n {
        let t = k as f64 * 0.3;
        let step = Vector6::new(0.05 * t.sin(), 0.03, 0.1 * t.cos(), 1.0, 0.2 * t.sin(), 0.05);
        truth.push(truth[k - 1].compose(&SE3::exp(&step)));
    }
    let nominal = NoiseModel::diagonal(&[
        SIGMA_R_NOMINAL,
        SIGMA_R_NOMINAL,
        SIGMA_R_NOMINAL,
        SIGMA_T_NOMINAL,
        SIGMA_T_NOMINAL,
        SIGMA_T_NOMINAL,
    ])
    .unwrap();
    let mut graph = FactorGraph::new();
    let mut groups = NoiseGroups::new();
    let rot = groups.add_group("rotation");
    let trans = groups.add_group("translation");
    let mut initial = Values::new();
    for k in 0..n {
        let z = truth[k].compose(&noise(&mut rng));
        initial.insert(Key(k as u64), z).unwrap();
        groups.assign_rows(graph.len(), 0..3, rot);
        groups.assign_rows(graph.len(), 3..6, trans);
        graph.add(VariablePrior::new(Key(k as u64), Box::new(z), nominal.clone()).unwrap());
        if k > 0 {
            let z = truth[k - 1].between(&truth[k]).compose(&noise(&mut rng));
            groups.assign_rows(graph.len(), 0..3, rot);
            groups.assign_rows(graph.len(), 3..6, trans);
            graph.add(NumericBetween { keys: [Key(k as u64 - 1), Key(k as u64)], z, noise: nominal.clone() });
        }
    }
    PoseGraph { graph: Arc::new(graph), groups, initial, truth }
}

/// `e = x̂.local(x_true)` and its NEES `eᵀ Σ⁻¹ e` for each key, with `Σ` the joint marginal.
fn nees(values: &Values, truth: &[SE3], cov: &rigcal_engine::MarginalCovariance) -> Vec<f64> {
    cov.keys
        .iter()
        .map(|k| {
            let est = values.get::<SE3>(*k).unwrap();
            let mut e = [0.0; 6];
            assert!(est.local(&truth[k.0 as usize], &mut e));
            let e = DVector::from_column_slice(&e);
            let s = cov.block(*k).unwrap();
            (e.transpose() * s.try_inverse().unwrap() * &e)[0]
        })
        .collect()
}

#[test]
fn se3_rotation_and_translation_noise_are_recovered_and_the_covariance_is_consistent() {
    let (k_r, k_t) = (5.0, 0.2);
    let truth_s2 = [k_r * k_r, k_t * k_t];
    let (n, runs) = (60, 24);
    let mut estimates = [Vec::new(), Vec::new()];
    let mut redundancies = [Vec::new(), Vec::new()];
    let (mut nees_vce, mut nees_nominal) = (Vec::new(), Vec::new());
    let mut iterations = Vec::new();
    let mut run_means = Vec::new();
    let mut seconds = 0.0;
    for run in 0..runs {
        let p = pose_graph(n, 1000 + run, k_r, k_t);
        let t = std::time::Instant::now();
        let options = VarianceComponentOptions { tolerance: 1e-8, ..Default::default() };
        let res = estimate_variance_components(&p.graph, &p.initial, &[], &p.groups, &options).unwrap();
        seconds += t.elapsed().as_secs_f64();
        assert!(res.converged, "run {run}: {:?}", res.history);
        iterations.push(res.iterations);
        for g in 0..2 {
            let e = &res.groups[g];
            assert!(e.estimable && !e.clamped);
            assert!((e.chi2 - e.redundancy).abs() < 1e-5 * e.redundancy);
            estimates[g].push(e.variance_factor);
            redundancies[g].push(e.redundancy);
        }
        let sum: f64 = res.groups.iter().map(|e| e.redundancy).sum();
        assert!((sum - (12 * n - 6 - 6 * n) as f64).abs() < 1e-9, "run {run}: {sum}");
        let keys: Vec<Key> = (0..n as u64).step_by(6).map(Key).collect();
        let cov = res.marginal_covariance(&keys).unwrap();
        let run_nees = nees(&res.values, &p.truth, &cov);
        run_means.push(run_nees.iter().sum::<f64>() / run_nees.len() as f64);
        nees_vce.extend(run_nees);
        // The same problem with the nominal noise.
        let mut opt = Optimizer::new(&p.graph, &p.initial, &[], SolverOptions::default()).unwrap();
        opt.run().unwrap();
        let cov0 = opt.marginal_covariance(&keys).unwrap();
        nees_nominal.extend(nees(&opt.values(), &p.truth, &cov0));
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    for g in 0..2 {
        let m = mean(&estimates[g]);
        // The relative standard deviation of σ̂² with `red` degrees of freedom is √(2 / red).
        let sds: Vec<f64> = redundancies[g].iter().map(|r| (2.0 / r).sqrt()).collect();
        println!(
            "group {g}: true σ² {:.4}, estimates mean {m:.5} (first run {:.5}, min {:.5}, max {:.5}), redundancy {:.1}, expected relative sd of one run {:.3}",
            truth_s2[g],
            estimates[g][0],
            estimates[g].iter().cloned().fold(f64::INFINITY, f64::min),
            estimates[g].iter().cloned().fold(0.0, f64::max),
            mean(&redundancies[g]),
            mean(&sds),
        );
        // Each run within 4 standard deviations, the mean of the runs within 4 of its own.
        for (run, (e, sd)) in estimates[g].iter().zip(&sds).enumerate() {
            assert!((e / truth_s2[g] - 1.0).abs() < 4.0 * sd, "group {g}, run {run}: {e} vs {}", truth_s2[g]);
        }
        let mean_sd = mean(&sds) / (runs as f64).sqrt();
        assert!((m / truth_s2[g] - 1.0).abs() < 4.0 * mean_sd, "group {g}: mean {m} vs {}", truth_s2[g]);
    }
    let (a, b) = (mean(&nees_vce), mean(&nees_nominal));
    println!(
        "NEES over {} pose estimates: {a:.3} with the estimated noise, {b:.1} with the nominal (dof 6); iterations {iterations:?}; {seconds:.2} s for {runs} estimations",
        nees_vce.len()
    );
    let sd = (run_means.iter().map(|x| (x - a) * (x - a)).sum::<f64>() / (runs as f64 - 1.0)).sqrt();
    println!("NEES: standard error of the mean over runs {:.3}", sd / (runs as f64).sqrt());
    // 24 runs × 10 poses (correlated within a run): the mean of χ²_6 samples is 6 ± ~0.5.
    assert!((a - 6.0).abs() < 1.0, "NEES {a}");
    assert!(b > 30.0, "the nominal noise should be inconsistent, NEES {b}");
}

// ---------------------------------------------------------------------------------------------
// Degenerate groups and bad input
// ---------------------------------------------------------------------------------------------

#[test]
fn a_group_absorbed_by_its_own_parameters_is_not_estimable() {
    let mut rng = StdRng::seed_from_u64(9);
    let mut g = FactorGraph::new();
    let mut groups = NoiseGroups::new();
    let a = groups.add_group("many");
    let b = groups.add_group("alone");
    for _ in 0..50 {
        let row = DMatrix::from_fn(1, 2, |_, _| normal(&mut rng));
        let z = DVector::from_element(1, row[0] - row[1] + 0.3 * normal(&mut rng));
        groups.assign(g.len(), a);
        g.add(LinearFactor { keys: vec![Key(0)], a: vec![row], z, noise: NoiseModel::unit(1) });
    }
    // Key 1 (dim 2) is measured only by this 2-row factor: its rows are fully absorbed.
    groups.assign(g.len(), b);
    g.add(LinearFactor::coordinate_difference(&[Key(1)], &[2], &[0, 1], 0.7, 1.0));
    let mut v = Values::new();
    v.insert(Key(0), VectorVariable::from_slice(&[0.0, 0.0])).unwrap();
    v.insert(Key(1), VectorVariable::from_slice(&[0.0, 0.0])).unwrap();
    let res = estimate_variance_components(&Arc::new(g), &v, &[], &groups, &tight()).unwrap();
    let (ea, eb) = (&res.groups[0], &res.groups[1]);
    println!("{ea:?}\n{eb:?}");
    assert!(res.converged);
    assert!(ea.estimable && (ea.variance_factor / 0.09 - 1.0).abs() < 0.6);
    assert!(!eb.estimable);
    assert!(eb.redundancy.abs() < 1e-9);
    assert_eq!(eb.variance_factor, 1.0, "a group that cannot be estimated keeps its factor");
    for e in [ea, eb] {
        assert!(e.variance_factor.is_finite() && e.redundancy.is_finite() && e.chi2.is_finite());
    }
}

#[test]
fn bad_groupings_and_options_are_errors() {
    let (g, _, v) = chain(10, 1);
    let run = |groups: &NoiseGroups, options: &VarianceComponentOptions| {
        estimate_variance_components(&g, &v, &[Key(0)], groups, options)
    };
    let o = VarianceComponentOptions::default();
    assert!(matches!(run(&NoiseGroups::new(), &o), Err(VarianceComponentError::NoGroups)));
    let mut groups = NoiseGroups::new();
    let a = groups.add_group("a");
    let b = groups.add_group("b");
    groups.assign(0, a);
    assert!(matches!(run(&groups, &o), Err(VarianceComponentError::EmptyGroup { group: 1, .. })));
    let mut bad = groups.clone();
    bad.assign(g.len(), b);
    assert!(matches!(run(&bad, &o), Err(VarianceComponentError::UnknownFactor { .. })));
    let mut bad = groups.clone();
    bad.assign_rows(1, 2..2, b);
    assert!(matches!(run(&bad, &o), Err(VarianceComponentError::BadRows { .. })));
    let mut bad = groups.clone();
    bad.assign_rows(1, 1..4, b);
    assert!(matches!(run(&bad, &o), Err(VarianceComponentError::BadRows { .. })));
    let mut bad = groups.clone();
    bad.assign_rows(0, 1..2, b);
    assert!(matches!(run(&bad, &o), Err(VarianceComponentError::OverlappingRows { row: 1, .. })));
    let mut bad = groups.clone();
    bad.assign(1, rigcal_engine::GroupId(7));
    assert!(matches!(run(&bad, &o), Err(VarianceComponentError::UnknownGroup { group: 7, .. })));
    groups.assign(1, b);
    assert!(run(&groups, &o).is_ok());
    for options in [
        VarianceComponentOptions { tolerance: 0.0, ..Default::default() },
        VarianceComponentOptions { min_redundancy: f64::NAN, ..Default::default() },
        VarianceComponentOptions { variance_factor_bounds: (1.0, 0.5), ..Default::default() },
        VarianceComponentOptions { initial_variance_factors: Some(vec![1.0]), ..Default::default() },
        VarianceComponentOptions { initial_variance_factors: Some(vec![1.0, -1.0]), ..Default::default() },
    ] {
        assert!(matches!(run(&groups, &options), Err(VarianceComponentError::BadOptions(_))), "{options:?}");
    }
    // A missing gauge is the engine's error, not numbers.
    let free = estimate_variance_components(&g, &v, &[], &groups, &o);
    assert!(free.is_err(), "{free:?}");
}

/// Timing of one estimation on a larger pose graph (run with `--ignored --nocapture`).
#[test]
#[ignore]
fn timing_of_a_large_pose_graph() {
    for n in [500, 2000] {
        let p = pose_graph(n, 77, 5.0, 0.2);
        let t = std::time::Instant::now();
        let options = VarianceComponentOptions { tolerance: 1e-6, ..Default::default() };
        let res = estimate_variance_components(&p.graph, &p.initial, &[], &p.groups, &options).unwrap();
        println!(
            "n = {n} poses ({} parameters, {} rows): {} iterations, {:.2} s total, {:.2} s solving, {:.2} s redundancies; σ² = {:?}",
            res.free_parameters,
            res.total_rows,
            res.iterations,
            t.elapsed().as_secs_f64(),
            res.solve_seconds,
            res.redundancy_seconds,
            res.variance_factors()
        );
    }
}

/// Linear problem with `kernel` on every factor, and gross outliers (30 σ) on a fraction of
/// instrument B's one-row factors: `(estimate without kernel, with kernel, outliers)`.
fn with_outliers(fraction: f64, kernel: RobustKernel) -> (Vec<f64>, Vec<f64>, usize) {
    let true_k = [0.5, 2.0];
    let p = linear_problem(21, true_k);
    let mut rng = StdRng::seed_from_u64(4);
    let (mut plain, mut robust) = (FactorGraph::new(), FactorGraph::new());
    let mut outliers = 0;
    for (fi, f) in p.graph.factors().iter().enumerate() {
        let mut lf = rigcal_engine::factor::factor_as::<LinearFactor>(f.as_ref()).unwrap().clone();
        // The last 60 factors are the single-row B ones.
        if fi >= 230 && rng.random::<f64>() < fraction {
            let sigma = lf.noise.covariance()[(0, 0)].sqrt() * true_k[1];
            lf.z[0] += 30.0 * sigma;
            outliers += 1;
        }
        plain.add(lf.clone());
        robust.add(Robust { inner: lf, kernel });
    }
    let a = estimate_variance_components(&Arc::new(plain), &p.initial, &[], &p.groups, &tight()).unwrap();
    let b = estimate_variance_components(&Arc::new(robust), &p.initial, &[], &p.groups, &tight()).unwrap();
    assert!(a.converged && b.converged);
    println!(
        "{kernel:?}, {outliers} outliers: σ² without kernel {:?}, with the kernel {:?} (true [0.25, 4.0]); {} iterations",
        a.variance_factors(),
        b.variance_factors(),
        b.iterations
    );
    (a.variance_factors(), b.variance_factors(), outliers)
}

/// On clean data a kernel that down-weights inliers (Huber at 1.5 σ weighs ~13% of the χ²
/// away) gives the same estimate as no kernel, thanks to the consistency factor.
#[test]
fn a_robust_kernel_on_clean_data_keeps_the_estimate_consistent() {
    for kernel in [RobustKernel::Huber(1.5), RobustKernel::Cauchy(2.385), RobustKernel::Tukey(4.685)] {
        let (plain, robust, _) = with_outliers(0.0, kernel);
        for g in 0..2 {
            assert!((robust[g] / plain[g] - 1.0).abs() < 0.08, "{kernel:?}, group {g}: {} vs {}", robust[g], plain[g]);
        }
    }
}

/// Gross outliers behind Tukey's kernel barely move the estimate, where without a kernel they
/// inflate σ²_B many times.
#[test]
fn outliers_under_a_redescending_kernel_barely_move_the_estimate() {
    let true_s2 = [0.25, 4.0];
    let (plain, robust, outliers) = with_outliers(0.05, RobustKernel::Tukey(4.685));
    assert!(outliers > 0);
    assert!(plain[1] > 3.0 * true_s2[1], "the outliers must matter without the kernel: {}", plain[1]);
    for g in 0..2 {
        assert!((robust[g] / true_s2[g] - 1.0).abs() < 0.35, "group {g}: {}", robust[g]);
    }
}
