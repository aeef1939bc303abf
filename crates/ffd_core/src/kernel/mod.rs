//! The batch evaluator: eq. (3) for sixteen points at a time.
//!
//! Every quantity is a [`Lane`] of sixteen `f32`s, one per point: one AVX-512 register,
//! two AVX2 registers, or an array the compiler vectorizes as it can. The tensor
//! product of eq. (3) is contracted one axis at a time (k, then j, then i), so a 4×4×4
//! lattice costs 64 + 16 + 4 multiply-adds per component instead of 64 triple products.
//! All sixteen points of a chunk share the same B-spline cell (the binding sorts them so),
//! which lets each control point be broadcast to all lanes. On lattices of many cells a
//! chunk may instead share only a row of cells along u: each lane then looks its control
//! points up in a register holding the row ([`contract::CellPerLane`]).
//!
//! Where many points share a cell (always for Bernstein lattices up to degree 5, whose one
//! cell is the whole box), eq. (3) is summed in power form instead: the polynomial of
//! that cell, by Horner's rule, with no basis functions per chunk.
//!
//! Modules, from the bottom up: [`simd`] (the register type and the one runtime
//! dispatch), [`span_poly`] (B-spline bases as polynomials on each knot span),
//! [`basis_lanes`] (one axis's basis functions), [`contract`] (the sums of
//! eq. 3), [`power_form`] (eq. 3 as one polynomial per cell), [`plan`] (a lattice
//! flattened for evaluation), [`chunk`] (eq. 3 for a chunk) and [`vectors`] (normals and tangents).
//! None of them knows `Lattice`: `eval.rs` and `binding/` build the plan.

mod basis_lanes;
mod chunk;
mod contract;
mod plan;
mod power_form;
pub(crate) mod simd;
mod span_poly;
mod vectors;

pub(crate) use plan::{AxisPlan, Plan, Scratch};
pub(crate) use simd::{Simd, WithSimd, dispatch};
pub use simd::{SimdLevel, set_simd_limit, simd_level};
pub(crate) use vectors::{
    jacobian_of_lane, lanes_from_vec3, transform_normals, transform_normals_v, transform_tangents,
};

use crate::basis::MAX_DIVISIONS;

/// Points evaluated together.
pub(crate) const LANES: usize = 16;
/// One value per point of a chunk.
pub(crate) type Lane = [f32; LANES];

/// `T` aligned to a cache line: for tables of [`Lane`]s read once per chunk, so that no
/// lane's load straddles two lines.
#[repr(C, align(64))]
#[derive(Clone, Copy)]
pub(crate) struct CacheAligned<T>(pub(crate) T);

const MAX_TERMS: usize = MAX_DIVISIONS as usize + 1;

/// `arr3!(|a| e)` is `[e, e, e]` with `a` = 0, 1, 2: written out, not a closure, because
/// an intrinsic called from a closure is compiled without the trampoline's instruction
/// set and can end up as an out-of-line call (a closure does not inherit
/// `#[target_feature]` from code it is inlined into).
macro_rules! arr3 {
    (|$a:ident| $e:expr) => {
        [
            {
                let $a = 0usize;
                $e
            },
            {
                let $a = 1usize;
                $e
            },
            {
                let $a = 2usize;
                $e
            },
        ]
    };
}

/// [`arr3!`] for a 3×3 block: `arr33!(|a, b| e)`.
macro_rules! arr33 {
    (|$a:ident, $b:ident| $e:expr) => {
        $crate::kernel::arr3!(|$a| $crate::kernel::arr3!(|$b| $e))
    };
}

pub(crate) use {arr3, arr33};
