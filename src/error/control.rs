//! Errors of the IDM calibration and the closed-loop simulation.

/// Why a calibration or a simulation could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// A calibration got no rows.
    #[error("no rows to calibrate on")]
    NoRows,
    /// A calibration row holds a non-finite speed, closing speed, gap or next speed.
    #[error("calibration rows must be finite")]
    NonFiniteRows,
    /// The NUTS sampler failed.
    #[error("NUTS chain {chain}: {msg}")]
    Sampler { chain: u64, msg: String },
    /// A policy name that is none of int, non, rand, hard, soft.
    #[error("unknown policy `{0}` (expected int, non, rand, hard, soft)")]
    UnknownPolicy(String),
    /// No policy to simulate.
    #[error("no policy to simulate")]
    NoPolicies,
    /// π_int was sampled by another score than the switching uses, so its threshold does not
    /// apply (`policy` names the policy file).
    #[error(
        "{policy}: π_int was sampled by {sampled_by}, but switching is by {switch_by}; the switching threshold must be given"
    )]
    ThresholdOfOtherScore {
        policy: String,
        sampled_by: String,
        switch_by: String,
    },
    /// π_int records no sampling threshold to switch at.
    #[error(
        "{policy}: the policy file records no sampling threshold; the switching threshold must be given"
    )]
    NoThreshold { policy: String },
    /// The switching threshold I0 is not finite or the soft-switch width β not positive.
    #[error(
        "{policy}: need a finite switching threshold I0 and a positive width β (got I0 = {i0}, β = {beta})"
    )]
    BadSwitch { policy: String, i0: f64, beta: f64 },
    /// A pair's longest evenly spaced stretch is too short to simulate.
    #[error(
        "pair `{pair}`: its longest evenly spaced stretch has {samples} samples; simulating needs at least {needed} (the history and two steps)"
    )]
    PairTooShort {
        pair: String,
        samples: usize,
        needed: usize,
    },
    /// A pair holds a non-finite speed, gap or acceleration in its simulated stretch.
    #[error("pair `{pair}`: non-finite speed, gap or acceleration at sample {sample}")]
    NonFinitePair { pair: String, sample: usize },
}
