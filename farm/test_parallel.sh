#!/usr/bin/env bash
# CI's test of farm/parallel.sh: tiles through GNU parallel (on this
# machine, and through a login file naming it) merge into the image of a
# whole render, bit for bit; frames through it make the animation.
set -euo pipefail
cd "$(dirname "$0")/.."
export IMP=$PWD/target/release/imp
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
flags=(--size 203x151 --aa 2)
"$IMP" render examples/csg.imp -o "$scratch/whole.png" "${flags[@]}"
farm/parallel.sh tiles examples/csg.imp "$scratch/tiled.png" 6 "${flags[@]}"
cmp "$scratch/whole.png" "$scratch/tiled.png"
# ':' is this machine in a login file: the path that ssh hosts take.
echo ':' > "$scratch/hosts"
SSHLOGINFILE=$scratch/hosts farm/parallel.sh tiles examples/csg.imp "$scratch/hosts.png" 4 "${flags[@]}"
cmp "$scratch/whole.png" "$scratch/hosts.png"
farm/parallel.sh frames examples/morph.imp "$scratch/frames" 4 --turntable 90 --size 64x48
for k in 1 2 3 4; do test -s "$scratch/frames/frame_0000$k.png"; done
test -s "$scratch/frames/animation.png"
echo "farm/parallel.sh: tiles and frames through GNU parallel agree with whole renders"
