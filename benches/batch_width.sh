#!/usr/bin/env bash
# The batch evaluator's cost by points per call: ns per op per point on one
# thread, for batches of 1 to 8 192 points (`imp bench --batch`). A
# renderer's rays of one tape come a few to a few hundred at a time, so the
# narrow columns are the ones tracing pays.
# Default files: ../shared/models/{colonnade,prospero}.vm when present, and
# a few examples.
# Usage: benches/batch_width.sh [FILES...]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=${CARGO_TARGET_DIR:-target}/release/imp
files=("$@")
if [ ${#files[@]} -eq 0 ]; then
  for m in colonnade prospero; do
    [ -f "../shared/models/$m.vm" ] && files+=("../shared/models/$m.vm")
  done
  files+=(examples/csg.imp examples/barth_sextic.imp examples/noisy_sphere.imp)
fi
batches=(1 4 8 16 64 256 8192)
printf '| file | ops |'; printf ' %s |' "${batches[@]}"; echo
printf '| --- | ---: |'; printf ' ---: |%.0s' "${batches[@]}"; echo
for f in "${files[@]}"; do
  row=""
  ops=""
  for b in "${batches[@]}"; do
    j=$("$bin" bench "$f" --threads 1 --batch "$b" --json)
    ops=$(python3 -c 'import json,sys; print(int(json.loads(sys.argv[1])["tape_ops"]))' "$j")
    ns=$(python3 -c 'import json,sys; print("%.3f" % json.loads(sys.argv[1])["ns_per_op_point"])' "$j")
    row+=" $ns |"
  done
  echo "| $(basename "$f") | $ops |$row"
done
