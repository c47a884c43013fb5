#!/usr/bin/env bash
# usage: outputs.sh BIN DEST — every output of scan, score, study and simulate on generated data and on
# ../shared/data/real (never copied into the repository), written by BIN from the same working directory
# (/tmp/run, as paths end up in the frame tables) and moved to DEST. Compare two DESTs with compare.py
# (byte for byte, JSON without timings) and rrd_compare.sh (rerun recordings, after compaction).
set -euo pipefail
BIN=$1; DEST=$2; O=/tmp/run; REAL="$(cd "$(dirname "$0")/../../.." && pwd)/shared/data/real/highd-bayes-idm-pairs/pairs_long.csv"
rm -rf "$O"; mkdir -p "$O"
"$BIN" demo --out "$O/demo" --quiet > "$O/demo.stdout"
"$BIN" synth --out "$O/data" --minutes 2 --seed 1 --quiet
"$BIN" pairs "$O/data" --out "$O/frames.parquet" --summary-json "$O/pairs.json" --quiet > "$O/pairs.stdout"
"$BIN" score "$O/demo/scan/frames.parquet" --model "$O/demo/scan/model.json" --out "$O/demo-scores.parquet" --emit-features --quiet > /dev/null
"$BIN" score "$O/demo/scan/frames.parquet" --model "$O/demo/scan/model.json" --out "$O/demo-mc.parquet" --js mc --quiet > /dev/null
"$BIN" study "$O/data" --out "$O/study" --runs 5 --tune 300 --draws 300 --quiet > "$O/study.stdout"
ids="$(awk -F, '$2 == "test" {print $1}' "$O/study/split.csv" | paste -sd, -)"
"$BIN" simulate "$O/study/frames.parquet" --model "$O/study/model.json" --policy-dir "$O/study/policies" --pair "$ids" --runs 5 --out "$O/resim" --quiet > "$O/resim.stdout"
"$BIN" "$REAL" --out "$O/realscan" --quiet > "$O/realscan.stdout"
"$BIN" "$REAL" --out "$O/realscan-pop" --per population --by w2 --quiet > /dev/null
"$BIN" pairs "$REAL" --out "$O/hd.parquet" --quiet > /dev/null
"$BIN" score "$O/hd.parquet" --model "$O/realscan/model.json" --out "$O/real-scores.parquet" --emit-features --quiet > /dev/null
"$BIN" score "$O/hd.parquet" --model "$O/demo/scan/model.json" --out "$O/real-demo-scores.parquet" --quiet > /dev/null
"$BIN" study "$REAL" --out "$O/realstudy" --quiet > "$O/realstudy.stdout"
rm -rf "$DEST"; mv "$O" "$DEST"; echo "outputs in $DEST"
