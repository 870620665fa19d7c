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
import json, os, statistics, subprocess, sys, tempfile

args = sys.argv[1:]
runs, size, files = 3, "512x512", []
while args:
    a = args.pop(0)
    if a == "--runs":
        runs = int(args.pop(0))
    elif a == "--size":
        size = args.pop(0)
    else:
        files.append(a)
if not files:
    files = sorted(f"examples/{f}" for f in os.listdir("examples") if f.endswith(".imp"))
tmp = tempfile.mkdtemp()

def stats(path, bound):
    out = os.path.join(tmp, "s.json")
    subprocess.run(["target/release/imp", "render", path, "--size", size, "-o", os.path.join(tmp, "x.png"),
                    "--stats", out, "--bound", bound], check=True, stderr=subprocess.DEVNULL)
    return json.load(open(out))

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
