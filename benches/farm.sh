#!/usr/bin/env bash
# Tiles and frames as farm jobs, measured in CPU time (user + system, which
# a busy machine changes far less than wall time):
#  - one image as N tiles through GNU parallel and merged, against the same
#    image as one render (the tiles' margins and their repeated setup are
#    the overhead);
#  - a turntable animation: total time and frames per second.
# Usage: [RUNS=N] benches/farm.sh [FILE] [SIZE] [TILES] [FRAMES] [FRAME_SIZE]
#   defaults: examples/csg.imp 4096x4096 16 120 640x480
set -euo pipefail
cd "$(dirname "$0")/.."
file=${1:-examples/csg.imp} size=${2:-4096x4096} tiles=${3:-16} frames=${4:-120} frame_size=${5:-640x480}
cargo build --release --quiet
export IMP=$PWD/target/release/imp
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
cpu() { # seconds of CPU of a command and its children, then wall seconds
  /usr/bin/time -f '%U %S %e' -o "$out/time" "$@" > /dev/null 2>&1
  awk '{ printf "%.2f %.2f\n", $1 + $2, $3 }' "$out/time"
}
# RUNS alternated runs of each (default 1); the medians are printed.
runs=${RUNS:-1}
median() { sort -n | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }
: > "$out/whole" ; : > "$out/tiled"
for _ in $(seq "$runs"); do
  cpu "$IMP" render "$file" -o "$out/whole.png" --size "$size" >> "$out/whole"
  cpu farm/parallel.sh tiles "$file" "$out/tiled.png" "$tiles" --size "$size" >> "$out/tiled"
  cmp "$out/whole.png" "$out/tiled.png"
done
whole_cpu=$(cut -d' ' -f1 "$out/whole" | median) whole_wall=$(cut -d' ' -f2 "$out/whole" | median)
tiled_cpu=$(cut -d' ' -f1 "$out/tiled" | median) tiled_wall=$(cut -d' ' -f2 "$out/tiled" | median)
printf '%-28s %10s %10s\n' "$file $size" cpu_s wall_s
printf '%-28s %10s %10s\n' "one render" "$whole_cpu" "$whole_wall"
printf '%-28s %10s %10s\n' "$tiles tiles, parallel, merge" "$tiled_cpu" "$tiled_wall"
awk -v a="$whole_cpu" -v b="$tiled_cpu" 'BEGIN { printf "tiling overhead (cpu)       %9.1f %%\n", 100 * (b / a - 1) }'
read -r anim_cpu anim_wall < <(cpu "$IMP" animate "$file" -o "$out/frames" --frames "$frames" --turntable 360 --size "$frame_size")
awk -v n="$frames" -v c="$anim_cpu" -v w="$anim_wall" -v s="$frame_size" \
  'BEGIN { printf "turntable %s x %d frames: %.1f s wall, %.1f s cpu, %.1f frames/s\n", s, n, w, c, n / w }'
