//! The worked examples of docs/theory.md, shared by the figures (`src/main.rs`)
//! and the checks of the numbers the guide quotes (`tests/theory.rs`): one source for both.

use ffd_core::{AxisBasis, Frame, Lattice};
use glam::{UVec3, Vec2, Vec3};

/// The unit cube with `divisions` on every axis and one basis.
pub fn cube(divisions: u32, basis: AxisBasis) -> Lattice {
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    Lattice::with_bases(f, UVec3::splat(divisions), [basis; 3]).unwrap()
}

/// The pulled point of the slice examples and its displacement.
pub const PULLED: UVec3 = UVec3::new(2, 1, 0);
pub const PULL: Vec3 = Vec3::new(0.2, 0.35, 0.0);
/// The NURBS weight the slice examples give the pulled point.
pub const SLICE_WEIGHT: f32 = 4.0;
/// The locality example's move of its interior point (2, 2).
pub const LOCAL_PULL: Vec3 = Vec3::new(0.12, 0.12, 0.0);
/// The volume example's sphere: rings × segments.
pub const SPHERE_RINGS: u32 = 24;
pub const SPHERE_SEGMENTS: u32 = 48;
/// The volume example's bulge: the interior points pushed out by this factor.
pub const BULGE_FACTOR: f32 = 2.0;

/// The slice examples: a 4 × 4 × 2 lattice on the unit cube (l = m = 3, n = 1), the
/// control point (2, 1) (both its k copies) pulled by [`PULL`], and optionally given a
/// NURBS weight. Seen in the slice u = ½.
pub fn slice_lattice(bases: [AxisBasis; 3], weight: Option<f32>, pulled: bool) -> Lattice {
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    let mut l = Lattice::with_bases(f, UVec3::new(3, 3, 1), bases).unwrap();
    for k in 0..2 {
        let ijk = UVec3::new(PULLED.x, PULLED.y, k);
        if pulled {
            l.set_point(ijk, l.point(ijk) + PULL);
        }
        if let Some(w) = weight {
            l.set_weight(ijk, w).unwrap();
        }
    }
    l
}

pub const BERNSTEIN: [AxisBasis; 3] = [AxisBasis::Bernstein; 3];
/// Quadratic B-splines in the slice, Bernstein (linear) across it.
pub const QUADRATIC: [AxisBasis; 3] = [
    AxisBasis::BSpline { degree: 2 },
    AxisBasis::BSpline { degree: 2 },
    AxisBasis::Bernstein,
];

/// The locality example: an 8 × 8 × 2 lattice (l = m = 7, n = 1) with the interior point
/// (2, 2) pulled by (0.12, 0.12, 0): a cubic B-spline moves only the region near it, a
/// Bernstein lattice of the same size moves all of it.
pub fn local_lattice(basis: AxisBasis) -> Lattice {
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    let mut l =
        Lattice::with_bases(f, UVec3::new(7, 7, 1), [basis, basis, AxisBasis::Bernstein]).unwrap();
    for k in 0..2 {
        let ijk = UVec3::new(2, 2, k);
        l.set_point(ijk, l.point(ijk) + LOCAL_PULL);
    }
    l
}

/// The direct-manipulation example: the Bernstein slice lattice, a point of a circle
/// (centre (½, ½), radius 0.3) grabbed at [`GRAB`] and dragged to [`GRAB_TARGET`], with
/// the control points of largest weight there pinned when `pinned` (see [`pinned_near`]).
pub const GRAB: Vec3 = Vec3::new(0.8, 0.5, 0.5);
pub const GRAB_TARGET: Vec3 = Vec3::new(1.0, 0.6, 0.5);

/// The pins of the example: P31 and P32 (both layers u), the two points of largest weight
/// at the grabbed point, so that the others must make up for them (pins far from the
/// handle, such as the left column, barely change the solution: 0.32798 → 0.32803).
pub fn pinned_near() -> Vec<UVec3> {
    [1, 2]
        .into_iter()
        .flat_map(|j| (0..2).map(move |k| UVec3::new(3, j, k)))
        .collect()
}

pub fn dragged(pinned: bool) -> Lattice {
    let mut l = slice_lattice(BERNSTEIN, None, false);
    let pins = if pinned { pinned_near() } else { Vec::new() };
    l.drag_points(&[(GRAB, GRAB_TARGET)], &pins).unwrap();
    l
}

/// The volume example: a 4 × 4 × 4 Bernstein lattice around the unit sphere (padding
/// 0.08 of its size, as the demo fits it), its 8 interior control points pushed outwards
/// from the centre by the factor 1 + d (a bulge).
pub fn sphere_lattice(d: f32) -> Lattice {
    let f = Frame::from_aabb_padded(Vec3::splat(-1.0), Vec3::splat(1.0), 0.08).unwrap();
    let mut l = Lattice::new(f, UVec3::splat(3)).unwrap();
    for ijk in bulged() {
        l.set_point(ijk, l.point(ijk) * (1.0 + d));
    }
    l
}

/// The interior points the bulge moves (pinned when the volume is restored).
pub fn bulged() -> Vec<UVec3> {
    (0..8)
        .map(|n| UVec3::new(1 + (n & 1), 1 + ((n >> 1) & 1), 1 + ((n >> 2) & 1)))
        .collect()
}

/// A UV sphere of radius 1 (closed, counter-clockwise outside): positions and triangles.
pub fn sphere(rings: u32, segments: u32) -> (Vec<Vec3>, Vec<u32>) {
    let mut p = vec![Vec3::Y];
    for r in 1..rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..segments {
            let phi = std::f32::consts::TAU * s as f32 / segments as f32;
            p.push(Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                -theta.sin() * phi.sin(),
            ));
        }
    }
    p.push(Vec3::NEG_Y);
    let ring = |r: u32, s: u32| 1 + (r - 1) * segments + s % segments;
    let mut t = Vec::new();
    let last = p.len() as u32 - 1;
    for s in 0..segments {
        t.extend([0, ring(1, s), ring(1, s + 1)]);
        t.extend([last, ring(rings - 1, s + 1), ring(rings - 1, s)]);
    }
    for r in 1..rings - 1 {
        for s in 0..segments {
            let (a, b, c, d) = (
                ring(r, s),
                ring(r, s + 1),
                ring(r + 1, s),
                ring(r + 1, s + 1),
            );
            t.extend([a, c, b, b, c, d]);
        }
    }
    (p, t)
}

/// The enclosed volume of the sphere deformed by `l`.
pub fn deformed_volume(l: &Lattice, p: &[Vec3], t: &[u32]) -> f32 {
    let moved: Vec<Vec3> = p.iter().map(|x| l.deform_point(*x)).collect();
    ffd_core::mesh_volume(&moved, t)
}

/// The cells the det(J) heat map paints per axis of the rest slice u = ½.
pub const DET_CELLS: u32 = 220;

/// The smallest and largest det(J) at the centres of the heat map's cells (the slice
/// u = ½ of `lattice`'s rest domain, [`DET_CELLS`] per axis): the ends of its colour scale.
pub fn det_range(lattice: &Lattice) -> (f32, f32) {
    let f = lattice.frame();
    let cell = 1.0 / DET_CELLS as f32;
    let mut range = (f32::INFINITY, f32::NEG_INFINITY);
    for y in 0..DET_CELLS {
        for x in 0..DET_CELLS {
            let stu = Vec3::new((x as f32 + 0.5) * cell, (y as f32 + 0.5) * cell, 0.5);
            let d = lattice.jacobian(f.world(stu)).determinant();
            range = (range.0.min(d), range.1.max(d));
        }
    }
    range
}

/// The conics example: one control polygon, end weights 1, the middle weight `w` of
/// [`CONIC_WEIGHTS`]: an ellipse arc (w < 1), a parabola (w = 1), a hyperbola arc (w > 1).
pub const CONIC_POLYGON: [Vec2; 3] = [
    Vec2::new(0.0, 0.0),
    Vec2::new(0.5, 1.0),
    Vec2::new(1.0, 0.0),
];

/// The middle weights the conics figure draws.
pub const CONIC_WEIGHTS: [f32; 3] = [0.5, 1.0, 2.0];

/// The rational quadratic Bézier curve on `p` with weights (1, w, 1) at `t`:
/// (B₀P₀ + w·B₁P₁ + B₂P₂) / (B₀ + w·B₁ + B₂), Bᵢ the quadratic Bernstein polynomials.
pub fn conic_point(p: [Vec2; 3], w: f32, t: f32) -> Vec2 {
    let b = [(1.0 - t) * (1.0 - t), 2.0 * t * (1.0 - t) * w, t * t];
    (p[0] * b[0] + p[1] * b[1] + p[2] * b[2]) / (b[0] + b[1] + b[2])
}

/// The demo's ball is the unit sphere; its lattice is fitted around the ball's box with
/// this padding (a fraction of the box's size on each side), as the demo does.
pub const BALL_PADDING: f32 = 0.08;

/// The demo's `bend` preset, written out (`tests/theory.rs` checks it against the demo's
/// own `Preset::Bend`): on the lattice around the ball, the control point with rest
/// parameters (s, t, u) moves by 0.9 |T| (s − ½)² along T/|T| and by −0.1 (s − ½) S. With
/// `top_weight`, the top layer (j = m) gets that NURBS weight (the demo's `--basis nurbs`).
pub fn bend_lattice(divisions: u32, basis: AxisBasis, top_weight: Option<f32>) -> Lattice {
    let f = Frame::from_aabb_padded(Vec3::splat(-1.0), Vec3::splat(1.0), BALL_PADDING).unwrap();
    let mut l = Lattice::with_bases(f, UVec3::splat(divisions), [basis; 3]).unwrap();
    let axes = f.axes();
    for a in 0..l.point_count() {
        let ijk = l.ijk_of(a);
        let rest = l.rest_point(ijk);
        let x = f.local(rest).x - 0.5;
        let up = axes.y_axis.normalize();
        l.set_point(
            ijk,
            rest + up * (0.9 * axes.y_axis.length() * x * x) - axes.x_axis * 0.1 * x,
        );
        if let (Some(w), true) = (top_weight, ijk.y == divisions) {
            l.set_weight(ijk, w).unwrap();
        }
    }
    l
}

/// How far a deformed lattice's object lags behind its control net: the control point
/// farthest from the image of its own rest position, and that distance.
pub fn largest_gap(l: &Lattice) -> (usize, f32) {
    (0..l.point_count())
        .map(|a| {
            (
                a,
                l.deform_point(l.rest_points()[a]).distance(l.points()[a]),
            )
        })
        .fold((0, 0.0), |best, x| if x.1 > best.1 { x } else { best })
}
