"""NumPy + POT baseline scorer, timed side by side with cf-scan.

usage: python3 tests/py/bench_numpy.py FRAMES.parquet MODEL.json [--frames N] [--cf-scan BIN] [--repeats R]

The baseline is what a careful Python user would write: batched GMR conditioning (NumPy),
stratified Monte Carlo JS with 256 draws per distribution and common random numbers, and POT's
network simplex (ot.emd2) per frame for MW2 with closed-form Bures costs. It runs on one core
(OMP/MKL threads pinned to 1). cf-scan is timed on the same frames with RAYON_NUM_THREADS=1.
Both are timed R times (default 3), taking turns, and the best of each is reported. Prints frames/s
for both and the JS error of the baseline against cf-scan's scores.
"""
import json
import os
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
import numpy as np
import ot
import pyarrow.parquet as pq
from scipy.linalg import sqrtm
from scipy.special import logsumexp

args = sys.argv[1:]
nmax, binary, repeats = 20000, None, 3
if "--frames" in args:
    i = args.index("--frames"); nmax = int(args[i + 1]); del args[i:i + 2]
if "--repeats" in args:
    i = args.index("--repeats"); repeats = int(args[i + 1]); del args[i:i + 2]
if "--cf-scan" in args:
    i = args.index("--cf-scan"); binary = args[i + 1]; del args[i:i + 2]
frames_path, model_path = args
model = json.load(open(model_path))
W, MU, COV = np.array(model["weights"]), np.array(model["means"]), np.array(model["covariances"])
K, D = MU.shape
h = model["history_steps"]
b = model["blocks"]
xf = np.arange(4 * h)
xg = np.array([i for i in xf if not (b["s_lead"][0] <= i < b["s_lead"][1])])
y = np.arange(b["a_future"][0], b["a_future"][1])

# cf-scan first: it also gives the conditioning vectors of every frame.
tmp = tempfile.mkdtemp()
scores = os.path.join(tmp, "s.parquet")
binary = binary or os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "release", "cf-scan")
env = dict(os.environ, RAYON_NUM_THREADS="1")


def run_cf_scan():
    t = time.perf_counter()
    subprocess.run([binary, "score", frames_path, "--model", model_path, "--out", scores, "--emit-features",
                    "--quiet"], check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


rust_wall = run_cf_scan()
sc = pq.read_table(scores).to_pandas()
X = np.stack(sc["cond"].to_numpy())
n_all = len(X)
X = X[:nmax]
N = len(X)


def prepare(idx):
    P = []
    for k in range(K):
        sxx = COV[k][np.ix_(idx, idx)]
        syx = COV[k][np.ix_(y, idx)]
        A = np.linalg.solve(sxx, syx.T).T
        L = np.linalg.cholesky(sxx)
        P.append(dict(mu=MU[k][idx], Linv=np.linalg.inv(L), A=A, my=MU[k][y],
                      norm=-0.5 * (len(idx) * np.log(2 * np.pi)) - np.log(np.diag(L)).sum(),
                      C=COV[k][np.ix_(y, y)] - A @ syx.T))
    return P


def condition(P, Xs):
    lw = np.empty((len(Xs), K)); m = np.empty((len(Xs), K, 3))
    for k, p in enumerate(P):
        d = Xs - p["mu"]
        z = d @ p["Linv"].T
        lw[:, k] = np.log(W[k]) + p["norm"] - 0.5 * (z * z).sum(1)
        m[:, :, :][:, k] = p["my"] + d @ p["A"].T
    return np.exp(lw - logsumexp(lw, axis=1, keepdims=True)), m


def mix_logpdf(Y, w, m, Lit, norm):  # Y: N×S×3, w: N×K, m: N×K×3, Lit: K×3×3 (L⁻ᵀ)
    # One small matrix product per component: |L⁻¹(y − m)|² (a three-operand einsum over
    # n, s, k was 4x slower).
    q = np.empty(Y.shape[:2] + (K,))
    for k in range(K):
        z = (Y - m[:, None, k, :]) @ Lit[k]
        q[:, :, k] = np.einsum("nsd,nsd->ns", z, z)
    with np.errstate(divide="ignore"):
        lw = np.log(w)
    t = lw[:, None, :] + norm[None, None, :] - 0.5 * q
    mx = t.max(axis=2, keepdims=True)  # plain max + exp + sum: 2x faster than scipy's
    return (np.log(np.exp(t - mx).sum(axis=2, keepdims=True)) + mx)[:, :, 0]


def baseline():
    t0 = time.perf_counter()
    Pf, Pg = prepare(xf), prepare(xg)
    Cf = np.array([p["C"] for p in Pf]); Cg = np.array([p["C"] for p in Pg])
    Lf, Lg = np.linalg.cholesky(Cf), np.linalg.cholesky(Cg)
    nf = np.array([-1.5 * np.log(2 * np.pi) - 0.5 * np.linalg.slogdet(c)[1] for c in Cf])
    ng = np.array([-1.5 * np.log(2 * np.pi) - 0.5 * np.linalg.slogdet(c)[1] for c in Cg])
    Cfi = np.linalg.inv(Lf).transpose(0, 2, 1)  # L⁻ᵀ: |L⁻¹d|² = dᵀC⁻¹d
    Cgi = np.linalg.inv(Lg).transpose(0, 2, 1)
    B = np.array([[np.trace(a + c - 2 * np.real(sqrtm(np.real(sqrtm(a)) @ c @ np.real(sqrtm(a))))) for c in Cg] for a in Cf])
    S = 256
    rng = np.random.default_rng(0)
    Z = rng.standard_normal((S, 3))
    U = (np.arange(S) + 0.5) / S  # stratified component choice, common random numbers
    js = np.empty(N); w2 = np.empty(N)
    for lo in range(0, N, 500):
        Xs = X[lo:lo + 500]
        wf, mf = condition(Pf, Xs)
        wg, mg = condition(Pg, Xs[:, xg])
        total = 0.0
        out = np.zeros(len(Xs))
        for (w, m, L, own) in ((wf, mf, Lf, 0), (wg, mg, Lg, 1)):
            comp = (U[None, :, None] > np.cumsum(w, 1)[:, None, :]).sum(-1).clip(0, K - 1)
            Y = m[np.arange(len(Xs))[:, None], comp] + np.einsum("nsij,sj->nsi", L[comp], Z)
            lf = mix_logpdf(Y, wf, mf, Cfi, nf)
            lg = mix_logpdf(Y, wg, mg, Cgi, ng)
            lm = np.logaddexp(lf, lg) - np.log(2)
            out += 0.5 * ((lf if own == 0 else lg) - lm).mean(1)
        js[lo:lo + 500] = np.clip(out, 0, np.log(2))
        for i in range(len(Xs)):
            M = ((mf[i][:, None, :] - mg[i][None, :, :]) ** 2).sum(-1) + B
            w2[lo + i] = np.sqrt(max(ot.emd2(wf[i], wg[i], M), 0.0))
    return js, w2, time.perf_counter() - t0


# Best of `repeats` for both, taking turns: this machine's speed drifts within seconds.
py = float("inf")
for r in range(repeats):
    js, w2, tb = baseline()
    py = min(py, tb)
    if r > 0:
        rust_wall = min(rust_wall, run_cf_scan())
print(f"{N} frames (of {n_all}); model K = {K}, D = {D}")
print(f"NumPy + POT baseline (1 core, best of {repeats}): {N / py:,.0f} frames/s for both scores")
print(f"cf-scan score (1 thread, whole run incl. start-up, reading and writing {n_all} frames, best of {repeats}): "
      f"{n_all / rust_wall:,.0f} frames/s")
print(f"ratio: {(n_all / rust_wall) / (N / py):.1f}x")
err = np.abs(js - sc["js"].to_numpy()[:N])
print(f"baseline JS vs cf-scan: mean |diff| {err.mean():.4f}, max {err.max():.4f} nats; "
      f"w2 max rel diff {np.max(np.abs(w2 - sc['w2'].to_numpy()[:N]) / np.maximum(w2, 1e-12)):.1e}")
