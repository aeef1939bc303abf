#!/usr/bin/env bash
# bevy_ffd against freshly resolved dependencies, as a game that depends on it by path
# gets them (the workspace's Cargo.lock pins older ones): its check must show no warning
# from bevy_ffd. (inventory 0.3.26, picked by a fresh resolve, once gave 32 unexpected
# `cfg` warnings, one per `#[derive(Reflect)]`, that the locked build never saw.)
# Skipped where the registry cannot be reached.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
# The tracked files (what a game's path dependency sees), without the lockfile.
git ls-files -z | tar --null -cT - | tar -x -C "$dir"
rm -f "$dir/Cargo.lock"
if ! (cd "$dir" && timeout 300 cargo generate-lockfile -q); then
  echo "fresh resolve skipped: the registry cannot be reached"
  exit 0
fi
# Its own target folder: the fresh versions would otherwise replace the locked ones'.
target="${CARGO_TARGET_DIR:-/var/tmp/bevy_ffd-target}/fresh-resolve"
log="$dir/check.log"
(cd "$dir" && CARGO_TARGET_DIR="$target" cargo check -p bevy_ffd --all-features \
  --message-format short) >"$log" 2>&1 || { cat "$log"; exit 1; }
if grep -E '^crates/[^ ]+: warning' "$log"; then
  echo "bevy_ffd warns under freshly resolved dependencies (above)"
  exit 1
fi
echo "fresh resolve: bevy_ffd checks without warnings ($(grep -cE '^ *(Checking|Compiling)' "$log") crates built)"
