"""Parquet as users write it: a frame table and a subset written by cf-scan, rewritten by
pyarrow (every codec, both data page versions, other logical types), pandas, polars and DuckDB
with their defaults, must give the same scores (bit for bit) and the same calibration.

usage: foreign_parquet.py CF_SCAN WORKDIR
"""

import json
import os
import subprocess
import sys

import duckdb
import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

BIN, WORK = sys.argv[1], sys.argv[2]
os.makedirs(WORK, exist_ok=True)


def run(*args):
    r = subprocess.run([BIN, *args], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"FAILED: cf-scan {' '.join(args)}\n{r.stdout}\n{r.stderr}")
    return r.stdout


def p(name):
    return os.path.join(WORK, name)


run("synth", "--out", p("data"), "--minutes", "2", "--seed", "11", "--quiet")
run("pairs", p("data"), "--out", p("frames.parquet"), "--quiet")
run("fit", p("frames.parquet"), "--out", p("model.json"), "--quiet")
run("score", p("frames.parquet"), "--model", p("model.json"), "--out", p("ref.parquet"), "--quiet")
ref = pq.read_table(p("ref.parquet"))
frames = pq.read_table(p("frames.parquet"))

variants = {}
for codec in ["snappy", "gzip", "brotli", "lz4", "zstd", "none"]:
    for version in ["1.0", "2.0"]:
        variants[f"pyarrow-{codec}-page{version}"] = (
            lambda f, c=codec, v=version: pq.write_table(
                frames, f, compression=c, data_page_version=v
            )
        )


def retyped(f):
    # Other logical types for the same columns: dictionary, large and view strings, int32 ids,
    # float lanes (whole values, with the nulls pandas turns into NaN) and float32 speeds.
    cols = {}
    for name in frames.column_names:
        c = frames.column(name)
        if name == "pair_id":
            c = pc.dictionary_encode(c)
        elif name == "source":
            c = c.cast(pa.large_string())
        elif name == "recording":
            c = c.cast(pa.string_view())
        elif name in ("follower_id", "frame"):
            c = c.cast(pa.int32())
        elif name == "lane":
            c = c.cast(pa.float64())
        cols[name] = c
    pq.write_table(pa.table(cols), f)


variants["pyarrow-retyped"] = retyped
variants["pandas-default"] = lambda f: pd.read_parquet(p("frames.parquet")).to_parquet(f)


def pandas_with_missing_lanes(f):
    # pandas holds an integer column with missing values as float64 (NaN), written as nulls.
    d = pd.read_parquet(p("frames.parquet")).astype({"lane": "float64", "leader_id": "float64"})
    d.loc[d.index % 7 == 0, "lane"] = float("nan")
    d.to_parquet(f)
    t = pq.read_table(f)
    assert t.schema.field("lane").type == pa.float64() and t.column("lane").null_count > 0


variants["pandas-missing-lanes-as-float"] = pandas_with_missing_lanes
variants["polars-default"] = lambda f: pl.read_parquet(p("frames.parquet")).write_parquet(f)
variants["duckdb-default"] = lambda f: duckdb.sql(
    f"COPY (SELECT * FROM '{p('frames.parquet')}') TO '{f}' (FORMAT parquet)"
)

for name, write in variants.items():
    f = p(f"frames-{name}.parquet")
    write(f)
    meta = pq.ParquetFile(f).metadata
    codecs = {meta.row_group(0).column(i).compression for i in range(meta.num_columns)}
    out = p(f"scores-{name}.parquet")
    run("score", f, "--model", p("model.json"), "--out", out, "--quiet")
    got = pq.read_table(out)
    for col in ["js", "w2"]:
        a, b = ref.column(col).to_pylist(), got.column(col).to_pylist()
        if a != b:
            sys.exit(f"FAILED: {name}: {col} differs from the cf-scan-written table's")
    print(f"{name} ({', '.join(sorted(codecs))}): {got.num_rows} scores equal to the original's")

# A refusal names the column: a lane that is not a whole number.
bad = frames.set_column(
    frames.column_names.index("lane"),
    "lane",
    pc.add(frames.column("lane").cast(pa.float64()), 0.5),
)
pq.write_table(bad, p("bad-lane.parquet"), compression="snappy")
r = subprocess.run(
    [BIN, "score", p("bad-lane.parquet"), "--model", p("model.json"), "--out", p("x.parquet")],
    capture_output=True,
    text=True,
)
assert r.returncode != 0 and "lane" in r.stderr and "bad-lane.parquet" in r.stderr, r.stderr
assert not os.path.exists(p("x.parquet"))
print("a lane that is not a whole number is refused naming the file and the column:", r.stderr.strip().splitlines()[-1])

# A subset rewritten by pandas and polars calibrates as the original does.
run("scan", p("frames.parquet"), "--model", p("model.json"), "--out", p("scan"), "--quiet")
sub = p("scan/subsets/interactive_10pct.parquet")
pd.read_parquet(sub).to_parquet(p("sub-pandas.parquet"))
pl.read_parquet(sub).write_parquet(p("sub-polars.parquet"))
policies = []
for s in [sub, p("sub-pandas.parquet"), p("sub-polars.parquet")]:
    out = s + ".policy.json"
    run("calibrate", s, "--out", out, "--draws", "100", "--tune", "100", "--chains", "2")
    d = json.load(open(out))
    policies.append(json.dumps(d["draws"], sort_keys=True))
assert policies[0] == policies[1] == policies[2], "calibrations differ"
print("subsets rewritten by pandas and polars calibrate to the same posterior draws")
