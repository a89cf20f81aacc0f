#!/usr/bin/env bash
# One shard of a uavtraj batch per task of a Slurm job array.
#
#   sbatch --array=1-N shard.sbatch SPEC OUT N    # what ./submit and ./resubmit do
#   sbatch --array=0-3 shard.sbatch SPEC OUT      # by hand: N = the number of array tasks
#
# With N given, array task ids are shard numbers 1..N (so `--array=2,5` reruns shards 2 and 5
# of N). Without it, N = SLURM_ARRAY_TASK_COUNT and shard I = (task id - SLURM_ARRAY_TASK_MIN)
# / step + 1, whether the array starts at 0, 1 or elsewhere.
# The shard writes OUT/shards/shard-IIII/ (results.ndjson, batch.json, summary.*), always with
# --resume: a rerun or a requeue continues the runs already recorded there.
# uavtraj: $UAVTRAJ if set, else `uavtraj` on PATH. --jobs: SLURM_CPUS_PER_TASK.
#SBATCH --job-name=uavtraj-shard
#SBATCH --cpus-per-task=4
#SBATCH --ntasks=1
#SBATCH --requeue
set -euo pipefail

die() { echo "shard.sbatch: $*" >&2; exit 2; }
[ $# -ge 2 ] || die "usage: sbatch --array=... shard.sbatch SPEC OUT [N]"
spec=$1 out=$2
[ -n "${SLURM_ARRAY_TASK_ID:-}" ] || die "not an array task (submit with sbatch --array=...)"
id=$SLURM_ARRAY_TASK_ID
if [ $# -ge 3 ]; then
  n=$3 i=$id
else
  n=${SLURM_ARRAY_TASK_COUNT:?} step=${SLURM_ARRAY_TASK_STEP:-1}
  i=$(( (id - ${SLURM_ARRAY_TASK_MIN:?}) / step + 1 ))
fi
[ "$i" -ge 1 ] && [ "$i" -le "$n" ] || die "array task $id is not a shard of 1..$n"

uavtraj=${UAVTRAJ:-uavtraj}
jobs=${SLURM_CPUS_PER_TASK:-1}
dir=$out/shards/$(printf 'shard-%04d' "$i")
mkdir -p "$dir"
echo "shard.sbatch: job ${SLURM_ARRAY_JOB_ID:-?}_${id} on $(hostname): shard $i/$n, --jobs $jobs, -> $dir" >&2
exec "$uavtraj" batch "$spec" --out "$dir" --shard "$i/$n" --jobs "$jobs" --resume
