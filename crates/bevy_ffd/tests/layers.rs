//! Stacks of layers on one mesh, against predictions composed in the test from each
//! layer's lattice (`ffd_core::Lattice::deform_point` and `jacobian` in that lattice's
//! space, mapped by the two `GlobalTransform`s): sequential F₂(F₁(X)), reordered
//! F₁(F₂(X)), additive X + Σ(F_k(X) − X), a layer at half strength, a sphere mask on a
//! layer entity, normals by the cofactor of J₂(Y₁)·J₁(X), a downstream fitted frame,
//! an `FfdTarget` in front of a layer, and the user's handle back when the layers go.

use bevy::mesh::Mesh3d;
use bevy::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{
    FfdCompose, FfdFrame, FfdLattice, FfdLayer, FfdLayerOf, FfdMask, FfdMaskSource, FfdProblems,
    FfdStack, FfdTarget, ProblemKind,
};

/// Two lattices: a squash over the whole sphere (explicit box, moved entity) and a bulge
/// over its top (fitted by default, so it fits the rest sphere).
fn lattices(app: &mut App) -> (Entity, Entity) {
    let squash = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2)).with_frame(FfdFrame::Explicit {
                origin: Vec3::splat(-1.2),
                s: Vec3::X * 2.4,
                t: Vec3::Y * 2.4,
                u: Vec3::Z * 2.4,
            }),
            Transform::from_xyz(0.1, 0.0, -0.1).with_rotation(Quat::from_rotation_y(0.3)),
        ))
        .id();
    let bulge = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::new(2, 3, 2)),
            Transform::from_xyz(0.0, 0.2, 0.0),
        ))
        .id();
    (squash, bulge)
}

/// Moves points of both lattices (after their first layout).
fn bend(app: &mut App, squash: Entity, bulge: Entity) {
    move_point(app, squash, UVec3::new(2, 2, 2), Vec3::new(0.3, -0.4, 0.1));
    move_point(app, squash, UVec3::new(1, 2, 1), Vec3::new(0.0, -0.5, 0.0));
    move_point(app, bulge, UVec3::new(1, 3, 1), Vec3::new(0.2, 0.4, -0.1));
    move_point(app, bulge, UVec3::new(1, 1, 1), Vec3::new(-0.1, 0.2, 0.3));
    app.update();
}

/// One layer's map in mesh space: (F(y), J(y)), from its lattice in lattice space.
fn layer(app: &App, lattice: Entity, mesh: Entity, y: Vec3) -> (Vec3, Mat3) {
    let l = lattice_state(app, lattice).lattice().unwrap();
    let to_lattice = mesh_to_lattice(app, lattice, mesh);
    let a = Mat3::from(to_lattice.matrix3);
    let (f, j) = l.deform_point_with_jacobian(to_lattice.transform_point3(y));
    (
        to_lattice.inverse().transform_point3(f),
        a.inverse() * j * a,
    )
}

fn spawn_mesh(app: &mut App) -> (Entity, Handle<Mesh>) {
    let source = add_mesh(app, sphere());
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), Transform::from_xyz(0.0, 0.1, 0.0)))
        .id();
    (mesh, source)
}

/// A layer of `lattice` at full strength on `mesh`.
fn add_layer(app: &mut App, lattice: Entity, mesh: Entity) -> Entity {
    app.world_mut()
        .spawn((FfdLayer::new(lattice), FfdLayerOf(mesh)))
        .id()
}

/// The rest vertices through `lattices` one after the other, at full strength.
fn chain(app: &App, mesh: Entity, lattices: &[Entity], rest: &[Vec3]) -> Vec<Vec3> {
    rest.iter()
        .map(|x| lattices.iter().fold(*x, |y, l| layer(app, *l, mesh, y).0))
        .collect()
}

/// A sphere under the squash and then the bulge lattice, laid out and bent: the app,
/// the lattices, the mesh, its source, and the two layer entities.
struct Stacked {
    app: App,
    squash: Entity,
    bulge: Entity,
    mesh: Entity,
    source: Handle<Mesh>,
    layers: [Entity; 2],
}

fn stacked() -> Stacked {
    let mut app = headless_app();
    let (squash, bulge) = lattices(&mut app);
    let (mesh, source) = spawn_mesh(&mut app);
    let layers = [
        add_layer(&mut app, squash, mesh),
        add_layer(&mut app, bulge, mesh),
    ];
    app.update();
    app.update();
    bend(&mut app, squash, bulge);
    Stacked {
        app,
        squash,
        bulge,
        mesh,
        source,
        layers,
    }
}

fn check(got: &[Vec3], want: &[Vec3], tol: f32, what: &str) {
    let d = max_distance(got, want);
    assert!(d < tol, "{what}: {d}");
}

#[test]
fn sequential_layers_compose_in_order_and_reorder() {
    let Stacked {
        mut app,
        squash,
        bulge,
        mesh,
        source,
        layers: [first, second],
    } = stacked();
    let rest = positions(&app, &source);
    let got = positions(&app, &mesh_handle(&app, mesh));
    let want = chain(&app, mesh, &[squash, bulge], &rest);
    check(&got, &want, 2e-5, "F2(F1(X))");
    // Both layers really move the sphere, and not the same way in either order.
    let one = chain(&app, mesh, &[squash], &rest);
    assert!(max_distance(&got, &one) > 0.02 && max_distance(&one, &rest) > 0.02);

    // Normals: the cofactor of J₂(Y₁)·J₁(X).
    let got_n = normals(&app, &mesh_handle(&app, mesh));
    let rest_n = normals(&app, &source);
    for (i, x) in rest.iter().enumerate() {
        let (y1, j1) = layer(&app, squash, mesh, *x);
        let (_, j2) = layer(&app, bulge, mesh, y1);
        let want = ffd_core::transform_normal(j2 * j1, rest_n[i]).normalize();
        assert!(
            got_n[i].distance(want) < 1e-4,
            "normal {i}: {} vs {want}",
            got_n[i]
        );
    }

    // Reordered: the bulge first.
    app.world_mut()
        .entity_mut(mesh)
        .insert_related::<FfdLayerOf>(0, &[second]);
    assert_eq!(
        app.world().get::<FfdStack>(mesh).unwrap().layers(),
        &[second, first]
    );
    app.update();
    let got = positions(&app, &mesh_handle(&app, mesh));
    let want = chain(&app, mesh, &[bulge, squash], &rest);
    check(&got, &want, 2e-5, "F1(F2(X))");

    // The fitted bulge lattice fits the rest sphere, not the squashed one: the padded box
    // of the rest vertices in its space.
    let to_bulge = mesh_to_lattice(&app, bulge, mesh);
    let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
    for p in &rest {
        let q = to_bulge.transform_point3(*p);
        (lo, hi) = (lo.min(q), hi.max(q));
    }
    let pad = 0.05 * (hi - lo).max_element();
    let frame = *lattice_state(&app, bulge)
        .control_lattice()
        .unwrap()
        .frame();
    assert!(
        frame.origin().distance(lo - pad) < 1e-5,
        "{}",
        frame.origin()
    );
}

#[test]
fn additive_layers_add_their_displacements() {
    let mut app = headless_app();
    let (squash, bulge) = lattices(&mut app);
    let (mesh, source) = spawn_mesh(&mut app);
    app.world_mut()
        .entity_mut(mesh)
        .insert(FfdCompose::Additive);
    app.world_mut()
        .spawn((FfdLayer::new(squash), FfdLayerOf(mesh)));
    let half = app
        .world_mut()
        .spawn((
            FfdLayer {
                lattice: bulge,
                strength: 0.5,
            },
            FfdLayerOf(mesh),
        ))
        .id();
    app.update();
    app.update();
    bend(&mut app, squash, bulge);
    let rest = positions(&app, &source);
    let got = positions(&app, &mesh_handle(&app, mesh));
    let predict = |app: &App, s: f32| -> Vec<Vec3> {
        rest.iter()
            .map(|x| {
                let (f1, _) = layer(app, squash, mesh, *x);
                let (f2, _) = layer(app, bulge, mesh, *x);
                *x + (f1 - *x) + (f2 - *x) * s
            })
            .collect()
    };
    check(&got, &predict(&app, 0.5), 2e-5, "X + D1 + D2/2");
    // Full strength: only that layer is evaluated again, the sum follows.
    app.world_mut().get_mut::<FfdLayer>(half).unwrap().strength = 1.0;
    app.update();
    let got = positions(&app, &mesh_handle(&app, mesh));
    check(&got, &predict(&app, 1.0), 2e-5, "X + D1 + D2");
    // A move of the first lattice alone.
    move_point(
        &mut app,
        squash,
        UVec3::new(0, 0, 0),
        Vec3::new(0.2, 0.2, 0.2),
    );
    app.update();
    let got = positions(&app, &mesh_handle(&app, mesh));
    check(&got, &predict(&app, 1.0), 2e-5, "after a move");
}

#[test]
fn half_strength_and_a_sphere_mask_on_a_layer() {
    let mut app = headless_app();
    let (squash, bulge) = lattices(&mut app);
    let (mesh, source) = spawn_mesh(&mut app);
    app.world_mut().spawn((
        FfdLayer {
            lattice: squash,
            strength: 0.5,
        },
        FfdLayerOf(mesh),
    ));
    // The mask in its own entity's space: a ball of radius 0.5 at (0, 0.8, 0) in the
    // world, the layer entity sitting at y = 0.8.
    let (radius, falloff) = (0.5, 0.4);
    app.world_mut().spawn((
        FfdLayer::new(bulge),
        FfdLayerOf(mesh),
        Transform::from_xyz(0.0, 0.8, 0.0),
        FfdMask::new(FfdMaskSource::Sphere {
            center: Vec3::ZERO,
            radius,
            falloff,
        }),
    ));
    app.update();
    app.update();
    bend(&mut app, squash, bulge);
    let rest = positions(&app, &source);
    let got = positions(&app, &mesh_handle(&app, mesh));
    // The mesh sits at y = 0.1: the ball's centre is at y = 0.7 in mesh space.
    let weight = |x: Vec3| {
        let d = (x.distance(Vec3::new(0.0, 0.7, 0.0)) - radius).max(0.0);
        let s = (d / falloff).min(1.0);
        1.0 - (3.0 * s * s - 2.0 * s * s * s)
    };
    let want: Vec<Vec3> = rest
        .iter()
        .map(|x| {
            let y1 = *x + (layer(&app, squash, mesh, *x).0 - *x) * 0.5;
            y1 + (layer(&app, bulge, mesh, y1).0 - y1) * weight(*x)
        })
        .collect();
    check(&got, &want, 2e-5, "half, then masked");
    assert!(rest.iter().any(|x| weight(*x) == 0.0) && rest.iter().any(|x| weight(*x) == 1.0));
}

#[test]
fn a_target_is_the_first_layer_and_the_handle_comes_back_when_all_go() {
    let mut app = headless_app();
    let (squash, bulge) = lattices(&mut app);
    let (mesh, source) = spawn_mesh(&mut app);
    app.world_mut().entity_mut(mesh).insert(FfdTarget(squash));
    let extra = add_layer(&mut app, bulge, mesh);
    app.update();
    app.update();
    bend(&mut app, squash, bulge);
    let rest = positions(&app, &source);
    let got = positions(&app, &mesh_handle(&app, mesh));
    let want = chain(&app, mesh, &[squash, bulge], &rest);
    check(&got, &want, 2e-5, "target, then layer");
    // The layer goes: the target alone, exactly as without layers.
    app.world_mut().entity_mut(extra).despawn();
    app.update();
    let got = positions(&app, &mesh_handle(&app, mesh));
    let want = predicted(&app, squash, mesh, &rest);
    check(&got, &want, 2e-5, "the target alone");
    // Only layers, and then none: the user's handle is back.
    app.world_mut().entity_mut(mesh).remove::<FfdTarget>();
    let only = add_layer(&mut app, bulge, mesh);
    app.update();
    app.update();
    assert_ne!(mesh_handle(&app, mesh), source, "bound by its layer");
    let got = positions(&app, &mesh_handle(&app, mesh));
    let want = chain(&app, mesh, &[bulge], &rest);
    check(&got, &want, 2e-5, "one layer");
    app.world_mut().entity_mut(only).despawn();
    app.update();
    assert_eq!(mesh_handle(&app, mesh), source);
}

#[test]
fn despawning_a_lattice_removes_its_layers() {
    let Stacked {
        mut app,
        squash,
        bulge,
        mesh,
        source,
        layers: [a, b],
    } = stacked();
    app.world_mut().entity_mut(squash).despawn();
    app.update();
    app.update();
    assert!(
        app.world().get_entity(a).is_err(),
        "the layer went with its lattice"
    );
    assert_eq!(app.world().get::<FfdStack>(mesh).unwrap().layers(), &[b]);
    let rest = positions(&app, &source);
    let got = positions(&app, &mesh_handle(&app, mesh));
    let want = chain(&app, mesh, &[bulge], &rest);
    check(&got, &want, 2e-5, "the bulge alone");
}

#[test]
fn a_layer_repointed_in_place_goes_with_its_new_lattice_only() {
    let Stacked {
        mut app,
        squash,
        bulge,
        mesh,
        layers: [a, b],
        ..
    } = stacked();
    // Layer a now reads the bulge, changed through `&mut FfdLayer` (no re-insert).
    app.world_mut().get_mut::<FfdLayer>(a).unwrap().lattice = bulge;
    app.update();
    // Its old lattice goes: nothing names it any more, both layers stay.
    app.world_mut().entity_mut(squash).despawn();
    app.update();
    assert!(
        app.world().get_entity(a).is_ok(),
        "a no longer names the squash"
    );
    assert_eq!(app.world().get::<FfdStack>(mesh).unwrap().layers(), &[a, b]);
    // Its new lattice goes: both layers naming it go with it.
    app.world_mut().entity_mut(bulge).despawn();
    app.update();
    assert!(app.world().get_entity(a).is_err() && app.world().get_entity(b).is_err());
}

#[test]
fn a_bad_layer_is_reported_on_the_layer() {
    let mut app = headless_app();
    let (squash, bulge) = lattices(&mut app);
    let (mesh, source) = spawn_mesh(&mut app);
    let good = add_layer(&mut app, squash, mesh);
    let nowhere = app.world_mut().spawn_empty().id();
    let bad = add_layer(&mut app, nowhere, mesh);
    app.update();
    app.update();
    let problems = app.world().resource::<FfdProblems>();
    assert!(problems.get(bad, ProblemKind::NotALattice).is_some());
    assert_eq!(
        positions(&app, &mesh_handle(&app, mesh)),
        positions(&app, &source)
    );
    // Pointed at a lattice, with a NaN strength: it counts as 0, and says so.
    *app.world_mut().get_mut::<FfdLayer>(bad).unwrap() = FfdLayer {
        lattice: bulge,
        strength: f32::NAN,
    };
    app.update();
    bend(&mut app, squash, bulge);
    let problems = app.world().resource::<FfdProblems>();
    assert!(problems.get(bad, ProblemKind::NotALattice).is_none());
    assert!(problems.get(bad, ProblemKind::NanStrength).is_some());
    assert!(problems.get(good, ProblemKind::NanStrength).is_none());
    let rest = positions(&app, &source);
    let want = chain(&app, mesh, &[squash], &rest);
    check(
        &positions(&app, &mesh_handle(&app, mesh)),
        &want,
        2e-5,
        "the NaN layer adds nothing",
    );
}

/// Over the exact budget, dragging one point of the last layer of a sequential stack (or
/// of any layer of an additive one) adds that point's influence to the positions, as for
/// one lattice: the exact prediction, with normals re-summed in the first still frame.
#[test]
fn a_drag_over_the_budget_adds_one_points_influence() {
    for compose in [FfdCompose::Sequential, FfdCompose::Additive] {
        let mut app = headless_app();
        app.world_mut()
            .resource_mut::<bevy_ffd::FfdSettings>()
            .exact_budget = std::time::Duration::ZERO;
        let (squash, bulge) = lattices(&mut app);
        let (mesh, source) = spawn_mesh(&mut app);
        app.world_mut().entity_mut(mesh).insert(compose);
        add_layer(&mut app, squash, mesh);
        add_layer(&mut app, bulge, mesh);
        app.update();
        app.update();
        bend(&mut app, squash, bulge);
        // Two more full updates: the cost is measured (and over the zero budget).
        for _ in 0..2 {
            move_point(&mut app, squash, UVec3::ZERO, Vec3::splat(0.01));
            move_point(&mut app, squash, UVec3::ONE, Vec3::splat(0.01));
            app.update();
        }
        let rest = positions(&app, &source);
        let normals_before = normals(&app, &mesh_handle(&app, mesh));
        // The last layer (sequential), or the first (additive: any layer may be dragged).
        let dragged = if compose == FfdCompose::Sequential {
            bulge
        } else {
            squash
        };
        move_point(
            &mut app,
            dragged,
            UVec3::new(1, 2, 1),
            Vec3::new(0.1, 0.2, -0.1),
        );
        app.update();
        let state = app.world().get::<bevy_ffd::FfdMeshState>(mesh).unwrap();
        assert!(!state.is_exact(), "{compose:?}: positions only");
        let want = |app: &App| -> Vec<Vec3> {
            match compose {
                FfdCompose::Sequential => chain(app, mesh, &[squash, bulge], &rest),
                FfdCompose::Additive => rest
                    .iter()
                    .map(|x| layer(app, squash, mesh, *x).0 + layer(app, bulge, mesh, *x).0 - *x)
                    .collect(),
            }
        };
        check(
            &positions(&app, &mesh_handle(&app, mesh)),
            &want(&app),
            2e-5,
            "incremental",
        );
        assert_eq!(
            normals(&app, &mesh_handle(&app, mesh)),
            normals_before,
            "normals lag"
        );
        // Still: re-summed exactly.
        app.update();
        let state = app.world().get::<bevy_ffd::FfdMeshState>(mesh).unwrap();
        assert!(state.is_exact(), "{compose:?}: exact again");
        check(
            &positions(&app, &mesh_handle(&app, mesh)),
            &want(&app),
            2e-5,
            "re-summed",
        );
        assert_ne!(normals(&app, &mesh_handle(&app, mesh)), normals_before);
    }
}
