//! Errors of the mixture model: fitting it, and reading a model file.

/// Why a model could not be fitted or used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// Too few training windows for the number of components (each needs d + 1).
    #[error(
        "{windows} training windows are too few for {components} components of dimension {dim} (need at least {needed})"
    )]
    TooFewWindows {
        windows: usize,
        components: usize,
        dim: usize,
        needed: usize,
    },
    /// A training dimension does not vary over the windows.
    #[error("training dimension {dim} is constant over all windows; no mixture can be fitted")]
    ConstantDimension { dim: usize },
    /// A covariance is not positive definite (`what` names which).
    #[error("{what} is not positive definite")]
    NotPositiveDefinite { what: String },
    /// An EM step left a covariance that is not positive definite: the covariance
    /// regularisation is too small for the data.
    #[error("a covariance lost positive definiteness during EM (regularisation {reg_covar})")]
    LostPositiveDefiniteness { reg_covar: f64 },
    /// The model was fitted at another sample period than the frames to score.
    #[error("the model was fitted at dt {model_dt_s} s but the frames are at {rate_hz} Hz")]
    RateMismatch { model_dt_s: f64, rate_hz: f64 },
    /// A model file's contents are malformed.
    #[error("{0}")]
    Malformed(String),
}
