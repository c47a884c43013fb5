#!/bin/sh
#SBATCH --job-name=cf-scan-merge
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=02:00:00
# Usage: sbatch merge.sbatch RUN_DIR — after every shard of the array has succeeded.
set -eu
cf-scan merge "$1"/parts/* --out "$1/scan" --force --quiet
