#!/usr/bin/env bash
# Progressive refinement vs per-pixel ray casting on every example, side by
# side in one run: evaluations per pixel, total time, their ratios, and the
# time to the first full preview.
# Usage: benches/render_methods.sh [WxH] [extra imp render flags...]
#   e.g. benches/render_methods.sh 512x384
set -euo pipefail
cd "$(dirname "$0")/.."
size=${1:-512x384}
shift || true
cargo build --release --quiet
out=$(mktemp -d)
printf '%-20s %10s %10s %8s %9s %9s %8s %10s %8s\n' example prog_epp ray_epp epp_x prog_s ray_s time_x first_s first_%
for f in examples/*.imp; do
  name=$(basename "$f" .imp)
  for m in progressive raycast; do
    ./target/release/imp render "$f" -o "$out/$name-$m.png" --size "$size" --method "$m" \
      --stats "$out/$name-$m.json" "$@" 2> /dev/null
  done
  python3 - "$name" "$out/$name-progressive.json" "$out/$name-raycast.json" <<'PY'
import json, sys
name, p, r = sys.argv[1], json.load(open(sys.argv[2])), json.load(open(sys.argv[3]))
pe, re_ = p["evaluations_per_pixel"], r["evaluations_per_pixel"]
print(f'{name:<20} {pe:>10.1f} {re_:>10.1f} {pe / re_:>8.3f} {p["total_s"]:>9.3f} {r["total_s"]:>9.3f} '
      f'{p["total_s"] / r["total_s"]:>8.3f} {p["first_frame_s"]:>10.4f} {100 * p["first_frame_s"] / p["total_s"]:>7.2f}%')
PY
done
rm -rf "$out"
