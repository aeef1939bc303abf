//! Blender's scenes in Bevy: the `.ffd.json` files that `tools/blender/make_reference.py`
//! wrote in Blender 5.0.1 (`ffd_core/tests/data/blender`), applied by [`FfdFromBlender`]
//! to entities laid out as Blender's glTF exporter lays them out (node `Name`s, Y-up:
//! (x, y, z) ↦ (x, z, −y), node transforms C·O·C⁻¹, each group in the attribute the
//! exporter named for it), must give
//! Blender's evaluated mesh, in Bevy's axes, to 1e-5 of the mesh's diagonal: one lattice,
//! rotated and scaled objects, two modifiers as a stack with a strength and an inverted
//! group, three modifiers on two groups (`_FFD_WEIGHT`, `_FFD_WEIGHT_1`), a lattice shared
//! by two meshes, and a keyframed lattice at every frame.

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Mesh3d, PrimitiveTopology};
use bevy::prelude::*;
use bevy_ffd::blender::{BLENDER_TO_BEVY, FfdBlenderLattice, to_bevy};
use bevy_ffd::testing::*;
use bevy_ffd::{ATTRIBUTE_FFD_WEIGHTS, FfdBlenderScene, FfdFromBlender, FfdLayerOf, FfdTarget};
use ffd_core::blender::{BlenderScene, MeshVertices, diagonal_error};

const DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../ffd_core/tests/data/blender"
);

fn read(name: &str, ext: &str) -> String {
    let path = format!("{DATA}/{name}.{ext}");
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The scene as the glTF export puts it under a root: per object a node (its name, its
/// transform in Bevy's axes) with one mesh child (the vertices in Bevy's axes, the first
/// vertex group's weights as `_FFD_WEIGHT`). Returns the app, the root and each object's
/// mesh entity by name.
fn spawn(name: &str) -> (App, Entity, Vec<(String, Entity)>) {
    let scene = BlenderScene::from_json(&read(name, "ffd.json")).unwrap();
    spawn_scene(scene, |object| format!("{object}.0"))
}

/// [`spawn`] for a scene read (or made) already, each primitive named by `primitive` from
/// its object's name (Bevy names a primitive without a material after its mesh, which
/// Blender names after the object: the same name as the node).
fn spawn_scene(
    scene: BlenderScene,
    primitive: impl Fn(&str) -> String,
) -> (App, Entity, Vec<(String, Entity)>) {
    let mut app = headless_app();
    let handle = app
        .world_mut()
        .resource_mut::<Assets<FfdBlenderScene>>()
        .add(FfdBlenderScene(scene.clone()));
    let root = app
        .world_mut()
        .spawn((Transform::default(), Visibility::default()))
        .id();
    let mut meshes = Vec::new();
    for object in &scene.objects {
        let node = Transform::from_matrix(
            BLENDER_TO_BEVY * object.matrix_world * BLENDER_TO_BEVY.inverse(),
        );
        let node = app
            .world_mut()
            .spawn((
                Name::new(object.name.clone()),
                node,
                Visibility::default(),
                ChildOf(root),
            ))
            .id();
        let positions: Vec<Vec3> = object.vertices.iter().map(|v| to_bevy(*v)).collect();
        let mut mesh = Mesh::new(PrimitiveTopology::PointList, RenderAssetUsages::default())
            .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions);
        // Each group in the attribute the exporter named for it (`_FFD_WEIGHT`, `_1`, …).
        for m in &object.modifiers {
            if let (Some(w), Some(name)) = (&m.weights, &m.weight_attribute) {
                let slot = name.strip_prefix("_FFD_WEIGHT").unwrap();
                let slot: usize = slot.strip_prefix('_').map_or(0, |k| k.parse().unwrap());
                mesh.insert_attribute(ATTRIBUTE_FFD_WEIGHTS[slot], w.clone());
            }
        }
        let mesh = add_mesh(&mut app, mesh);
        let e = app
            .world_mut()
            .spawn((
                Name::new(primitive(&object.name)),
                Mesh3d(mesh),
                ChildOf(node),
            ))
            .id();
        meshes.push((object.name.clone(), e));
    }
    app.world_mut()
        .entity_mut(root)
        .insert(FfdFromBlender { scene: handle });
    for _ in 0..4 {
        app.update();
    }
    (app, root, meshes)
}

/// Worst distance from Blender's mesh (in Bevy's axes) over the diagonal.
fn error(app: &App, mesh: Entity, blender: &[Vec3]) -> f32 {
    let want: Vec<Vec3> = blender.iter().map(|v| to_bevy(*v)).collect();
    diagonal_error(&positions(app, &mesh_handle(app, mesh)), &want).expect("one vertex each")
}

#[test]
fn blender_scenes_deform_in_bevy_as_in_blender() {
    for name in [
        "bspline_u4",
        "cardinal_vw4",
        "mixed_a",
        "weights_inverted",
        "strength_half",
        "strength_over",
        "transforms",
        "two_modifiers",
        "two_groups",
        "sized_first",
    ] {
        let (app, _, meshes) = spawn(name);
        let blender = MeshVertices::from_json(&read(name, "blender.json")).unwrap();
        let scene = BlenderScene::from_json(&read(name, "ffd.json")).unwrap();
        for (object, mesh) in &meshes {
            let want = blender.get(object).unwrap();
            let rest = &scene
                .objects
                .iter()
                .find(|o| &o.name == object)
                .unwrap()
                .vertices;
            // Blender moved it, and Bevy moved it the same way.
            assert!(diagonal_error(rest, want).unwrap() > 1e-3, "{name}");
            let e = error(&app, *mesh, want);
            println!("{name:>16} {object}: {e:.1e} of the diagonal");
            assert!(e <= 1e-5, "{name} {object}: {e:e}");
        }
    }
}

/// Two modifiers become a stack of two layers on the mesh (the second masked by the
/// group, inverted); the second mesh on the shared lattice gets a plain `FfdTarget`; one
/// lattice entity per Blender lattice.
#[test]
fn modifiers_become_layers_and_shared_lattices_one_entity() {
    let (mut app, root, meshes) = spawn("two_modifiers");
    let mesh = |name: &str| meshes.iter().find(|(n, _)| n == name).unwrap().1;
    let (cloud, other) = (mesh("Cloud"), mesh("Other"));
    let mut layers = app
        .world_mut()
        .query::<(&FfdLayerOf, Option<&bevy_ffd::FfdMask>)>();
    let of_cloud: Vec<_> = layers
        .iter(app.world())
        .filter(|(l, _)| l.0 == cloud)
        .map(|(_, m)| m.copied())
        .collect();
    assert_eq!(of_cloud.len(), 2);
    assert_eq!(
        of_cloud
            .iter()
            .filter(|m| m.is_some_and(|m| m.invert))
            .count(),
        1
    );
    let target = app.world().get::<FfdTarget>(other).unwrap().0;
    let mut lattices = app
        .world_mut()
        .query::<(Entity, &FfdBlenderLattice, &ChildOf)>();
    let all: Vec<_> = lattices
        .iter(app.world())
        .map(|(e, l, c)| (e, l.name.clone(), c.parent()))
        .collect();
    assert_eq!(all.len(), 2, "{all:?}");
    // No glTF nodes for the lattice objects here: under the root.
    assert!(all.iter().all(|(_, _, p)| *p == root));
    assert_eq!(all.iter().find(|(_, n, _)| n == "Twist").unwrap().0, target);
}

/// A keyframed lattice plays: at each exported frame the mesh is Blender's at that frame.
#[test]
fn lattice_animation_plays_in_step_with_blender() {
    let (mut app, _, meshes) = spawn("shape_keys");
    let frames = MeshVertices::frames_from_json(&read("shape_keys", "blender.json")).unwrap();
    assert_eq!(frames.len(), 12);
    let mesh = meshes[0].1;
    let mut q = app.world_mut().query::<&mut FfdBlenderLattice>();
    let fps = q.single(app.world()).unwrap().fps;
    let mut worst = 0.0f32;
    for (frame, blender) in &frames {
        {
            let mut player = q.single_mut(app.world_mut()).unwrap();
            player.playing = false;
            player.seconds = (*frame - 1) as f32 / fps;
        }
        app.update();
        app.update();
        let e = error(&app, mesh, blender.get("Cloud").unwrap());
        assert!(e <= 1e-5, "frame {frame}: {e:e}");
        worst = worst.max(e);
    }
    println!("12 frames: worst {worst:.1e} of the diagonal");
}

/// An `FfdLattice` with Blender bases made in code: a point moved deforms the sphere as
/// `ffd_core` predicts (positions and cofactor normals), an `FfdWeight` on another point
/// is ignored rather than freezing the lattice, and switching an axis to Bernstein and back
/// keeps every point's displacement.
#[test]
fn blender_bases_on_a_lattice_made_in_code() {
    use bevy_ffd::{FfdBasis, FfdInterpolation, FfdLattice, FfdWeight};
    let mut app = headless_app();
    let settings = FfdLattice::new(UVec3::new(3, 2, 0))
        .with_basis(FfdBasis::Blender(FfdInterpolation::Cardinal));
    let (lattice, mesh, source) = bound_sphere(&mut app, settings);
    let weighted = control_point(&mut app, lattice, UVec3::new(0, 1, 0));
    app.world_mut().entity_mut(weighted).insert(FfdWeight(2.0));
    move_point(
        &mut app,
        lattice,
        UVec3::new(3, 2, 0),
        Vec3::new(0.3, 0.4, -0.2),
    );
    app.update();
    let rest = positions(&app, &source);
    let got = positions(&app, &mesh_handle(&app, mesh));
    let want = predicted(&app, lattice, mesh, &rest);
    assert!(
        max_distance(&got, &want) < 1e-5,
        "{}",
        max_distance(&got, &want)
    );
    assert!(max_distance(&got, &rest) > 0.05, "the point moved nothing");
    assert!(
        lattice_state(&app, lattice)
            .lattice()
            .unwrap()
            .weights()
            .is_none()
    );
    // Bernstein along s (same divisions) and back: displacements kept point by point.
    for basis in [
        FfdBasis::Bernstein,
        FfdBasis::Blender(FfdInterpolation::Cardinal),
    ] {
        app.world_mut()
            .get_mut::<FfdLattice>(lattice)
            .unwrap()
            .bases[0] = basis;
        app.update();
        app.update();
    }
    let after = positions(&app, &mesh_handle(&app, mesh));
    assert!(
        max_distance(&after, &got) < 1e-5,
        "{}",
        max_distance(&after, &got)
    );
}

/// Blender's default names (object "Cube", mesh "Cube", no material): the primitive has the
/// node's name, and was collected twice (as the node's child and as itself), so every layer
/// was spawned twice and the mesh deformed twice.
#[test]
fn a_primitive_named_as_its_node_is_deformed_once() {
    for name in ["weights", "two_modifiers"] {
        let scene = BlenderScene::from_json(&read(name, "ffd.json")).unwrap();
        let layers: usize = scene.objects.iter().map(|o| o.modifiers.len()).sum();
        let (mut app, _, meshes) = spawn_scene(scene, str::to_owned);
        let blender = MeshVertices::from_json(&read(name, "blender.json")).unwrap();
        for (object, mesh) in &meshes {
            let e = error(&app, *mesh, blender.get(object).unwrap());
            assert!(e <= 1e-5, "{name} {object}: {e:e}");
        }
        let spawned = app
            .world_mut()
            .query::<&FfdLayerOf>()
            .iter(app.world())
            .count();
        assert!(
            spawned <= layers,
            "{name}: {spawned} layers for {layers} modifiers"
        );
    }
}

/// A negative modifier strength, which Blender applies (the vertices move the other way),
/// is carried: Bevy's mesh is what `ffd_core::blender` evaluates (strength −0.5 and −1.5).
#[test]
fn a_negative_strength_pushes_the_other_way_as_in_blender() {
    for strength in [-0.5, -1.5] {
        let mut scene = BlenderScene::from_json(&read("strength_half", "ffd.json")).unwrap();
        for o in &mut scene.objects {
            for m in &mut o.modifiers {
                m.strength = strength;
            }
        }
        let want: Vec<Vec<Vec3>> = scene
            .objects
            .iter()
            .map(|o| o.evaluate().unwrap())
            .collect();
        let (app, _, meshes) = spawn_scene(scene.clone(), |o| format!("{o}.0"));
        for ((object, mesh), want) in meshes.iter().zip(&want) {
            let rest = &scene
                .objects
                .iter()
                .find(|o| &o.name == object)
                .unwrap()
                .vertices;
            assert!(diagonal_error(rest, want).unwrap() > 1e-3);
            let e = error(&app, *mesh, want);
            assert!(e <= 1e-5, "{strength} {object}: {e:e}");
        }
    }
}

/// Frames at the two ends of i32 (once an overflow panic in `Update`) and a rate that is
/// not a positive number (once NaN in every control point).
#[test]
fn extreme_frames_and_bad_rates_neither_panic_nor_write_nan() {
    use bevy_ffd::blender::lattice_bundle;
    use ffd_core::blender::LatticeAnimation;
    let scene = BlenderScene::from_json(&read("shape_keys", "ffd.json")).unwrap();
    let mut lattice = scene.objects[0].modifiers[0].lattice.clone();
    let frames = lattice.animation.as_ref().unwrap().frames.clone();
    lattice.animation = Some(LatticeAnimation {
        frame_start: i32::MIN,
        frame_end: i32::MIN + frames.len() as i32 - 1,
        frames,
    });
    let (_, _, player, _) = lattice_bundle(&lattice, 24.0, i32::MAX).unwrap();
    assert!(player.frame_position().is_finite());
    assert!(
        player
            .points_at(player.frame_position())
            .iter()
            .all(|p| p.is_finite())
    );
    for fps in [0.0, -24.0, f32::NAN, f32::INFINITY] {
        let e = lattice_bundle(&lattice, fps, 1).unwrap_err();
        assert!(e.to_string().contains("frames per second"), "{fps}: {e}");
    }
    // A player whose rate is set to NaN in code stands at frame 0.
    let (_, _, mut player, _) = lattice_bundle(&lattice, 24.0, 1).unwrap();
    player.fps = f32::NAN;
    assert_eq!(player.frame_position(), 0.0);
    assert!(player.points_at(f32::NAN).iter().all(|p| p.is_finite()));
}
