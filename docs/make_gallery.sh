#!/usr/bin/env bash
# Renders the README gallery (docs/gallery/*.png) and the flip-book of the
# progressive refinement (docs/flipbook.png: a few --frames side by side),
# and README's meshing picture: csg.imp's exported mesh, drawn by
# benches/peer/src/mesh_png.rs, beside its render.
# Needs ImageMagick (`convert`) for the flip-book strip.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
mkdir -p docs/gallery
for f in examples/*.imp; do
  name=$(basename "$f" .imp)
  ./target/release/imp render "$f" -o "docs/gallery/$name.png" --size 256x192 --aa 3 --soft-shadows --ao
done
mesh=$(mktemp -d)
./target/release/imp mesh examples/csg.imp -o "$mesh/csg.stl" --resolution 64
cargo run --release --quiet --manifest-path benches/peer/Cargo.toml --bin mesh_png -- \
  examples/csg.imp "$mesh/csg.stl" docs/gallery/csg_mesh.png 480x360
./target/release/imp render examples/csg.imp -o docs/gallery/csg_render.png --size 480x360 --aa 3
rm -rf "$mesh"
frames=$(mktemp -d)
./target/release/imp render examples/torus_quartic.imp -o "$frames/final.png" --size 256x192 --frames "$frames/f"
ls "$frames/f"/frame_*.png | awk 'NR == 1 || NR % 4 == 0' | head -5 > "$frames/pick"
convert $(cat "$frames/pick") "$frames/final.png" +append docs/flipbook.png
rm -rf "$frames"
