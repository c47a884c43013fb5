//! Interaction intensity: per frame, the joint mixture is conditioned into
//! `f = p(a_future | s_foll, s_lead, a_hist)` and `g = p(a_future | s_foll, a_hist)` (the mixture
//! marginalised over s_lead, then conditioned), and the frame is scored by the Jensen–Shannon
//! divergence `js` (nats, in [0, ln 2]) and the mixture 2-Wasserstein distance `w2` (m/s²) of the
//! two. Everything that does not depend on the frame (conditional covariances, regression matrices,
//! quadrature points, Bures terms) is computed once per model in [`Scorer::new`].
//!
//! One file per job (the JS estimator's idea, its levels, and the cases that need them:
//! `docs/js-estimator.md`; the cases as tests: `cases`):
//! - `conditional`: the joint mixture conditioned on a frame ([`Conditional`]);
//! - `scorer`: the front ([`Scorer`], [`JsMethod`], [`Which`], [`FrameScore`], [`Scratch`]);
//! - `mixture`: [`MixtureScorer`], the precomputation per pair of component covariances and
//!   the dispatch to the estimators;
//! - `refine`: the refinement policy of the default JS estimator: its levels and the decision
//!   which level a frame goes to next;
//! - `rules`: the quadrature rules (tensor Gauss–Hermite, scrambled Sobol) laid out per pair
//!   of components; `quadrature`: one level's integral over every source component;
//! - `rqmc`: the randomised level, for the sources whose integrand the tensor rules do not
//!   resolve, with an error estimate of its own;
//! - `mc` (Monte Carlo), `w2` (the mixture Wasserstein distance), `simd` (the builds of the
//!   node loops), `kernels` (the node loops themselves);
//! - [`audit`], [`gauss`], [`ot`], [`table`], [`IntensityError`] (in [`crate::error`]).

pub mod audit;
#[cfg(test)]
mod cases;
mod conditional;
pub mod gauss;
mod kernels;
mod mc;
mod mixture;
pub mod ot;
mod quadrature;
mod refine;
mod rqmc;
mod rules;
mod scorer;
mod simd;
pub mod table;
#[cfg(test)]
mod testing;
mod w2;

pub use crate::error::IntensityError;
pub use conditional::Conditional;
pub use mixture::MixtureScorer;
pub use scorer::{FrameScore, JsMethod, Scorer, Scratch, Which};
pub use simd::Simd;

/// ln 2π, for the Gaussian normalisers.
const LN_2PI: f64 = 1.837_877_066_409_345_5;
