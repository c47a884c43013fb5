#!/bin/bash
# The scores against the generator's counterfactual influence in the three worlds of
# `cf-scan synth --interaction` (docs/groundtruth.md): one recording of MINUTES per world and
# seed, scanned with the defaults; one line of figures per world and seed.
#
#   examples/controls.sh MINUTES SEED...      e.g. examples/controls.sh 3 21 22 23
set -euo pipefail
[ $# -ge 2 ] || { echo "usage: $0 MINUTES SEED..." >&2; exit 2; }
cargo build --release --quiet
B="${CARGO_TARGET_DIR:-target}/release/cf-scan"
M=$1; shift
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
for seed in "$@"; do
  for w in normal strong none; do
    d="$tmp/$w-$seed"
    "$B" synth --out "$d/data" --minutes "$M" --seed "$seed" --interaction "$w" --quiet >/dev/null
    "$B" scan "$d/data" --out "$d/scan" --quiet --seed 1 >/dev/null
    python3 - "$d/scan/summary.json" "$w" "$seed" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); w, seed = sys.argv[2], sys.argv[3]
g, a = s["groundtruth_influence"], s["groundtruth_auc"]
sub = {x["file"][8:-8]: x["mean_influence_m_s2"] for x in s["sampling"]["subsets"]}
q = s["intensity"]["js_nats"]
f = lambda x: "nan" if x is None else f"{x:.3f}"
print(f"{w:7s} seed {seed} pairs {s['pairs']:4d} frames {g['frames']:6d} "
      f"js p50 {q['p50']:.4f} p99 {q['p99']:.4f} | sp_js {f(g['spearman_js'])} sp_w2 {f(g['spearman_w2'])} "
      f"auc_js {f(g['auc_top_js'])} auc_w2 {f(g['auc_top_w2'])} | mode auc js {f(a and a['js'])} | "
      f"int3 {f(sub['interactive_3pct'])} rnd3 {f(sub['random_3pct'])} non3 {f(sub['non_interactive_3pct'])} "
      f"int10 {f(sub['interactive_10pct'])} rnd10 {f(sub['random_10pct'])} non10 {f(sub['non_interactive_10pct'])}")
PY
  done
done
