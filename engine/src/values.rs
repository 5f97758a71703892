//! [`Values`]: the current estimate of every variable, by key.
//!
//! Insertion order is kept (it is the default elimination order before fill-reducing
//! reordering, and the order of output files).

use crate::error::EngineError;
use crate::key::Key;
use crate::variable::{downcast, Variable};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// A set of variables indexed by [`Key`].
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(from = "Vec<(Key, Box<dyn Variable>)>", into = "Vec<(Key, Box<dyn Variable>)>")]
pub struct Values {
    entries: Vec<(Key, Box<dyn Variable>)>,
    index: HashMap<Key, usize>,
}

impl From<Vec<(Key, Box<dyn Variable>)>> for Values {
    fn from(entries: Vec<(Key, Box<dyn Variable>)>) -> Self {
        let mut v = Values::default();
        for (k, x) in entries {
            // Duplicate keys in a serialized file: the last one wins, as for a map.
            v.insert_or_assign_boxed(k, x);
        }
        v
    }
}

impl From<Values> for Vec<(Key, Box<dyn Variable>)> {
    fn from(v: Values) -> Self {
        v.entries
    }
}

impl Values {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of variables.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// `true` if there is no variable.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Inserts a new variable; an error if the key is present.
    pub fn insert<V: Variable>(&mut self, key: Key, value: V) -> Result<(), EngineError> {
        self.insert_boxed(key, Box::new(value))
    }

    /// Inserts a boxed variable; an error if the key is present.
    pub fn insert_boxed(&mut self, key: Key, value: Box<dyn Variable>) -> Result<(), EngineError> {
        if self.index.contains_key(&key) {
            return Err(EngineError::DuplicateKey(key));
        }
        self.index.insert(key, self.entries.len());
        self.entries.push((key, value));
        Ok(())
    }

    /// Inserts or replaces a variable.
    pub fn insert_or_assign_boxed(&mut self, key: Key, value: Box<dyn Variable>) {
        match self.index.get(&key) {
            Some(&i) => self.entries[i].1 = value,
            None => {
                self.index.insert(key, self.entries.len());
                self.entries.push((key, value));
            }
        }
    }

    /// `true` if the key has a value.
    pub fn contains(&self, key: Key) -> bool {
        self.index.contains_key(&key)
    }

    /// The variable of a key.
    pub fn get_dyn(&self, key: Key) -> Option<&dyn Variable> {
        self.index.get(&key).map(|&i| self.entries[i].1.as_ref())
    }

    /// The variable of a key, as its concrete type.
    pub fn get<V: Variable>(&self, key: Key) -> Option<&V> {
        self.get_dyn(key).and_then(downcast::<V>)
    }

    /// Mutable access to the boxed variable of a key.
    pub fn get_mut_boxed(&mut self, key: Key) -> Option<&mut Box<dyn Variable>> {
        self.index.get(&key).map(|&i| &mut self.entries[i].1)
    }

    /// Position of a key in insertion order.
    pub fn position(&self, key: Key) -> Option<usize> {
        self.index.get(&key).copied()
    }

    /// Keys in insertion order.
    pub fn keys(&self) -> impl Iterator<Item = Key> + '_ {
        self.entries.iter().map(|(k, _)| *k)
    }

    /// `(key, variable)` pairs in insertion order.
    pub fn iter(&self) -> impl Iterator<Item = (Key, &dyn Variable)> + '_ {
        self.entries.iter().map(|(k, v)| (*k, v.as_ref()))
    }

    /// Total tangent dimension.
    pub fn total_dim(&self) -> usize {
        self.entries.iter().map(|(_, v)| v.dim()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lie::SE3;
    use crate::variable::VectorVariable;

    #[test]
    fn insert_get_and_duplicates() {
        let mut v = Values::new();
        v.insert(Key(1), SE3::identity()).unwrap();
        v.insert(Key(0), VectorVariable::scalar(3.0)).unwrap();
        assert!(matches!(v.insert(Key(1), SE3::identity()), Err(EngineError::DuplicateKey(Key(1)))));
        assert_eq!(v.keys().collect::<Vec<_>>(), vec![Key(1), Key(0)]);
        assert!(v.get::<SE3>(Key(1)).is_some());
        assert!(v.get::<SE3>(Key(0)).is_none());
        assert_eq!(v.total_dim(), 7);
        let json = serde_json::to_string(&v).unwrap();
        let back: Values = serde_json::from_str(&json).unwrap();
        assert_eq!(back.keys().collect::<Vec<_>>(), vec![Key(1), Key(0)]);
        assert_eq!(back.get::<VectorVariable>(Key(0)).unwrap().0[0], 3.0);
    }
}
