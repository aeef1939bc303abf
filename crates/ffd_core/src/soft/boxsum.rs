//! FastLSM's separable sums (Rivers & James, *FastLSM*, SIGGRAPH 2007, §4): the sum of a
//! per-point value over every region at once.
//!
//! Reads values laid out point by point (`stride` numbers each, points in
//! [`crate::Lattice::points`] order, k fastest); writes, in place, each point's sum over
//! its box: the points within `w` index steps of it along every axis, clamped to the
//! lattice. A region of the soft body is such a box, so a box sum is three one-axis window
//! sums in turn (along k, then j, then i): 3 (2w + 1) additions per number and point
//! instead of (2w + 1)³. And because box membership is symmetric (point i is in r's box
//! exactly when r is in i's), the same sums, taken over per-region values, give each point
//! the sum over the regions that hold it.

use glam::UVec3;

/// Replaces every point's `stride` numbers in `values` by their sum over the point's box
/// of half-width `w`; `scratch` is working memory (resized as needed).
pub(crate) fn box_sums(
    dims: UVec3,
    w: u32,
    stride: usize,
    values: &mut [f32],
    scratch: &mut Vec<f32>,
) {
    let (nx, ny, nz) = (dims.x as usize, dims.y as usize, dims.z as usize);
    debug_assert_eq!(values.len(), nx * ny * nz * stride);
    let w = w as usize;
    // Along each axis (k, j, i: points between neighbours along it, points along it) the
    // lattice is a run of lines, and the numbers of one step along a line are contiguous
    // (all `step` points' `stride` numbers): a window sum is a sum of whole blocks.
    for (step, n) in [(1, nz), (nz, ny), (nz * ny, nx)] {
        if w == 0 || n == 1 {
            continue;
        }
        let block = step * stride;
        for line in values.chunks_exact_mut(n * block) {
            scratch.clear();
            scratch.extend_from_slice(line);
            for (c, out) in line.chunks_exact_mut(block).enumerate() {
                let (lo, hi) = (c.saturating_sub(w), (c + w).min(n - 1));
                out.copy_from_slice(&scratch[lo * block..(lo + 1) * block]);
                for q in lo + 1..=hi {
                    for (o, v) in out.iter_mut().zip(&scratch[q * block..(q + 1) * block]) {
                        *o += *v;
                    }
                }
            }
        }
    }
}

/// How many points each point's box of half-width `w` holds (Nᵢ: also how many regions
/// hold point i).
pub(crate) fn box_counts(dims: UVec3, w: u32) -> Vec<u32> {
    let along = |c: u32, n: u32| (c + w).min(n - 1) - c.saturating_sub(w) + 1;
    let mut counts = Vec::with_capacity((dims.x * dims.y * dims.z) as usize);
    for i in 0..dims.x {
        for j in 0..dims.y {
            for k in 0..dims.z {
                counts.push(along(i, dims.x) * along(j, dims.y) * along(k, dims.z));
            }
        }
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the sum over the box written out, on a lattice that is not a cube, for
    /// half-widths 0 to 3 (wider than the lattice along one axis).
    #[test]
    fn box_sums_are_the_sums_over_each_box() {
        let dims = UVec3::new(3, 5, 2);
        let n = 30;
        let value = |p: usize, c: usize| ((p * 7 + c * 3) % 11) as f32 - 4.0;
        for w in 0..=3u32 {
            let mut v: Vec<f32> = (0..n * 2).map(|x| value(x / 2, x % 2)).collect();
            box_sums(dims, w, 2, &mut v, &mut Vec::new());
            let counts = box_counts(dims, w);
            let at = |i: i32, j: i32, k: i32| ((i * 5 + j) * 2 + k) as usize;
            for i in 0..3i32 {
                for j in 0..5i32 {
                    for k in 0..2i32 {
                        let (mut want, mut count) = ([0.0f32; 2], 0);
                        let w = w as i32;
                        for a in (i - w).max(0)..=(i + w).min(2) {
                            for b in (j - w).max(0)..=(j + w).min(4) {
                                for c in (k - w).max(0)..=(k + w).min(1) {
                                    want[0] += value(at(a, b, c), 0);
                                    want[1] += value(at(a, b, c), 1);
                                    count += 1;
                                }
                            }
                        }
                        let p = at(i, j, k);
                        assert_eq!([v[2 * p], v[2 * p + 1]], want, "w = {w}, ({i}, {j}, {k})");
                        assert_eq!(counts[p], count);
                    }
                }
            }
        }
    }
}
