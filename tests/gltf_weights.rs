//! How a weight painted in Blender reaches an `FfdMask`: through a glTF file's custom
//! vertex attribute `_FFD_WEIGHT`, loaded by Bevy's glTF loader with
//! `GltfPlugin::add_custom_vertex_attribute("FFD_WEIGHT", ATTRIBUTE_FFD_WEIGHT)`.
//!
//! `assets/weighted_bar.glb` is written by `weighted_bar()` below with the `gltf` crate
//! (the glTF JSON model and its GLB writer), checked here to be exactly that file, and
//! loaded by Bevy's own loader (the same crate's parser and validator): the registered name must be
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

/// The bar as a binary glTF 2.0 file, written with the `gltf` crate (its JSON model and
/// its GLB writer): POSITION, NORMAL and `_FFD_WEIGHT` (SCALAR float), u16 indices, one
/// buffer.
fn weighted_bar() -> Vec<u8> {
    use gltf::json::accessor::{ComponentType, GenericComponentType, Type};
    use gltf::json::validation::Checked::Valid;
    use gltf::json::validation::USize64;
    use gltf::json::{self, Index};
    let (p, w, idx) = bar();
    let n = p.len();
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut push_view = |bin: &mut Vec<u8>, bytes: Vec<u8>| {
        views.push((bin.len(), bytes.len()));
        bin.extend(bytes);
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
    };
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    push_view(&mut bin, f32s(p.as_flattened()));
    push_view(&mut bin, f32s(&[0.0, 0.0, 1.0].repeat(n)));
    push_view(&mut bin, f32s(&w));
    push_view(&mut bin, idx.iter().flat_map(|i| i.to_le_bytes()).collect());
    let mut root = json::Root::default();
    root.asset.generator = Some("bevy_ffd tests/gltf_weights.rs".into());
    let buffer = root.push(json::Buffer {
        byte_length: USize64::from(bin.len()),
        extensions: None,
        extras: Default::default(),
        name: None,
        uri: None,
    });
    let accessor = |root: &mut json::Root, view: usize, component, ty, count, bounds| {
        let (offset, length) = views[view];
        let view = root.push(json::buffer::View {
            buffer,
            byte_length: USize64::from(length),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            extensions: None,
            extras: Default::default(),
            name: None,
            target: None,
        });
        let (min, max): (Option<json::Value>, Option<json::Value>) = match bounds {
            Some((lo, hi)) => (Some(json::Value::from(lo)), Some(json::Value::from(hi))),
            None => (None, None),
        };
        root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Valid(GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(ty),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    };
    let bounds = Some((vec![-0.2f32, 0.0, -0.02], vec![0.2f32, 2.0, 0.02]));
    let positions = accessor(&mut root, 0, ComponentType::F32, Type::Vec3, n, bounds);
    let normals = accessor(&mut root, 1, ComponentType::F32, Type::Vec3, n, None);
    let weights = accessor(&mut root, 2, ComponentType::F32, Type::Scalar, n, None);
    let indices = accessor(
        &mut root,
        3,
        ComponentType::U16,
        Type::Scalar,
        idx.len(),
        None,
    );
    let primitive = json::mesh::Primitive {
        attributes: [
            (json::mesh::Semantic::Positions, positions),
            (json::mesh::Semantic::Normals, normals),
            // Serialised as "_FFD_WEIGHT": the glTF model keeps custom names without the
            // leading underscore, as Bevy's loader looks them up.
            (json::mesh::Semantic::Extras("FFD_WEIGHT".into()), weights),
        ]
        .into_iter()
        .map(|(s, a)| (Valid(s), a))
        .collect(),
        extensions: None,
        extras: Default::default(),
        indices: Some(indices),
        material: None,
        mode: Valid(json::mesh::Mode::Triangles),
        targets: None,
    };
    let mesh = root.push(json::Mesh {
        extensions: None,
        extras: Default::default(),
        name: Some("bar".into()),
        primitives: vec![primitive],
        weights: None,
    });
    let node = root.push(json::Node {
        mesh: Some(mesh),
        name: Some("bar".into()),
        ..Default::default()
    });
    let scene: Index<json::Scene> = root.push(json::Scene {
        extensions: None,
        extras: Default::default(),
        name: None,
        nodes: vec![node],
    });
    root.scene = Some(scene);
    let json = json::serialize::to_vec(&root).expect("serialisable");
    let glb = gltf::binary::Glb {
        header: gltf::binary::Header {
            magic: *b"glTF",
            version: 2,
            length: 0, // set by the writer
        },
        json: std::borrow::Cow::Owned(json),
        bin: Some(std::borrow::Cow::Owned(bin)),
    };
    glb.to_vec().expect("a valid GLB")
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
    let committed = std::fs::read(&path).unwrap();
    let first = committed.iter().zip(&bytes).position(|(a, b)| a != b);
    assert!(
        committed == bytes,
        "assets/{PATH} ({} bytes) is not what the writer writes ({} bytes; first difference at \
         {first:?}): regenerate with FFD_WRITE_ASSETS=1",
        committed.len(),
        bytes.len()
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
