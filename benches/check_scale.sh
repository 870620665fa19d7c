#!/usr/bin/env bash
# `imp check` on long flat sums `x + x + ... + x` of N terms (tapes of N ops):
# wall time of the whole command (parse, compile, bound search, 10 000
# sampled gradients and the hill climb) and with `--samples 10`, against
# `imp bench` on the same tape for scale.
# Usage: benches/check_scale.sh [N...]   (default: 1000 16000 100000 1000000)
#        IMP=path/to/imp benches/check_scale.sh ...   times another binary
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${IMP:-}" ]; then
  cargo build --release --quiet
fi
bin=${IMP:-${CARGO_TARGET_DIR:-target}/release/imp}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
sizes=("$@")
[ ${#sizes[@]} -gt 0 ] || sizes=(1000 16000 100000 1000000)
seconds() {
  local start=$EPOCHREALTIME
  "$@" >/dev/null 2>&1 || true
  python3 -c "import sys; print(float(sys.argv[2]) - float(sys.argv[1]))" "$start" "$EPOCHREALTIME"
}
printf '%10s %12s %14s %12s\n' terms check_s check_s_10 bench_s
for n in "${sizes[@]}"; do
  python3 -c "import sys; print('surface ' + ' + '.join(['x'] * int(sys.argv[1])) + ';')" "$n" > "$tmp/flat.imp"
  printf '%10d %12.2f %14.2f %12.2f\n' "$n" \
    "$(seconds "$bin" check "$tmp/flat.imp")" \
    "$(seconds "$bin" check --samples 10 "$tmp/flat.imp")" \
    "$(seconds "$bin" bench "$tmp/flat.imp")"
done
