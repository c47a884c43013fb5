"""Compares two output trees of tests/compare/outputs.sh: bytes, or JSON without timing fields."""
import json, os, sys, hashlib
a, b = sys.argv[1], sys.argv[2]
def walk(d):
    out = []
    for r, _, fs in os.walk(d):
        for f in fs:
            out.append(os.path.relpath(os.path.join(r, f), d))
    return sorted(out)
fa, fb = walk(a), walk(b)
if fa != fb:
    print("file lists differ:", set(fa) ^ set(fb))
TIMING = {"steps_per_second", "min_ess_bulk_per_second", "stages_s", "stages_seconds", "frames_per_second", "seconds", "output_dir", "elapsed_s", "seconds_total", "fit_s", "score_s", "calibrate_s", "simulate_s", "total_s", "timings_s", "timing"}
def strip(x):
    if isinstance(x, dict) and x.get("file") == "review.rrd":
        return {"file": "review.rrd"}
    if isinstance(x, dict):
        return {k: strip(v) for k, v in x.items() if k not in TIMING}
    if isinstance(x, list):
        return [strip(v) for v in x]
    if isinstance(x, str):
        return x.replace(a, "ROOT").replace(b, "ROOT")
    return x
same = diff = 0
for f in fa:
    if f not in fb: continue
    pa, pb = os.path.join(a, f), os.path.join(b, f)
    da, db = open(pa, "rb").read(), open(pb, "rb").read()
    if da == db:
        same += 1; continue
    if f.endswith(".json"):
        ja, jb = strip(json.loads(da)), strip(json.loads(db))
        if ja == jb:
            same += 1; print(f"  {f}: same but for timings/paths"); continue
    if f.endswith(".rrd"):
        print(f"  {f}: differs (rrd: {len(da)} vs {len(db)} bytes)"); continue
    if da.replace(a.encode(), b"R") == db.replace(b.encode(), b"R"):
        same += 1; print(f"  {f}: same but for the output path"); continue
    diff += 1; print(f"DIFF {f}")
print(f"{same} same, {diff} different, of {len(fa)}")
