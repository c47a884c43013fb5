#!/usr/bin/env bash
# Coverage-guided fuzzing of every reader of untrusted bytes (src/fuzzing.rs) with libFuzzer,
# built by cargo-fuzz on the stable toolchain (no sanitizer: Rust's checks and debug
# assertions are what fail; libFuzzer's -rss_limit_mb and -timeout bound memory and time).
#
#   fuzz/run.sh [SECONDS_PER_TARGET] [TARGET...]      (default: 60 s, every target)
#
# Per target: fuzzes from the kept corpus (fuzz/corpus.tar.zst) and fresh seeds (examples/fuzz_seeds.rs,
# plus the MCAP conformance files of ../shared when present) for the given time, keeps every
# failing input in fuzz/regressions/T (tests/fuzz_corpus.rs replays them in `cargo test`),
# minimises the corpus and packs it into fuzz/corpus.tar.zst, and prints executions, coverage
# and findings.
set -euo pipefail
cd "$(dirname "$0")"
secs="${1:-60}"
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(mcap fleet highd pair_table parquet config)
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --version 0.13.2 --locked
FUZZ_TARGET_DIR="${FUZZ_TARGET_DIR:-$HOME/.cache/cf-scan-fuzz-target}"
cargo fuzz build -s none --target-dir "$FUZZ_TARGET_DIR"
# The built binaries, run directly (cargo fuzz run would rebuild whenever the sources change).
bin="$FUZZ_TARGET_DIR/$(rustc -vV | sed -n 's/^host: //p')/release"
seeds="$(mktemp -d)"
work="$(mktemp -d)"
# The targets' scratch directories (src/fuzzing.rs: /dev/shm/cf-scan-fuzz-<pid>-...) of fuzzer
# processes that have ended; each process sweeps those of earlier ones when it starts, this
# sweeps the last ones.
sweep() {
  for d in /dev/shm/cf-scan-fuzz-* "${TMPDIR:-/tmp}"/cf-scan-fuzz-*; do
    [ -d "$d" ] || continue
    pid="${d##*/cf-scan-fuzz-}"; pid="${pid%%-*}"
    [ -d "/proc/$pid" ] || rm -rf "$d"
  done
}
trap 'rm -rf "$seeds" "$work"; sweep' EXIT
# The kept corpus: fuzz/corpus.tar.zst (corpus/<target>/..., minimised), unpacked to work in.
kept="$work/kept"
mkdir -p "$kept/corpus"
[ -f corpus.tar.zst ] && zstd -dq < corpus.tar.zst | tar -x -C "$kept"
conf="$(cd .. && pwd)/../shared/data/mcap-conformance"
(cd .. && cargo run --quiet --example fuzz_seeds -- "$seeds" $( [ -d "$conf" ] && echo "$conf" ))
printf '%-11s %8s %10s %8s %6s %8s %s\n' target seconds execs exec/s cov corpus findings
for t in "${targets[@]}"; do
  case "$t" in
    mcap|fleet) max=65536 ;;
    *) max=16384 ;;
  esac
  mkdir -p "$kept/corpus/$t" "regressions/$t" "$work/$t/new" "$work/$t/min" "$work/$t/art"
  log="$work/$t/log"
  # Fork mode with the ignore flags: keep going after a finding, for the whole time.
  "$bin/$t" "$work/$t/new" "$kept/corpus/$t" "$seeds/$t" \
    -max_total_time="$secs" -max_len="$max" -rss_limit_mb=1024 -malloc_limit_mb=1024 \
    -timeout=10 -fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1 \
    -artifact_prefix="$work/$t/art/" >"$log" 2>&1 || true
  execs="$(grep -oE '^#[0-9]+' "$log" | tail -1 | tr -d '#')"
  cov="$(grep -oE 'cov: [0-9]+' "$log" | tail -1 | cut -d' ' -f2)"
  found=0
  # Crashes only: an input that is slow or large is not replayed by `cargo test`.
  for a in "$work/$t/art"/crash-*; do
    [ -e "$a" ] || continue
    cp "$a" "regressions/$t/$(basename "$a")"
    found=$((found + 1))
  done
  # The kept corpus: the smallest set with the same coverage.
  "$bin/$t" "$work/$t/min" "$kept/corpus/$t" "$work/$t/new" "$seeds/$t" \
    -merge=1 -max_len="$max" -rss_limit_mb=1024 -timeout=10 >"$work/$t/merge.log" 2>&1 || {
      echo "minimising the corpus of $t failed:"; tail -20 "$work/$t/merge.log"; exit 1; }
  rm -rf "$kept/corpus/$t" && mv "$work/$t/min" "$kept/corpus/$t"
  n="$(ls "$kept/corpus/$t" | wc -l)"
  printf '%-11s %8s %10s %8s %6s %8s %s\n' "$t" "$secs" "${execs:-0}" \
    "$(( ${execs:-0} / (secs > 0 ? secs : 1) ))" "${cov:-?}" "$n" "$found"
  if [ "$found" -gt 0 ]; then
    grep -m3 -E "panicked at|ERROR: libFuzzer|==ERROR" "$log" | sed 's/^/    /' || true
  fi
done
# Packed (about 30 MB of inputs compress to a few hundred KB), reproducibly.
tar -C "$kept" --sort=name --owner=0 --group=0 --numeric-owner --mtime=@0 -cf - corpus \
  | zstd -19 -q -f -o corpus.tar.zst
echo "kept corpus: fuzz/corpus.tar.zst ($(stat -c %s corpus.tar.zst) bytes); failing inputs: fuzz/regressions/"
