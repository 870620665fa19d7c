# Shared set-up of the benches that render FILES (default examples/*.imp) at
# SIZE (default: the sourcing script's $default_size): goes to the repository,
# builds the release binary, and sets `bin`, `size`, `files` and `tmp` (a
# directory removed on exit).
# Usage, in a bench: default_size=WxH; source "$(dirname "$0")/setup.sh" "$@"
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cargo build --release --quiet
bin=${CARGO_TARGET_DIR:-target}/release/imp
size=${SIZE:-$default_size}
files=("$@")
[ ${#files[@]} -gt 0 ] || files=(examples/*.imp)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
