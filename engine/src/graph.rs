//! [`FactorGraph`]: the list of factors of a problem, serializable as a whole.

use crate::error::EngineError;
use crate::factor::Factor;
use crate::key::Key;
use crate::values::Values;
use crate::variable::Variable;
use serde::{Deserialize, Serialize};

/// An ordered list of factors. Serializes through typetag, so any registered factor type
/// round-trips (`{"type": "BetweenSE3", ...}`).
#[derive(Debug, Default, Serialize, Deserialize)]
pub struct FactorGraph {
    factors: Vec<Box<dyn Factor>>,
}

impl FactorGraph {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }
    /// Appends a factor.
    pub fn add<F: Factor + 'static>(&mut self, factor: F) {
        self.factors.push(Box::new(factor));
    }
    /// Appends a boxed factor.
    pub fn add_boxed(&mut self, factor: Box<dyn Factor>) {
        self.factors.push(factor);
    }
    /// Number of factors.
    pub fn len(&self) -> usize {
        self.factors.len()
    }
    /// `true` if there is no factor.
    pub fn is_empty(&self) -> bool {
        self.factors.is_empty()
    }
    /// The factors, in insertion order.
    pub fn factors(&self) -> &[Box<dyn Factor>] {
        &self.factors
    }
    /// Every key used by a factor (sorted, unique).
    pub fn keys(&self) -> Vec<Key> {
        let mut k: Vec<Key> = self.factors.iter().flat_map(|f| f.keys().iter().copied()).collect();
        k.sort_unstable();
        k.dedup();
        k
    }

    /// The cost `0.5 Σ ρ(‖W r‖²)` at `values` (sequential; `+∞` terms where a factor is undefined).
    pub fn cost(&self, values: &Values) -> Result<f64, EngineError> {
        let mut total = 0.0;
        let mut r = Vec::new();
        for (fi, f) in self.factors.iter().enumerate() {
            let mut vars: Vec<&dyn Variable> = Vec::with_capacity(f.keys().len());
            for k in f.keys() {
                let v = values.get_dyn(*k).ok_or_else(|| EngineError::MissingVariable {
                    factor: fi,
                    type_name: f.type_name().to_string(),
                    key: *k,
                })?;
                vars.push(v);
            }
            r.clear();
            r.resize(f.residual_dim(), 0.0);
            if f.evaluate(&vars, &mut r, None).is_err() {
                return Ok(f64::INFINITY);
            }
            total += crate::factor::whitened_cost(f.as_ref(), &mut r);
        }
        Ok(if total.is_finite() { total } else { f64::INFINITY })
    }
}
