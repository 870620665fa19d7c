#!/usr/bin/env bash
# The cost of the final pass's extras per example at 640x480: hard shadows,
# soft shadows and ambient occlusion, each against the plain render, in
# alternating runs (medians of whole-render seconds, `total_s` in the
# stats), and the evaluations of each (which do not depend on the machine).
# Files whose own statements ask for shadows or occlusion are left out:
# their plain render is not plain.
# Usage: benches/shading_cost.sh [--runs 3] [--size 640x480] [FILES...]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
python3 - "$@" <<'PY'
import os, re, statistics, sys, tempfile

sys.path.insert(0, "benches")
from common import examples, parse, render_stats

opts, files = parse(sys.argv[1:])
runs, size = opts["runs"], opts["size"]
if not files:
    files = examples()
own_look = re.compile(r"^\s*(shadows|occlusion)\b", re.M)
files = [f for f in files if not own_look.search(open(f).read())]
tmp = tempfile.mkdtemp()
modes = {"plain": [], "hard": ["--shadows"], "soft": ["--soft-shadows"], "ao": ["--ao"]}

def stats(path, flags):
    return render_stats("target/release/imp", path, size, flags, tmp)

print(f"{'file':<20} {'plain s':>8} {'hard/plain':>10} {'soft/plain':>10} {'soft/hard':>9} {'ao/plain':>8}"
      f" {'evals plain':>11} {'hard':>10} {'soft':>10} {'ao':>10}")
for path in files:
    rows = {m: [] for m in modes}
    for _ in range(runs):
        for m, flags in modes.items():
            rows[m].append(stats(path, flags))
    t = lambda m, k: rows[m][k]["total_s"]
    ratio = lambda a, b: statistics.median(t(a, k) / t(b, k) for k in range(runs))
    ev = lambda m: rows[m][0]["evaluations"]
    print(f"{os.path.basename(path):<20} {statistics.median(r['total_s'] for r in rows['plain']):>8.3f}"
          f" {ratio('hard', 'plain'):>10.2f} {ratio('soft', 'plain'):>10.2f} {ratio('soft', 'hard'):>9.2f}"
          f" {ratio('ao', 'plain'):>8.2f} {ev('plain'):>11} {ev('hard'):>10} {ev('soft'):>10} {ev('ao'):>10}", flush=True)
PY
