#!/usr/bin/env bash
# Segment tests of crawling rays on and off (--no-segments), progressive with
# local bounds: evaluations per pixel, segment jets per pixel, time, and the
# ratios on / off, side by side in one run.
# Usage: SIZE=WxH benches/segments.sh [FILES...]   (default 512x384, examples/*.imp)
set -euo pipefail
default_size=512x384
source "$(dirname "$0")/setup.sh" "$@"
printf '%-22s | %8s %8s | %8s %8s %8s | %7s %7s\n' file "off epp" "off s" "on epp" "jets/px" "on s" "epp x" "time x"
for f in "${files[@]}"; do
  "$bin" render "$f" -o "$tmp/out.png" --size "$size" --no-segments --stats "$tmp/off.json" 2>/dev/null
  "$bin" render "$f" -o "$tmp/out.png" --size "$size" --stats "$tmp/on.json" 2>/dev/null
  python3 - "$f" "$tmp" <<'PY'
import json, sys
f, tmp = sys.argv[1], sys.argv[2]
off, on = (json.load(open(f"{tmp}/{k}.json")) for k in ("off", "on"))
px = on["width"] * on["height"]
print(f'{f.split("/")[-1]:<22} | {off["evaluations_per_pixel"]:>8.2f} {off["total_s"]:>8.3f} | '
      f'{on["evaluations_per_pixel"]:>8.2f} {on["segment_jets"] / px:>8.3f} {on["total_s"]:>8.3f} | '
      f'{on["evaluations"] / max(off["evaluations"], 1):>7.3f} {on["total_s"] / max(off["total_s"], 1e-9):>7.3f}')
PY
done
