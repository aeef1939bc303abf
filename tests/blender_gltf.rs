//! The Blender hand-off end to end: `assets/blender/lattice_scene.glb` (Blender 5.0.1's
//! own glTF export of `tools/blender/make_example.py`'s scene, modifiers not applied)
//! loaded by Bevy's glTF loader, with `lattice_scene.ffd.json` applied by
//! `FfdFromBlender`, held at Blender frames 1, 12, 24 and 36, against Blender's evaluated
//! mesh at those frames (`lattice_scene.blender.json`).
//!
//! The glTF splits Blender's vertices where faces meet at hard edges (Suzanne is shaded
//! smooth, but her UV-less seams and loose parts still split some), so glTF vertex order
//! is not Blender's: each glTF vertex is matched to its Blender vertex by rest position
//! (C·x, C: Z-up to Y-up), and must carry that vertex's group weight in `_FFD_WEIGHT`
//! (the exported attribute, not vertex order, is what maps the mask) and end where
//! Blender moved it, to 1e-5 of the mesh's diagonal.

use bevy::gltf::GltfPlugin;
use bevy::prelude::*;
use bevy_ffd::blender::{FfdBlenderLattice, to_bevy};
use bevy_ffd::testing::{headless_app_with, mesh_handle, read_vec3};
use bevy_ffd::{ATTRIBUTE_FFD_WEIGHT, FfdFromBlender, FfdLayerOf};

const DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/blender/lattice_scene.blender.json"
);

fn vec3s(v: &serde_json::Value) -> Vec<Vec3> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| {
            Vec3::new(
                p[0].as_f64().unwrap() as f32,
                p[1].as_f64().unwrap() as f32,
                p[2].as_f64().unwrap() as f32,
            )
        })
        .collect()
}

#[test]
fn blenders_gltf_export_deforms_as_blender_does() {
    let blender: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(DATA).unwrap()).unwrap();
    let rest: Vec<Vec3> = vec3s(&blender["rest"]).into_iter().map(to_bevy).collect();
    let weights: Vec<f32> = blender["weights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_f64().unwrap() as f32)
        .collect();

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
    let mut layered = false;
    for _ in 0..2000 {
        app.update();
        let mut q = app.world_mut().query::<&FfdLayerOf>();
        if q.iter(app.world()).count() == 2 {
            layered = true;
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(layered, "the scene and its lattices did not come up");
    let mesh = {
        let mut q = app.world_mut().query::<&FfdLayerOf>();
        q.iter(app.world()).next().unwrap().0
    };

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
    assert!(weights.contains(&0.0) && weights.iter().any(|w| *w > 0.9));

    let diagonal = {
        let lo = rest.iter().fold(Vec3::INFINITY, |a, x| a.min(*x));
        let hi = rest.iter().fold(Vec3::NEG_INFINITY, |a, x| a.max(*x));
        (hi - lo).length()
    };
    for frame in [1, 12, 24, 36] {
        {
            let mut q = app.world_mut().query::<&mut FfdBlenderLattice>();
            for mut l in q.iter_mut(app.world_mut()) {
                l.playing = false;
                l.seconds = (frame as f32 - l.frame_start) / l.fps;
            }
        }
        app.update();
        app.update();
        let want: Vec<Vec3> = vec3s(&blender["frames"][frame.to_string()]["Suzanne"])
            .into_iter()
            .map(to_bevy)
            .collect();
        let handle = mesh_handle(&app, mesh);
        let got = read_vec3(
            app.world().resource::<Assets<Mesh>>().get(&handle).unwrap(),
            Mesh::ATTRIBUTE_POSITION,
        );
        let worst = got
            .iter()
            .zip(&map)
            .map(|(g, &i)| (*g - want[i]).length())
            .fold(0.0, f32::max)
            / diagonal;
        let moved = map
            .iter()
            .map(|&i| (want[i] - rest[i]).length())
            .fold(0.0, f32::max)
            / diagonal;
        println!(
            "frame {frame}: worst {worst:.1e} of the diagonal (Blender moved vertices up to {moved:.2})"
        );
        assert!(moved > 0.01, "frame {frame}: Blender moved nothing");
        assert!(worst <= 1e-5, "frame {frame}: {worst:e}");
    }
}
