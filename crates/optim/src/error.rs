//! Errors: API misuse and bad input only. Not converging is a [`crate::SolveStatus`], not an error.

/// What went wrong before a solve could start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum OptimError {
    /// A dimension does not match what the problem declares.
    #[error("dimension mismatch for {what}: expected {expected}, got {got}")]
    Dimension {
        /// Which quantity.
        what: &'static str,
        /// What the problem declares.
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// A setting is out of its valid range.
    #[error("invalid setting {field} = {value}: {why}")]
    Setting {
        /// The field name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The valid range.
        why: &'static str,
    },
    /// The initial guess or the problem data contain NaN or infinity where a number is needed.
    #[error("non-finite value in {what} at stage {stage}, entry {index}")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
        /// Stage index.
        stage: usize,
        /// Entry within the stage.
        index: usize,
    },
    /// A lower bound exceeds its upper bound.
    #[error("inconsistent bounds for {what} at stage {stage}, entry {index}: lo {lo} > hi {hi}")]
    Bounds {
        /// Which quantity.
        what: &'static str,
        /// Stage index.
        stage: usize,
        /// Entry within the stage.
        index: usize,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// The reference solver could not be set up.
    #[error("reference solver: {0}")]
    Reference(String),
}
