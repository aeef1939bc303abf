//! A binding's chunks through the kernel: eq. (3) for each, and the results moved to the
//! caller's slices (straight for full chunks in order, gathered and scattered otherwise).

use std::marker::PhantomData;

use glam::{Mat3, Vec3, Vec4};

use super::{Binding, DeformTargets, mixes_cells};
use crate::kernel::{self, LANES, Lane, Plan, Scratch, Simd};

impl Binding {
    /// Deforms chunks `range` with the best kernel this CPU has.
    pub(super) fn run(
        &self,
        plan: &Plan,
        io: &Io<'_>,
        range: std::ops::Range<usize>,
        derivs: bool,
    ) {
        kernel::dispatch(Deform {
            binding: self,
            plan,
            io,
            range,
            derivs,
        })
    }

    /// `MIXED`: some chunks mix cells along u (compiled out where none does, so that
    /// the other chunks' loop stays as lean as it was).
    #[inline(always)]
    fn run_chunks<S: Simd, const DERIVS: bool, const MIXED: bool>(
        &self,
        plan: &Plan,
        io: &Io<'_>,
        range: std::ops::Range<usize>,
    ) {
        let mut scratch = Scratch::take();
        for ch in range {
            let start = self.chunk_starts[ch] as usize;
            let count = self.chunk_starts[ch + 1] as usize - start;
            let c = self.chunk_cells[ch];
            // Where each lane goes in the caller's slices; a short chunk's extra lanes
            // point at its last point, to gather from, and are never written.
            let mut dst = [0usize; LANES];
            for (l, d) in dst.iter_mut().enumerate() {
                let k = start + l.min(count - 1);
                *d = self.order.as_ref().map_or(k, |o| o[k] as usize);
            }
            let stu = load_chunk(&self.stu, start);
            let rest = load_chunk(&self.rest, start);
            let r = plan.evaluate::<S, DERIVS>(
                &mut scratch,
                [c[0] as u32, c[1] as u32, c[2] as u32],
                self.chunk_slots[ch],
                MIXED && mixes_cells(c),
                &stu,
                &rest,
            );
            // A full chunk in the caller's order is sixteen consecutive Vec3s: move it with
            // SIMD shuffles instead of 48 scalar stores.
            let contiguous = self.order.is_none() && count == LANES;
            // SAFETY (all accesses below): `order` is a permutation of 0..len (or the
            // identity), so every index is in bounds and written by exactly one chunk of
            // one task; the rest slices have `len` entries (checked in `deform`). Vec3 is
            // three packed f32s, so sixteen in a row are 48.
            // SAFETY: as for this chunk's accesses above: indices in bounds, one writer each.
            unsafe {
                if contiguous {
                    S::store_xyz(
                        &r.pos,
                        &mut *(io.positions.add(start) as *mut [f32; 3 * LANES]),
                    );
                } else {
                    let pos = kernel::arr3!(|i| S::store(r.pos[i]));
                    scatter_vec3(io.positions, &dst[..count], &pos);
                }
            }
            if !DERIVS {
                continue;
            }
            if let Some((rest_n, out_n)) = io.normals {
                // SAFETY: as for this chunk's accesses above: indices in bounds, one writer each.
                unsafe {
                    if contiguous {
                        let n = S::load_xyz(&*(rest_n.add(start) as *const [f32; 3 * LANES]));
                        let n = kernel::transform_normals_v::<S>(&r.jac, n);
                        S::store_xyz(&n, &mut *(out_n.add(start) as *mut [f32; 3 * LANES]));
                    } else {
                        let n = gather_vec3(rest_n, &dst);
                        let n = kernel::transform_normals::<S>(&r.jac, &n);
                        scatter_vec3(out_n, &dst[..count], &n);
                    }
                }
            }
            if let Some((rest_t, out_t)) = io.tangents {
                let mut t = [[0.0; LANES]; 3];
                let mut w = [0.0; LANES];
                for l in 0..LANES {
                    // SAFETY: as for this chunk's accesses above: indices in bounds, one writer each.
                    let v = unsafe { *rest_t.add(dst[l]) };
                    (t[0][l], t[1][l], t[2][l], w[l]) = (v.x, v.y, v.z, v.w);
                }
                let t = kernel::transform_tangents::<S>(&r.jac, &t);
                for (l, &d) in dst[..count].iter().enumerate() {
                    let v = Vec4::new(t[0][l], t[1][l], t[2][l], w[l]);
                    // SAFETY: as for this chunk's accesses above: indices in bounds, one writer each.
                    unsafe { out_t.add(d).write(v) };
                }
            }
            if io.volume_ratios.is_some() || io.jacobians.is_some() {
                let jac = kernel::arr33!(|c, i| S::store(r.jac[c][i]));
                for (l, &d) in dst[..count].iter().enumerate() {
                    let j = kernel::jacobian_of_lane(&jac, l);
                    if let Some(out_d) = io.volume_ratios {
                        // SAFETY: as for this chunk's accesses above: indices in bounds, one writer each.
                        unsafe { out_d.add(d).write(j.determinant()) };
                    }
                    if let Some(out_j) = io.jacobians {
                        // SAFETY: as for this chunk's accesses above: indices in bounds, one writer each.
                        unsafe { out_j.add(d).write(j) };
                    }
                }
            }
        }
        scratch.give_back();
    }

    /// Adds one control point's influence on chunks `range` with the best kernel this CPU
    /// has ([`Binding::add_point_influence`]).
    pub(super) fn add_influence(
        &self,
        plan: &Plan,
        io: &Io<'_>,
        range: std::ops::Range<usize>,
        ijk: [usize; 3],
        delta: Vec3,
    ) {
        kernel::dispatch(AddInfluence {
            binding: self,
            plan,
            io,
            range,
            ijk,
            delta,
        })
    }

    #[inline(always)]
    fn delta_chunks<S: Simd>(
        &self,
        plan: &Plan,
        io: &Io<'_>,
        range: std::ops::Range<usize>,
        ijk: [usize; 3],
        delta: Vec3,
    ) {
        let mut scratch = Scratch::take();
        let d = [S::splat(delta.x), S::splat(delta.y), S::splat(delta.z)];
        for ch in range {
            let c = self.chunk_cells[ch];
            let cell = [c[0] as u32, c[1] as u32, c[2] as u32];
            let u_per_lane = mixes_cells(c);
            // A chunk that mixes cells spans c[3] more of them along u.
            if !plan.influences(cell, c[3] as usize, ijk) {
                continue;
            }
            let start = self.chunk_starts[ch] as usize;
            let count = self.chunk_starts[ch + 1] as usize - start;
            let stu = load_chunk(&self.stu, start);
            let w = plan.weight::<S>(&mut scratch, cell, u_per_lane, &stu, ijk);
            // SAFETY: as in `run_chunks`: every index is in bounds and owned by one chunk.
            unsafe {
                if self.order.is_none() && count == LANES {
                    let p = &mut *(io.positions.add(start) as *mut [f32; 3 * LANES]);
                    let v = S::load_xyz(p);
                    let v = kernel::arr3!(|a| S::fma(w, d[a], v[a]));
                    S::store_xyz(&v, p);
                } else {
                    let w = S::store(w);
                    for l in 0..count {
                        let k = start + l;
                        let i = self.order.as_ref().map_or(k, |o| o[k] as usize);
                        *io.positions.add(i) += delta * w[l];
                    }
                }
            }
        }
        scratch.give_back();
    }
}

/// Lanes `start..start + LANES` of three SoA arrays (padded by `LANES` copies of the last
/// point). A short chunk's extra lanes hold the next points, evaluated but never written.
#[inline(always)]
fn load_chunk(v: &[Vec<f32>; 3], start: usize) -> [Lane; 3] {
    kernel::arr3!(|a| {
        let lanes: &Lane = v[a][start..start + LANES]
            .try_into()
            .expect("the arrays are padded by LANES");
        *lanes
    })
}

/// Reads `src[idx[l]]` into lane `l`.
///
/// # Safety
/// Every index must be in bounds of the allocation behind `src`.
#[inline(always)]
unsafe fn gather_vec3(src: *const Vec3, idx: &[usize; LANES]) -> [Lane; 3] {
    let mut out = [[0.0; LANES]; 3];
    for (l, &i) in idx.iter().enumerate() {
        // SAFETY: guaranteed by the caller.
        let v = unsafe { *src.add(i) };
        (out[0][l], out[1][l], out[2][l]) = (v.x, v.y, v.z);
    }
    out
}

/// Writes lane `l` to `dst[idx[l]]` for each index given.
///
/// # Safety
/// Every index must be in bounds, and no other thread may access those elements.
#[inline(always)]
unsafe fn scatter_vec3(dst: *mut Vec3, idx: &[usize], v: &[Lane; 3]) {
    for (l, &i) in idx.iter().enumerate() {
        // SAFETY: guaranteed by the caller.
        unsafe { dst.add(i).write(Vec3::new(v[0][l], v[1][l], v[2][l])) };
    }
}

/// Raw views of the caller's slices, shared by the parallel tasks. It holds the slices'
/// borrow (`'a`), so the borrow checker keeps them alive and untouched while it exists.
pub(super) struct Io<'a> {
    positions: *mut Vec3,
    normals: Option<(*const Vec3, *mut Vec3)>,
    tangents: Option<(*const Vec4, *mut Vec4)>,
    volume_ratios: Option<*mut f32>,
    jacobians: Option<*mut Mat3>,
    borrow: PhantomData<&'a mut [Vec3]>,
}

// SAFETY: the pointers come from slices borrowed for `'a` (held by `borrow`), and tasks
// write disjoint indices (see `run_chunks`).
unsafe impl Send for Io<'_> {}
// SAFETY: as for `Send`: shared between tasks that write disjoint indices.
unsafe impl Sync for Io<'_> {}

impl<'a> Io<'a> {
    pub(super) fn new(t: DeformTargets<'a>) -> Self {
        Self {
            borrow: PhantomData,
            positions: t.positions.as_mut_ptr(),
            normals: t.normals.map(|(r, o)| (r.as_ptr(), o.as_mut_ptr())),
            tangents: t.tangents.map(|(r, o)| (r.as_ptr(), o.as_mut_ptr())),
            volume_ratios: t.volume_ratios.map(|o| o.as_mut_ptr()),
            jacobians: t.jacobians.map(|o| o.as_mut_ptr()),
        }
    }
}

/// [`Binding::deform`] on one task's chunks, for [`kernel::dispatch`].
struct Deform<'a> {
    binding: &'a Binding,
    plan: &'a Plan,
    io: &'a Io<'a>,
    range: std::ops::Range<usize>,
    derivs: bool,
}

impl kernel::WithSimd for Deform<'_> {
    type Output = ();

    #[inline(always)]
    fn run<S: Simd>(self) {
        let Self {
            binding,
            plan,
            io,
            range,
            derivs,
        } = self;
        match (derivs, binding.cells_per_lane) {
            (true, true) => binding.run_chunks::<S, true, true>(plan, io, range),
            (true, false) => binding.run_chunks::<S, true, false>(plan, io, range),
            (false, true) => binding.run_chunks::<S, false, true>(plan, io, range),
            (false, false) => binding.run_chunks::<S, false, false>(plan, io, range),
        }
    }
}

/// [`Binding::add_point_influence`] on one task's chunks, for [`kernel::dispatch`].
struct AddInfluence<'a> {
    binding: &'a Binding,
    plan: &'a Plan,
    io: &'a Io<'a>,
    range: std::ops::Range<usize>,
    ijk: [usize; 3],
    delta: Vec3,
}

impl kernel::WithSimd for AddInfluence<'_> {
    type Output = ();

    #[inline(always)]
    fn run<S: Simd>(self) {
        self.binding
            .delta_chunks::<S>(self.plan, self.io, self.range, self.ijk, self.delta)
    }
}
