//! Errors of the intensity scorer: the model cannot be conditioned, or the estimator asked for
//! cannot be laid out for it. Each variant names what it concerns; none names a CLI flag (the
//! CLI puts the model file's name and its own flags around them).

/// Why a scorer could not be prepared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntensityError {
    /// The model's mixture is malformed (the model's own check, passed on).
    #[error(transparent)]
    Model(#[from] super::ModelError),
    /// A covariance block that must be positive definite is not (`what` names which).
    #[error("{what} is not positive definite")]
    NotPositiveDefinite { what: String },
    /// A Cholesky factor could not be inverted (`what` names whose).
    #[error("{what} is singular")]
    Singular { what: String },
    /// f and g have different numbers of components, or none.
    #[error("f and g need the same number K >= 1 of components (got {f} and {g})")]
    Components { f: usize, g: usize },
    /// A rule of the JS estimator outside its range: `count` nodes or points of a rule that
    /// takes `1..=max` of them, or a future of `dy` samples where at most `max_dy` are
    /// supported.
    #[error(
        "{rule} needs 1..={max} {unit} and a future of at most {max_dy} samples (got {count}, {dy})"
    )]
    BadMethod {
        /// The rule: "quadrature" or "quasi-Monte Carlo".
        rule: &'static str,
        /// What `count` counts: "nodes" (per dimension) or "points".
        unit: &'static str,
        count: usize,
        max: usize,
        dy: usize,
        max_dy: usize,
    },
}
