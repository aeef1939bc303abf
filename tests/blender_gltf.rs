//! The Blender hand-off end to end: `assets/blender/lattice_scene.glb` (Blender 5.0.1's
//! own glTF export of `tools/blender/make_example.py`'s scene, modifiers not applied)
//! loaded by Bevy's glTF loader, with `lattice_scene.ffd.json` applied by
//! `FfdFromBlender`, held at Blender frames 1, 12, 24 and 36, against Blender's evaluated
//! mesh at those frames (`lattice_scene.blender.json`, read with
//! `ffd_core::blender::MeshVertices`).
//!
//! The glTF exporter splits Blender's vertices at UV seams, so glTF vertex order is not
//! Blender's: each glTF vertex is matched to its Blender vertex by rest position (C·x, C:
//! Z-up to Y-up), and must carry that vertex's group weight in `_FFD_WEIGHT` (the exported
//! attribute, not vertex order, is what maps the mask) and end where Blender moved it, to
//! 1e-5 of the mesh's diagonal.

use bevy::gltf::GltfPlugin;
use bevy::prelude::*;
use bevy_ffd::blender::{FfdBlenderLattice, to_bevy};
use bevy_ffd::testing::{headless_app_with, mesh_handle, read_vec3};
use bevy_ffd::{ATTRIBUTE_FFD_WEIGHT, FfdFromBlender, FfdLayerOf};
use ffd_core::blender::{BlenderScene, MeshVertices, diagonal_error};

const ASSETS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/blender/lattice_scene");

fn read(ext: &str) -> String {
    std::fs::read_to_string(format!("{ASSETS}.{ext}")).unwrap()
}

/// Bevy's glTF loader and scenes, headless, with the example's scene spawned; returns
/// the app and the Suzanne mesh entity once its two layers are on.
fn load() -> (App, Entity) {
    let (app, meshes) = load_scene("lattice_scene", 2);
    (app, meshes[0])
}

/// Bevy's glTF loader and scenes, headless, with `assets/blender/{name}.glb` spawned and
/// its `.ffd.json` applied; returns the app and the meshes with layers, once `layers`
/// layers are on.
fn load_scene(name: &str, layers: usize) -> (App, Vec<Entity>) {
    let mut app = headless_app_with((
        // Every weight slot, as the README registers them (the glTF crate strips the
        // leading underscore of `_FFD_WEIGHT_k`).
        bevy_ffd::ATTRIBUTE_FFD_WEIGHTS
            .iter()
            .fold(GltfPlugin::default(), |p, a| {
                p.add_custom_vertex_attribute(a.name, *a)
            }),
        bevy::scene::ScenePlugin,
    ));
    app.init_asset::<StandardMaterial>()
        .init_asset::<Image>()
        .init_asset::<AnimationClip>();
    // What the glTF scene holds besides the mesh (no renderer registers them here).
    app.register_type::<MeshMaterial3d<StandardMaterial>>()
        .register_type::<Camera3d>()
        .register_type::<Camera>()
        .register_type::<Projection>()
        .register_type::<DirectionalLight>();
    let (scene, ffd) = {
        let assets = app.world().resource::<AssetServer>();
        (
            assets.load(GltfAssetLabel::Scene(0).from_asset(format!("blender/{name}.glb"))),
            assets.load(format!("blender/{name}.ffd.json")),
        )
    };
    app.world_mut()
        .spawn((SceneRoot(scene), FfdFromBlender { scene: ffd }));
    for _ in 0..2000 {
        app.update();
        let mut q = app.world_mut().query::<&FfdLayerOf>();
        let on: Vec<Entity> = q.iter(app.world()).map(|l| l.0).collect();
        if on.len() == layers {
            let mut meshes = on;
            meshes.sort();
            meshes.dedup();
            return (app, meshes);
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    panic!("the scene and its lattices did not come up");
}

#[test]
fn blenders_gltf_export_deforms_as_blender_does() {
    // Blender's vertices before the modifiers and the group's weights, as exported.
    let suzanne = BlenderScene::from_json(&read("ffd.json"))
        .unwrap()
        .objects
        .remove(0);
    let rest: Vec<Vec3> = suzanne.vertices.iter().map(|v| to_bevy(*v)).collect();
    let weights = suzanne
        .modifiers
        .iter()
        .find_map(|m| m.weights.clone())
        .unwrap();
    assert!(weights.contains(&0.0) && weights.iter().any(|w| *w > 0.9));
    let frames = MeshVertices::frames_from_json(&read("blender.json")).unwrap();
    assert_eq!(
        frames.iter().map(|(f, _)| *f).collect::<Vec<_>>(),
        [1, 12, 24, 36]
    );
    let (mut app, mesh) = load();

    // The glTF's rest vertices, matched to Blender's by position; the weight travelled.
    let original = {
        let meshes = app.world().resource::<Assets<Mesh>>();
        let (_, m) = meshes
            .iter()
            .find(|(_, m)| m.attribute(ATTRIBUTE_FFD_WEIGHT).is_some())
            .unwrap();
        m.clone()
    };
    let gltf_rest = read_vec3(&original, Mesh::ATTRIBUTE_POSITION);
    let Some(bevy::mesh::VertexAttributeValues::Float32(gltf_w)) =
        original.attribute(ATTRIBUTE_FFD_WEIGHT)
    else {
        panic!("no _FFD_WEIGHT in the glTF mesh");
    };
    assert!(
        gltf_rest.len() > rest.len(),
        "{} glTF vertices for {} Blender ones: nothing split",
        gltf_rest.len(),
        rest.len()
    );
    let map: Vec<usize> = gltf_rest
        .iter()
        .map(|p| {
            let (i, d) = rest
                .iter()
                .enumerate()
                .map(|(i, r)| (i, (*r - *p).length()))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            assert!(d < 1e-5, "glTF vertex {p} is no Blender vertex ({d})");
            i
        })
        .collect();
    for (k, &i) in map.iter().enumerate() {
        assert!(
            (gltf_w[k] - weights[i]).abs() < 1e-6,
            "vertex {k}: weight {} for Blender's {}",
            gltf_w[k],
            weights[i]
        );
    }

    // Each lattice entity is a child of the glTF node Blender wrote for its lattice object.
    let mut lattices = app.world_mut().query::<(&FfdBlenderLattice, &ChildOf)>();
    let mut names = app.world_mut().query::<&Name>();
    let parents: Vec<(String, String)> = lattices
        .iter(app.world())
        .map(|(l, c)| {
            (
                l.name.clone(),
                names.get(app.world(), c.parent()).unwrap().to_string(),
            )
        })
        .collect();
    assert_eq!(parents.len(), 2);
    assert!(parents.iter().all(|(l, node)| l == node), "{parents:?}");

    for (frame, blender) in &frames {
        let mut q = app.world_mut().query::<&mut FfdBlenderLattice>();
        for mut l in q.iter_mut(app.world_mut()) {
            l.playing = false;
            l.seconds = (*frame as f32 - l.frame_start) / l.fps;
        }
        app.update();
        app.update();
        let want: Vec<Vec3> = blender
            .get("Suzanne")
            .unwrap()
            .iter()
            .map(|v| to_bevy(*v))
            .collect();
        let handle = mesh_handle(&app, mesh);
        let meshes = app.world().resource::<Assets<Mesh>>();
        let got = read_vec3(meshes.get(&handle).unwrap(), Mesh::ATTRIBUTE_POSITION);
        // Where Blender put each glTF vertex's own vertex.
        let want_gltf: Vec<Vec3> = map.iter().map(|&i| want[i]).collect();
        let worst = diagonal_error(&got, &want_gltf).unwrap();
        let moved = diagonal_error(&rest, &want).unwrap();
        println!(
            "frame {frame}: worst {worst:.1e} of the diagonal (Blender moved vertices up to {moved:.2})"
        );
        assert!(moved > 0.01, "frame {frame}: Blender moved nothing");
        assert!(worst <= 1e-5, "frame {frame}: {worst:e}");
    }
}

/// Linked duplicates (two objects sharing one mesh, Alt+D) masked by different groups
/// (`tools/blender/make_linked.py`): the one exported mesh carries each object's group in
/// its own attribute, and each object ends where Blender moved it (the exporter once wrote
/// both groups into `_FFD_WEIGHT`, so the first object was masked by the second's group).
#[test]
fn linked_duplicates_masked_by_different_groups_each_keep_their_group() {
    let scene = BlenderScene::from_json(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/assets/blender/linked_duplicates.ffd.json"
        ))
        .unwrap(),
    )
    .unwrap();
    let blender = MeshVertices::from_json(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/assets/blender/linked_duplicates.blender.json"
        ))
        .unwrap(),
    )
    .unwrap();
    let attributes: Vec<Option<String>> = scene
        .objects
        .iter()
        .map(|o| o.modifiers[0].weight_attribute.clone())
        .collect();
    assert_eq!(
        attributes,
        [Some("_FFD_WEIGHT".into()), Some("_FFD_WEIGHT_1".into())]
    );
    let (mut app, meshes) = load_scene("linked_duplicates", 2);
    assert_eq!(meshes.len(), 2, "one mesh entity per object");
    let mut names = app.world_mut().query::<&Name>();
    let mut parents = app.world_mut().query::<&ChildOf>();
    app.update();
    for mesh in meshes {
        // The object's node: the mesh entity's parent (a primitive of the node).
        let node = parents.get(app.world(), mesh).unwrap().parent();
        let object = names.get(app.world(), node).unwrap().to_string();
        let o = scene.objects.iter().find(|o| o.name == object).unwrap();
        let rest: Vec<Vec3> = o.vertices.iter().map(|v| to_bevy(*v)).collect();
        let want: Vec<Vec3> = blender
            .get(&object)
            .unwrap()
            .iter()
            .map(|v| to_bevy(*v))
            .collect();
        let got = read_vec3(
            app.world()
                .resource::<Assets<Mesh>>()
                .get(&mesh_handle(&app, mesh))
                .unwrap(),
            Mesh::ATTRIBUTE_POSITION,
        );
        // Each glTF vertex against Blender's vertex at its rest position (the glTF
        // exporter splits vertices at UV seams).
        let source = app
            .world()
            .get::<bevy_ffd::FfdMeshState>(mesh)
            .unwrap()
            .source()
            .clone();
        let gltf_rest = read_vec3(
            app.world().resource::<Assets<Mesh>>().get(&source).unwrap(),
            Mesh::ATTRIBUTE_POSITION,
        );
        let want_gltf: Vec<Vec3> = gltf_rest
            .iter()
            .map(|p| {
                let i = (0..rest.len())
                    .min_by(|a, b| {
                        (rest[*a] - *p)
                            .length()
                            .total_cmp(&(rest[*b] - *p).length())
                    })
                    .unwrap();
                want[i]
            })
            .collect();
        let worst = diagonal_error(&got, &want_gltf).unwrap();
        let moved = diagonal_error(&rest, &want).unwrap();
        println!("{object}: worst {worst:.1e} of the diagonal (moved up to {moved:.2})");
        assert!(moved > 0.01, "{object}: Blender moved nothing");
        assert!(worst <= 1e-5, "{object}: {worst:e}");
    }
}
