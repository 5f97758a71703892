//! [`FactorGraph`]: the list of factors of a problem, serializable as a whole.

use crate::factor::Factor;
use crate::key::Key;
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
}
