# shellcheck shell=bash
# Shared by submit, resubmit and status (sourced; runs where you submit, not in jobs).

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)

die() { echo "$(basename "$0"): $*" >&2; exit 2; }

shard_dir() { printf '%s/shards/shard-%04d' "$1" "$2"; }

# Number of distinct complete records in a results.ndjson (a torn last line, without its
# newline, is what a killed run leaves: not counted).
records() {
  local f=$1/results.ndjson
  [ -f "$f" ] || { echo 0; return; }
  head -n "$(wc -l < "$f")" "$f" | sed -n 's/^{"index":\([0-9]*\),.*/\1/p' | sort -u | wc -l
}

# total_runs of the batch, from the batch.json of any shard that has started (empty if none).
total_runs() {
  local f
  for f in "$1"/shards/shard-*/batch.json; do
    [ -f "$f" ] || continue
    sed -n 's/^ *"total_runs": *\([0-9]*\).*/\1/p' "$f"
    return
  done
}

# Loads OUT/submit.env: SPEC, N, UAVTRAJ, SBATCH_ARGS.
load_env() {
  [ -f "$1/submit.env" ] || die "$1/submit.env not found: not a folder made by examples/slurm/submit"
  # shellcheck disable=SC1091
  source "$1/submit.env"
}

# The environment of every job: the binary, its libhsl.so and these scripts, all from OUT/bin.
export_opt() {
  local dir e hsl
  dir=$(dirname "$UAVTRAJ")
  e="--export=ALL,UAVTRAJ=$UAVTRAJ,UAVTRAJ_SLURM=$dir"
  hsl=$dir/libhsl.so
  [ ! -f "$hsl" ] || e+=",UAVTRAJ_HSL_LIB=$hsl"
  echo "$e"
}

# Submits the array of shards $2 (an --array list: "1-4" or "2,4") of OUT $1 and the merge job
# that waits for it (afterok), with SBATCH_ARGS and the options in "${@:3}"; records both job
# ids in OUT/jobs.
submit_jobs() {
  local out=$1 list=$2 array merge
  shift 2
  local env
  env=$(export_opt)
  array=$(sbatch --parsable --chdir="$out" --array="$list" --open-mode=append \
    --output="$out/logs/shard-%a-%A.out" "$env" "${SBATCH_ARGS[@]}" "$@" \
    "$here/shard.sbatch" "$SPEC" "$out" "$N" | cut -d';' -f1)
  [ -n "$array" ] || die "sbatch of the shard array failed"
  echo "array $array" >> "$out/jobs"
  merge=$(sbatch --parsable --chdir="$out" --dependency="afterok:$array" \
    --output="$out/logs/merge-%j.out" "$env" "${SBATCH_ARGS[@]}" "$@" --cpus-per-task=1 \
    "$here/merge.sbatch" "$out" | cut -d';' -f1)
  [ -n "$merge" ] || die "sbatch of the merge job failed (the array $array is queued)"
  echo "merge $merge" >> "$out/jobs"
  echo "submitted shards $list of $N as array job $array; merge job $merge runs after it (afterok)"
  echo "results: $out/merged/ (shards in $out/shards/, logs in $out/logs/)"
}

# Submits only the merge job (every shard is complete), with no dependency.
submit_merge() {
  local out=$1 merge
  shift
  merge=$(sbatch --parsable --chdir="$out" --output="$out/logs/merge-%j.out" \
    "$(export_opt)" "${SBATCH_ARGS[@]}" "$@" \
    --cpus-per-task=1 "$here/merge.sbatch" "$out" | cut -d';' -f1)
  [ -n "$merge" ] || die "sbatch of the merge job failed"
  echo "merge $merge" >> "$out/jobs"
  echo "every shard is complete: submitted merge job $merge; results: $out/merged/"
}
