//! A deformed lattice and its target saved as a `DynamicScene` (RON) and loaded into a
//! fresh app deform the mesh identically.

use bevy::ecs::entity::EntityHashMap;
use bevy::mesh::Mesh3d;
use bevy::prelude::*;
use bevy::scene::serde::SceneDeserializer;
use bevy::scene::{DynamicScene, DynamicSceneBuilder, ScenePlugin};
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{FfdLayer, FfdLayerOf, FfdStack, FfdTargets};
use serde::de::DeserializeSeed;

fn scene_app() -> App {
    let mut app = headless_app_with(ScenePlugin);
    app.register_type::<Name>()
        .register_type::<ChildOf>()
        .register_type::<Children>()
        // Full apps register it through `reflect_auto_register`.
        .register_type::<Transform>();
    app
}

/// `entities` as a RON scene, with what a deformed scene needs: lattices and their
/// control points, targets and layers, transforms, names, and both sides of every
/// relationship (hooks are skipped on load).
fn save(app: &App, entities: Vec<Entity>) -> String {
    let scene = DynamicSceneBuilder::from_world(app.world())
        .deny_all()
        .allow_component::<FfdLattice>()
        .allow_component::<FfdControlPoint>()
        .allow_component::<FfdWeight>()
        .allow_component::<FfdTarget>()
        .allow_component::<FfdTargets>()
        .allow_component::<FfdLayer>()
        .allow_component::<FfdLayerOf>()
        .allow_component::<FfdStack>()
        .allow_component::<Transform>()
        .allow_component::<Name>()
        .allow_component::<ChildOf>()
        .allow_component::<Children>()
        .extract_entities(entities.into_iter())
        .build();
    let registry = app.world().resource::<AppTypeRegistry>().clone();
    scene.serialize(&registry.read()).unwrap()
}

/// The scene loaded into a fresh app: the app, the entity map, and a new sphere asset
/// (live handles do not serialise) for the caller to put on the mesh.
fn load(text: &str) -> (App, EntityHashMap<Entity>, Handle<Mesh>) {
    let mut fresh = scene_app();
    let source = add_mesh(&mut fresh, sphere());
    let registry = fresh.world().resource::<AppTypeRegistry>().clone();
    let loaded: DynamicScene = SceneDeserializer {
        type_registry: &registry.read(),
    }
    .deserialize(&mut ron::Deserializer::from_str(text).unwrap())
    .unwrap();
    let mut map = EntityHashMap::default();
    loaded.write_to_world(fresh.world_mut(), &mut map).unwrap();
    (fresh, map, source)
}

#[test]
fn a_deformed_lattice_round_trips_through_a_dynamic_scene() {
    let mut app = scene_app();
    let source = add_mesh(&mut app, sphere());
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::new(2, 3, 2)),
            Transform::from_xyz(1.0, 0.0, 0.5).with_rotation(Quat::from_rotation_y(0.5)),
        ))
        .id();
    let mesh = app
        .world_mut()
        .spawn((
            Mesh3d(source.clone()),
            Transform::from_xyz(1.2, 0.1, 0.4),
            FfdTarget(lattice),
        ))
        .id();
    app.update();
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 3, 1),
        Vec3::new(0.4, 0.3, 0.0),
    );
    let cp = control_point(&mut app, lattice, UVec3::new(1, 1, 1));
    app.world_mut().entity_mut(cp).insert(FfdWeight(2.5));
    app.update();
    let deformed = positions(&app, &mesh_handle(&app, mesh));

    // Save: the lattice, its control points, the target.
    let mut entities = vec![lattice, mesh];
    entities.extend(app.world().get::<Children>(lattice).unwrap().iter());
    let text = save(&app, entities);
    assert!(
        text.contains("P[2,3,1]"),
        "control points are saved by name"
    );

    // Load into a fresh app; live handles do not serialise, so the mesh is re-added.
    let (mut fresh, map, source2) = load(&text);
    let new_mesh = map[&mesh];
    let new_lattice = map[&lattice];
    assert_eq!(
        fresh.world().get::<FfdTarget>(new_mesh),
        Some(&FfdTarget(new_lattice)),
        "the target's entity is mapped"
    );
    fresh
        .world_mut()
        .entity_mut(new_mesh)
        .insert(Mesh3d(source2));
    fresh.update();
    fresh.update();
    let mut q = fresh.world_mut().query::<&FfdControlPoint>();
    assert_eq!(
        q.iter(fresh.world()).count(),
        3 * 4 * 3,
        "no duplicate points"
    );
    let again = positions(&fresh, &mesh_handle(&fresh, new_mesh));
    let d = max_distance(&again, &deformed);
    assert!(d < 1e-6, "the loaded scene deforms differently (by {d})");
}

#[test]
fn a_stack_of_layers_round_trips_with_its_order() {
    let mut app = scene_app();
    let source = add_mesh(&mut app, sphere());
    let a = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2)),
            Transform::from_xyz(0.2, 0.0, 0.0),
        ))
        .id();
    let b = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::new(1, 2, 1)),
            Transform::from_xyz(0.0, 0.3, 0.0),
        ))
        .id();
    let mesh = app.world_mut().spawn(Mesh3d(source.clone())).id();
    // Spawned a, b but ordered b, a: the order is the stack's, not the spawn order.
    let la = app
        .world_mut()
        .spawn((FfdLayer::new(a), FfdLayerOf(mesh)))
        .id();
    let lb = app
        .world_mut()
        .spawn((
            FfdLayer {
                lattice: b,
                strength: 0.7,
            },
            FfdLayerOf(mesh),
        ))
        .id();
    app.world_mut()
        .entity_mut(mesh)
        .insert_related::<FfdLayerOf>(0, &[lb]);
    app.update();
    move_point(&mut app, a, UVec3::new(2, 2, 1), Vec3::new(0.3, 0.3, 0.0));
    move_point(&mut app, b, UVec3::new(1, 2, 0), Vec3::new(-0.2, 0.4, 0.1));
    app.update();
    let deformed = positions(&app, &mesh_handle(&app, mesh));

    let mut entities = vec![a, b, mesh, la, lb];
    for l in [a, b] {
        entities.extend(app.world().get::<Children>(l).unwrap().iter());
    }
    let (mut fresh, map, source2) = load(&save(&app, entities));
    let new_mesh = map[&mesh];
    assert_eq!(
        fresh.world().get::<FfdStack>(new_mesh).unwrap().layers(),
        &[map[&lb], map[&la]],
        "the order survives"
    );
    assert_eq!(
        fresh.world().get::<FfdLayer>(map[&lb]).unwrap().lattice,
        map[&b],
        "the layer's lattice is mapped"
    );
    fresh
        .world_mut()
        .entity_mut(new_mesh)
        .insert(Mesh3d(source2));
    fresh.update();
    fresh.update();
    let again = positions(&fresh, &mesh_handle(&fresh, new_mesh));
    let d = max_distance(&again, &deformed);
    assert!(d < 1e-6, "the loaded stack deforms differently (by {d})");
}
