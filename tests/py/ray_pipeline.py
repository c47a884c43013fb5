"""The Ray Data pipeline on a local Ray cluster (ray.init(num_cpus=2), a real Ray runtime):
`cf_scan.ray.scan` with 1 and 2 workers, and `python -m cf_scan.ray scan`, each equal to
`cf-scan scan` of the same inputs; prints the wall time and frames per second of each.

Usage: ray_pipeline.py CF_SCAN_BINARY WORK_DIR [RECORDINGS MINUTES]
"""
import os
import subprocess
import sys
import time

import ray

import cf_scan
import cf_scan.ray
from outputs_equal import assert_same_outputs

binary, work = sys.argv[1], os.path.abspath(sys.argv[2])
recordings = sys.argv[3] if len(sys.argv) > 3 else "4"
minutes = sys.argv[4] if len(sys.argv) > 4 else "1"
os.makedirs(work, exist_ok=True)
os.chdir(work)


def run(*args):
    r = subprocess.run([binary, *args, "--quiet"], capture_output=True, text=True)
    assert r.returncode == 0, f"cf-scan {' '.join(args)}: {r.stderr}"
    return r.stdout


run("synth", "--out", "data", "--recordings", recordings, "--minutes", minutes, "--seed", "31")
run("fit", "data", "--out", "model.json", "--components", "4", "--n-init", "1")
flags = ["--per", "population", "--fractions", "3,10"]
t0 = time.perf_counter()
run("scan", "data", "--model", "model.json", "--out", "single", *flags)
cli_s = time.perf_counter() - t0
import json
frames = json.load(open("single/summary.json"))["scoring"]["scored_frames"]
print(f"cf-scan scan: {frames} frames in {cli_s:.1f} s ({frames / cli_s:.0f} frames/s), 2 threads")

ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
for workers in (1, 2):
    out = f"ray-{workers}"
    s = cf_scan.ray.scan("data", "model.json", out, workers=workers, per="population", fractions=[3, 10])
    r = s["ray"]
    n = assert_same_outputs("single", out, f"ray, {workers} workers")
    print(f"cf_scan.ray.scan, {workers} worker(s) x {r['threads_per_worker']} threads: {r['wall_seconds']:.1f} s "
          f"({frames / r['wall_seconds']:.0f} frames/s), {n} files equal to cf-scan scan")
ray.shutdown()

# The module's command line, on its own local cluster.
r = subprocess.run([sys.executable, "-m", "cf_scan.ray", "scan", "data", "--model", "model.json",
                    "--out", "ray-cli", *flags], capture_output=True, text=True)
assert r.returncode == 0, r.stderr[-3000:]
print(r.stdout.strip())
assert_same_outputs("single", "ray-cli", "python -m cf_scan.ray")
# An error is a message and exit 1, not a traceback.
r = subprocess.run([sys.executable, "-m", "cf_scan.ray", "scan", "no-such-dir", "--model", "model.json",
                    "--out", "ray-bad"], capture_output=True, text=True)
assert r.returncode == 1 and "no-such-dir" in r.stderr and "Traceback" not in r.stderr, r.stderr[-2000:]
print("ray pipeline: all checks passed")
