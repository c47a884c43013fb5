#!/usr/bin/env python3
"""Checks a scan's review.rrd with the real rerun tooling (rerun-sdk 0.36.x CLI).

usage: check_rrd.py SCAN_DIR

- `rerun rrd verify` accepts the file (footer, manifest, every chunk decodes);
- `rerun rrd print` lists, for every reviewed pair of summary.json, the documented entities
  (speeds, gap, accelerations, js, w2, top-down boxes, info), plus the population histograms and
  the summary, and a blueprint that is activated;
- `rerun rrd stats` shows the `pair_time` and `recording_time` time lines;
- the blueprint's tabs come in review order (summary.json's `review.pair_ids`: most interactive
  by rank, then random), each named by its tag, score and pair id; flagged pairs have their
  flag markers; the review index is there;
- the logged gap and js values of two reviewed pairs equal frames.parquet / scores.parquet, at
  the right times (pair_time = t_s - t_s of the pair's most intense frame, the first frame with
  the highest sampling score).
"""
import json
import re
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq


def run(*args):
    r = subprocess.run(["rerun", *args], capture_output=True, text=True)
    return r.returncode, r.stdout + r.stderr


def main():
    scan = Path(sys.argv[1])
    rrd = scan / "review.rrd"
    summary = json.load(open(scan / "summary.json"))
    rc, out = run("rrd", "verify", str(rrd))
    assert rc == 0, f"rerun rrd verify failed:\n{out}"
    rc, out = run("rrd", "print", str(rrd))
    assert rc == 0, out
    entities = set(re.findall(r" - (/[^ ]+) - ", out))
    reviewed = summary["review"]["pair_ids"]
    assert len(reviewed) == summary["review"]["pairs"] > 0
    need = ["speed/v_foll", "speed/v_lead", "gap/gap", "accel/a_foll", "js/js", "w2/w2",
            "topdown/follower", "topdown/leader", "topdown/lane", "info"]
    missing = [f"/{r['entity']}/{n}" for r in reviewed for n in need
               if f"/{r['entity']}/{n}" not in entities]
    assert not missing, f"missing entities: {missing[:10]}"
    for r in reviewed:
        plots = {"accel" if f["check"] in ("accel", "speed_change", "speed_step") else "gap"
                 for f in r["flags"]}
        for plot in plots:
            assert f"/{r['entity']}/{plot}/flagged" in entities, (r["pair_id"], plot)
    tags = [r["tab"] for r in reviewed]
    tops = [t for t in tags if t.startswith("#")]
    rands = [t for t in tags if t.startswith("R")]
    if tops or rands:
        assert tags == tops + rands, tags
        assert tops == [f"#{i + 1}" for i in range(len(tops))], tops
        assert rands == [f"R{i + 1}" for i in range(len(rands))], rands
        means = [r["mean_score"] for r in reviewed[:len(tops)]]
        assert means == sorted(means, reverse=True), means
    rc, bp = run("rrd", "print", "-vvv", str(rrd))
    assert rc == 0
    by = summary["sampling"]["by"]
    tab_re = re.compile(r"((?:#|R)?\d+) " + by + r" [0-9.]+(?: ⚠)? · ([^\]│┆]+?)\s*\]")
    # Blueprint ids count up in the order the tree is logged (depth first, children in order),
    # so the tabs' container ids give the tab order.
    named = []
    for chunk in bp.split("\nChunk(")[1:]:
        m = re.match(r"[^\n]* - /container/[0-9a-f-]*?([0-9a-f]{12}) - ", chunk)
        t = tab_re.search(chunk)
        if m and t:
            named.append((int(m.group(1), 16), t.group(1), t.group(2)))
    tabs = [(t, pid) for _, t, pid in sorted(named)]
    assert tabs == [(r["tab"], r["pair_id"]) for r in reviewed], (tabs[:5], tags[:5])
    for e in ["/population/histogram_js", "/population/histogram_w2", "/summary", "/review/index"]:
        assert e in entities, e
    assert re.search(r"BlueprintActivationCommand\(.*make_active: true", out), "no active blueprint"
    rc, stats = run("rrd", "stats", str(rrd))
    assert rc == 0 and "pair_time" in stats and "recording_time" in stats, stats[-2000:]

    frames = pq.read_table(scan / "frames.parquet").to_pandas()
    scores = pq.read_table(scan / "scores.parquet").to_pandas()
    row = re.compile(r"┆ (-?P[0-9A-Z.]+) +┆ (-?P[0-9A-Z.]+) +┆ \[([-+0-9.eE]+)\]")

    def secs(d):  # ISO 8601 durations as rerun prints them: P0D, PT0.2S, PT1M2.5S, -PT3S
        if d.startswith("-"):
            return -secs(d[1:])
        m = re.fullmatch(r"P(?:0D)?(?:T(?:(\d+)H)?(?:(\d+)M)?(?:([\d.]+)S)?)?", d)
        h, mi, s = (float(x) if x else 0.0 for x in m.groups())
        return 3600 * h + 60 * mi + s

    checked = 0
    for r in reviewed[:2]:
        f = frames[frames.pair_id == r["pair_id"]].sort_values("t_s")
        sc = scores[scores.pair_id == r["pair_id"]]
        t0 = sc.t_s.loc[sc[by].idxmax()]  # the first of equals; NaN skipped
        for name, table, col in [("gap/gap", f, "gap"),
                                 ("js/js", scores[scores.pair_id == r["pair_id"]], "js")]:
            rc, txt = run("rrd", "print", "-vvv", "--entity", f"/{r['entity']}/{name}", str(rrd))
            got = [(secs(a), secs(b), float(v)) for a, b, v in row.findall(txt)]
            assert len(got) == len(table), (name, len(got), len(table))
            for (pt, rt, v), (_, want) in zip(got, table.iterrows()):
                assert abs(rt - want.t_s) < 1e-6 and abs(pt - (want.t_s - t0)) < 1e-6, (pt, rt, want.t_s)
                assert abs(v - want[col]) <= 1e-12 * max(1.0, abs(v)), (name, v, want[col])
            checked += len(got)
    print(f"review.rrd: verified by rerun {run('--version')[1].split()[1]}; "
          f"{len(reviewed)} reviewed pairs with all entities; {checked} logged values match the tables")


if __name__ == "__main__":
    main()
