#!/usr/bin/env bash
# The peer benchmark: imp against fidget (its VM and JIT 3D renderers, a
# registry dependency) on the same .vm models, both on 2 threads; see
# benches/peer/README.md. Builds imp's binary and the separate crate
# benches/peer (not part of the root workspace, not built by CI), then runs it.
# Usage: benches/peer.sh [--quick] [--imp PATH] [--models colonnade,prospero,csg100,csg1k,csg10k]
#          [--sizes 512,1024] [--runs 3] [--models-dir DIR] [--keep DIR] [--json FILE]
#        benches/peer.sh [--models colonnade,prospero] [--runs 3] mesh [--depths 7,8]   (meshing)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
cargo build --release --quiet --manifest-path benches/peer/Cargo.toml
exec benches/peer/target/release/peer "$@"
