//! `FfdMask` on a mesh bound with `FfdTarget`: each vertex shows X + m·(F(X) − X), with
//! F from `ffd_core` (`testing::predicted`) and m computed here: painted weights 0, ½, 1
//! and inverted, a vertex-colour channel, weights averaged across a seam, a sphere mask
//! (its smoothstep written out here, moved by editing it), normals against the cofactor
//! of J' = I + m(J − I) + (F − X) ⊗ ∇m with ∇m by central differences, a bad mask, and
//! vertices with m = 0 left out of the work.

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Mesh3d, PrimitiveTopology};
use bevy::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{
    ATTRIBUTE_FFD_WEIGHT, ATTRIBUTE_FFD_WEIGHTS, FfdColorChannel, FfdLattice, FfdMask,
    FfdMaskSource, FfdProblems, FfdStats, FfdTarget, ProblemKind,
};

/// Points inside the unit ball (the lattice is fitted to them), with normals.
fn points() -> Vec<Vec3> {
    (0..40)
        .map(|i| {
            let f = i as f32 + 0.5;
            Vec3::new(
                (f * 0.618).fract(),
                (f * 0.754).fract(),
                (f * 0.569).fract(),
            ) * 1.6
                - Vec3::splat(0.8)
        })
        .collect()
}

fn point_mesh(points: &[Vec3]) -> Mesh {
    let normals: Vec<[f32; 3]> = points
        .iter()
        .map(|p| (*p + Vec3::new(0.3, 1.0, 0.2)).normalize().to_array())
        .collect();
    Mesh::new(PrimitiveTopology::PointList, RenderAssetUsages::default())
        .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, points.to_vec())
        .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, normals)
}

/// Binds `mesh` with `mask`, moves the centre control point and two others; returns the
/// app, lattice, mesh entity and source handle.
fn run(mesh: Mesh, mask: Option<FfdMask>) -> (App, Entity, Entity, Handle<Mesh>) {
    let mut app = headless_app();
    let source = add_mesh(&mut app, mesh);
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
    let mut e = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), FfdTarget(lattice)));
    if let Some(mask) = mask {
        e.insert(mask);
    }
    let mesh = e.id();
    app.update();
    app.update();
    move_point(&mut app, lattice, UVec3::ONE, Vec3::new(0.2, 0.3, -0.1));
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 2, 1),
        Vec3::new(-0.1, 0.2, 0.1),
    );
    app.update();
    (app, lattice, mesh, source)
}

/// X + m·(F(X) − X) for the mesh's rest vertices, F from ffd_core.
fn expected(app: &App, lattice: Entity, mesh: Entity, rest: &[Vec3], m: &[f32]) -> Vec<Vec3> {
    let full = predicted(app, lattice, mesh, rest);
    rest.iter()
        .zip(full)
        .zip(m)
        .map(|((x, f), m)| *x + (f - *x) * *m)
        .collect()
}

fn deformed(app: &App, mesh: Entity) -> Mesh {
    let handle = mesh_handle(app, mesh);
    app.world()
        .resource::<Assets<Mesh>>()
        .get(&handle)
        .unwrap()
        .clone()
}

#[test]
fn painted_weights_scale_the_deformation_and_invert_flips_them() {
    let rest = points();
    let painted: Vec<f32> = (0..rest.len())
        .map(|i| [0.0, 0.5, 1.0, 0.25][i % 4])
        .collect();
    for invert in [false, true] {
        let mesh = point_mesh(&rest).with_inserted_attribute(ATTRIBUTE_FFD_WEIGHT, painted.clone());
        let mask = FfdMask {
            source: FfdMaskSource::Attribute,
            invert,
        };
        let (app, lattice, entity, _) = run(mesh, Some(mask));
        let m: Vec<f32> = painted
            .iter()
            .map(|w| if invert { 1.0 - w } else { *w })
            .collect();
        let want = expected(&app, lattice, entity, &rest, &m);
        let copy = deformed(&app, entity);
        let got = read_vec3(&copy, Mesh::ATTRIBUTE_POSITION);
        assert!(max_distance(&got, &want) < 1e-5, "invert {invert}");
        // m = 0 is exactly at rest; m = 1 moved visibly.
        for (i, w) in m.iter().enumerate() {
            if *w == 0.0 {
                assert_eq!(got[i], rest[i], "vertex {i}");
            }
        }
        assert!(got[2].distance(rest[2]) > 0.01 || got[0].distance(rest[0]) > 0.01);
        // The weights are consumed: the copy does not carry them.
        assert!(!copy.contains_attribute(ATTRIBUTE_FFD_WEIGHT));
        // Only the vertices with m > 0 were deformed.
        let active = m.iter().filter(|w| **w > 0.0).count();
        assert_eq!(app.world().resource::<FfdStats>().vertices_deformed, active);
    }
}

/// A weight slot reads its own attribute (`FFD_WEIGHT_2`), not slot 0's, and the copy
/// drops only that one; a slot past the last is a bad mask.
#[test]
fn a_weight_slot_reads_its_own_attribute() {
    let rest = points();
    let slot2: Vec<f32> = (0..rest.len()).map(|i| [0.0, 1.0, 0.3][i % 3]).collect();
    let other = vec![1.0; rest.len()];
    let mesh = point_mesh(&rest)
        .with_inserted_attribute(ATTRIBUTE_FFD_WEIGHT, other)
        .with_inserted_attribute(ATTRIBUTE_FFD_WEIGHTS[2], slot2.clone());
    let (app, lattice, entity, _) = run(
        mesh.clone(),
        Some(FfdMask::new(FfdMaskSource::WeightSlot(2))),
    );
    let want = expected(&app, lattice, entity, &rest, &slot2);
    let copy = deformed(&app, entity);
    assert!(max_distance(&read_vec3(&copy, Mesh::ATTRIBUTE_POSITION), &want) < 1e-5);
    assert!(!copy.contains_attribute(ATTRIBUTE_FFD_WEIGHTS[2]));
    assert!(copy.contains_attribute(ATTRIBUTE_FFD_WEIGHT));
    let (app, _, entity, _) = run(mesh, Some(FfdMask::new(FfdMaskSource::WeightSlot(7))));
    let problems = app.world().resource::<FfdProblems>();
    assert!(problems.get(entity, ProblemKind::BadMask).is_some());
}

#[test]
fn one_vertex_colour_channel_is_the_weight() {
    let rest = points();
    let colors: Vec<[f32; 4]> = (0..rest.len())
        .map(|i| [0.9, (i % 3) as f32 * 0.5, 0.1, 1.0])
        .collect();
    let mesh = point_mesh(&rest).with_inserted_attribute(Mesh::ATTRIBUTE_COLOR, colors.clone());
    let mask = FfdMask::new(FfdMaskSource::VertexColor(FfdColorChannel::Green));
    let (app, lattice, entity, _) = run(mesh, Some(mask));
    let m: Vec<f32> = colors.iter().map(|c| c[1]).collect();
    let want = expected(&app, lattice, entity, &rest, &m);
    let copy = deformed(&app, entity);
    assert!(max_distance(&read_vec3(&copy, Mesh::ATTRIBUTE_POSITION), &want) < 1e-5);
    assert!(
        !copy.contains_attribute(Mesh::ATTRIBUTE_COLOR),
        "no tint from the mask"
    );
}

#[test]
fn split_vertices_at_a_seam_get_the_mean_weight() {
    // Vertex 5 is split: a copy at the end with another weight (a UV seam).
    let mut rest = points();
    rest.push(rest[5]);
    let mut painted = vec![1.0; rest.len()];
    painted[5] = 0.2;
    *painted.last_mut().unwrap() = 0.8;
    let mesh = point_mesh(&rest).with_inserted_attribute(ATTRIBUTE_FFD_WEIGHT, painted.clone());
    let (app, lattice, entity, _) = run(mesh, Some(FfdMask::new(FfdMaskSource::Attribute)));
    let got = read_vec3(&deformed(&app, entity), Mesh::ATTRIBUTE_POSITION);
    let last = rest.len() - 1;
    assert_eq!(got[5], got[last], "the seam does not tear");
    let mut m = painted;
    (m[5], m[last]) = (0.5, 0.5);
    let want = expected(&app, lattice, entity, &rest, &m);
    assert!(max_distance(&got, &want) < 1e-5);
}

/// The sphere mask written out: 1 inside, 1 − (3x² − 2x³) over the falloff.
fn sphere_weight(x: Vec3, center: Vec3, radius: f32, falloff: f32) -> f32 {
    let d = ((x - center).length() - radius).max(0.0);
    let s = (d / falloff).min(1.0);
    1.0 - (3.0 * s * s - 2.0 * s * s * s)
}

#[test]
fn a_sphere_mask_fades_moves_and_keeps_normals_exact() {
    let rest = points();
    let (center, radius, falloff) = (Vec3::new(0.3, 0.2, 0.0), 0.4, 0.4);
    let sphere = |center| {
        FfdMask::new(FfdMaskSource::Sphere {
            center,
            radius,
            falloff,
        })
    };
    let (mut app, lattice, entity, source) = run(point_mesh(&rest), Some(sphere(center)));
    let m: Vec<f32> = rest
        .iter()
        .map(|x| sphere_weight(*x, center, radius, falloff))
        .collect();
    assert!(
        m.iter().any(|w| *w > 0.05 && *w < 0.95),
        "some vertices are in the fade"
    );
    assert!(m.contains(&0.0) && m.contains(&1.0));
    let got = read_vec3(&deformed(&app, entity), Mesh::ATTRIBUTE_POSITION);
    assert!(max_distance(&got, &expected(&app, lattice, entity, &rest, &m)) < 1e-5);

    // Normals: the cofactor of J' = I + m(J − I) + (F − X) ⊗ ∇m, ∇m by differences.
    let state = lattice_state(&app, lattice);
    let l = state.lattice().unwrap().clone();
    let to_lattice = mesh_to_lattice(&app, lattice, entity);
    let a = Mat3::from(to_lattice.matrix3);
    let rest_normals = normals(&app, &source);
    let got_n = read_vec3(&deformed(&app, entity), Mesh::ATTRIBUTE_NORMAL);
    for (i, x) in rest.iter().enumerate() {
        let h = 1e-3;
        let grad = Vec3::from_array(std::array::from_fn(|c| {
            let mut e = Vec3::ZERO;
            e[c] = h;
            (sphere_weight(*x + e, center, radius, falloff)
                - sphere_weight(*x - e, center, radius, falloff))
                / (2.0 * h)
        }));
        let xl = to_lattice.transform_point3(*x);
        let j = a.inverse() * l.jacobian(xl) * a;
        let moved = predicted(&app, lattice, entity, &[*x])[0] - *x;
        let outer = Mat3::from_cols(moved * grad.x, moved * grad.y, moved * grad.z);
        let jm = Mat3::IDENTITY + (j - Mat3::IDENTITY) * m[i] + outer;
        let want = ffd_core::transform_normal(jm, rest_normals[i]).normalize();
        assert!(
            got_n[i].distance(want) < 2e-3,
            "vertex {i}: {} vs {want}",
            got_n[i]
        );
    }

    // Moved: the weights follow the sphere.
    let moved_center = Vec3::new(-0.3, -0.2, 0.1);
    *app.world_mut().get_mut::<FfdMask>(entity).unwrap() = sphere(moved_center);
    app.update();
    let m: Vec<f32> = rest
        .iter()
        .map(|x| sphere_weight(*x, moved_center, radius, falloff))
        .collect();
    let got = read_vec3(&deformed(&app, entity), Mesh::ATTRIBUTE_POSITION);
    assert!(max_distance(&got, &expected(&app, lattice, entity, &rest, &m)) < 1e-5);
}

#[test]
fn a_bad_mask_is_reported_and_the_mesh_keeps_its_shape() {
    let rest = points();
    // No FFD_WEIGHT attribute on the mesh.
    let (mut app, _, entity, _) = run(
        point_mesh(&rest),
        Some(FfdMask::new(FfdMaskSource::Attribute)),
    );
    let problems = app.world().resource::<FfdProblems>();
    assert!(problems.get(entity, ProblemKind::BadMask).is_some());
    let got = read_vec3(&deformed(&app, entity), Mesh::ATTRIBUTE_POSITION);
    assert_eq!(got, rest, "not deformed unmasked");
    // A usable mask clears it and deforms.
    *app.world_mut().get_mut::<FfdMask>(entity).unwrap() = FfdMask::new(FfdMaskSource::Box {
        half_extents: Vec3::splat(0.4),
        falloff: 0.2,
    });
    app.update();
    let problems = app.world().resource::<FfdProblems>();
    assert!(problems.get(entity, ProblemKind::BadMask).is_none());
    let got = read_vec3(&deformed(&app, entity), Mesh::ATTRIBUTE_POSITION);
    assert!(max_distance(&got, &rest) > 0.01);
    // Removing the mask deforms every vertex fully again.
    app.world_mut().entity_mut(entity).remove::<FfdMask>();
    app.update();
    let lattice = app.world().get::<FfdTarget>(entity).unwrap().0;
    let got = read_vec3(&deformed(&app, entity), Mesh::ATTRIBUTE_POSITION);
    let want = predicted(&app, lattice, entity, &rest);
    assert!(max_distance(&got, &want) < 1e-5);
}

/// Colours a game writes into the deformed copy (as the demo's volume view does) stay
/// through deformations: only an attribute a mask consumes is dropped.
#[test]
fn a_games_own_colours_on_the_copy_are_left_alone() {
    let rest = points();
    let (mut app, lattice, entity, _) = run(point_mesh(&rest), None);
    let copy = mesh_handle(&app, entity);
    let colors = vec![[1.0, 0.0, 0.0, 1.0]; rest.len()];
    app.world_mut()
        .resource_mut::<Assets<Mesh>>()
        .get_mut(&copy)
        .unwrap()
        .insert_attribute(Mesh::ATTRIBUTE_COLOR, colors);
    app.update();
    let before = app.world().resource::<ModifiedMeshes>().0;
    move_point(&mut app, lattice, UVec3::ONE, Vec3::new(0.0, 0.1, 0.0));
    app.update();
    // One rewrite, no removal and re-insertion of the colours.
    assert_eq!(app.world().resource::<ModifiedMeshes>().0, before + 1);
    assert!(deformed(&app, entity).contains_attribute(Mesh::ATTRIBUTE_COLOR));
}
