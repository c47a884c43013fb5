"""The Python package against the CLI on the same data: read_pairs gives the frame table of
`cf-scan pairs`, Model.score the bits of `cf-scan score`, Model.fit the model of `cf-scan fit`,
scan_shard + merge the outputs of `cf-scan scan`, merge_histograms the counts of
histograms.csv; bad input raises CfScanError naming the file.

Usage: python_package.py CF_SCAN_BINARY WORK_DIR
"""
import json
import os
import subprocess
import sys

import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq

import cf_scan
from outputs_equal import assert_same_outputs

binary, work = sys.argv[1], os.path.abspath(sys.argv[2])
os.makedirs(work, exist_ok=True)
os.chdir(work)


def run(*args):
    r = subprocess.run([binary, *args, "--quiet"], capture_output=True, text=True)
    assert r.returncode == 0, f"cf-scan {' '.join(args)}: {r.stderr}"
    return r.stdout


run("synth", "--out", "data", "--recordings", "3", "--minutes", "1", "--seed", "17")
run("fit", "data", "--out", "model.json", "--components", "3", "--n-init", "1")
run("pairs", "data", "--out", "frames.parquet")
run("score", "data", "--model", "model.json", "--out", "scores.parquet")

# read_pairs = cf-scan pairs (values and types; the file adds Parquet metadata).
t = cf_scan.read_pairs("data")
cli = pq.read_table("frames.parquet")
assert t.schema.equals(cli.schema, check_metadata=False), (t.schema, cli.schema)
assert t.equals(cli.cast(t.schema)), "read_pairs differs from cf-scan pairs"
print(f"read_pairs: {t.num_rows} frames of {len(set(t['pair_id'].to_pylist()))} pairs, equal to cf-scan pairs")

# The README's notebook lines; Model.score = cf-scan score, bit for bit.
m = cf_scan.Model.load("model.json")
s = m.score(t)
cs = pq.read_table("scores.parquet")
assert s.schema.equals(cs.schema, check_metadata=False), (s.schema, cs.schema)
for col in s.column_names:
    a, b = s[col].combine_chunks(), cs[col].combine_chunks()
    if pa.types.is_floating(a.type):
        # Bits, not values: the same estimator in the same order.
        import numpy as np
        xa = np.asarray(a.to_numpy(zero_copy_only=False), dtype=np.float64).view(np.uint64)
        xb = np.asarray(b.to_numpy(zero_copy_only=False), dtype=np.float64).view(np.uint64)
        assert (a.is_null().to_pylist() == b.is_null().to_pylist()) and (xa == xb).all(), col
    else:
        assert a.equals(b), col
print(f"Model.score: {s.num_rows} frames, the same bits as cf-scan score ({m!r})")

# Tables from other writers: a polars-like stream object (pyarrow RecordBatchReader) works too.
s2 = m.score(pa.RecordBatchReader.from_batches(t.schema, t.to_batches()))
assert s2.equals(s)

# Model.fit = cf-scan fit on the same frames (provenance aside).
run("fit", "frames.parquet", "--out", "model-frames.json", "--components", "3", "--n-init", "1")
fitted = cf_scan.Model.fit(t, components=3, n_init=1, inputs=["frames.parquet"])
fitted.save("model-py.json")
a, b = json.load(open("model-frames.json")), json.load(open("model-py.json"))
for x in (a, b):
    x["fit"].pop("seconds", None)
assert a == b, "Model.fit differs from cf-scan fit"
print(f"Model.fit: the model of cf-scan fit ({fitted.components} components)")

# Two shards from Python, merged, = cf-scan scan.
run("scan", "data", "--model", "model.json", "--out", "single", "--per", "population", "--fractions", "3,10")
for i in range(2):
    r = cf_scan.scan_shard("data", i, 2, "model.json", f"parts/{i}", per="population", fractions=[3, 10])
    assert r["shard"] == i and r["count"] == 2 and not r["failed"], r
summary = cf_scan.merge(["parts/1", "parts/0"], "merged")
n = assert_same_outputs("single", "merged", "python shards")
print(f"scan_shard + merge: {n} files equal to cf-scan scan (summary keys: {len(summary)})")

# merge_histograms = histograms.csv's counts.
h = cf_scan.merge_histograms(["parts/0", "parts/1"])
csv = pcsv.read_csv("single/histograms.csv", convert_options=pcsv.ConvertOptions(
    column_types={"bin": pa.string(), "source": pa.string(), "recording": pa.string()},
    strings_can_be_null=False))
assert h.num_rows == csv.num_rows, (h.num_rows, csv.num_rows)
assert h["count"].to_pylist() == csv["count"].to_pylist()
assert h["bin"].to_pylist() == csv["bin"].to_pylist()
assert [x or "" for x in csv["source"].to_pylist()] == h["source"].to_pylist()
print(f"merge_histograms: {h.num_rows} rows, the counts of histograms.csv")

# Bad input: CfScanError naming the file.
try:
    cf_scan.read_pairs("no/such/dir")
    raise AssertionError("read_pairs of a missing path did not raise")
except cf_scan.CfScanError as e:
    assert "no/such/dir" in str(e), e
try:
    cf_scan.Model.load("frames.parquet")
    raise AssertionError("loading a Parquet file as a model did not raise")
except cf_scan.CfScanError as e:
    assert "frames.parquet" in str(e), e
try:
    m.score(pa.table({"x": [1.0]}))
    raise AssertionError("scoring a table without the frame columns did not raise")
except cf_scan.CfScanError as e:
    print(f"bad table: {e}")
print("python package: all checks passed")
