# What the bench scripts share, sourced from the repository root: the release build in the
# shared target directory, `$roundview` (its binary) and `$work` (a scratch folder removed on
# exit).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/roundview-target}"
cargo build --release --quiet
roundview="$CARGO_TARGET_DIR/release/roundview"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
