//! The WGSL deformation (`bevy_ffd::gpu::FFD_WGSL`, with the material's bindings) against
//! `ffd_core`: validated by naga everywhere, and run point by point in a compute shader
//! where a Vulkan adapter exists (Mesa's software driver is enough; without one, the
//! readback is skipped visibly: listed in `gpu_skips.txt` and counted by `.ci/run`, and
//! a failure where `FFD_REQUIRE_GPU` is set).

use bevy::math::{Mat3, UVec3, Vec3};
use bevy_ffd::gpu::GpuLattice;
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
        let packed = GpuLattice::with_blend(lattice, blend);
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
