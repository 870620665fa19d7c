#!/usr/bin/env bash
# The automatic bound's search of `imp render`, per example: the bound it
# found, its seconds, and the render's evaluations, with local and global
# bounds, on one thread and on all of them. The search ends by budgets of
# cells and jet cost units, not by time, so both runs must agree on the
# bound and the evaluations (`same`).
# Usage: benches/bound_search.sh [FILES...]   (default: examples/*.imp)
#        SIZE=WxH benches/bound_search.sh ...  (default 512x384)
set -euo pipefail
default_size=512x384
source "$(dirname "$0")/setup.sh" "$@"
printf '%-22s %-6s | %12s %9s %9s | %12s %9s | %s\n' \
  example bound "L" "search_s" "ev/px" "1-thread L" "search_s" same
for f in "${files[@]}"; do
  for b in local global; do
    "$bin" render "$f" -o "$tmp/out.png" --size "$size" --bound "$b" --stats "$tmp/all.json" 2>/dev/null
    RAYON_NUM_THREADS=1 "$bin" render "$f" -o "$tmp/out.png" --size "$size" --bound "$b" \
      --stats "$tmp/one.json" 2>/dev/null
    python3 - "$f" "$b" "$tmp" <<'PY'
import json, sys
f, b, tmp = sys.argv[1], sys.argv[2], sys.argv[3]
a, o = json.load(open(f"{tmp}/all.json")), json.load(open(f"{tmp}/one.json"))
same = a["lipschitz"] == o["lipschitz"] and a["evaluations"] == o["evaluations"]
print(f'{f.split("/")[-1]:<22} {b:<6} | {a["lipschitz"]:>12.4f} {a["bound_s"]:>9.3f} {a["evaluations_per_pixel"]:>9.2f}'
      f' | {o["lipschitz"]:>12.4f} {o["bound_s"]:>9.3f} | {"yes" if same else "NO"}')
PY
  done
done
