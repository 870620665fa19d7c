#!/usr/bin/env bash
# Tape pruning on and off (--no-prune), progressive tracer, global bound,
# per file at 512x384: evaluations per pixel, time, mean tape length
# evaluated, boxes pruned, and the time ratio pruned / unpruned.
# Default files: a few examples, a generated ring of 640 parts (4 802 ops),
# and ../shared/models/prospero.vm when present (bounds [-1, 1]^3, its
# automatic bound: 14.5, which `imp check` confirms by sampling).
# Usage: benches/prune.sh [FILES...]   (SIZE=WxH to change the size)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=${CARGO_TARGET_DIR:-target}/release/imp
size=${SIZE:-512x384}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
files=("$@")
if [ ${#files[@]} -eq 0 ]; then
  python3 - "$tmp/ring640.imp" <<'PY'
import math, sys
n = 640
w = 2.5 / n
lines = ["bounds [-2, -1, -2] .. [2, 1, 2];"]
for i in range(n):
    a = i * 2 * math.pi / n
    x, y, z = 1.4 * math.cos(a), 0.3 * math.sin(3 * a), 1.4 * math.sin(a)
    part = (f"sphere(p - [{x:.5f}, {y:.5f}, {z:.5f}], {w:.5f})" if i % 2 == 0 else
            f"box(rotate_y(p - [{x:.5f}, {y:.5f}, {z:.5f}], {17.0 * i:.1f}), [{w:.5f}, 0.2, {w:.5f}])")
    lines.append(f"let u0 = {part};" if i == 0 else f"let u{i} = smin(u{i - 1}, {part}, {w / 4:.5f});")
lines.append(f"surface u{n - 1};")
lines.append("camera eye [0, 2.5, 3.5] target [0, 0, 0] fov 45;")
open(sys.argv[1], "w").write("\n".join(lines) + "\n")
PY
  files=(examples/csg.imp examples/functions.imp examples/barth_sextic.imp examples/landscape.imp "$tmp/ring640.imp")
  [ -f ../shared/models/prospero.vm ] && files+=(../shared/models/prospero.vm)
fi
printf '%-16s | %8s %8s %9s | %8s %8s %9s %7s | %7s\n' file "ev/px" time_s tape "ev/px" time_s tape prunes "time x"
for f in "${files[@]}"; do
  "$bin" render "$f" -o "$tmp/a.png" --size "$size" --bound global --no-prune --stats "$tmp/off.json" 2>/dev/null
  "$bin" render "$f" -o "$tmp/b.png" --size "$size" --bound global --stats "$tmp/on.json" 2>/dev/null
  python3 - "$f" "$tmp" <<'PY'
import json, sys
f, tmp = sys.argv[1], sys.argv[2]
off, on = (json.load(open(f"{tmp}/{k}.json")) for k in ("off", "on"))
name = f.split("/")[-1]
print(f'{name:<16} | {off["evaluations_per_pixel"]:>8.2f} {off["total_s"]:>8.3f} {off["mean_tape_len"]:>9.1f} | '
      f'{on["evaluations_per_pixel"]:>8.2f} {on["total_s"]:>8.3f} {on["mean_tape_len"]:>9.1f} {on["prunes"]:>7} | '
      f'{on["total_s"] / max(off["total_s"], 1e-9):>7.3f}')
PY
done
