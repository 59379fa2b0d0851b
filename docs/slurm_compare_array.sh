#!/usr/bin/env bash
# A comparison of planners over many seeds as a Slurm job array: task K of N runs every N-th
# seed of the range for every planner (`iaplan compare --shard K/N`), and the same positions of
# the ablation range, into its own folder; the last task to finish merges the folders into the
# table, JSON and figures one `iaplan compare --seeds` run over the whole range writes.
#
#   mkdir -p out/compare-shards && sbatch docs/slurm_compare_array.sh   # edit SEEDS, --array
#   # or by hand, after the array has finished:
#   iaplan merge out/compare-shards/*/ --out out/compare --json
#
# Every task needs the `iaplan` binary (cargo build --release) on a path all nodes see, and so
# does every external planner of PLANNERS (e.g. "ia,baseline,external:/shared/peer --flag").
# Any scheduler works the same way: N independent `iaplan compare --shard K/N` commands with
# the same arguments, then one merge.
#SBATCH --job-name=iaplan-compare
#SBATCH --array=0-15
#SBATCH --cpus-per-task=4
#SBATCH --time=02:00:00
#SBATCH --output=out/compare-shards/slurm-%A_%a.log
set -euo pipefail

SEEDS="${SEEDS:-0..200}"
ABLATION_SEEDS="${ABLATION_SEEDS-0..40}"   # set it empty to skip the ablation
PLANNERS="${PLANNERS:-ia,baseline}"
TRAFFIC="${TRAFFIC:-e2}"
N="${SLURM_ARRAY_TASK_COUNT:-16}"
K="${SLURM_ARRAY_TASK_ID:?run under sbatch, or set SLURM_ARRAY_TASK_ID}"
IAPLAN="${IAPLAN:-./target/release/iaplan}"
OUT="out/compare-shards/$K"

"$IAPLAN" compare --seeds "$SEEDS" --ablation-seeds "$ABLATION_SEEDS" --planners "$PLANNERS" \
    --traffic "$TRAFFIC" --shard "$K/$N" --jobs "${SLURM_CPUS_PER_TASK:-0}" --out "$OUT" --json \
    > "$OUT.json.part"
mv "$OUT.json.part" "$OUT.json"   # a shard counts as done only once its run has finished

# The last task to finish merges (the merge could also be a separate
# `sbatch --dependency=afterok:$SLURM_ARRAY_JOB_ID` submission).
done_count=$(ls out/compare-shards/*.json 2>/dev/null | wc -l)
if [ "$done_count" -eq "$N" ]; then
    mkdir -p out/compare
    "$IAPLAN" merge out/compare-shards/[0-9]*/ --out out/compare --json > out/compare/merged.json
fi
