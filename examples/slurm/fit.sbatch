#!/bin/sh
#SBATCH --job-name=cf-scan-fit
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=02:00:00
# Usage: sbatch fit.sbatch LOGS RUN_DIR
set -eu
cf-scan fit "$1" --out "$2/model.json" --sample-inputs 50 --train-pairs 200 --quiet
