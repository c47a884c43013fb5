#!/usr/bin/env python3
"""Checks a simulation recording (simulation.rrd of `cf-scan study` or `simulate`) with the real
rerun tooling (rerun-sdk 0.36.x CLI).

usage: check_sim_rrd.py OUT_DIR FRAMES.parquet

- `rerun rrd verify` accepts the file;
- `rerun rrd print` lists, for every simulated pair of simulation.json, the human and every
  policy's speed, gap, acceleration and intensity, ψ of the switching policies, the info text,
  the table and an active blueprint; `rrd stats` shows both time lines;
- the logged human gap of the first pair equals the frame table over the simulated stretch;
- the logged ψ of π_soft is sigmoid((I − I0)/β) of the logged intensity, and ψ of π_hard is
  1 exactly where I > I0 (the switching rule, recomputed from the recording).
"""
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq


def run(*args):
    r = subprocess.run(["rerun", *args], capture_output=True, text=True)
    return r.returncode, r.stdout + r.stderr


def safe(pid):
    return "".join(c if c.isascii() and (c.isalnum() or c in "-_") else "_" for c in pid)


ROW = re.compile(r"┆ (P[0-9A-Z.]+) +┆ (P[0-9A-Z.]+) +┆ \[([-+0-9.eE]+)\]")


def secs(d):
    m = re.fullmatch(r"P(?:0D)?(?:T(?:(\d+)H)?(?:(\d+)M)?(?:([\d.]+)S)?)?", d)
    h, mi, s = (float(x) if x else 0.0 for x in m.groups())
    return 3600 * h + 60 * mi + s


def series(rrd, entity):
    rc, txt = run("rrd", "print", "-vvv", "--entity", entity, str(rrd))
    assert rc == 0, txt
    return {round(secs(a), 6): float(v) for a, _, v in ROW.findall(txt)}


def main():
    out, frames_path = Path(sys.argv[1]), sys.argv[2]
    rrd = out / "simulation.rrd"
    sim = json.load(open(out / "simulation.json"))
    rc, txt = run("rrd", "verify", str(rrd))
    assert rc == 0, f"rerun rrd verify failed:\n{txt}"
    rc, txt = run("rrd", "print", str(rrd))
    assert rc == 0, txt
    entities = set(re.findall(r" - (/[^ ]+) - ", txt))
    policies = sorted({p for p in ["int", "non", "rand", "hard", "soft"]
                       if any(e.endswith(f"/gap/{p}") for e in entities)})
    assert policies, "no simulated trajectories in the recording"
    missing = []
    for p in sim["pairs"]:
        base = f"/sim/{safe(p['pair_id'])}"
        need = [f"{q}/human" for q in ["speed", "gap", "accel"]] + ["speed/leader", "info",
                                                                       "intensity/threshold"]
        for pol in policies:
            need += [f"{q}/{pol}" for q in ["speed", "gap", "accel", "intensity"]]
            if pol in ("hard", "soft"):
                need.append(f"psi/{pol}")
        missing += [f"{base}/{n}" for n in need if f"{base}/{n}" not in entities]
    assert not missing, f"missing entities: {missing[:10]}"
    assert "/table" in entities
    assert re.search(r"BlueprintActivationCommand\(.*make_active: true", txt), "no active blueprint"
    rc, stats = run("rrd", "stats", str(rrd))
    assert rc == 0 and "pair_time" in stats and "recording_time" in stats

    frames = pq.read_table(frames_path).to_pandas()
    p = sim["pairs"][0]
    base = f"/sim/{safe(p['pair_id'])}"
    f = frames[frames.pair_id == p["pair_id"]].sort_values("t_s").iloc[p["stretch"][0]:p["stretch"][1]]
    t0 = f.t_s.iloc[0]
    gap = series(rrd, f"{base}/gap/human")
    assert len(gap) == len(f), (len(gap), len(f))
    for _, r in f.iterrows():
        assert abs(gap[round(r.t_s - t0, 6)] - r.gap) < 1e-12
    checked = len(gap)
    i0, beta = p["i0"], p["beta"]
    for pol in [x for x in ("soft", "hard") if x in policies]:
        inten = series(rrd, f"{base}/intensity/{pol}")
        psi = series(rrd, f"{base}/psi/{pol}")
        assert len(psi) == len(inten) > 0, (len(psi), len(inten))
        for t, v in psi.items():
            want = (1.0 / (1.0 + math.exp(-(inten[t] - i0) / beta)) if pol == "soft"
                    else float(inten[t] > i0))
            assert abs(v - want) < 1e-12, (pol, t, v, want)
            assert 0.0 <= v <= 1.0
        checked += len(psi)
    print(f"simulation.rrd: verified by rerun; {len(sim['pairs'])} pairs × {len(policies)} policies "
          f"with all entities; {checked} logged values match the frame table and the switching rule")


if __name__ == "__main__":
    main()
