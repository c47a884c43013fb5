"""Writes tests/fixtures/pot_mw2.json: random 3-D Gaussian mixture pairs with POT's
ot.gmm.gmm_ot_loss (squared MW2) and ot.gmm.dist_bures_squared, for the Rust tests.

usage: python3 tests/py/make_pot_fixture.py  (needs pot >= 0.9.5)
"""
import json

import numpy as np
import ot

rng = np.random.default_rng(20261215)
cases = []
for K in [1, 2, 3, 6, 6, 8]:
    def mixture():
        w = rng.dirichlet(np.ones(K))
        m = rng.normal(0, 1.0, (K, 3))
        c = []
        for _ in range(K):
            a = rng.normal(0, 0.5, (3, 3))
            c.append(a @ a.T + 0.05 * np.eye(3))
        return w, m, np.array(c)
    wf, mf, cf = mixture()
    wg, mg, cg = mixture()
    loss = float(ot.gmm.gmm_ot_loss(mf, mg, cf, cg, wf, wg))
    bures = ot.gmm.dist_bures_squared(mf, mg, cf, cg)
    cases.append({"wf": wf.tolist(), "mf": mf.tolist(), "cf": cf.tolist(),
                  "wg": wg.tolist(), "mg": mg.tolist(), "cg": cg.tolist(),
                  "gmm_ot_loss": loss, "dist_bures_squared": np.asarray(bures).tolist()})
json.dump({"generator": "tests/py/make_pot_fixture.py", "pot": ot.__version__, "cases": cases},
          open("tests/fixtures/pot_mw2.json", "w"), indent=1)
print(f"wrote {len(cases)} cases with POT {ot.__version__}")
