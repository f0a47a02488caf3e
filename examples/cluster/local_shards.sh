#!/bin/bash
# Runs a sweep the way the cluster examples do — N shards as separate processes, then
# `flexarm sweep merge` — on this machine, and checks that the merged results.csv is
# byte-identical to an unsharded run of the same file.
#
#   examples/cluster/local_shards.sh SWEEP.toml [N=3] [WORKDIR=out/local_shards]
#
# Environment: FLEXARM (binary, default target/release/flexarm), THREADS (per shard,
# default 1). Exit status 0 when the two results.csv are identical, 1 when they differ.
set -euo pipefail

FILE=${1:?usage: $0 SWEEP.toml [N] [WORKDIR]}
N=${2:-3}
WORK=${3:-out/local_shards}
FLEXARM=${FLEXARM:-target/release/flexarm}
THREADS=${THREADS:-1}

[[ -x "$FLEXARM" ]] || { echo "$FLEXARM not found: cargo build --release" >&2; exit 2; }
if [[ -e "$WORK" ]]; then
    echo "$WORK exists: remove it or give another WORKDIR" >&2
    exit 2
fi
mkdir -p "$WORK/logs"

# 1. The shards, in parallel, each in its own directory (as the array tasks / pods do).
pids=()
for ((i = 0; i < N; i++)); do
    "$FLEXARM" sweep "$FILE" --out "$WORK/shard_$i" --shard "$i/$N" --threads "$THREADS" \
        >"$WORK/logs/shard_$i.log" 2>&1 &
    pids+=($!)
done
fail=0
for ((i = 0; i < N; i++)); do
    if ! wait "${pids[$i]}"; then
        echo "shard $i/$N failed (rc != 0), see $WORK/logs/shard_$i.log" >&2
        fail=1
    fi
done
# A failed shard leaves rows missing: the merge says "incomplete" and the cmp below fails.
[[ $fail == 0 ]] || echo "note: a shard exited non-zero; merging anyway" >&2

# 2. The merge job.
"$FLEXARM" sweep merge "$WORK"/shard_* --out "$WORK/merged" >"$WORK/logs/merge.log" 2>&1 ||
    { cat "$WORK/logs/merge.log" >&2; exit 2; }

# 3. The reference: the same file, unsharded.
"$FLEXARM" sweep "$FILE" --out "$WORK/unsharded" --threads "$THREADS" \
    >"$WORK/logs/unsharded.log" 2>&1 || true

if cmp "$WORK/merged/results.csv" "$WORK/unsharded/results.csv"; then
    echo "ok: $N shards merged == unsharded ($(($(wc -l <"$WORK/merged/results.csv") - 1)) rows)"
else
    echo "DIFFERENT: $WORK/merged/results.csv vs $WORK/unsharded/results.csv" >&2
    exit 1
fi
