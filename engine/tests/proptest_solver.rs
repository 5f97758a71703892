//! Property tests of the minimizers: on random nonlinear problems (2D localization from
//! ranges, with and without a robust kernel, from random starts) an accepted step never raises
//! the cost, the final cost is at most the initial one, and the result is finite.

use nalgebra::DMatrixViewMut;
use proptest::prelude::*;
use rigcal_engine::factor::variable_as;
use rigcal_engine::{
    Factor, FactorError, FactorGraph, Key, NoiseModel, Optimizer, RobustKernel, SolverKind, SolverOptions, Values,
    Variable, VectorVariable,
};
use serde::{Deserialize, Serialize};

/// `‖p − anchor‖ − range` on a 2-vector `p`.
#[derive(Debug, Serialize, Deserialize)]
struct Range {
    keys: [Key; 1],
    anchor: [f64; 2],
    range: f64,
    noise: NoiseModel,
    robust: Option<RobustKernel>,
}

#[typetag::serde]
impl Factor for Range {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn residual_dim(&self) -> usize {
        1
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> Option<&RobustKernel> {
        self.robust.as_ref()
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        let p = &variable_as::<VectorVariable>(vars, 0)?.0;
        let (dx, dy) = (p[0] - self.anchor[0], p[1] - self.anchor[1]);
        let d = (dx * dx + dy * dy).sqrt();
        if d == 0.0 {
            return Err(FactorError::Undefined("on the anchor".into()));
        }
        residual[0] = d - self.range;
        if let Some(mut j) = jacobian {
            j[(0, 0)] = dx / d;
            j[(0, 1)] = dy / d;
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
struct Problem {
    anchors: Vec<[f64; 2]>,
    truth: [f64; 2],
    noise: Vec<f64>,
    start: [f64; 2],
    kernel: u8,
}

fn problem() -> impl Strategy<Value = Problem> {
    let anchor = (-10.0..10.0f64, -10.0..10.0f64).prop_map(|(x, y)| [x, y]);
    (
        prop::collection::vec(anchor, 3..12),
        (-8.0..8.0f64, -8.0..8.0f64),
        prop::collection::vec(-0.5..0.5f64, 12),
        (-15.0..15.0f64, -15.0..15.0f64),
        0u8..3,
    )
        .prop_map(|(anchors, t, noise, s, kernel)| Problem {
            anchors,
            truth: [t.0, t.1],
            noise,
            start: [s.0, s.1],
            kernel,
        })
}

fn build(p: &Problem) -> (FactorGraph, Values) {
    let mut g = FactorGraph::new();
    for (i, a) in p.anchors.iter().enumerate() {
        let d = ((p.truth[0] - a[0]).powi(2) + (p.truth[1] - a[1]).powi(2)).sqrt();
        let robust = match p.kernel {
            1 => Some(RobustKernel::Huber(1.0)),
            2 => Some(RobustKernel::Cauchy(1.0)),
            _ => None,
        };
        g.add(Range {
            keys: [Key(0)],
            anchor: *a,
            range: d + p.noise[i],
            noise: NoiseModel::isotropic(1, 0.1).unwrap(),
            robust,
        });
    }
    let mut v = Values::new();
    v.insert(Key(0), VectorVariable::from_slice(&p.start)).unwrap();
    (g, v)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn an_accepted_step_never_raises_the_cost(p in problem()) {
        let (g, v) = build(&p);
        for solver in [SolverKind::LevenbergMarquardt, SolverKind::Dogleg, SolverKind::GaussNewton] {
            let options = SolverOptions { solver, record_iterations: true, max_iterations: 50, ..Default::default() };
            let Ok(mut opt) = Optimizer::new(&g, &v, &[], options) else { continue };
            let Ok(s) = opt.run() else { continue };
            let s = s.clone();
            let mut previous = s.initial_cost;
            for r in &s.log {
                prop_assert!(r.cost <= previous, "{solver:?}: iteration {} raised the cost {previous} -> {}", r.iteration, r.cost);
                prop_assert!(r.cost.is_finite());
                previous = r.cost;
            }
            prop_assert!(s.final_cost <= s.initial_cost, "{solver:?}: {} > {}", s.final_cost, s.initial_cost);
            prop_assert!((s.final_cost - previous).abs() <= 1e-12 * (1.0 + previous), "{solver:?}: final {} vs last accepted {previous}", s.final_cost);
            let values = opt.values();
            let x = &values.get::<VectorVariable>(Key(0)).unwrap().0;
            prop_assert!(x.iter().all(|c| c.is_finite()), "{solver:?}: {x}");
            // The returned cost is the cost at the returned values.
            let at = opt.cost_at_current().unwrap();
            prop_assert!((at - s.final_cost).abs() <= 1e-9 * (1.0 + at), "{solver:?}: {at} vs {}", s.final_cost);
        }
    }
}
