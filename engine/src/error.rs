//! Errors raised by the engine.

use crate::key::Key;
use thiserror::Error;

/// Everything that can go wrong while building or solving a problem.
#[derive(Debug, Error)]
pub enum EngineError {
    /// A factor refers to a key that has no value.
    #[error("factor {factor} ({type_name}) refers to variable {key}, which has no value")]
    MissingVariable {
        /// Index of the factor in the graph.
        factor: usize,
        /// Type name of the factor.
        type_name: String,
        /// The missing key.
        key: Key,
    },
    /// A variable has a different type or dimension than a factor expects.
    #[error("factor {factor}: {message}")]
    BadFactor {
        /// Index of the factor in the graph.
        factor: usize,
        /// What was wrong.
        message: String,
    },
    /// Values given for a problem lack one of its variables, or give it another type.
    #[error("variable {0} has no value of the problem's type")]
    MissingValue(Key),
    /// A key was listed as fixed but has no value.
    #[error("fixed variable {0} has no value")]
    UnknownFixedKey(Key),
    /// The same key was inserted twice.
    #[error("variable {0} is already present")]
    DuplicateKey(Key),
    /// The initial point gives a non-finite cost.
    #[error("the cost at the initial values is not finite (factor {factor}, {type_name})")]
    NonFiniteInitialCost {
        /// Index of the first factor with a non-finite residual.
        factor: usize,
        /// Its type name.
        type_name: String,
    },
    /// The linear system stays singular however it is damped: some variables are not
    /// determined by the factors (missing gauge, unobserved variable).
    #[error(
        "the normal equations are singular even with damping; variables not determined by the factors: {}",
        keys_list(.keys)
    )]
    Indeterminate {
        /// The variables whose columns were rank deficient (as far as they could be located).
        keys: Vec<Key>,
    },
    /// Sparse linear-algebra failure (out of memory, bad structure).
    #[error("sparse linear algebra failed: {0}")]
    Linear(String),
    /// The caller's interrupt hook asked a multi-stage computation (e.g. the chordal
    /// initialization) to stop before it finished: no result.
    #[error("interrupted before the computation finished")]
    Interrupted,
    /// A covariance was requested for a variable that is fixed or absent.
    #[error("no marginal covariance for {0}: it is fixed or not in the problem")]
    NoCovariance(Key),
}

fn keys_list(keys: &[Key]) -> String {
    if keys.is_empty() {
        return "(could not be located)".to_string();
    }
    let shown: Vec<String> = keys.iter().take(20).map(|k| k.to_string()).collect();
    let more = if keys.len() > 20 { format!(" and {} more", keys.len() - 20) } else { String::new() };
    format!("{}{}", shown.join(", "), more)
}
