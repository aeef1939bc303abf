//! The batch evaluator: eq. (3) for eight points at a time.
//!
//! Every quantity is a [`Lane`] of eight `f32`s, one per point, and every loop over lanes
//! is a fixed-length loop that the compiler turns into one SIMD instruction. The tensor
//! product of eq. (3) is contracted one axis at a time (k, then j, then i), so a 4×4×4
//! lattice costs 64 + 16 + 4 multiply-adds per component instead of 64 triple products.
//! All eight points of a chunk share the same B-spline cell (the binding sorts them so),
//! which lets each control point be broadcast to all lanes.
//!
//! Modules, from the bottom up: [`simd`] (the register type and the one runtime
//! dispatch), [`basis_lanes`] (one axis's basis functions), [`contract`] (the sums of
//! eq. 3), [`plan`] (a lattice flattened for evaluation, eq. 3 for a chunk) and
//! [`vectors`] (normals and tangents). None of them knows `Lattice`: `eval.rs` and
//! `binding.rs` build the plan.

mod basis_lanes;
mod contract;
mod plan;
pub(crate) mod simd;
mod vectors;

pub(crate) use plan::{Plan, Scratch};
pub(crate) use simd::{Simd, WithSimd, dispatch};
pub use simd::{SimdLevel, set_simd_limit, simd_level};
pub(crate) use vectors::{
    jacobian_of_lane, lanes_from_vec3, transform_normals, transform_normals_v, transform_tangents,
};

use crate::basis::{MAX_BSPLINE_DEGREE, MAX_DIVISIONS};

/// Points evaluated together.
pub(crate) const LANES: usize = 8;
/// One value per point of a chunk.
pub(crate) type Lane = [f32; LANES];
const MAX_TERMS: usize = MAX_DIVISIONS as usize + 1;
const MAX_KNOTS: usize = (MAX_DIVISIONS + MAX_BSPLINE_DEGREE + 2) as usize;

/// `[f(0), f(1), f(2)]`. Unlike `array::map`, always inlined, which matters: a SIMD value
/// passed through a non-inlined call leaves the AVX2 code path.
#[inline(always)]
pub(crate) fn arr3<T>(mut f: impl FnMut(usize) -> T) -> [T; 3] {
    [f(0), f(1), f(2)]
}

/// [`arr3`] for a 3×3 block.
#[inline(always)]
pub(crate) fn arr33<T>(mut f: impl FnMut(usize, usize) -> T) -> [[T; 3]; 3] {
    arr3(|a| arr3(|b| f(a, b)))
}
