"""scikit-learn's GaussianMixture on the windows that `examples/bench_em.rs` wrote, timed.

usage: python3 tests/py/bench_em.py WINDOWS.npy --k K --n-init N --tol TOL --reg-covar R
                                    --max-iter M --threads T [--seed S]

Full covariances, k-means initialisation (scikit-learn's default), the given K, restarts,
tolerance (change of the mean log-likelihood per window, as cf-scan's), reg_covar and iteration
limit; BLAS and OpenMP limited to T threads (the environment is set before NumPy loads, and
threadpoolctl limits the pools again). Prints one JSON line: seconds (fit only), the mean
log-likelihood per window of the fitted model (`score`), the kept run's iterations and whether
it converged.
"""
import json
import os
import sys
import time

args = sys.argv[1:]
path = args.pop(0)
opts = {"--k": 6, "--n-init": 3, "--tol": 1e-4, "--reg-covar": 1e-6, "--max-iter": 300,
        "--threads": 1, "--seed": 0}
while args:
    flag = args.pop(0)
    if flag not in opts or not args:
        sys.exit(f"bench_em.py: unknown flag or missing value: {flag}")
    value = args.pop(0)
    opts[flag] = int(value) if isinstance(opts[flag], int) else float(value)
threads = str(opts["--threads"])
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = threads

import numpy as np  # noqa: E402
import sklearn  # noqa: E402
from sklearn.mixture import GaussianMixture  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

X = np.load(path)
if X.ndim != 2 or not np.isfinite(X).all():
    sys.exit(f"bench_em.py: {path}: expected a finite 2-D array, found shape {X.shape}")
with threadpool_limits(limits=opts["--threads"]):
    gm = GaussianMixture(n_components=opts["--k"], covariance_type="full",
                         n_init=opts["--n-init"], tol=opts["--tol"],
                         reg_covar=opts["--reg-covar"], max_iter=opts["--max-iter"],
                         random_state=opts["--seed"])
    t = time.perf_counter()
    gm.fit(X)
    seconds = time.perf_counter() - t
    ll = float(gm.score(X))
print(json.dumps({"seconds": seconds, "mean_log_likelihood": ll, "n_iter": int(gm.n_iter_),
                  "converged": bool(gm.converged_), "sklearn": sklearn.__version__,
                  "numpy": np.__version__}))
