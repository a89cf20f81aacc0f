#!/usr/bin/env bash
# Combines the shards in OUT/shards/ into OUT/merged/ with `uavtraj batch merge`, once every
# shard is complete; exits 3 naming the incomplete shards otherwise (run ./resubmit OUT).
#
#   sbatch --dependency=afterok:ARRAYJOB merge.sbatch OUT    # what ./submit does
# uavtraj: $UAVTRAJ if set, else `uavtraj` on PATH; $UAVTRAJ_SLURM: this folder (for ./status).
#SBATCH --job-name=uavtraj-merge
#SBATCH --cpus-per-task=1
#SBATCH --ntasks=1
set -euo pipefail

[ $# -eq 1 ] || { echo "usage: sbatch merge.sbatch OUT" >&2; exit 2; }
out=$1
uavtraj=${UAVTRAJ:-uavtraj}
if ! "${UAVTRAJ_SLURM:?set UAVTRAJ_SLURM to examples/slurm}/status" "$out" >&2; then
  echo "merge.sbatch: not merging an incomplete batch: run $UAVTRAJ_SLURM/resubmit $out" >&2
  exit 3
fi
shopt -s nullglob
"$uavtraj" batch merge "$out"/shards/shard-*/ --out "$out/merged"
