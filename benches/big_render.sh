#!/usr/bin/env bash
# Large renders: wall, user and system (kernel: page faults) seconds and the
# peak resident memory of `imp render` per file and size, through
# /usr/bin/time. With OLD=/path/to/an/older/imp, that binary renders each
# case right before this one (side by side, same machine state).
# Usage: benches/big_render.sh [FILES...]   (default: sphere, torus_quartic)
#        SIZES="2048x2048 4096x4096" OLD=/tmp/imp-old benches/big_render.sh ...
set -euo pipefail
default_size=unused
source "$(dirname "$0")/setup.sh" "$@"
[ $# -gt 0 ] || files=(examples/sphere.imp examples/torus_quartic.imp)
sizes=${SIZES:-"2048x2048 4096x4096"}
printf '%-20s %-10s %-5s %8s %8s %8s %9s\n' example size bin wall_s user_s sys_s peak_MB
for f in "${files[@]}"; do
  for s in $sizes; do
    for which in ${OLD:+old} new; do
      b=$bin
      [ "$which" = old ] && b=$OLD
      /usr/bin/time -f '%e %U %S %M' -o "$tmp/time" "$b" render "$f" -o "$tmp/out.png" --size "$s" 2>/dev/null
      read -r wall user sys kb < "$tmp/time"
      printf '%-20s %-10s %-5s %8s %8s %8s %9d\n' "$(basename "$f" .imp)" "$s" "$which" "$wall" "$user" "$sys" $((kb / 1024))
    done
  done
done
