#!/usr/bin/env bash
# E2 over many seeds as a Slurm job array: task K of N runs every N-th seed of the range
# (`iaplan e2 --shard K/N`) into its own folder; a job that depends on the array merges the
# folders into the aggregate one `iaplan e2 --seeds` run over the whole range would print.
#
#   mkdir -p out/e2-shards && sbatch docs/slurm_e2_array.sh   # the array (edit SEEDS, --array)
#   # or by hand, after the array has finished:
#   iaplan merge out/e2-shards/* --out out/e2 --json
#
# Every task needs the `iaplan` binary (cargo build --release) on a path all nodes see. Any
# scheduler works the same way: N independent `iaplan e2 --shard K/N` commands, then one merge.
#SBATCH --job-name=iaplan-e2
#SBATCH --array=0-31
#SBATCH --cpus-per-task=4
#SBATCH --time=01:00:00
#SBATCH --output=out/e2-shards/slurm-%A_%a.log
set -euo pipefail

SEEDS="${SEEDS:-0..1000}"
N="${SLURM_ARRAY_TASK_COUNT:-32}"
K="${SLURM_ARRAY_TASK_ID:?run under sbatch, or set SLURM_ARRAY_TASK_ID}"
IAPLAN="${IAPLAN:-./target/release/iaplan}"
OUT="out/e2-shards/$K"

"$IAPLAN" e2 --seeds "$SEEDS" --shard "$K/$N" --jobs "${SLURM_CPUS_PER_TASK:-0}" --out "$OUT" --json \
    > "$OUT.json.part"
mv "$OUT.json.part" "$OUT.json"   # a shard counts as done only once its run has finished

# The last task to finish merges (the merge job could also be a separate
# `sbatch --dependency=afterok:$SLURM_ARRAY_JOB_ID` submission).
done_count=$(ls out/e2-shards/*.json 2>/dev/null | wc -l)
if [ "$done_count" -eq "$N" ]; then
    mkdir -p out/e2
    "$IAPLAN" merge out/e2-shards/[0-9]*/ --out out/e2 --json > out/e2/merged.json
fi
