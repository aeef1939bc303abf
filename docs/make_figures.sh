#!/usr/bin/env bash
# Regenerates every figure of docs/theory.md: the plots (drawn by ffd_core, no display
# needed) and the demo screenshots (need a display; headless, run this under
# `xvfb-run -s "-screen 0 1280x720x24"` with WGPU_BACKEND=vulkan and mesa-vulkan-drivers).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run --release --example figures
for basis in bernstein bspline nurbs; do
  cargo run --release --example ball -- \
    --screenshot "docs/figures/demo_bend_$basis.png" --frames 60 --preset bend --basis "$basis"
done
