#!/bin/bash
# Sharded `flexarm sweep` on a Slurm cluster: a job array with one task per shard, then a
# merge job that Slurm starts only when every shard succeeded (afterok).
#
# Submit both with one command (from a login node, where FILE and DIR are on shared storage):
#
#     N=16 FILE=$PWD/scenarios/my_sweep.toml DIR=$PWD/out/my_sweep \
#         bash examples/cluster/slurm_sweep.sbatch
#
# Run with plain `bash`, the script submits itself as the array (`sbatch --array=0-(N-1)`)
# and then the dependent merge job `flexarm sweep merge DIR/shard_* --out DIR`. Inside the
# array (SLURM_ARRAY_TASK_ID set) it runs shard i of N (0-based):
#
#     flexarm sweep FILE --out DIR/shard_i --shard i/N --threads $SLURM_CPUS_PER_TASK
#
# A pre-empted task is requeued (--requeue) and continues with --resume. A failed shard can
# be rerun alone: `sbatch --array=<i> --export=ALL,N=...,FILE=...,DIR=... slurm_sweep.sbatch`,
# then the merge by hand: `flexarm sweep merge DIR/shard_* --out DIR`.
#
#SBATCH --job-name=flexarm-sweep
#SBATCH --cpus-per-task=8
#SBATCH --mem-per-cpu=500M
#SBATCH --time=02:00:00
#SBATCH --output=flexarm-sweep-%A_%a.log
#SBATCH --requeue

set -euo pipefail

: "${FILE:?set FILE to the sweep TOML file (shared storage)}"
: "${DIR:?set DIR to the output directory (shared storage)}"
: "${N:?set N to the number of shards}"
FLEXARM=${FLEXARM:-flexarm} # path to the release binary if it is not on PATH

if [[ -z "${SLURM_ARRAY_TASK_ID:-}" ]]; then
    # Submitter mode: the array, then the merge that waits for all of it.
    mkdir -p "$DIR"
    export N FILE DIR FLEXARM
    array=$(sbatch --parsable --array="0-$((N - 1))" --export=ALL "$0")
    array=${array%%;*} # "jobid;cluster" on multi-cluster sites
    merge=$(sbatch --parsable --dependency="afterok:$array" --job-name=flexarm-sweep-merge \
        --cpus-per-task=1 --time=00:30:00 --output="flexarm-sweep-merge-%j.log" \
        --export=ALL --wrap="\"$FLEXARM\" sweep merge \"$DIR\"/shard_* --out \"$DIR\"")
    echo "submitted shard array $array ($N tasks) and merge job $merge"
    exit 0
fi

i=$SLURM_ARRAY_TASK_ID
threads=${SLURM_CPUS_PER_TASK:-1}
resume=()
# A requeued task (pre-emption, node failure) keeps the rows it already wrote.
if [[ "${SLURM_RESTART_COUNT:-0}" != 0 && -d "$DIR/shard_$i" ]]; then
    resume=(--resume)
fi
exec "$FLEXARM" sweep "$FILE" --out "$DIR/shard_$i" --shard "$i/$N" --threads "$threads" \
    "${resume[@]}"
