//! Workspace-level check that the two crates agree: the plugin deforms a mesh exactly as
//! `ffd_core` evaluates eq. (3) for the same control points.

use bevy::mesh::{Mesh3d, VertexAttributeValues};
use bevy::prelude::*;
use bevy_ffd::prelude::*;

#[test]
fn plugin_and_core_agree_on_a_cuboid() {
    let mut app = bevy_ffd::testing::headless_app();
    let cube = app
        .world_mut()
        .resource_mut::<Assets<Mesh>>()
        .add(Cuboid::new(2.0, 1.0, 1.0));
    let lattice = app
        .world_mut()
        .spawn(
            FfdLattice::new(UVec3::new(1, 2, 3)).with_frame(FfdFrame::Explicit {
                origin: Vec3::new(-1.0, -0.5, -0.5),
                s: Vec3::X * 2.0,
                t: Vec3::Y,
                u: Vec3::Z,
            }),
        )
        .id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(cube.clone()), FfdTarget(lattice)))
        .id();
    app.update();
    app.update();
    let mut q = app
        .world_mut()
        .query::<(&FfdControlPoint, &mut Transform)>();
    for (p, mut t) in q.iter_mut(app.world_mut()) {
        if p.index == UVec3::new(1, 2, 3) {
            t.translation += Vec3::new(0.5, 0.5, 0.5);
        }
    }
    app.update();

    let mut core = ffd_core::Lattice::from_aabb(
        Vec3::new(-1.0, -0.5, -0.5),
        Vec3::new(1.0, 0.5, 0.5),
        UVec3::new(1, 2, 3),
    )
    .unwrap();
    core.set_point(
        UVec3::new(1, 2, 3),
        core.point(UVec3::new(1, 2, 3)) + Vec3::splat(0.5),
    );
    let meshes = app.world().resource::<Assets<Mesh>>();
    let get = |h: &Handle<Mesh>| match meshes
        .get(h)
        .unwrap()
        .attribute(Mesh::ATTRIBUTE_POSITION)
        .unwrap()
    {
        VertexAttributeValues::Float32x3(p) => p.iter().map(|p| Vec3::from(*p)).collect::<Vec<_>>(),
        _ => unreachable!(),
    };
    let rest = get(&cube);
    let deformed = get(&app.world().get::<Mesh3d>(mesh).unwrap().0);
    for (r, d) in rest.iter().zip(&deformed) {
        assert!((core.deform_point(*r) - *d).length() < 1e-5);
    }
    // The corner vertex (1, 0.5, 0.5) follows its control point P_123 exactly, to
    // (1.5, 1.0, 1.0); the opposite corner stays.
    for (r, d) in rest.iter().zip(&deformed) {
        if *r == Vec3::new(1.0, 0.5, 0.5) {
            assert!((*d - Vec3::new(1.5, 1.0, 1.0)).length() < 1e-6, "{d}");
        }
        if *r == Vec3::new(-1.0, -0.5, -0.5) {
            assert_eq!(*d, *r);
        }
    }
    assert!(rest.contains(&Vec3::new(1.0, 0.5, 0.5)));
}
