#!/usr/bin/env bash
# Tightness of the automatic Lipschitz bound on every example:
# automatic bound / empirical max |grad f| (sampled + hill climbing).
# Usage: benches/bound_tightness.sh [FILES...]   (default: examples/*.imp)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
files=("$@")
[ ${#files[@]} -gt 0 ] || files=(examples/*.imp)
printf '%-28s %8s %14s %14s %8s %7s %9s\n' example ops automatic sampled ratio cells time_s
for f in "${files[@]}"; do
  start=$(date +%s.%N)
  json=$(./target/release/imp check "$f" --json --samples 20000 || true)
  end=$(date +%s.%N)
  python3 - "$f" "$json" "$start" "$end" <<'PY'
import json, sys
f, text, t0, t1 = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
j = json.loads(text)
auto = j["lipschitz"]
ratio = (auto / j["empirical_max_gradient"]) if auto and j["empirical_max_gradient"] else None
fmt = lambda v, p: "unbounded" if v is None else f"{v:.{p}f}"
print(f'{f.split("/")[-1]:<28} {j["tape_ops"]:>8} {fmt(auto, 4):>14} {j["empirical_max_gradient"]:>14.4f} {fmt(ratio, 3):>8} {j["cells"]:>7} {t1 - t0:>9.2f}')
PY
done
