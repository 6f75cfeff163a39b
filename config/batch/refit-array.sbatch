#!/bin/bash
# Refits journalled scans as a Slurm job array: task i runs `gonio fit` on line i+1 of SCANS
# (one scan folder a line, STATE_DIR/scans/ID). README.md beside this file.
#
#   sbatch --array=0-$(( $(wc -l < scans.txt) - 1 ))%4 config/batch/refit-array.sbatch scans.txt
#
# %4: at most four tasks at once. The options, in one place: GONIO_FIT_OPTIONS (here, or
# sbatch --export=ALL,GONIO_FIT_OPTIONS="--atlas 2048"); GONIO: the gonio to run.
#SBATCH --job-name=gonio-refit
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --output=gonio-refit-%A_%a.out
set -euo pipefail

GONIO=${GONIO:-gonio}
GONIO_FIT_OPTIONS=${GONIO_FIT_OPTIONS:---atlas 1024}

list=${1:?usage: sbatch --array=0-N%K refit-array.sbatch SCANS.txt}
line=$((${SLURM_ARRAY_TASK_ID:?not a task of a job array} + 1))
scan=$(sed -n "${line}p" "$list")
if [ -z "$scan" ]; then
  echo "gonio-refit: $list has no scan on line $line" >&2
  exit 1
fi

# gonio fit: 0 fitted, 3 the fit is current for these views and options, else failed. Its
# results are renamed into place together once all are written: a task killed midway leaves
# the previous fit, and the task run again fits anew.
set +e
# shellcheck disable=SC2086 # the options are words
"$GONIO" fit "$scan" $GONIO_FIT_OPTIONS
status=$?
set -e
case $status in
  0) echo "gonio-refit: fitted $scan" ;;
  3) echo "gonio-refit: $scan is current, nothing to do" ;;
  *) echo "gonio-refit: $scan failed (gonio fit exited $status)" >&2; exit "$status" ;;
esac
