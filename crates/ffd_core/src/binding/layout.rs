//! How a binding lays its points out: sorted by B-spline cell within blocks of
//! consecutive points, and cut into chunks of up to sixteen points that share a cell, so
//! that each control point of the cell is broadcast to all lanes.
//!
//! A lattice of many cells (16×16×16 cubic: 2,197) leaves too few points per cell in a
//! block to fill chunks, unless the block grows past what the cache holds of the caller's
//! slices. There, where the u axis has at most sixteen control points, chunks group the
//! cells of a row along u instead ([`mixes_cells`]): their points share the cell along
//! s and t, and each lane picks its own control points along u from a register holding
//! the row (`kernel::contract::CellPerLane`). Each cell's points still fill whole chunks
//! of their own first; only the rest share a chunk with the row's other cells.

use std::collections::HashMap;

use crate::kernel::LANES;

/// True if chunk cell `c` (`[i, j, k, n]`) is a chunk that mixes the cells k..=k+n of
/// row (i, j) along u (n > 0), not one cell (n = 0).
#[inline]
pub(super) fn mixes_cells(c: [u8; 4]) -> bool {
    c[3] != 0
}

/// Chunks a B-spline cell must hold for the binding to sum it in power form: converting
/// a cell costs about as much as evaluating a few chunks in it.
const POWER_FORM_CHUNKS: usize = 8;
/// Consecutive chunks a power-form cell must hold on average: its coefficients (768 bytes
/// for a cubic cell) are only fast to read while they stay in cache, as its control
/// points (12 bytes each, shared with neighbouring cells) are.
const POWER_FORM_RUN: usize = 4;

/// The cells of a lattice, as a binding groups their points.
#[derive(Clone, Copy, Debug)]
pub(super) struct Cells {
    /// B-spline spans per axis (1 for Bernstein).
    pub(super) spans: [u32; 3],
    /// Chunks may mix the cells of a row along u.
    pub(super) per_lane: bool,
}

impl Cells {
    /// How a lattice of `spans` cells groups points whose cells are `cells`: by rows
    /// along u where that is possible (`per_lane_possible`: the lattice and the CPU
    /// allow it), one cell per chunk would need blocks larger than
    /// [`Cells::sort_block`] allows to fill chunks, and the points are scattered. Points
    /// that come in runs of one cell ([`in_runs`], a mesh in its vertex order) fill
    /// chunks at any block size, and keep the larger blocks, whose busy cells go to
    /// power form.
    pub(super) fn new(spans: [u32; 3], per_lane_possible: bool, cells: &[u32]) -> Self {
        let mut layout = Self {
            spans,
            per_lane: false,
        };
        layout.per_lane =
            per_lane_possible && layout.count() * POINTS_PER_GROUP > MAX_BLOCK && !in_runs(cells);
        layout
    }

    pub(super) fn count(&self) -> usize {
        self.spans.iter().product::<u32>() as usize
    }

    /// Consecutive cells (by flat index) that chunks may mix: a row along u, or one.
    fn group_len(&self) -> usize {
        if self.per_lane {
            self.spans[2] as usize
        } else {
            1
        }
    }

    /// How many consecutive points are sorted together: about 64 points a group keep
    /// chunks of sixteen mostly full, and at most 64 Ki points (768 KiB of positions) keep
    /// a block's writes in cache. Tuned with `cargo bench -p ffd_core`.
    pub(super) fn sort_block(&self) -> usize {
        (self.count() / self.group_len() * POINTS_PER_GROUP).clamp(MIN_BLOCK, MAX_BLOCK)
    }

    /// Cell (i, j, k) of flat index `cell`.
    fn ijk(&self, cell: u32) -> [u32; 3] {
        let [_, m, n] = self.spans;
        [cell / (m * n), (cell / n) % m, cell % n]
    }
}

const POINTS_PER_GROUP: usize = 64;
const MIN_BLOCK: usize = 8 * 1024;
const MAX_BLOCK: usize = 64 * 1024;

/// True if consecutive points share their cell for [`RUN`] points or more on average,
/// as a mesh's vertices in their natural order do (a 1M-vertex sphere in a 16³ lattice:
/// 27), and random points do not (1).
fn in_runs(cells: &[u32]) -> bool {
    let changes = cells.windows(2).filter(|w| w[0] != w[1]).count();
    cells.len() >= RUN * (changes + 1)
}

/// Points a cell's runs hold on average for [`in_runs`].
const RUN: usize = 8;

/// Sorted position → caller's index: a counting sort by cell within each block of
/// `block` consecutive points, or `None` where the points are in order already.
///
/// Stable, so each cell keeps the caller's order. Sorting within blocks, not over the
/// whole batch, keeps each chunk's writes inside a window of the caller's slices that
/// stays in cache. With cells per lane, each row along u lists its cells' whole chunks
/// first (each cell's points but the last `count % 16`), then those remainders.
pub(super) fn sort(cells: &[u32], layout: &Cells, block: usize) -> Option<Vec<u32>> {
    if layout.count() <= 1 || cells.is_sorted() {
        return None;
    }
    let (count, group) = (layout.count(), layout.group_len());
    let whole = |n: u32| {
        if layout.per_lane {
            n / LANES as u32 * LANES as u32
        } else {
            n
        }
    };
    let mut order = vec![0u32; cells.len()];
    let mut counts = vec![0u32; count];
    // Where each cell's whole chunks and its remainder start.
    let mut whole_at = vec![0u32; count];
    let mut rest_at = vec![0u32; count];
    for start in (0..cells.len()).step_by(block) {
        let end = (start + block).min(cells.len());
        counts.fill(0);
        for &c in &cells[start..end] {
            counts[c as usize] += 1;
        }
        let mut at = start as u32;
        for g in (0..count).step_by(group) {
            for c in g..g + group {
                whole_at[c] = at;
                at += whole(counts[c]);
            }
            for c in g..g + group {
                rest_at[c] = at;
                at += counts[c] - whole(counts[c]);
                // From here on: how many of the cell's points still go to whole chunks.
                counts[c] = whole(counts[c]);
            }
        }
        for (i, &c) in cells[start..end].iter().enumerate() {
            let c = c as usize;
            let slot = if counts[c] > 0 {
                counts[c] -= 1;
                &mut whole_at[c]
            } else {
                &mut rest_at[c]
            };
            order[*slot as usize] = (start + i) as u32;
            *slot += 1;
        }
    }
    Some(order)
}

/// The chunks of `len` sorted points whose cells `cell_of` gives: each chunk's start
/// (plus `len` at the end) and its cell, `[i, j, k, 0]`, or `[i, j, k, n]` for one that
/// mixes the cells k..=k+n of row (i, j) along u (sorted by k, so those of its first and
/// last point bound them).
pub(super) fn chunks(
    len: usize,
    cell_of: impl Fn(usize) -> u32,
    layout: &Cells,
    block: usize,
) -> (Vec<u32>, Vec<[u8; 4]>) {
    let group = layout.group_len() as u32;
    let mut starts = Vec::with_capacity(len / LANES + 2);
    let mut run = 0;
    for k in 0..len {
        let g = cell_of(k) / group;
        if run == 0 || run == LANES || k % block == 0 || g != cell_of(k - 1) / group {
            starts.push(k as u32);
            run = 0;
        }
        run += 1;
    }
    starts.push(len as u32);
    let cells = starts
        .windows(2)
        .map(|w| {
            let (first, last) = (cell_of(w[0] as usize), cell_of(w[1] as usize - 1));
            // Cells per axis are at most MAX_DIVISIONS = 64, so they fit a byte.
            let [i, j, k] = layout.ijk(first);
            [i as u8, j as u8, k as u8, (last - first) as u8]
        })
        .collect();
    (starts, cells)
}

/// The cells to sum in power form, from each chunk's cell, and each chunk's slot there
/// (`u32::MAX` for none): single-cell lattices, and cells holding at least
/// [`POWER_FORM_CHUNKS`] chunks, [`POWER_FORM_RUN`] in a row on average. Chunks that mix
/// cells never are.
pub(super) fn power_slots(chunk_cells: &[[u8; 4]], cell_count: usize) -> (Vec<[u32; 3]>, Vec<u32>) {
    // Per cell: chunks, and runs of consecutive chunks.
    let mut chunks_in = HashMap::<[u8; 4], [usize; 2]>::new();
    for (i, c) in chunk_cells.iter().enumerate() {
        let count = chunks_in.entry(*c).or_default();
        count[0] += 1;
        if i == 0 || chunk_cells[i - 1] != *c {
            count[1] += 1;
        }
    }
    let mut slots = HashMap::new();
    let mut cells = Vec::new();
    let chunk_slots = chunk_cells
        .iter()
        .map(|c| {
            let [chunks, runs] = chunks_in[c];
            let few = chunks < POWER_FORM_CHUNKS || chunks < POWER_FORM_RUN * runs;
            if mixes_cells(*c) || (cell_count > 1 && few) {
                return u32::MAX;
            }
            *slots.entry(*c).or_insert_with(|| {
                cells.push([c[0] as u32, c[1] as u32, c[2] as u32]);
                cells.len() as u32 - 1
            })
        })
        .collect();
    (cells, chunk_slots)
}

#[cfg(test)]
mod tests {
    use glam::{UVec3, Vec3};

    use super::{Cells, LANES, mixes_cells};
    use crate::{AxisBasis, Binding, Frame, Lattice};

    /// `points` random (xorshift), so cells come in no order.
    fn random_points(n: usize) -> Vec<Vec3> {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut unit = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        (0..n).map(|_| Vec3::new(unit(), unit(), unit())).collect()
    }

    /// Checks a binding of `points` to a cubic lattice of `divisions`: `order` is a
    /// permutation that moves no point out of its block of `block`; every chunk is one to
    /// sixteen points of one block and of the cell it names (or, if it mixes cells, of
    /// the row along u it names, in order of k); no cell leaves sixteen points or more
    /// to mixed chunks. Returns the number of mixed chunks.
    fn check_layout(divisions: u32, points: &[Vec3], block: usize) -> usize {
        let frame = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
        let bases = [AxisBasis::CUBIC_BSPLINE; 3];
        let lattice = Lattice::with_bases(frame, UVec3::splat(divisions), bases).unwrap();
        let b = Binding::new(&lattice, points).unwrap();
        let per_lane = b.chunk_cells.iter().any(|c| mixes_cells(*c));
        let layout = Cells {
            spans: [divisions - 2; 3],
            per_lane,
        };
        assert_eq!(layout.sort_block(), block);
        let order = b.order.as_ref().expect("random points are reordered");
        let mut seen = vec![false; points.len()];
        for (k, &i) in order.iter().enumerate() {
            assert_eq!(k / block, i as usize / block, "point {i} left its block");
            assert!(!std::mem::replace(&mut seen[i as usize], true));
        }
        let cell = |i: u32| {
            let stu = frame.local(points[i as usize]);
            [0, 1, 2].map(|a| AxisBasis::CUBIC_BSPLINE.cell(divisions, stu[a]) as u8)
        };
        let mut mixed = 0;
        let mut left_to_mixed = std::collections::HashMap::<(usize, [u8; 3]), usize>::new();
        for ch in 0..b.chunk_starts.len() - 1 {
            let (start, end) = (b.chunk_starts[ch] as usize, b.chunk_starts[ch + 1] as usize);
            assert!((1..=LANES).contains(&(end - start)));
            assert_eq!(start / block, (end - 1) / block);
            let c = b.chunk_cells[ch];
            if mixes_cells(c) {
                mixed += 1;
                let ks: Vec<u8> = order[start..end].iter().map(|&i| cell(i)[2]).collect();
                assert!(ks.is_sorted(), "{ks:?}");
                assert_eq!([ks[0], ks[ks.len() - 1]], [c[2], c[2] + c[3]]);
                for &i in &order[start..end] {
                    assert_eq!(cell(i)[..2], c[..2]);
                    *left_to_mixed.entry((start / block, cell(i))).or_default() += 1;
                }
            } else {
                for &i in &order[start..end] {
                    assert_eq!(cell(i), [c[0], c[1], c[2]]);
                }
            }
        }
        assert!(left_to_mixed.values().all(|&n| n < LANES));
        mixed
    }

    /// 16 control points along each axis, 2,197 cells: with AVX-512, rows along u share
    /// chunks, in blocks of 169 rows × 64 points; otherwise one cell a chunk, in blocks of
    /// 64 Ki.
    #[test]
    fn many_cells_share_chunks_by_row() {
        let points = random_points(200_000);
        if crate::simd_level() == crate::SimdLevel::Avx512 {
            assert!(check_layout(15, &points, 169 * 64) > 0);
        } else {
            assert_eq!(check_layout(15, &points, 64 * 1024), 0);
        }
    }

    /// The same lattice with points that come in runs of one cell (sorted by cell, then
    /// the runs of 32 in reverse): one cell a chunk, in blocks of 64 Ki, as for few cells.
    #[test]
    fn points_in_runs_of_a_cell_keep_chunks_of_one_cell() {
        let mut points = random_points(200_000);
        points.sort_by_key(|p| (*p * 13.0).floor().as_uvec3().to_array());
        let mut runs: Vec<&[Vec3]> = points.chunks(32).collect();
        runs.reverse();
        let points: Vec<Vec3> = runs.concat();
        assert_eq!(check_layout(15, &points, 64 * 1024), 0);
    }

    /// 8 control points along each axis, 125 cells: one cell a chunk, blocks of 8 Ki.
    #[test]
    fn few_cells_fill_chunks_of_their_own() {
        assert_eq!(check_layout(7, &random_points(50_000), 8 * 1024), 0);
    }
}
