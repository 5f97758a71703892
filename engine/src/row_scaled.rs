//! [`RowScaledFactor`]: a factor of a shared graph with its whitened rows rescaled.
//!
//! For a factor with residual `r`, square-root information `W` and row scales `s ∈ R^m`
//! (`s_i > 0`), the wrapper whitens with `W' = S W`, `S = diag(s)`: its whitened residual is
//! `(W' r)_i = s_i (W r)_i`, its information `Λ' = Wᵀ S² W`. A scale `s_i = 1/σ_i` multiplies
//! the variance of whitened row `i` by `σ_i²` (the nominal model says 1). This is how a
//! variance factor per noise group is applied to existing factors without changing them (see
//! [`crate::variance_components`]).
//!
//! `W'` keeps the form of the noise model where it can: a unit, isotropic or diagonal model
//! becomes diagonal (`σ'_i = σ_i / s_i`), a full model stays upper triangular (`S R` is upper
//! triangular when `R` is). With all scales equal to 1 the factor's own noise model is used
//! unchanged, so the cost and the normal equations are bit-identical to the original factor's.
//!
//! The robust kernel can be the factor's own or none (`with_kernel = false`): the variance
//! component estimation folds the kernel's weights at a solution into the scales and drops
//! the kernel.
//!
//! The factor itself is not copied: the wrapper holds the graph (an [`Arc`]) and the index.
//! It serializes as the inner factor plus the scales and round-trips (the deserialized wrapper
//! owns a one-factor graph).

use crate::factor::{Factor, FactorError};
use crate::graph::FactorGraph;
use crate::key::Key;
use crate::noise::NoiseModel;
use crate::robust::RobustKernel;
use crate::variable::Variable;
use nalgebra::DMatrixViewMut;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::sync::Arc;

/// Why [`RowScaledFactor::new`] refused its arguments.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RowScaleError {
    /// The factor index is not in the graph.
    #[error("factor index {index} out of range (graph has {factors} factors)")]
    UnknownFactor {
        /// The index asked for.
        index: usize,
        /// How many factors the graph has.
        factors: usize,
    },
    /// Not one scale per residual row.
    #[error("factor {index}: {scales} row scales for a residual of dimension {rows}")]
    RowCount {
        /// The factor.
        index: usize,
        /// Scales given.
        scales: usize,
        /// Residual rows of the factor.
        rows: usize,
    },
    /// A scale that is not finite and positive.
    #[error("factor {index}: row scale {row} is {scale}; expected a finite value > 0")]
    BadScale {
        /// The factor.
        index: usize,
        /// The row.
        row: usize,
        /// The scale given.
        scale: f64,
    },
    /// The scaled noise model is not valid.
    #[error("factor {index}: {reason}")]
    Noise {
        /// The factor.
        index: usize,
        /// What is wrong with it.
        reason: String,
    },
}

/// Factor `index` of `graph` with whitened rows scaled by `row_scale` (module documentation).
#[derive(Debug)]
pub struct RowScaledFactor {
    graph: Arc<FactorGraph>,
    index: usize,
    row_scale: Vec<f64>,
    noise: NoiseModel,
    kernel: Option<RobustKernel>,
}

impl RowScaledFactor {
    /// Wraps factor `index` of `graph`. `row_scale` must have one finite, positive entry per
    /// residual row. `with_kernel`: keep the factor's robust kernel (else none).
    pub fn new(
        graph: Arc<FactorGraph>,
        index: usize,
        row_scale: Vec<f64>,
        with_kernel: bool,
    ) -> Result<Self, RowScaleError> {
        let f = graph.factors().get(index).ok_or(RowScaleError::UnknownFactor { index, factors: graph.len() })?;
        let m = f.residual_dim();
        if row_scale.len() != m {
            return Err(RowScaleError::RowCount { index, scales: row_scale.len(), rows: m });
        }
        if let Some((row, &scale)) = row_scale.iter().enumerate().find(|(_, s)| !(s.is_finite() && **s > 0.0)) {
            return Err(RowScaleError::BadScale { index, row, scale });
        }
        let noise =
            scaled_noise(f.noise_model(), &row_scale).map_err(|reason| RowScaleError::Noise { index, reason })?;
        let kernel = if with_kernel { f.robust_kernel().copied() } else { None };
        Ok(Self { graph, index, row_scale, noise, kernel })
    }

    /// The wrapped factor.
    pub fn inner(&self) -> &dyn Factor {
        self.graph.factors()[self.index].as_ref()
    }

    /// Index of the wrapped factor in its graph.
    pub fn index(&self) -> usize {
        self.index
    }

    /// The scales `s_i` of the whitened rows.
    pub fn row_scale(&self) -> &[f64] {
        &self.row_scale
    }
}

/// The noise model `S W` (module documentation).
fn scaled_noise(noise: &NoiseModel, s: &[f64]) -> Result<NoiseModel, String> {
    if s.iter().all(|&x| x == 1.0) {
        return Ok(noise.clone());
    }
    let sigmas = |base: &dyn Fn(usize) -> f64| -> Result<NoiseModel, String> {
        let v: Vec<f64> = (0..s.len()).map(|i| base(i) / s[i]).collect();
        NoiseModel::diagonal(&v).map_err(|e| e.to_string())
    };
    match noise {
        NoiseModel::Unit { .. } => sigmas(&|_| 1.0),
        NoiseModel::Isotropic { sigma, .. } => sigmas(&|_| *sigma),
        NoiseModel::Diagonal { sigmas: base } => sigmas(&|i| base[i]),
        NoiseModel::Gaussian { sqrt_information } => {
            let mut w = sqrt_information.clone();
            for (i, si) in s.iter().enumerate() {
                w.row_mut(i).scale_mut(*si);
            }
            if w.iter().any(|x| !x.is_finite()) {
                return Err("scaled square-root information is not finite".into());
            }
            Ok(NoiseModel::Gaussian { sqrt_information: w })
        }
    }
}

#[derive(Serialize)]
struct Repr<'a> {
    inner: &'a dyn Factor,
    row_scale: &'a [f64],
    with_kernel: bool,
}

#[derive(Deserialize)]
struct OwnedRepr {
    inner: Box<dyn Factor>,
    row_scale: Vec<f64>,
    with_kernel: bool,
}

impl Serialize for RowScaledFactor {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        Repr { inner: self.inner(), row_scale: &self.row_scale, with_kernel: self.kernel.is_some() }
            .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for RowScaledFactor {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let r = OwnedRepr::deserialize(deserializer)?;
        let mut g = FactorGraph::new();
        g.add_boxed(r.inner);
        RowScaledFactor::new(Arc::new(g), 0, r.row_scale, r.with_kernel).map_err(serde::de::Error::custom)
    }
}

#[typetag::serde(name = "RowScaledFactor")]
impl Factor for RowScaledFactor {
    fn keys(&self) -> &[Key] {
        self.inner().keys()
    }
    fn residual_dim(&self) -> usize {
        self.inner().residual_dim()
    }
    fn noise_model(&self) -> &NoiseModel {
        &self.noise
    }
    fn robust_kernel(&self) -> Option<&RobustKernel> {
        self.kernel.as_ref()
    }
    fn evaluate(
        &self,
        vars: &[&dyn Variable],
        residual: &mut [f64],
        jacobian: Option<DMatrixViewMut<'_, f64>>,
    ) -> Result<(), FactorError> {
        self.inner().evaluate(vars, residual, jacobian)
    }
    fn type_name(&self) -> &'static str {
        self.inner().type_name()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prior::VariablePrior;
    use crate::variable::VectorVariable;
    use nalgebra::DMatrix;

    fn graph_with(noise: NoiseModel) -> Arc<FactorGraph> {
        let mut g = FactorGraph::new();
        let p = VariablePrior::new(Key(0), Box::new(VectorVariable::from_slice(&[0.0, 0.0, 0.0])), noise).unwrap();
        g.add(p);
        Arc::new(g)
    }

    #[test]
    fn scales_multiply_the_whitened_rows() {
        let info = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0]);
        let s = vec![0.5, 2.0, 3.0];
        for noise in [
            NoiseModel::unit(3),
            NoiseModel::isotropic(3, 0.3).unwrap(),
            NoiseModel::diagonal(&[0.1, 0.2, 0.4]).unwrap(),
            NoiseModel::from_information(&info).unwrap(),
        ] {
            let g = graph_with(noise.clone());
            let f = RowScaledFactor::new(g.clone(), 0, s.clone(), true).unwrap();
            let mut a = vec![0.3, -1.2, 0.7];
            let mut b = a.clone();
            noise.whiten(&mut a);
            f.noise_model().whiten(&mut b);
            for i in 0..3 {
                assert!((b[i] - s[i] * a[i]).abs() < 1e-12 * a[i].abs().max(1.0), "{noise:?}");
            }
            let unscaled = RowScaledFactor::new(g, 0, vec![1.0; 3], true).unwrap();
            assert_eq!(unscaled.noise_model(), &noise);
        }
    }

    #[test]
    fn bad_scales_are_rejected_and_the_wrapper_round_trips() {
        let g = graph_with(NoiseModel::unit(3));
        assert!(RowScaledFactor::new(g.clone(), 1, vec![1.0; 3], true).is_err());
        assert!(RowScaledFactor::new(g.clone(), 0, vec![1.0; 2], true).is_err());
        assert!(RowScaledFactor::new(g.clone(), 0, vec![1.0, 0.0, 1.0], true).is_err());
        assert!(RowScaledFactor::new(g.clone(), 0, vec![1.0, f64::NAN, 1.0], true).is_err());
        let f: Box<dyn Factor> = Box::new(RowScaledFactor::new(g, 0, vec![1.0, 2.0, 4.0], true).unwrap());
        let json = serde_json::to_string(&f).unwrap();
        let back: Box<dyn Factor> = serde_json::from_str(&json).unwrap();
        assert_eq!(back.noise_model(), f.noise_model());
        assert_eq!(back.keys(), f.keys());
    }
}
