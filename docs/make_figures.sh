#!/usr/bin/env bash
# Regenerates every figure of docs/theory.md: the plots (drawn by ffd_core, no display
# needed) and the demo screenshots (need a display; headless, run this under
# `xvfb-run -s "-screen 0 1280x720x24"` with WGPU_BACKEND=vulkan and mesa-vulkan-drivers).
#
# FFD_PROFILE=dev uses the debug build (already there after `cargo test --workspace`)
# instead of a release build.
set -euo pipefail
cd "$(dirname "$0")/.."
profile="${FFD_PROFILE:-release}"
cargo run --profile "$profile" -p ffd_figures
for basis in bernstein bspline nurbs; do
  # The 3D view alone: the panel carries per-run readouts (timings, the volume) and,
  # wider for some bases, would hide part of the lattice.
  cargo run --profile "$profile" --example ball -- --no-panel \
    --screenshot "docs/figures/demo_bend_$basis.png" --frames 60 --preset bend --basis "$basis"
done
