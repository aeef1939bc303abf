//! How a weight painted in Blender reaches an `FfdMask`: through a glTF file's custom
//! vertex attribute `_FFD_WEIGHT`, loaded by Bevy's glTF loader with
//! `GltfPlugin::add_custom_vertex_attribute("FFD_WEIGHT", ATTRIBUTE_FFD_WEIGHT)`.
//!
//! `assets/weighted_bar.glb` is written by `weighted_bar()` below (a binary glTF writer:
//! JSON and BIN chunks), checked here to be exactly that file, and loaded by Bevy's own
//! loader (the `gltf` crate's parser and validator): the registered name must be
//! `FFD_WEIGHT`, since the glTF crate strips the leading underscore, and a name with the
//! underscore, or a format that does not match, leaves the mesh without weights (Bevy
//! only warns), which the mask reports as `Problem::BadMask`.
//! Regenerate the file with `FFD_WRITE_ASSETS=1 cargo test --test gltf_weights`.

use bevy::gltf::GltfPlugin;
use bevy::mesh::{MeshVertexAttribute, VertexAttributeValues, VertexFormat};
use bevy::prelude::*;
use bevy_ffd::testing::{headless_app_with, max_distance, mesh_handle, predicted, read_vec3};
use bevy_ffd::{ATTRIBUTE_FFD_WEIGHT, FfdMask, FfdMaskSource, FfdProblems, ProblemKind};

const ROWS: usize = 9;
const PATH: &str = "weighted_bar.glb";

/// The bar's vertices: three columns of `ROWS` points along y = 0..2 (so a lattice over
/// it bends it), painted with the weight y / 2, as weight painting in Blender would.
fn bar() -> (Vec<[f32; 3]>, Vec<f32>, Vec<u16>) {
    let mut p = Vec::new();
    let mut w = Vec::new();
    for r in 0..ROWS {
        let y = 2.0 * r as f32 / (ROWS - 1) as f32;
        for x in [-0.2, 0.0, 0.2] {
            p.push([x, y, 0.1 * x]);
            w.push(y / 2.0);
        }
    }
    let mut idx = Vec::new();
    for r in 0..ROWS as u16 - 1 {
        for c in 0..2u16 {
            let a = r * 3 + c;
            idx.extend([a, a + 1, a + 3, a + 1, a + 4, a + 3]);
        }
    }
    (p, w, idx)
}

/// The bar as a binary glTF 2.0 file: POSITION, NORMAL and `_FFD_WEIGHT` (SCALAR float)
/// and u16 indices in one buffer.
fn weighted_bar() -> Vec<u8> {
    let (p, w, idx) = bar();
    let n = p.len();
    let mut bin: Vec<u8> = Vec::new();
    p.iter().flatten().for_each(|v| bin.extend(v.to_le_bytes()));
    (0..n).for_each(|_| {
        [0.0f32, 0.0, 1.0]
            .iter()
            .for_each(|v| bin.extend(v.to_le_bytes()))
    });
    w.iter().for_each(|v| bin.extend(v.to_le_bytes()));
    idx.iter().for_each(|v| bin.extend(v.to_le_bytes()));
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let (pos_len, w_len, i_len) = (n * 12, n * 4, idx.len() * 2);
    let json = format!(
        r#"{{"asset":{{"version":"2.0","generator":"bevy_ffd tests/gltf_weights.rs"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0,"name":"bar"}}],"meshes":[{{"name":"bar","primitives":[{{"attributes":{{"POSITION":0,"NORMAL":1,"_FFD_WEIGHT":2}},"indices":3}}]}}],"buffers":[{{"byteLength":{}}}],"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{pos_len}}},{{"buffer":0,"byteOffset":{pos_len},"byteLength":{pos_len}}},{{"buffer":0,"byteOffset":{},"byteLength":{w_len}}},{{"buffer":0,"byteOffset":{},"byteLength":{i_len}}}],"accessors":[{{"bufferView":0,"componentType":5126,"count":{n},"type":"VEC3","min":[-0.2,0.0,-0.02],"max":[0.2,2.0,0.02]}},{{"bufferView":1,"componentType":5126,"count":{n},"type":"VEC3"}},{{"bufferView":2,"componentType":5126,"count":{n},"type":"SCALAR"}},{{"bufferView":3,"componentType":5123,"count":{},"type":"SCALAR"}}]}}"#,
        bin.len(),
        2 * pos_len,
        2 * pos_len + w_len,
        idx.len()
    );
    let mut json = json.into_bytes();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(json);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    out
}

#[test]
fn the_committed_file_is_what_the_writer_writes() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(PATH);
    let bytes = weighted_bar();
    if std::env::var_os("FFD_WRITE_ASSETS").is_some() {
        std::fs::write(&path, &bytes).unwrap();
    }
    assert_eq!(
        std::fs::read(&path).unwrap(),
        bytes,
        "regenerate: FFD_WRITE_ASSETS=1"
    );
}

/// An app with Bevy's glTF loader registering `name` for `attribute`; the bar loaded.
fn load(name: &str, attribute: MeshVertexAttribute) -> (App, Handle<Mesh>) {
    let mut app =
        headless_app_with(GltfPlugin::default().add_custom_vertex_attribute(name, attribute));
    // The loader also makes the file's scene and a default material (no renderer here).
    app.init_asset::<StandardMaterial>()
        .init_asset::<Image>()
        .init_asset::<Scene>()
        .init_asset::<AnimationClip>();
    let handle: Handle<Mesh> = app.world().resource::<AssetServer>().load(
        GltfAssetLabel::Primitive {
            mesh: 0,
            primitive: 0,
        }
        .from_asset(PATH),
    );
    for _ in 0..2000 {
        app.update();
        if app.world().resource::<Assets<Mesh>>().contains(&handle) {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(
        app.world().resource::<Assets<Mesh>>().contains(&handle),
        "not loaded"
    );
    (app, handle)
}

/// The bar loaded, bound to a lattice with an attribute mask, bent.
fn bend(app: &mut App, handle: &Handle<Mesh>) -> (Entity, Entity) {
    let lattice = app
        .world_mut()
        .spawn(bevy_ffd::FfdLattice::new(UVec3::new(1, 2, 1)))
        .id();
    let mesh = app
        .world_mut()
        .spawn((
            Mesh3d(handle.clone()),
            bevy_ffd::FfdTarget(lattice),
            FfdMask::new(FfdMaskSource::Attribute),
        ))
        .id();
    app.update();
    app.update();
    let cp = bevy_ffd::testing::control_point(app, lattice, UVec3::new(1, 2, 1));
    app.world_mut()
        .get_mut::<Transform>(cp)
        .unwrap()
        .translation += Vec3::new(0.5, 0.2, 0.0);
    app.update();
    (lattice, mesh)
}

#[test]
fn painted_weights_reach_the_mask_through_gltf() {
    let (mut app, handle) = load("FFD_WEIGHT", ATTRIBUTE_FFD_WEIGHT);
    let mesh = app.world().resource::<Assets<Mesh>>().get(&handle).unwrap();
    let (p, w, _) = bar();
    match mesh.attribute(ATTRIBUTE_FFD_WEIGHT) {
        Some(VertexAttributeValues::Float32(got)) => assert_eq!(got, &w),
        other => panic!("no weights: {other:?}"),
    }
    let (lattice, entity) = bend(&mut app, &handle);
    let rest: Vec<Vec3> = p.iter().map(|p| Vec3::from(*p)).collect();
    let full = predicted(&app, lattice, entity, &rest);
    let want: Vec<Vec3> = rest
        .iter()
        .zip(&full)
        .zip(&w)
        .map(|((x, f), m)| *x + (*f - *x) * *m)
        .collect();
    let copy = mesh_handle(&app, entity);
    let got = read_vec3(
        app.world().resource::<Assets<Mesh>>().get(&copy).unwrap(),
        Mesh::ATTRIBUTE_POSITION,
    );
    assert!(max_distance(&got, &want) < 1e-5);
    // The bottom row (weight 0) stays, the top (weight 1) follows the lattice fully.
    assert_eq!(got[0], rest[0]);
    assert!(got[got.len() - 1].distance(rest[rest.len() - 1]) > 0.1);
}

#[test]
fn the_underscore_or_a_wrong_format_leaves_no_weights() {
    for (name, format) in [
        ("_FFD_WEIGHT", VertexFormat::Float32),
        ("FFD_WEIGHT", VertexFormat::Float32x2),
    ] {
        let attribute = MeshVertexAttribute::new("FFD_WEIGHT", 0x0ffd_0002, format);
        let (mut app, handle) = load(name, attribute);
        let mesh = app.world().resource::<Assets<Mesh>>().get(&handle).unwrap();
        assert!(
            !mesh.contains_attribute(ATTRIBUTE_FFD_WEIGHT),
            "{name} {format:?}"
        );
        let (_, entity) = bend(&mut app, &handle);
        let problems = app.world().resource::<FfdProblems>();
        assert!(
            problems.get(entity, ProblemKind::BadMask).is_some(),
            "{name} {format:?}: the mask says why nothing bends"
        );
    }
}
