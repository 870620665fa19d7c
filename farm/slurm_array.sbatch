#!/usr/bin/env bash
#SBATCH --job-name=imp
#SBATCH --cpus-per-task=1
# One Slurm array task: tile (or frame) SLURM_ARRAY_TASK_ID of N.
#
#   sbatch --array=1-N farm/slurm_array.sbatch tiles  FILE DIR N [imp render flags...]
#   sbatch --array=1-N farm/slurm_array.sbatch frames FILE DIR N [imp animate flags...]
#
# Tiles go to DIR/tile_I.png (with their sidecars): join them with
# `imp merge OUT.png DIR/tile_*.png`. Frames go to DIR: a last
# `imp animate FILE -o DIR --frames N` writes the animated PNG. DIR must be
# shared by the nodes. IMP names the imp binary (default: imp on PATH).
set -euo pipefail
mode=$1 file=$2 dir=$3 count=$4
shift 4
task=${SLURM_ARRAY_TASK_ID:?run this with sbatch --array=1-N}
imp=${IMP:-imp}
case $mode in
  # The tiles share one cache of the bound and the grid of local bounds in
  # DIR/.cache: the first tasks compute them, the others load them.
  tiles) exec "$imp" render "$file" -o "$dir/tile_$task.png" --tile "$task/$count" --cache "$dir/.cache" "$@" ;;
  frames) exec "$imp" animate "$file" -o "$dir" --frames "$count" --frame "$task" "$@" ;;
  *) echo "slurm_array.sbatch: the mode is tiles or frames, found '$mode'" >&2; exit 2 ;;
esac
