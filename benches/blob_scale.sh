#!/usr/bin/env bash
# Blob sets of 10, 100, 1 000 and 10 000 blobs (centres spread over a sphere
# of radius 1.2, radii shrinking as 1/sqrt(N) so the shell stays about equally
# covered): compile time, the automatic bound, and render cost per pixel.
# Usage: benches/blob_scale.sh [WxH] [extra imp render flags...]
#        BLOBS_DIR=/tmp benches/blob_scale.sh ...   keeps the files as /tmp/blobsN.imp
set -euo pipefail
cd "$(dirname "$0")/.."
size=${1:-512x384}
shift || true
cargo build --release --quiet
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
keep=${BLOBS_DIR:-}
printf '%8s %10s %12s %12s %12s %14s\n' blobs compile_s lipschitz ev_per_px total_s us_per_px
for n in 10 100 1000 10000; do
  python3 - "$n" > "$tmp/b$n.imp" <<'PY'
import math, sys
n = int(sys.argv[1])
r = 1.6 / math.sqrt(n)          # about equal coverage of the shell
print("bounds [-2, -2, -2] .. [2, 2, 2];")
print("blobs shell {")
print("  kernel wyvill;")
golden = math.pi * (3 - math.sqrt(5))
for i in range(n):
    y = 1 - 2 * (i + 0.5) / n
    s = math.sqrt(1 - y * y)
    t = golden * i
    print(f"  blob [{1.2 * s * math.cos(t):.6f}, {1.2 * y:.6f}, {1.2 * s * math.sin(t):.6f}] radius {2.5 * r:.6f};")
print("}")
print("surface 0.3 - shell(p);")
PY
  [ -z "$keep" ] || cp "$tmp/b$n.imp" "$keep/blobs$n.imp"
  start=$(date +%s.%N)
  ./target/release/imp tape "$tmp/b$n.imp" > /dev/null
  end=$(date +%s.%N)
  ./target/release/imp render "$tmp/b$n.imp" -o "$tmp/b$n.png" --size "$size" --stats "$tmp/b$n.json" "$@"
  python3 - "$n" "$tmp/b$n.json" "$start" "$end" <<'PY'
import json, sys
n, j, t0, t1 = int(sys.argv[1]), json.load(open(sys.argv[2])), float(sys.argv[3]), float(sys.argv[4])
px = j["width"] * j["height"]
print(f'{n:>8} {t1 - t0:>10.3f} {j["lipschitz"]:>12.3f} {j["evaluations_per_pixel"]:>12.1f} {j["total_s"]:>12.3f} {1e6 * j["total_s"] / px:>14.3f}')
PY
done
