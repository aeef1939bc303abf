//! The WGSL deformation (`bevy_ffd::gpu::FFD_WGSL`, with the material's bindings) against
//! `ffd_core`: validated by naga everywhere, and run point by point in a compute shader
//! where a Vulkan adapter exists (Mesa's software driver is enough; without one, the
//! readback is skipped visibly: listed in `gpu_skips.txt` and counted by `.ci/run`, and
//! a failure where `FFD_REQUIRE_GPU` is set).

use bevy::math::{Mat3, UVec3, Vec3};
use bevy_ffd::gpu::{GpuLattice, GpuStack};
use ffd_core::blender::Interpolation;
use ffd_core::{AxisBasis, Frame, Lattice, OutsidePolicy};

#[path = "support/compute.rs"]
mod compute;

#[test]
fn the_wgsl_parses_and_validates() {
    for terms in [4, 8, 16, 65] {
        let source = compute::source(terms);
        let module = naga::front::wgsl::parse_str(&source).unwrap_or_else(|e| {
            panic!("{}", e.emit_to_string(&source));
        });
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("{}", e.emit_to_string(&source)));
    }
}

/// Lattices covering the bases, rational ones, and every outside policy.
fn lattices() -> Vec<Lattice> {
    let frame = Frame::new(
        Vec3::new(-1.0, 0.5, 2.0),
        Vec3::new(2.0, 0.3, 0.0),
        Vec3::new(-0.2, 1.5, 0.1),
        Vec3::new(0.0, 0.2, 1.8),
    )
    .unwrap();
    let mut out = Vec::new();
    for (d, bases, rational, outside) in [
        (
            UVec3::splat(3),
            [AxisBasis::Bernstein; 3],
            false,
            OutsidePolicy::FollowBoundary,
        ),
        (
            UVec3::new(1, 2, 7),
            [AxisBasis::Bernstein; 3],
            true,
            OutsidePolicy::Unaffected,
        ),
        (
            UVec3::new(6, 5, 7),
            [AxisBasis::CUBIC_BSPLINE; 3],
            false,
            OutsidePolicy::FollowBoundary,
        ),
        (
            UVec3::new(4, 20, 5),
            [
                AxisBasis::BSpline { degree: 2 },
                AxisBasis::Bernstein,
                AxisBasis::BSpline { degree: 5 },
            ],
            true,
            OutsidePolicy::FollowBoundary,
        ),
        (
            UVec3::new(3, 4, 2),
            [
                AxisBasis::CUBIC_BSPLINE,
                AxisBasis::Bernstein,
                AxisBasis::Bernstein,
            ],
            false,
            OutsidePolicy::Falloff { distance: 0.4 },
        ),
        (
            UVec3::new(2, 3, 3),
            [AxisBasis::Bernstein; 3],
            true,
            OutsidePolicy::Falloff { distance: 0.7 },
        ),
        // Blender's interpolations (their end points repeat in the uploaded net), one
        // point along t, mixed with the crate's own bases.
        (
            UVec3::new(3, 0, 5),
            [
                AxisBasis::Blender(Interpolation::Cardinal),
                AxisBasis::Blender(Interpolation::Linear),
                AxisBasis::Blender(Interpolation::BSpline),
            ],
            false,
            OutsidePolicy::FollowBoundary,
        ),
        (
            UVec3::new(4, 2, 3),
            [
                AxisBasis::Blender(Interpolation::CatmullRom),
                AxisBasis::Bernstein,
                AxisBasis::CUBIC_BSPLINE,
            ],
            false,
            OutsidePolicy::Falloff { distance: 0.5 },
        ),
    ] {
        let mut l = Lattice::with_bases(frame, d, bases)
            .unwrap()
            .with_outside_policy(outside);
        if matches!(outside, OutsidePolicy::Falloff { .. }) {
            // Measured in another space than the frame's, as for a mesh under a scaled
            // lattice entity.
            l.set_distance_axes(Some(Mat3::from_diagonal(Vec3::new(1.0, 0.5, 2.0))));
        }
        for (i, p) in l.points_mut().iter_mut().enumerate() {
            let f = i as f32;
            *p += Vec3::new((f * 0.37).sin(), (f * 0.71).cos(), (f * 1.13).sin()) * 0.15;
        }
        if rational {
            let w = (0..l.point_count())
                .map(|i| 0.5 + (i % 5) as f32 * 0.4)
                .collect();
            l.set_weights(Some(w)).unwrap();
        }
        out.push(l);
    }
    out
}

/// Points inside, on the faces of, and outside the box, in (s, t, u).
fn samples() -> Vec<Vec3> {
    (0..300)
        .map(|i| {
            let f = i as f32 + 0.5;
            let mut p = Vec3::new(
                (f * 0.618).fract(),
                (f * 0.754).fract(),
                (f * 0.569).fract(),
            );
            match i % 6 {
                0 => p.x = 0.0,
                1 => p.y = 1.0,
                2 => p = p * 1.3 - Vec3::splat(0.15), // partly outside
                3 => p = p * 2.0 - Vec3::splat(0.5),  // far outside, beyond some falloffs
                _ => {}
            }
            p
        })
        .collect()
}

#[test]
fn the_wgsl_deforms_like_ffd_core() {
    let (n, t) = (compute::normal(), compute::tangent());
    let mut worst = [0.0f32; 4];
    let all = lattices();
    // Each lattice whole, and half of it (X + ½(F(X) − X): strength on a weighted lattice).
    let cases = all.iter().flat_map(|l| [(l, 1.0f32), (l, 0.5)]);
    for (case, (lattice, blend)) in cases.enumerate() {
        let points: Vec<Vec3> = samples()
            .iter()
            .map(|s| lattice.frame().world(*s))
            .collect();
        let packed = GpuStack::single(GpuLattice::with_blend(lattice, blend));
        let control = bytemuck::cast_slice(&packed.control);
        // Arrays as short as the lattice allows, as the material has them.
        let Some(gpu) = compute::run(packed.terms, &packed.uniform, control, &points) else {
            compute::skipped("wgsl: the readback (naga still validated the module)");
            return;
        };
        for (i, x) in points.iter().enumerate() {
            let (full, j): (Vec3, Mat3) = lattice.deform_point_with_jacobian(*x);
            let want = *x + (full - *x) * blend;
            let j = Mat3::IDENTITY * (1.0 - blend) + j * blend;
            let got = Vec3::new(gpu[3 * i][0], gpu[3 * i][1], gpu[3 * i][2]);
            assert!(
                got.distance(want) < 2e-4,
                "case {case} point {i}: {got} vs {want}"
            );
            worst[0] = worst[0].max(got.distance(want));
            let det = gpu[3 * i][3];
            assert!(
                (det - j.determinant()).abs() < 2e-3 * j.determinant().abs().max(1.0),
                "case {case} point {i}: det {det} vs {}",
                j.determinant()
            );
            let normal = Vec3::new(gpu[3 * i + 1][0], gpu[3 * i + 1][1], gpu[3 * i + 1][2]);
            let want_n = ffd_core::transform_normal(j, n).normalize();
            assert!(
                normal.distance(want_n) < 1e-3,
                "case {case} point {i}: {normal} vs {want_n}"
            );
            let tangent = Vec3::new(gpu[3 * i + 2][0], gpu[3 * i + 2][1], gpu[3 * i + 2][2]);
            let want_t = (j * t).normalize();
            assert!(
                tangent.distance(want_t) < 1e-3 && gpu[3 * i + 2][3] == -1.0,
                "case {case} point {i}: tangent {tangent} vs {want_t}"
            );
            worst[1] = worst[1].max((det - j.determinant()).abs());
            worst[2] = worst[2].max(normal.distance(want_n));
            worst[3] = worst[3].max(tangent.distance(want_t));
        }
    }
    println!(
        "GPU against ffd_core, {} lattices x 300 points, whole and halved: position {:.1e}, det J {:.1e}, \
         normal {:.1e}, tangent {:.1e}",
        all.len(),
        worst[0],
        worst[1],
        worst[2],
        worst[3]
    );
}

/// A mask written out here: 1 − smoothstep over `falloff` of the distance from a ball
/// (`half.w` > 0: its radius, centre `half.xyz`) or a box (half extents `half.xyz`), in
/// the space `to_mask` takes x to; inverted if asked.
fn mask_weight(
    x: Vec3,
    to_mask: bevy::math::Affine3A,
    half: bevy::math::Vec4,
    falloff: f32,
    invert: bool,
) -> f32 {
    let q = to_mask.transform_point3(x);
    let d = if half.w > 0.0 {
        (q.distance(half.truncate()) - half.w).max(0.0)
    } else {
        (q.abs() - half.truncate()).max(Vec3::ZERO).length()
    };
    let s = (d / falloff).min(1.0);
    let w = 1.0 - s * s * (3.0 - 2.0 * s);
    if invert { 1.0 - w } else { w }
}

/// `ffd_deform_stack` against the composition written out here from `ffd_core`: two
/// layers (a blended B-spline lattice under an inverted box mask, a Bernstein one at
/// strength 0.7 under a sphere mask in a rotated, scaled space), sequential and additive;
/// positions, and normals by the cofactor of the chain's Jacobian with ∇m by central
/// differences.
#[test]
fn the_wgsl_stack_composes_like_the_cpu_path() {
    use bevy::math::{Affine3A, Quat, Vec4};
    use bevy_ffd::FfdMaskSource;
    use bevy_ffd::gpu::{GpuLayer, GpuMask};
    let all = lattices();
    let (first, second) = (&all[2], &all[0]);
    let (blend, strength) = (0.8, 0.7);
    let box_to = Affine3A::from_translation(Vec3::new(-0.5, -1.0, -2.5));
    let ball_to = Affine3A::from_scale_rotation_translation(
        Vec3::new(1.0, 0.7, 1.2),
        Quat::from_rotation_y(0.4),
        Vec3::new(0.3, -1.2, -2.0),
    );
    let (box_half, box_falloff) = (Vec4::new(0.6, 0.7, 0.5, 0.0), 0.5);
    let (ball, ball_falloff) = (Vec4::new(0.2, 0.3, 0.4, 0.5), 0.6);
    let layers = [
        GpuLayer {
            lattice: GpuLattice::with_blend(first, blend),
            strength: 1.0,
            mask: Some(GpuMask {
                source: FfdMaskSource::Box {
                    half_extents: box_half.truncate(),
                    falloff: box_falloff,
                },
                invert: true,
                mesh_to_mask: box_to,
            }),
        },
        GpuLayer {
            lattice: GpuLattice::new(second),
            strength,
            mask: Some(GpuMask {
                source: FfdMaskSource::Sphere {
                    center: ball.truncate(),
                    radius: ball.w,
                    falloff: ball_falloff,
                },
                invert: false,
                mesh_to_mask: ball_to,
            }),
        },
    ];
    let m1 = |x: Vec3| mask_weight(x, box_to, box_half, box_falloff, true);
    let m2 = |x: Vec3| mask_weight(x, ball_to, ball, ball_falloff, false);
    let grad = |m: &dyn Fn(Vec3) -> f32, x: Vec3| {
        let h = 1e-3;
        Vec3::from_array(std::array::from_fn(|c| {
            let mut e = Vec3::ZERO;
            e[c] = h;
            (m(x + e) - m(x - e)) / (2.0 * h)
        }))
    };
    let outer = |d: Vec3, g: Vec3| Mat3::from_cols(d * g.x, d * g.y, d * g.z);
    // One layer on y: (d = F_b(y) − y, J_b), with X + b(F − X) for the blended one.
    let f1 = |y: Vec3| {
        let (f, j) = first.deform_point_with_jacobian(y);
        (
            (f - y) * blend,
            Mat3::IDENTITY + (j - Mat3::IDENTITY) * blend,
        )
    };
    let f2 = |y: Vec3| second.deform_point_with_jacobian(y);
    let n = compute::normal();
    for additive in [false, true] {
        let stack = GpuStack::new(&layers, additive);
        let points: Vec<Vec3> = samples().iter().map(|s| first.frame().world(*s)).collect();
        let control = bytemuck::cast_slice(&stack.control);
        let Some(gpu) = compute::run(stack.terms, &stack.uniform, control, &points) else {
            compute::skipped("wgsl: the stack's readback (naga still validated the module)");
            return;
        };
        let (mut worst, mut worst_n, mut masked) = (0.0f32, 0.0f32, 0);
        for (i, x) in points.iter().enumerate() {
            let (w1, g1) = (m1(*x), grad(&m1, *x));
            let (w2, g2) = (strength * m2(*x), grad(&m2, *x) * strength);
            masked += usize::from(w1 > 0.0 && w1 < 1.0 || w2 > 0.0 && w2 < strength);
            let (d1, j1) = f1(*x);
            let y1 = *x + d1 * w1;
            let jy1 = Mat3::IDENTITY + (j1 - Mat3::IDENTITY) * w1 + outer(d1, g1);
            let (want, j) = if additive {
                let (f, j2) = f2(*x);
                let d2 = f - *x;
                (
                    *x + d1 * w1 + d2 * w2,
                    jy1 + (j2 - Mat3::IDENTITY) * w2 + outer(d2, g2),
                )
            } else {
                let (f, j2) = f2(y1);
                let d2 = f - y1;
                (
                    y1 + d2 * w2,
                    (Mat3::IDENTITY + (j2 - Mat3::IDENTITY) * w2) * jy1 + outer(d2, g2),
                )
            };
            let got = Vec3::new(gpu[3 * i][0], gpu[3 * i][1], gpu[3 * i][2]);
            assert!(
                got.distance(want) < 2e-4,
                "additive {additive}, point {i}: {got} vs {want}"
            );
            let got_n = Vec3::new(gpu[3 * i + 1][0], gpu[3 * i + 1][1], gpu[3 * i + 1][2]);
            let want_n = ffd_core::transform_normal(j, n).normalize();
            assert!(
                got_n.distance(want_n) < 2e-3,
                "additive {additive}, point {i}: normal {got_n} vs {want_n}"
            );
            worst = worst.max(got.distance(want));
            worst_n = worst_n.max(got_n.distance(want_n));
        }
        assert!(masked > 30, "{masked} points in a fade");
        println!(
            "GPU stack (additive {additive}) against ffd_core composed: position {worst:.1e}, normal {worst_n:.1e}"
        );
    }
}
