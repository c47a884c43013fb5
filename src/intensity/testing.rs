//! Helpers of the unit tests of the special paths.

use super::{JsMethod, MixtureScorer, Scratch, Which};

/// The JS of 3-D mixtures f (covariances `cf`, weights `wf`, means `mf`) and g under a
/// method.
pub(super) fn js_3d<'a>(
    cf: &'a [Vec<f64>],
    cg: &'a [Vec<f64>],
    wf: &'a [f64],
    mf: &'a [f64],
    wg: &'a [f64],
    mg: &'a [f64],
) -> impl FnMut(JsMethod) -> f64 + 'a {
    let which = Which {
        js: true,
        w2: false,
    };
    let mut sc = Scratch::default();
    move |m| {
        MixtureScorer::new(cf, cg, 3, m)
            .unwrap()
            .score(wf, mf, wg, mg, which, 3, &mut sc)
            .js
    }
}

/// Bounded Monte Carlo, standard deviation ≤ 3.5e-4 nats.
pub(super) const REFERENCE_MC: JsMethod = JsMethod::MonteCarloEntropy {
    samples: 1_000_000,
    seed: 5,
};
