#!/usr/bin/env bash
# Local against global bounds per example at 512x512: whole-render seconds
# (`total_s`) of `--bound local` and `--bound global` in alternating runs
# (medians), their ratio, the evaluations of each, and which of the two
# the default `--bound auto` takes (`bound` in its stats).
# Usage: benches/bound_modes.sh [--runs 3] [--size 512x512] [FILES...]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
python3 - "$@" <<'PY'
import os, statistics, sys, tempfile

sys.path.insert(0, "benches")
from common import examples, parse, render_stats

opts, files = parse(sys.argv[1:], size="512x512")
runs, size = opts["runs"], opts["size"]
if not files:
    files = examples()
tmp = tempfile.mkdtemp()

def stats(path, bound):
    return render_stats("target/release/imp", path, size, ["--bound", bound], tmp)

print(f"{'file':<20} {'L':>9} {'local s':>8} {'global s':>8} {'global/local':>12} {'evals local':>11} {'evals global':>12} {'auto':>6}")
for path in files:
    rows = {"local": [], "global": []}
    for _ in range(runs):
        for b in rows:
            rows[b].append(stats(path, b))
    auto = stats(path, "auto")["bound"]
    t = {b: statistics.median(r["total_s"] for r in rows[b]) for b in rows}
    ratio = statistics.median(g["total_s"] / l["total_s"] for l, g in zip(rows["local"], rows["global"]))
    print(f"{os.path.basename(path):<20} {rows['local'][0]['lipschitz']:>9.3f} {t['local']:>8.3f} {t['global']:>8.3f}"
          f" {ratio:>12.2f} {rows['local'][0]['evaluations']:>11} {rows['global'][0]['evaluations']:>12} {auto:>6}", flush=True)
PY
