#!/usr/bin/env bash
# Fine cells in the local bounds: per file, evaluations per pixel, build time
# and total time with --local-refine 1 (none), 2 and 4, and with the
# automatic choice (which the last columns name), at one image size.
# Usage: SIZE=WxH benches/fine_cells.sh [FILES...]
#        (default size 1536x1152, default files examples/*.imp)
set -euo pipefail
default_size=1536x1152
source "$(dirname "$0")/setup.sh" "$@"
printf '%-22s | %-22s | %-22s | %-22s | %s\n' file "refine 1: epp build s" "refine 2" "refine 4" "auto: refine blocks epp s"
for f in "${files[@]}"; do
  for r in 1 2 4 auto; do
    args=(); [ "$r" = auto ] || args=(--local-refine "$r")
    "$bin" render "$f" -o "$tmp/out.png" --size "$size" "${args[@]}" --stats "$tmp/$r.json" 2>/dev/null
  done
  python3 - "$f" "$tmp" <<'PY'
import json, sys
f, tmp = sys.argv[1], sys.argv[2]
j = {r: json.load(open(f"{tmp}/{r}.json")) for r in ("1", "2", "4", "auto")}
cell = lambda s: f'{s["evaluations_per_pixel"]:6.1f} {s["bound_build_s"]:6.3f} {s["total_s"]:6.3f}'
a = j["auto"]
print(f'{f.split("/")[-1]:<22} | {cell(j["1"]):<22} | {cell(j["2"]):<22} | {cell(j["4"]):<22} | '
      f'{a["local_refine"]:.0f} {a["refined_cells"]:.0f} {a["evaluations_per_pixel"]:.1f} {a["total_s"]:.3f}')
PY
done
