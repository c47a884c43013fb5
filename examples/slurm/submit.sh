#!/bin/sh
# Usage: submit.sh LOGS RUN_DIR SHARDS — fit, N shards, merge, each waiting for the one before.
set -eu
logs=$1 run=$2 n=$3
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$run/slurm"
# --parsable prints "id" or "id;cluster"; --kill-on-invalid-dep: a step whose predecessor failed
# is cancelled instead of waiting forever.
fit=$(sbatch --parsable --output="$run/slurm/fit-%j.out" "$here/fit.sbatch" "$logs" "$run")
fit=${fit%%;*}
scan=$(sbatch --parsable --dependency=afterok:"$fit" --kill-on-invalid-dep=yes \
  --array=0-$((n - 1)) --output="$run/slurm/scan-%A_%a.out" \
  "$here/scan.sbatch" "$logs" "$run" "$n")
scan=${scan%%;*}
merge=$(sbatch --parsable --dependency=afterok:"$scan" --kill-on-invalid-dep=yes \
  --output="$run/slurm/merge-%j.out" "$here/merge.sbatch" "$run")
merge=${merge%%;*}
echo "fit $fit, scan array $scan ($n shards), merge $merge; results in $run/scan"
