#!/usr/bin/env bash
# Global vs local Lipschitz bounds, both tracers, per example at 512x384:
# evaluations per pixel and total time (local includes building its bounds),
# the local render's segment jets per pixel (not in its evaluations), then the
# ratios local/global per method (time x: render; +search x: with each mode's
# search for the automatic global bound, by its budgets of cells and jet
# cost units) and progressive-local / raycast-global (the paper's baseline).
# Usage: benches/local_bounds.sh [FILES...]   (default: examples/*.imp)
#        SIZE=WxH benches/local_bounds.sh ...  (default 512x384)
set -euo pipefail
default_size=512x384
source "$(dirname "$0")/setup.sh" "$@"
printf '%-22s %-11s | %10s %8s %8s | %10s %7s %8s %7s %8s | %7s %7s %9s\n' \
  example method "global ev/px" "time_s" search_s "local ev/px" jets/px "time_s" build_s search_s "ev x" "time x" "+search x"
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
    px = l["width"] * l["height"]
    with_search = (l["total_s"] + l["bound_s"]) / max(g["total_s"] + g["bound_s"], 1e-9)
    print(f'{name:<22} {m:<11} | {g["evaluations_per_pixel"]:>12.1f} {g["total_s"]:>8.3f} {g["bound_s"]:>8.3f} | '
          f'{l["evaluations_per_pixel"]:>11.1f} {l["segment_jets"] / px:>7.3f} {l["total_s"]:>8.3f} '
          f'{l["bound_build_s"]:>7.3f} {l["bound_s"]:>8.3f} | '
          f'{l["evaluations"] / max(g["evaluations"], 1):>7.3f} {l["total_s"] / max(g["total_s"], 1e-9):>7.3f} '
          f'{with_search:>9.3f}')
pl, rg = j[("progressive", "local")], j[("raycast", "global")]
print(f'{name:<22} {"prog-local / raycast-global":<40} '
      f'{pl["evaluations"] / max(rg["evaluations"], 1):>7.3f} {pl["total_s"] / max(rg["total_s"], 1e-9):>7.3f}')
PY
done
