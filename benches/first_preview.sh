#!/usr/bin/env bash
# Time to the first full preview (`first_frame_s` in the stats) and to the
# final image, per example and outside model, at 640x480; with --vs, side by
# side against another imp binary (alternating runs, medians), and the
# evaluations of both (which do not depend on the machine).
# Usage: benches/first_preview.sh [--vs OTHER_IMP] [--runs 3] [--size 640x480] [FILES...]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
python3 - "$@" <<'PY'
import os, statistics, sys, tempfile

sys.path.insert(0, "benches")
from common import examples, parse, render_stats

opts, files = parse(sys.argv[1:], options=("--vs",))
other, runs, size = opts["vs"], opts["runs"], opts["size"]
if not files:
    files = examples() + [f for f in ("../shared/models/colonnade.vm",) if os.path.exists(f)]
imp = "target/release/imp"
tmp = tempfile.mkdtemp()

def stats(binary, path):
    return render_stats(binary, path, size, [], tmp)

head = f"{'file':<20} {'first s':>8} {'total s':>8} {'evals':>9}"
if other:
    head += f" {'other first':>11} {'other total':>11} {'other evals':>11} {'first ratio':>11} {'total ratio':>11}"
print(head)
for path in files:
    mine, theirs = [], []
    for _ in range(runs):
        mine.append(stats(imp, path))
        if other:
            theirs.append(stats(other, path))
    med = lambda rows, key: statistics.median(r[key] for r in rows)
    name = os.path.basename(path)
    row = f"{name:<20} {med(mine, 'first_frame_s'):>8.3f} {med(mine, 'total_s'):>8.3f} {mine[0]['evaluations']:>9}"
    if other:
        ratio = lambda key: statistics.median(a[key] / b[key] for a, b in zip(mine, theirs))
        row += (f" {med(theirs, 'first_frame_s'):>11.3f} {med(theirs, 'total_s'):>11.3f} {theirs[0]['evaluations']:>11}"
                f" {ratio('first_frame_s'):>11.3f} {ratio('total_s'):>11.3f}")
    print(row, flush=True)
PY
