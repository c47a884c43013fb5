#!/bin/bash
# Memory and throughput of `cf-scan scan` at fleet size (docs/benchmarks.md "Fleet scan at 10 GB").
#
#   examples/fleet_scale.sh [GIGABYTES] [SCRATCH]     default 10 GB in a temporary directory
#
# Generates 4 recordings of 15 minutes (`synth --seed 21`), converts them into uncompressed fleet
# logs (MCAP, cf-scan's protobuf format, one log per vehicle: about 5,100 logs, 1.8 GB) and gives
# them to one scan as hard-linked copies until the inputs add up to GIGABYTES (the bytes are read
# again each time; only the disk space is shared). Prints the input size, each stage's time, the
# read throughput and the peak resident memory of the scan (from /usr/bin/time -v, the whole
# process).
set -euo pipefail
GB=${1:-10}
cargo build --release --quiet
B="${CARGO_TARGET_DIR:-target}/release/cf-scan"
if [ -n "${2:-}" ]; then tmp=$2; mkdir -p "$tmp"; else tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT; fi
[ -x /usr/bin/time ] || { echo "needs /usr/bin/time (GNU time) for the peak memory" >&2; exit 1; }
if [ ! -d "$tmp/logs" ]; then
  "$B" synth --out "$tmp/synth" --recordings 4 --minutes 15 --seed 21 --quiet >/dev/null
  "$B" convert "$tmp/synth" --out "$tmp/logs.tmp" --compression none --quiet >/dev/null
  mv "$tmp/logs.tmp" "$tmp/logs"
fi
one=$(du -sb --apparent-size "$tmp/logs" | cut -f1)
copies=$(( (GB * 1000000000 + one - 1) / one ))
inputs=("$tmp/logs")
for i in $(seq 2 "$copies"); do
  [ -d "$tmp/c$i" ] || cp -al "$tmp/logs" "$tmp/c$i"
  inputs+=("$tmp/c$i")
done
total=$(( one * copies ))
logs=$(( $(find "$tmp/logs" -name '*.mcap' | wc -l) * copies ))
rm -rf "$tmp/scan"
/usr/bin/time -v -o "$tmp/time.txt" "$B" scan "${inputs[@]}" --out "$tmp/scan" --quiet >/dev/null
python3 - "$tmp/scan/summary.json" "$tmp/time.txt" "$total" "$logs" <<'PY'
import json, re, sys
s = json.load(open(sys.argv[1])); t = open(sys.argv[2]).read()
total, logs = int(sys.argv[3]), int(sys.argv[4])
rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", t).group(1)) / 1024
wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", t).group(1)
st = s["stages_seconds"]
print(f"inputs: {logs} fleet logs, {total / 1e9:.2f} GB; {s['pairs']} pairs, {s['frames']} frames scored")
print("stages: " + ", ".join(f"{k} {v:.1f} s" for k, v in st.items()))
print(f"read throughput (pairs stage): {total / 1e6 / st['pairs']:.0f} MB/s; "
      f"whole scan {total / 1e6 / st['total']:.0f} MB/s ({wall} wall)")
print(f"peak RSS: {rss:.0f} MB")
PY
