#!/usr/bin/env bash
# `imp view` under Xvfb at 640x480: the latency from a file save to the first
# new preview on screen, the latency of a camera move (with xdotool), and the
# window's frame rate while refining. Each file is copied to a temporary
# directory, opened, then saved SAVES times a second apart, alternating two
# kinds of edit: a comment appended (the function is unchanged, so its
# Lipschitz bound is reused) and a constant added to a one-line `surface`
# statement (a new function: the bound is searched again). Either way the
# render restarts from scratch.
# Needs Xvfb (apt-get install xvfb; xdotool for camera moves).
# Usage: benches/view_latency.sh [FILES...]   (default: examples/*.imp and benches/view/*.imp)
set -euo pipefail
cd "$(dirname "$0")/.."
command -v Xvfb > /dev/null || { echo "needs Xvfb (apt-get install xvfb)"; exit 1; }
cargo build --release --quiet
imp=$PWD/target/release/imp
files=("$@")
[ ${#files[@]} -gt 0 ] || files=(examples/*.imp benches/view/*.imp)
SAVES=${SAVES:-6}
tmp=$(mktemp -d)
exec 3> "$tmp/display"
Xvfb -displayfd 3 -screen 0 1024x768x24 -nolisten tcp 2> /dev/null &
xvfb=$!
trap 'kill $xvfb 2> /dev/null; rm -rf "$tmp"' EXIT
for _ in $(seq 50); do [ -s "$tmp/display" ] && break; sleep 0.1; done
export DISPLAY=:$(head -1 "$tmp/display")
printf '%-24s %6s %14s %14s %12s %12s %8s %9s\n' example saves comment_ms geometry_ms move_med_ms move_max_ms fps images/s
for f in "${files[@]}"; do
  copy=$tmp/$(basename "$f")
  cp "$f" "$copy"
  "$imp" view "$copy" --size 640x480 --timings --quit-after $((SAVES + 4)) 2> "$tmp/log" > /dev/null &
  viewer=$!
  sleep 1.5
  for i in $(seq "$SAVES"); do
    if [ $((i % 2)) = 1 ]; then
      echo "# edit $i" >> "$copy"
    else
      sed -E "s/^surface (.*);[[:space:]]*$/surface (\1) + 0.00$i;/" "$f" > "$copy"
    fi
    sleep 1
  done
  if command -v xdotool > /dev/null; then
    xdotool mousemove 512 384
    for key in Left Left Up Right; do
      xdotool keydown "$key"; sleep 0.05; xdotool keyup "$key"; sleep 0.4
    done
  fi
  wait $viewer || { echo "imp view failed on $f:"; cat "$tmp/log"; exit 1; }
  python3 - "$f" "$tmp/log" <<'PY'
# comment_ms and geometry_ms: median/max over the saves of that kind.
import re, statistics, sys
f, log = sys.argv[1], open(sys.argv[2]).read()
saves = [float(m) for m in re.findall(r"reload: first preview ([\d.]+) ms", log)]
comment, geometry = saves[0::2], saves[1::2]
moves = [float(m) for m in re.findall(r"camera: first preview ([\d.]+) ms", log)]
rate = re.search(r"\(([\d.]+) fps\), \d+ new images \(([\d.]+) per s\)", log)
med = lambda v: f"{statistics.median(v):.1f}" if v else "-"
top = lambda v: f"{max(v):.1f}" if v else "-"
both = lambda v: f"{med(v)}/{top(v)}"
fps, images = rate.groups() if rate else ("-", "-")
name = f.split("/")[-1]
print(f"{name:<24} {len(saves):>6} {both(comment):>14} {both(geometry):>14} {med(moves):>12} {top(moves):>12} {fps:>8} {images:>9}")
PY
done
