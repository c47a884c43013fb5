"""Asserts that two scan output directories are the same: every file byte for byte, except
summary.json (compared without timings, the output directory and the recording's size) and
review.rrd (holds its id and write time; its pairs are in the summary)."""
import json
import os

TIMING = {"stages_seconds", "frames_per_second", "output_dir", "threads"}


def _files(d):
    out = []
    for r, _, fs in os.walk(d):
        out += [os.path.relpath(os.path.join(r, f), d) for f in fs]
    return sorted(out)


def _strip(x):
    if isinstance(x, dict) and x.get("file") == "review.rrd":
        return {"file": "review.rrd"}
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in TIMING}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def assert_same_outputs(a, b, what=""):
    fa, fb = _files(a), _files(b)
    assert fa == fb, f"{what}: file lists differ: {sorted(set(fa) ^ set(fb))}"
    for f in fa:
        pa, pb = os.path.join(a, f), os.path.join(b, f)
        if f == "review.rrd":
            continue
        if f == "summary.json":
            ja, jb = (_strip(json.load(open(p))) for p in (pa, pb))
            assert ja == jb, f"{what}: summary.json differs: " + ", ".join(
                k for k in ja if ja.get(k) != jb.get(k))
            continue
        with open(pa, "rb") as x, open(pb, "rb") as y:
            assert x.read() == y.read(), f"{what}: {f} differs"
    return len(fa)
