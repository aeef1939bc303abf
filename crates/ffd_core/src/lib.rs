//! Free-Form Deformation of solid geometric models (Sederberg & Parry, SIGGRAPH 1986),
//! engine-free, on [`glam`].
//!
//! FFD embeds an object in a lattice of control points and bends space itself: move the
//! control points and every point inside follows smoothly. It takes three steps.
//!
//! 1. **Frame** (eq. 1). The lattice spans a parallelepiped X = X0 + sS + tT + uU. Every
//!    point X gets local coordinates (s, t, u) in [0, 1]³, from the cross-product formulas
//!    s = (T×U)·(X−X0) / ((T×U)·S) and cyclically ([`Frame::local`]).
//! 2. **Rest grid** (eq. 2). l+1, m+1, n+1 control points per axis sit at
//!    P_ijk = X0 + (i/l)S + (j/m)T + (k/n)U ([`Lattice::rest_point`]).
//! 3. **Deformation** (eq. 3). After the P_ijk move, a point goes to
//!    X_ffd = Σ_i B_i^l(s) Σ_j B_j^m(t) Σ_k B_k^n(u) P_ijk, with the Bernstein polynomials
//!    B_i^l(s) = C(l, i)(1−s)^(l−i) s^i ([`Lattice::deform_point`]).
//!
//! A worked example: on the unit cube with l = m = n = 1 (the eight corners), the point
//! (0.5, 0.5, 0.5) has s = t = u = ½ and every weight B_i(s)B_j(t)B_k(u) = ⅛. Lift the
//! corner P_111 by 1 and the centre rises by ⅛:
//!
//! ```
//! use ffd_core::{Binding, Lattice};
//! use glam::{UVec3, Vec3};
//!
//! let mut lattice = Lattice::from_aabb(Vec3::ZERO, Vec3::ONE, UVec3::ONE)?;
//! lattice.set_point(UVec3::ONE, Vec3::new(1.0, 1.0, 2.0));
//! let centre = lattice.deform_point(Vec3::splat(0.5));
//! assert!((centre - Vec3::new(0.5, 0.5, 0.625)).length() < 1e-6);
//!
//! // For meshes, bind the vertices once and re-deform after every move.
//! let vertices = vec![Vec3::splat(0.5), Vec3::new(1.0, 1.0, 1.0)];
//! let binding = Binding::new(&lattice, &vertices)?;
//! let mut out = vec![Vec3::ZERO; vertices.len()];
//! binding.deform_positions(&lattice, &mut out)?;
//! assert_eq!(out[1], Vec3::new(1.0, 1.0, 2.0)); // the corner follows its control point
//! # Ok::<(), ffd_core::FfdError>(())
//! ```
//!
//! Beyond the paper: per-axis clamped B-spline bases ([`AxisBasis::BSpline`], local
//! control), Blender's four lattice interpolations and its Lattice modifier, reproduced
//! to f32 rounding ([`AxisBasis::Blender`], [`blender`]), NURBS weights ([`Lattice::set_weight`]), exact Jacobians
//! ([`Lattice::jacobian`]) that transform normals by the cofactor matrix, a policy for
//! points outside the box ([`OutsidePolicy`]), and [`Binding`], a precomputed batch
//! evaluator that runs sixteen points per SIMD instruction (AVX-512; AVX2 and portable
//! paths too) on all cores.
//!
//! **Reading the code.** Start with [`reference`](mod@reference): eq. (1)–(3) written
//! exactly as the paper reads, one formula per line. Then `basis.rs` and `recurrence.rs`
//! (the Bernstein triangle and Cox–de Boor, once for f32 and f64), `frame.rs` (eq. 1) and
//! `lattice.rs` (eq. 2). The fast path is that reference made fast: `binding/` precomputes
//! (s, t, u) per point and groups points by B-spline cell (`binding/layout.rs`; on
//! lattices of many cells, by row of cells along u), and `kernel/` evaluates eq. (3) for
//! sixteen points at a time (`kernel/chunk.rs`), contracting the sum one axis at a time
//! (`kernel/contract.rs`), with B-spline bases as per-span polynomials fitted to
//! Cox–de Boor (`kernel/span_poly.rs`), eq. (3) in power form on cells that many points
//! share, summed by Horner's rule (`kernel/power_form.rs`), and the one CPU-feature
//! dispatch in `kernel/simd/`. `tests/reference.rs` checks the fast path against a literal
//! f64 evaluation for every basis and degree.
#![warn(missing_docs)]
// The one crate of the workspace with `unsafe`: the SIMD kernel (intrinsics behind
// runtime detection) and the binding's disjoint writes from parallel tasks. Every block
// says why it is sound (`clippy::undocumented_unsafe_blocks`, a workspace lint).
#![allow(unsafe_code)]

mod basis;
mod binding;
pub mod blender;
mod bounds;
pub mod direct;
mod error;
mod eval;
mod falloff;
mod frame;
mod kernel;
mod lattice;
mod layout;
mod polar;
mod recurrence;
pub mod reference;
mod resample;
pub mod soft;
mod volume;
pub mod weighting;

pub use basis::{
    AxisBasis, MAX_BSPLINE_DEGREE, MAX_DIVISIONS, bernstein, bernstein_all, bspline_nonzero,
};
pub use binding::{Binding, DeformTargets};
pub use error::{FfdError, all_finite};
pub use falloff::falloff;
pub use frame::Frame;
pub use kernel::{SimdLevel, set_simd_limit, simd_level};
pub use lattice::{Lattice, MAX_WEIGHT_RATIO, OutsidePolicy};
pub use layout::Layout;
pub use polar::polar_rotation;
pub use volume::{Shown, mesh_volume};
pub use weighting::{weighted, weighted_after, weighted_displacement, weighted_point};

/// n' ∝ cof(J)·n: how a normal transforms under a deformation with Jacobian `j`,
/// normalized. Unlike J·n it stays perpendicular to the deformed surface under
/// non-uniform stretch. Returns `n` unchanged where J is singular.
pub fn transform_normal(j: glam::Mat3, n: glam::Vec3) -> glam::Vec3 {
    let (c0, c1, c2) = (j.x_axis, j.y_axis, j.z_axis);
    // cof(J) = det(J)·J^(−T) has columns J₁×J₂, J₂×J₀, J₀×J₁.
    let v = c1.cross(c2) * n.x + c2.cross(c0) * n.y + c0.cross(c1) * n.z;
    v.try_normalize().unwrap_or(n)
}
