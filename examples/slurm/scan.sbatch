#!/bin/sh
#SBATCH --job-name=cf-scan-scan
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=12:00:00
# Usage: sbatch --array=0-7 scan.sbatch LOGS RUN_DIR 8 — one task per shard; the task id is
# the shard, so a failed task resubmitted alone (--array=3 ... 8) is still shard 3 of 8.
set -eu
export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-2}"
# --force: a requeued task replaces what an earlier attempt of the same shard committed.
cf-scan scan "$1" --model "$2/model.json" --shard "auto/$3" --out "$2/parts/{shard}" \
  --per population --force --quiet
