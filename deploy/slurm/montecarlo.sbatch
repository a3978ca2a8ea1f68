#!/usr/bin/env bash
# The Monte Carlo study of saarti on Slurm: an array job of SHARDS tasks, one shard each
# (`saarti montecarlo --shard auto`, K from SLURM_ARRAY_TASK_ID), and a merge job that runs when every
# task has succeeded (--dependency=afterok). See deploy/README.md.
#
#   SHARDS=8 OUT=$PWD/study deploy/slurm/montecarlo.sbatch submit     # on the login node: submits both
#
# Settings (environment, passed on to the jobs with --export=ALL):
#   SHARDS         number of array tasks (default 8)
#   RUNS_PER_CELL  obstacle draws per cell (default 100: the paper's 1200 runs)
#   SEED           the study's seed (default 2019)
#   OUT            shared folder of the study: OUT/shard-<task id>/ per task, the merged table in OUT/
#   SAARTI         the saarti binary, the same path on every node (default: saarti on PATH)
#   BASE           optional TOML scenario for --base
# A task run again (requeued or resubmitted) rewrites its folder with the same bytes, so a failed task is
# simply run again: sbatch --array=<its id> deploy/slurm/montecarlo.sbatch
#
#SBATCH --job-name=saarti-mc
#SBATCH --cpus-per-task=4
#SBATCH --mem=2G
#SBATCH --time=00:30:00
#SBATCH --output=saarti-mc-%A_%a.out
set -euo pipefail

SHARDS="${SHARDS:-8}"
RUNS_PER_CELL="${RUNS_PER_CELL:-100}"
SEED="${SEED:-2019}"
OUT="${OUT:-$PWD/saarti-study}"
SAARTI="${SAARTI:-saarti}"
study=(--runs-per-cell "$RUNS_PER_CELL" --seed "$SEED")
if [ -n "${BASE:-}" ]; then
    study+=(--base "$BASE")
fi

case "${1:-task}" in
submit)
    export SHARDS RUNS_PER_CELL SEED OUT SAARTI BASE
    mkdir -p "$OUT"
    array=$(sbatch --parsable --export=ALL --array="0-$((SHARDS - 1))" "$0" task)
    array="${array%%;*}" # `jobid;cluster` on multi-cluster set-ups
    merge=$(sbatch --parsable --export=ALL --dependency="afterok:$array" --job-name=saarti-mc-merge \
        --cpus-per-task=1 --output="saarti-mc-merge-%j.out" "$0" merge)
    echo "submitted array job $array ($SHARDS tasks) and merge job ${merge%%;*} into $OUT"
    ;;
task)
    : "${SLURM_ARRAY_TASK_ID:?run this as a task of an array job (sbatch --array=0-N), or give submit}"
    exec "$SAARTI" montecarlo --shard auto --shards "$SHARDS" "${study[@]}" \
        --jobs "${SLURM_CPUS_PER_TASK:-1}" --out "$OUT/shard-$SLURM_ARRAY_TASK_ID"
    ;;
merge)
    # every task's folder; saarti merge refuses a study with a draw missing or twice
    exec "$SAARTI" merge "$OUT"/shard-* "${study[@]}" --out "$OUT"
    ;;
*)
    echo "usage: $0 [submit|task|merge]" >&2
    exit 2
    ;;
esac
