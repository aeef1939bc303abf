//! [`Binding::rebind`]: eq. (1) inverted again, in place, for points that moved but kept
//! their cells (a sequential layer's input, every frame the layer before it moves).
//!
//! Reads the new points and the binding's sort order; writes the binding's local
//! coordinates (s, t, u) and rest coordinates, bit for bit what [`Binding::new`] writes.

use glam::Vec3;

use super::Binding;
use crate::error::coordinates;
use crate::kernel::{self, LANES, Simd};
use crate::{FfdError, Frame, Lattice, all_finite};

impl Binding {
    /// Binds `points` in place of the points bound before: the same result as
    /// [`Binding::new`]`(lattice, points)`, bit for bit, made in place when there are as
    /// many points, for the same layout, each in the cell its predecessor was in (then
    /// the sort by cell and the chunks of the old binding hold as they are, and only the
    /// coordinates of eq. 1 are computed again, with no allocation); otherwise bound
    /// anew. For points that move a little from frame to frame: a layer deforming the
    /// output of a layer before it.
    ///
    /// # Errors
    /// As [`Binding::new`]; the binding is then left as it was.
    pub fn rebind(&mut self, lattice: &Lattice, points: &[Vec3]) -> Result<(), FfdError> {
        if points.len() != self.len || !self.fits(lattice) {
            *self = Self::new(lattice, points)?;
            return Ok(());
        }
        let frame = *lattice.frame();
        let bases = lattice.bases();
        let d = lattice.divisions();
        let single = [0, 1, 2].iter().all(|a| bases[*a].span_count(d[*a]) == 1);
        let n = self.len;
        // Eq. (1) inverted for every point, checked before anything is written.
        all_finite(points, "point")?;
        if !single {
            let cell = |stu: [f32; 3]| [0, 1, 2].map(|a| bases[a].cell(d[a], stu[a]));
            let source = |k: usize| self.order.as_ref().map_or(k, |o| o[k] as usize);
            for k in 0..n {
                let old = [self.stu[0][k], self.stu[1][k], self.stu[2][k]];
                if cell(frame.local(points[source(k)]).to_array()) != cell(old) {
                    *self = Self::new(lattice, points)?;
                    return Ok(());
                }
            }
        }
        match &self.order {
            // In the caller's order: sixteen points at a time in SIMD lanes
            // (`kernel::dispatch`; a layer's input is rebound every frame it moves).
            None => kernel::dispatch(Local {
                frame: &frame,
                points: &points[..n],
                stu: &mut self.stu,
                rest: &mut self.rest,
            }),
            // Sorted by cell: point by point in the bound order.
            Some(order) => {
                for (k, o) in order[..n].iter().enumerate() {
                    let p = points[*o as usize];
                    let stu = frame.local(p);
                    for a in 0..3 {
                        self.stu[a][k] = stu[a];
                        self.rest[a][k] = p[a];
                    }
                }
            }
        }
        // The padding: copies of the last point, as `new` makes it.
        for v in self.stu.iter_mut().chain(&mut self.rest) {
            let last = if n > 0 { v[n - 1] } else { 0.0 };
            v[n..].fill(last);
        }
        Ok(())
    }
}

/// Eq. (1) inverted, (s, t, u) = A⁻¹·(X − X0), for points in the caller's order, sixteen
/// to a chunk in SIMD lanes: the same products summed in the same order as
/// [`Frame::local`] (glam's matrix times vector, column by column), so bit for bit its
/// result; the rest coordinates copied beside them.
struct Local<'a> {
    frame: &'a Frame,
    points: &'a [Vec3],
    stu: &'a mut [Vec<f32>; 3],
    rest: &'a mut [Vec<f32>; 3],
}

impl kernel::WithSimd for Local<'_> {
    type Output = ();

    #[inline(always)]
    fn run<S: Simd>(self) {
        let Self {
            frame,
            points,
            stu,
            rest,
        } = self;
        let n = points.len();
        let (m, o) = (frame.inverse_axes(), frame.origin());
        // (Written out, no closures: a closure is compiled without the trampoline's
        // instruction set, and each intrinsic in it would become a call.)
        // Row a of A⁻¹ and the origin, in every lane.
        let mut rows = [[S::splat(0.0); 3]; 3];
        for a in 0..3 {
            rows[a] = [
                S::splat(m.x_axis[a]),
                S::splat(m.y_axis[a]),
                S::splat(m.z_axis[a]),
            ];
        }
        let origin = [S::splat(o.x), S::splat(o.y), S::splat(o.z)];
        let whole = n / LANES * LANES;
        let flat = coordinates(points);
        let mut start = 0;
        while start < whole {
            let chunk: &[f32; 3 * LANES] = flat[3 * start..3 * (start + LANES)]
                .try_into()
                .expect("a whole chunk");
            let x = S::load_xyz(chunk);
            let v = [
                S::sub(x[0], origin[0]),
                S::sub(x[1], origin[1]),
                S::sub(x[2], origin[2]),
            ];
            for a in 0..3 {
                let [c0, c1, c2] = rows[a];
                let s = S::add(S::add(S::mul(c0, v[0]), S::mul(c1, v[1])), S::mul(c2, v[2]));
                stu[a][start..start + LANES].copy_from_slice(&S::store(s));
                rest[a][start..start + LANES].copy_from_slice(&S::store(x[a]));
            }
            start += LANES;
        }
        for (k, p) in points.iter().enumerate().skip(whole) {
            let s = frame.local(*p);
            for a in 0..3 {
                stu[a][k] = s[a];
                rest[a][k] = p[a];
            }
        }
    }
}
