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
    let mut app = headless_app_with((
        GltfPlugin::default().add_custom_vertex_attribute("FFD_WEIGHT", ATTRIBUTE_FFD_WEIGHT),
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
            assets.load(GltfAssetLabel::Scene(0).from_asset("blender/lattice_scene.glb")),
            assets.load("blender/lattice_scene.ffd.json"),
        )
    };
    app.world_mut()
        .spawn((SceneRoot(scene), FfdFromBlender { scene: ffd }));
    for _ in 0..2000 {
        app.update();
        let mut q = app.world_mut().query::<&FfdLayerOf>();
        let layers: Vec<Entity> = q.iter(app.world()).map(|l| l.0).collect();
        if layers.len() == 2 {
            return (app, layers[0]);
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
