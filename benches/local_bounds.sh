#!/usr/bin/env bash
# Global vs local Lipschitz bounds, both tracers, per example at 512x384:
# evaluations per pixel and total time (local includes building its bounds),
# then the ratios local/global per method and progressive-local / raycast-global
# (the paper's baseline).
# Usage: benches/local_bounds.sh [FILES...]   (default: examples/*.imp)
#        SIZE=WxH benches/local_bounds.sh ...  (default 512x384)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=${CARGO_TARGET_DIR:-target}/release/imp
size=${SIZE:-512x384}
files=("$@")
[ ${#files[@]} -gt 0 ] || files=(examples/*.imp)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf '%-22s %-11s | %10s %8s | %10s %8s %7s | %7s %7s\n' \
  example method "global ev/px" "time_s" "local ev/px" "time_s" build_s "ev x" "time x"
for f in "${files[@]}"; do
  for m in progressive raycast; do
    for b in global local; do
      "$bin" render "$f" -o "$tmp/out.png" --size "$size" --method "$m" --bound "$b" \
        --stats "$tmp/$m-$b.json" 2>/dev/null
    done
  done
  python3 - "$f" "$tmp" <<'PY'
import json, sys
f, tmp = sys.argv[1], sys.argv[2]
j = {(m, b): json.load(open(f"{tmp}/{m}-{b}.json")) for m in ("progressive", "raycast") for b in ("global", "local")}
name = f.split("/")[-1]
for m in ("progressive", "raycast"):
    g, l = j[(m, "global")], j[(m, "local")]
    print(f'{name:<22} {m:<11} | {g["evaluations_per_pixel"]:>12.1f} {g["total_s"]:>8.3f} | '
          f'{l["evaluations_per_pixel"]:>11.1f} {l["total_s"]:>8.3f} {l["bound_build_s"]:>7.3f} | '
          f'{l["evaluations"] / max(g["evaluations"], 1):>7.3f} {l["total_s"] / max(g["total_s"], 1e-9):>7.3f}')
pl, rg = j[("progressive", "local")], j[("raycast", "global")]
print(f'{name:<22} {"prog-local / raycast-global":<40} '
      f'{pl["evaluations"] / max(rg["evaluations"], 1):>7.3f} {pl["total_s"] / max(rg["total_s"], 1e-9):>7.3f}')
PY
done
