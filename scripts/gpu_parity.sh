#!/usr/bin/env bash
# The GPU path against the CPU path, as pictures: the ball demo rendered with and without
# `--gpu` (same preset, basis, camera and frame count) under Xvfb with Mesa's software
# Vulkan driver (lavapipe runs the WGSL vertex and prepass shaders), compared pixel by
# pixel over the 3D view, shadows included. The panel is left out: its "deform on the
# GPU" checkbox differs by design.
#
#   scripts/gpu_parity.sh [BALL [CHARACTER [CROWD]]]
#       BALL, CHARACTER, CROWD: the demo, the character and the crowd example (default:
#       the debug builds that `cargo test --workspace` leaves in the target folder)
#
# The character case: Bevy's fox running, mid-jump, with a big-head lattice on its head
# joint and a squash-and-stretch lattice on its body, both after skinning (CPU path: the
# plugin skins and deforms an unskinned copy; GPU path: the vertex shaders skin, then
# deform), and a helmet on a socket; the whole window (it has no panel).
#
# Last, batching: the crowd example's GPU props (one mesh, four StandardMaterials) must
# draw with one draw per material in every pass (Bevy's binned phases, counted in the
# render world by `crowd --draws`).
#
# Prints, per case, the mean and largest per-channel difference (0-255 levels) and the
# number of pixels that differ at all. Exit 0: every case within the limits below; 1: a
# case beyond them or a run that failed; 77: Xvfb, the Vulkan driver or ImageMagick is
# missing (nothing was compared).
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-target}"
ball="${1:-$target/debug/examples/ball}"
character="${2:-$target/debug/examples/character}"
crowd="${3:-$target/debug/examples/crowd}"
# Limits: no visible difference. Measured on lavapipe: mean ≈ 1e-5 levels, 19 to 70
# pixels of 684,000 differ, by 1 level (7 at one silhouette pixel): rounding in another
# order of operations.
max_mean=0.05   # levels, over the view
max_peak=24     # levels, at any pixel
max_pixels=2000 # of 950 × 720

for tool in Xvfb xvfb-run convert compare; do
  if ! command -v "$tool" >/dev/null; then
    echo "gpu_parity: $tool is missing (apt-get install -y xvfb xauth mesa-vulkan-drivers imagemagick): skipped"
    exit 77
  fi
done
if ! ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1; then
  echo "gpu_parity: Mesa's lavapipe Vulkan driver is missing (mesa-vulkan-drivers): skipped"
  exit 77
fi
for bin in "$ball" "$character" "$crowd"; do
  if [ ! -x "$bin" ]; then
    echo "gpu_parity: no binary at $bin (run cargo test --workspace or cargo build --examples)"
    exit 1
  fi
done

out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
status=0
# Window 1280 × 720; the 3D view is right of the 330-pixel panel.
view="950x720+330+0"
# Compares $out/cpu-view.png with $out/gpu-view.png and prints the verdict for case $1.
judge() {
  # ImageMagick prints "raw (normalised)" and exits 1 when the pictures differ at all;
  # the normalised value times 255 is in levels.
  metric() { compare -metric "$1" "$out/cpu-view.png" "$out/gpu-view.png" null: 2>&1 || true; }
  mean=$(metric MAE | sed -E 's/.*\((.*)\).*/\1/')
  peak=$(metric PAE | sed -E 's/.*\((.*)\).*/\1/')
  pixels=$(metric AE | cut -d' ' -f1)
  verdict=$(awk -v m="$mean" -v p="$peak" -v n="$pixels" -v mm="$max_mean" -v mp="$max_peak" \
    -v mn="$max_pixels" 'BEGIN {
      printf "mean %.1e, max %.0f levels, %d pixels differ: ", m * 255, p * 255, n
      if (m * 255 <= mm && p * 255 <= mp && n <= mn) print "ok"; else print "TOO DIFFERENT"
    }')
  echo "gpu_parity: $1: $verdict"
  case "$verdict" in *"TOO DIFFERENT"*) status=1 ;; esac
}

# (The `--prepass` case draws with depth and motion-vector prepasses: the prepass
# shader's motion-vector branch, which deforms by the previous frame's lattice too. The
# `--morph` cases give the ball a morph target: Bevy's shader adds it to the CPU path's
# copy, the plugin's to the GPU path's rest vertex, F(X) + Δ on both.)
for case in "twist bernstein" "paper bernstein" "bend bspline" "bulge nurbs" "layers bernstein" \
  "twist bernstein --prepass" "twist bernstein --morph --prepass" "bend bspline --morph"; do
  set -- $case
  preset="$1" basis="$2" extra="${*:3}"
  for path in cpu gpu; do
    flag=()
    [ "$path" = gpu ] && flag=(--gpu)
    # (Word-split on purpose: the extra flags.)
    [ -n "$extra" ] && flag+=($extra)
    if ! WGPU_BACKEND=vulkan xvfb-run -a -s "-screen 0 1280x720x24" \
      "$ball" --screenshot "$out/$path.png" --frames 30 --preset "$preset" --basis "$basis" \
      "${flag[@]}" >"$out/$path.log" 2>&1; then
      echo "gpu_parity: the $path run of $preset/$basis failed:"
      tail -n 20 "$out/$path.log"
      exit 1
    fi
    convert "$out/$path.png" -crop "$view" +repage "$out/$path-view.png"
  done
  judge "$preset/$basis${extra:+ $extra}"
done

# The character, after skinning on both paths, 30 frames after it appears (mid-jump);
# then with its big head masked by a painted vertex group (`--masked`: the head joint's
# skin weights, evaluated on the CPU and read by the vertex shaders as a vertex attribute).
for variant in plain masked; do
  for path in cpu gpu; do
    flag=()
    [ "$path" = gpu ] && flag+=(--gpu)
    [ "$variant" = masked ] && flag+=(--masked)
    # (The fox is loaded from assets/: the binary runs outside cargo.)
    if ! BEVY_ASSET_ROOT="$PWD" WGPU_BACKEND=vulkan xvfb-run -a -s "-screen 0 1280x720x24" \
      "$character" --screenshot "$out/$path-view.png" --frames 30 "${flag[@]}" \
      >"$out/$path.log" 2>&1; then
      echo "gpu_parity: the $path run of the $variant character failed:"
      tail -n 20 "$out/$path.log"
      exit 1
    fi
  done
  judge "character/after skinning ($variant)"
done

# Batching: 64 props on the GPU path share one mesh and four StandardMaterials, so four
# shared FfdMaterials: each pass draws them in 4 draws, and the ground in one more (the
# camera's opaque pass, and the directional light's four shadow cascades).
want="opaque [5], shadow [5, 5, 5, 5]"
if ! WGPU_BACKEND=vulkan xvfb-run -a -s "-screen 0 1280x720x24" \
  "$crowd" --draws --count 64 --screenshot "$out/crowd.png" --frames 32 \
  >"$out/crowd.log" 2>&1; then
  echo "gpu_parity: the crowd run failed:"
  tail -n 20 "$out/crowd.log"
  exit 1
fi
got=$(sed -n 's/^crowd: draws per pass: \(.*\) (per view)$/\1/p' "$out/crowd.log")
if [ "$got" = "$want" ]; then
  echo "gpu_parity: crowd (64 GPU props, 4 materials): draws per pass $got: ok"
else
  echo "gpu_parity: crowd (64 GPU props, 4 materials): draws per pass '$got', want '$want': TOO MANY"
  status=1
fi
exit $status
