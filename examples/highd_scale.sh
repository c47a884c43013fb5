#!/bin/bash
# A highD-sized scan end to end (docs/benchmarks.md "highD-sized scan").
#
#   examples/highd_scale.sh [RECORDINGS] [MINUTES] [SCRATCH]   default 60 recordings of 16.5 min
#
# highD is 60 recordings of 15-20 minutes (about 110,000 vehicles, 16.5 hours). This generates
# RECORDINGS recordings of MINUTES each (`synth --seed 31`, kept in SCRATCH/data between runs
# when SCRATCH is given), runs `cf-scan scan` on them with its defaults (K = 6 fitted on 200
# pairs, js + w2, subsets, review recording) on all cores, and prints the input, each stage's
# time, the scoring speed and the peak resident memory of the scan (/usr/bin/time -v, the whole
# process). With FLEET_LOGS=N it then converts the first recordings into at least N fleet logs
# (MCAP, cf-scan's protobuf format, one log per vehicle) and scans those the same way.
set -euo pipefail
N=${1:-60}
MIN=${2:-16.5}
cargo build --release --quiet
B="${CARGO_TARGET_DIR:-target}/release/cf-scan"
if [ -n "${3:-}" ]; then tmp=$3; mkdir -p "$tmp"; else tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT; fi
[ -x /usr/bin/time ] || { echo "needs /usr/bin/time (GNU time) for the peak memory" >&2; exit 1; }
tag="$N-$MIN"
if [ "$(cat "$tmp/data.tag" 2>/dev/null)" != "$tag" ]; then
  rm -rf "$tmp/data" "$tmp/data.tag"
  start=$(date +%s.%N)
  "$B" synth --out "$tmp/data" --recordings "$N" --minutes "$MIN" --seed 31 --quiet >/dev/null
  echo "generated $N recordings of $MIN min in $(awk "BEGIN {printf \"%.0f\", $(date +%s.%N) - $start}") s"
  echo "$tag" > "$tmp/data.tag"
fi

report() { # summary.json, time -v output, input description
  python3 - "$1" "$2" "$3" <<'PY'
import json, re, sys
s = json.load(open(sys.argv[1])); t = open(sys.argv[2]).read()
rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", t).group(1)) / 1024
wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", t).group(1)
cpu = float(re.search(r"User time \(seconds\): (\S+)", t).group(1)) + float(
    re.search(r"System time \(seconds\): (\S+)", t).group(1))
st = s["stages_seconds"]
sc = s["scoring"]
print(f"input: {sys.argv[3]}; {s['pairs']} pairs, {s['frames']} frames, {sc['scored_frames']} scored")
print("stages: " + ", ".join(f"{k} {v:.1f} s" for k, v in st.items()))
print(f"scoring: {sc['frames_per_second']:.0f} frames/s on {sc['threads']} threads "
      f"({sc['frames_per_second'] / sc['threads']:.0f} per thread)")
print(f"wall {wall}, CPU {cpu:.0f} s; peak RSS {rss:.0f} MB")
PY
}

bytes=$(du -sb --apparent-size "$tmp/data" | cut -f1)
vehicles=$(python3 - "$tmp/data" <<'PY'
import csv, glob, sys
print(sum(sum(1 for _ in csv.DictReader(open(p))) for p in glob.glob(sys.argv[1] + "/*_tracksMeta.csv")))
PY
)
rm -rf "$tmp/scan"
/usr/bin/time -v -o "$tmp/time.txt" "$B" scan "$tmp/data" --out "$tmp/scan" --quiet >/dev/null
report "$tmp/scan/summary.json" "$tmp/time.txt" \
  "$N highD recordings of $MIN min, $vehicles vehicles, $((bytes / 1000000)) MB"

if [ -n "${FLEET_LOGS:-}" ]; then
  if [ "$(cat "$tmp/logs.tag" 2>/dev/null)" != "$tag-$FLEET_LOGS" ]; then
    rm -rf "$tmp/logs" "$tmp/logs.tag" "$tmp/fleet-src"
    mkdir -p "$tmp/fleet-src"
    # Whole recordings (with their meta files) until they hold FLEET_LOGS vehicles.
    python3 - "$tmp/data" "$tmp/fleet-src" "$FLEET_LOGS" <<'PY'
import csv, glob, os, sys
src, dst, want = sys.argv[1], sys.argv[2], int(sys.argv[3])
have = 0
for meta in sorted(glob.glob(src + "/*_tracksMeta.csv")):
    if have >= want:
        break
    rec = os.path.basename(meta).split("_")[0]
    for p in glob.glob(f"{src}/{rec}_*"):
        os.link(p, os.path.join(dst, os.path.basename(p)))
    have += sum(1 for _ in csv.DictReader(open(meta)))
PY
    "$B" convert "$tmp/fleet-src" --out "$tmp/logs.tmp" --compression none --quiet >/dev/null
    mv "$tmp/logs.tmp" "$tmp/logs"
    echo "$tag-$FLEET_LOGS" > "$tmp/logs.tag"
  fi
  logs=$(find "$tmp/logs" -name '*.mcap' | wc -l)
  lbytes=$(du -sb --apparent-size "$tmp/logs" | cut -f1)
  rm -rf "$tmp/fleet-scan"
  /usr/bin/time -v -o "$tmp/time-fleet.txt" "$B" scan "$tmp/logs" --out "$tmp/fleet-scan" --quiet >/dev/null
  report "$tmp/fleet-scan/summary.json" "$tmp/time-fleet.txt" "$logs fleet logs, $((lbytes / 1000000)) MB"
fi
