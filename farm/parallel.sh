#!/usr/bin/env bash
# Renders on GNU parallel: the tiles of one image, or the frames of an
# animation, one job each, then joins them with imp.
#
#   farm/parallel.sh tiles  FILE OUT.png N [imp render flags...]
#   farm/parallel.sh frames FILE DIR     N [imp animate flags...]
#
# IMP names the imp binary (default: imp on PATH). With SSHLOGINFILE set,
# the jobs run on its hosts (parallel --sshloginfile; each host needs imp
# on its PATH): the input goes out with each job and the tile comes back.
# Frames over ssh need a directory that every host shares.
set -euo pipefail
if [[ $# -lt 4 ]]; then
  sed -n '2,12p' "$0" >&2
  exit 2
fi
mode=$1 file=$2 out=$3 count=$4
shift 4
imp=${IMP:-imp}
hosts=()
if [[ -n ${SSHLOGINFILE:-} ]]; then
  hosts=(--sshloginfile "$SSHLOGINFILE")
fi
case $mode in
  tiles)
    # The jobs work in a scratch directory beside the output, with the
    # input copied in under a relative name, so that ssh hosts can be sent
    # the input and return the tile and its sidecar.
    work=$(mktemp -d "$(dirname "$out")/.imp-tiles.XXXXXX")
    trap 'rm -rf "$work"' EXIT
    ext=${file##*.}
    cp "$file" "$work/input.$ext"
    # On this machine the tiles share one cache of the bound and the grid of
    # local bounds: the first jobs compute them, the others load them. Over
    # ssh each host computes its own.
    transfer=() cache=(--cache cache)
    if [[ ${#hosts[@]} -gt 0 ]]; then
      transfer=(--transferfile "input.$ext" --return "tile_{}.png" --return "tile_{}.tile.json" --cleanup)
      cache=()
    fi
    (cd "$work" && seq 1 "$count" | parallel --will-cite --halt now,fail=1 "${hosts[@]}" "${transfer[@]}" \
      "$imp" render "input.$ext" -o "tile_{}.png" --tile "{}/$count" "${cache[@]}" "$@")
    "$imp" merge "$out" "$work"/tile_*.png
    ;;
  frames)
    seq 1 "$count" | parallel --will-cite --halt now,fail=1 "${hosts[@]}" \
      "$imp" animate "$file" -o "$out" --frames "$count" --frame "{}" "$@"
    # Every frame is there: this run only writes the animated PNG.
    "$imp" animate "$file" -o "$out" --frames "$count" "$@"
    ;;
  *)
    echo "farm/parallel.sh: the mode is tiles or frames, found '$mode'" >&2
    exit 2
    ;;
esac
