//! The GPU path without a window: what `FfdGpuPlugin` hands the vertex shader (its
//! material and buffers), bounds, picking, and switching back and forth. The shader
//! itself runs here as a compute shader on the plugin's own buffers where a Vulkan
//! adapter exists (for skinned meshes: on the posed vertices Bevy's `skin_model` gives
//! it, after skinning); `scripts/gpu_parity.sh` compares rendered pictures.

use bevy::asset::RenderAssetUsages;
use bevy::camera::primitives::{Aabb, MeshAabb};
use bevy::camera::visibility::NoFrustumCulling;
use bevy::ecs::system::RunSystemOnce;
use bevy::math::Affine3A;
use bevy::mesh::morph::{MeshMorphWeights, MorphAttributes, MorphTargetImage};
use bevy::mesh::skinning::SkinnedMesh;
use bevy::mesh::{Mesh3d, MeshTag};
use bevy::picking::backend::ray::{RayId, RayMap};
use bevy::picking::mesh_picking::ray_cast::{MeshRayCast, MeshRayCastSettings, SimplifiedMesh};
use bevy::picking::pointer::PointerId;
use bevy::prelude::*;
use bevy::render::storage::ShaderStorageBuffer;
use bevy_ffd::prelude::*;
use bevy_ffd::problem::GpuRefusal;
use bevy_ffd::testing::{
    ModifiedMeshes, Rig, control_point, deform_world, headless_app_with, joint_matrices,
    lattice_state, max_distance, mesh_handle, mesh_to_lattice, move_point, posed, positions,
    predicted, predicted_normals, rig, skin, sphere, world_lattice,
};
use bevy_ffd::{
    FfdColorChannel, FfdCompose, FfdMeshState, FfdProblems, FfdSkinning, Problem, ProblemKind,
};

#[path = "support/compute.rs"]
mod compute;

/// A GPU mesh's painted weights as `compute::run_painted` takes them, two vec4 a vertex
/// for its `n` vertices: read from the arena's weights slab where its stack row's fourth
/// word says (its start plus one; 0: no painted mask, every weight 1).
fn painted_of(app: &App, mesh: Entity, n: usize) -> Vec<[f32; 4]> {
    let material = material_of::<FfdMaterial>(app, mesh);
    let stacks = bevy_ffd::testing::arena_bytes(app, &material.extension.stacks);
    let row = app.world().get::<MeshTag>(mesh).unwrap().0 as usize;
    let word = row * bevy_ffd::gpu::GPU_STACK_ROW_BYTES + 12;
    let at = u32::from_le_bytes(stacks[word..word + 4].try_into().unwrap()) as usize;
    if at == 0 {
        return vec![[1.0; 4]; 2 * n];
    }
    let painted = bevy_ffd::testing::arena_bytes(app, &material.extension.painted);
    painted[(at - 1) * 16..(at - 1 + 2 * n) * 16]
        .chunks_exact(16)
        .map(|v| {
            let f = |k: usize| f32::from_le_bytes(v[4 * k..4 * k + 4].try_into().unwrap());
            [f(0), f(1), f(2), f(3)]
        })
        .collect()
}

/// Whether GPU mesh `mesh` draws the mesh `source` (no copy of its own).
fn draws(app: &App, mesh: Entity, source: &Handle<Mesh>) -> bool {
    app.world().get::<Mesh3d>(mesh).unwrap().0.id() == source.id()
}

const RED: Color = Color::srgb(0.9, 0.1, 0.1);

/// A headless app with the GPU plugin (no renderer: everything but the drawing).
fn app() -> App {
    headless_app_with(FfdGpuPlugin)
}

/// A GPU lattice and a sphere in it with a red `StandardMaterial`, placed by `place`
/// (a child of the lattice).
fn scene(app: &mut App, place: Transform) -> (Entity, Entity, Handle<Mesh>) {
    let source = app.world_mut().resource_mut::<Assets<Mesh>>().add(sphere());
    let red = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::from_color(RED));
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(3)),
            FfdDeformOn::Gpu,
            Transform::from_xyz(0.5, -1.0, 2.0),
        ))
        .id();
    let mesh = app
        .world_mut()
        .spawn((
            Mesh3d(source.clone()),
            MeshMaterial3d(red),
            FfdTarget(lattice),
            place,
            // Ray casts look at visibility (a full app adds it with the renderer).
            Visibility::default(),
            ChildOf(lattice),
        ))
        .id();
    for _ in 0..2 {
        app.update();
    }
    (lattice, mesh, source)
}

/// The `M` the mesh is drawn with.
fn material_of<M: Material>(app: &App, mesh: Entity) -> &M {
    let handle = &app.world().get::<MeshMaterial3d<M>>(mesh).unwrap().0;
    app.world().resource::<Assets<M>>().get(handle).unwrap()
}

/// The arena's three buffers as the material binds them, and the mesh's row (its
/// `MeshTag`).
fn arena_of(app: &App, mesh: Entity) -> compute::Arena {
    let material = material_of::<FfdMaterial>(app, mesh);
    let bytes = |h: &Handle<ShaderStorageBuffer>| bevy_ffd::testing::arena_bytes(app, h);
    compute::Arena {
        stacks: bytes(&material.extension.stacks),
        layers: bytes(&material.extension.layers),
        control: bytes(&material.extension.control),
        row: app.world().get::<MeshTag>(mesh).unwrap().0,
    }
}

/// The mesh's `FfdMaterial`, and its stack read out of the arena: the stack's header
/// and its layers' rows (as `GpuStack::uniform`, each layer's first control point
/// counted from the mesh's range), and its control range (this frame's nets, then the
/// previous frame's where the header's z says so).
fn shader_inputs(app: &App, mesh: Entity) -> (FfdMaterial, Vec<u8>, Vec<u8>) {
    let material = material_of::<FfdMaterial>(app, mesh).clone();
    let arena = arena_of(app, mesh);
    let word = |b: &[u8], i: usize| u32::from_le_bytes(b[4 * i..4 * i + 4].try_into().unwrap());
    let head = &arena.stacks[48 * arena.row as usize..48 * (arena.row as usize + 1)];
    let (count, previous) = (word(head, 0) as usize, word(head, 2) as usize);
    let row_bytes = bevy_ffd::gpu::GPU_LAYER_ROW_BYTES;
    let rows: Vec<&[u8]> = (0..count)
        .map(|k| {
            let r = word(head, 4 + k) as usize;
            &arena.layers[r * row_bytes..(r + 1) * row_bytes]
        })
        .collect();
    // (`FfdLattice`: divisions at byte 128, the first control point's index at 156.)
    let first = rows.iter().map(|l| word(l, 39)).min().unwrap_or(0);
    let nets: u32 = rows
        .iter()
        .map(|l| (word(l, 32) + 1) * (word(l, 33) + 1) * (word(l, 34) + 1))
        .sum();
    let len = if previous > 0 { 2 * nets } else { nets } as usize;
    let mut uniform = head[..16].to_vec();
    for l in rows {
        let mut l = l.to_vec();
        let rebased = word(&l, 39) - first;
        l[156..160].copy_from_slice(&rebased.to_le_bytes());
        uniform.extend(l);
    }
    let at = 16 * first as usize;
    let control = arena.control[at..at + 16 * len].to_vec();
    (material, uniform, control)
}

/// The largest distances of the compute entry point's positions and normals (see
/// `compute::run`) from `want` and `want_n`.
fn worst_against(gpu: &[[f32; 4]], want: &[Vec3], want_n: &[Vec3]) -> (f32, f32) {
    let (mut worst, mut worst_n) = (0.0f32, 0.0f32);
    for i in 0..want.len() {
        let got = Vec3::new(gpu[3 * i][0], gpu[3 * i][1], gpu[3 * i][2]);
        let got_n = Vec3::new(gpu[3 * i + 1][0], gpu[3 * i + 1][1], gpu[3 * i + 1][2]);
        worst = worst.max(got.distance(want[i]));
        worst_n = worst_n.max(got_n.distance(want_n[i]));
    }
    (worst, worst_n)
}

/// The GPU path against the CPU path for `mesh` (on the GPU, with `FfdCpuImage`, its
/// source's normals all `compute::normal()`): the shader on the plugin's buffers and the
/// slab's painted weights, the picking image, and the CPU path switched to (through
/// `lattice`) all give the same mesh, inside the plugin's bounds; the mesh is bent. The
/// CPU path's copy, for what a test checks beside. `what` names the case.
fn gpu_agrees_with_cpu(
    app: &mut App,
    lattice: Entity,
    mesh: Entity,
    rest: &[Vec3],
    what: &str,
) -> Handle<Mesh> {
    let (material, uniform, control) = shader_inputs(app, mesh);
    let painted = painted_of(app, mesh, rest.len());
    let image = {
        let h = &app.world().get::<SimplifiedMesh>(mesh).unwrap().0;
        let m = app.world().resource::<Assets<Mesh>>().get(h).unwrap();
        bevy_ffd::testing::read_vec3(m, Mesh::ATTRIBUTE_POSITION)
    };
    let aabb = *app.world().get::<Aabb>(mesh).unwrap();
    let gpu = compute::run_painted(material.extension.terms, &uniform, &control, rest, &painted);
    // The CPU path, switched to, writes the mesh into its copy.
    app.world_mut().entity_mut(lattice).insert(FfdDeformOn::Cpu);
    app.update();
    let copy = mesh_handle(app, mesh);
    let cpu = positions(app, &copy);
    let cpu_n = bevy_ffd::testing::normals(app, &copy);
    assert!(max_distance(&cpu, rest) > 0.05, "{what}: bent");
    assert!(
        max_distance(&image, &cpu) < 1e-5,
        "{what}: the picking image"
    );
    for p in &cpu {
        let (lo, hi) = (aabb.min(), aabb.max());
        assert!(
            p.cmpge(Vec3::from(lo) - 1e-5).all() && p.cmple(Vec3::from(hi) + 1e-5).all(),
            "{what}: {p} outside the bounds"
        );
    }
    let Some(gpu) = gpu else {
        compute::skipped(&format!("gpu::{what}"));
        return copy;
    };
    // The entry point transforms one normal, the one the source's normals were all set
    // to: the copy's normals are the CPU's cofactor of the chain's Jacobian applied to it.
    let (worst, worst_n) = worst_against(&gpu, &cpu, &cpu_n);
    println!("{what} on the GPU vs the CPU path: position {worst:.1e}, normal {worst_n:.1e}");
    assert!(worst < 1e-5 && worst_n < 1e-4, "{what}: {worst} {worst_n}");
    copy
}

/// A transform with rotation and non-uniform scale, so mesh space ≠ lattice space.
fn skewed() -> Transform {
    Transform::from_xyz(0.2, 0.1, -0.3)
        .with_rotation(Quat::from_euler(EulerRot::XYZ, 0.4, -0.7, 0.2))
        .with_scale(Vec3::new(1.3, 0.8, 1.1))
}

#[test]
fn a_gpu_mesh_is_drawn_at_rest_with_the_plugins_material() {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, Transform::default());
    let rest = positions(&app, &source);
    let (material, ..) = shader_inputs(&app, mesh);
    assert_eq!(material.base.base_color, RED);
    assert!(
        app.world()
            .get::<MeshMaterial3d<StandardMaterial>>(mesh)
            .is_none()
    );

    let uploads_before = app.world().resource::<ModifiedMeshes>().0;
    move_point(
        &mut app,
        lattice,
        UVec3::new(3, 3, 3),
        Vec3::new(0.0, 0.7, 0.0),
    );
    app.update();
    // The drawn mesh keeps its rest vertices, and no mesh asset is re-uploaded.
    assert_eq!(positions(&app, &mesh_handle(&app, mesh)), rest);
    assert_eq!(app.world().resource::<ModifiedMeshes>().0, uploads_before);
}

#[test]
fn the_buffers_hold_the_lattice_in_mesh_space() {
    let mut app = app();
    let (lattice, mesh, _) = scene(&mut app, skewed());
    let delta = Vec3::new(0.3, -0.2, 0.5);
    move_point(&mut app, lattice, UVec3::new(1, 2, 3), delta);
    app.update();
    let (_, uniform, control) = shader_inputs(&app, mesh);
    let control: &[[f32; 4]] = bytemuck::cast_slice(&control);
    let to_mesh: Affine3A = mesh_to_lattice(&app, lattice, mesh).inverse();
    // P − P_rest of the moved point (flat index (i·4 + j)·4 + k), seen from mesh space;
    // every other point at rest. (No camera draws motion vectors: no previous net.)
    assert_eq!(control.len(), 64);
    let moved = (4 + 2) * 4 + 3;
    let want = to_mesh.transform_vector3(delta);
    for (i, c) in control.iter().enumerate() {
        let got = Vec3::new(c[0], c[1], c[2]);
        let expected = if i == moved { want } else { Vec3::ZERO };
        assert!(
            got.distance(expected) < 1e-6,
            "point {i}: {got} vs {expected}"
        );
        assert_eq!(c[3], 0.0);
    }
    // X0 of eq. (1), mesh space.
    let origin_lattice = app
        .world()
        .get::<FfdLatticeState>(lattice)
        .unwrap()
        .lattice()
        .unwrap()
        .frame()
        .origin();
    // The stack's header (one layer, sequential, no previous net), then the layer's
    // lattice.
    let header: &[u32] = bytemuck::cast_slice(&uniform[..16]);
    assert_eq!(header, [1, 0, 0, 0]);
    let origin: &[f32] = bytemuck::cast_slice(&uniform[16..28]);
    let want_origin = to_mesh.transform_point3(origin_lattice);
    assert!(Vec3::from_slice(origin).distance(want_origin) < 1e-5);
}

#[test]
fn the_shader_on_the_plugins_buffers_gives_the_cpu_paths_mesh() {
    shader_on_the_plugins_buffers(false);
    // A weighted lattice at strength ½: the shader blends its output, X + ½ (F(X) − X).
    shader_on_the_plugins_buffers(true);
}

fn shader_on_the_plugins_buffers(weighted_half: bool) {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, skewed());
    move_point(
        &mut app,
        lattice,
        UVec3::new(3, 3, 3),
        Vec3::new(0.4, 0.6, -0.2),
    );
    move_point(
        &mut app,
        lattice,
        UVec3::new(0, 1, 2),
        Vec3::new(-0.3, 0.1, 0.2),
    );
    if weighted_half {
        let cp = control_point(&mut app, lattice, UVec3::new(2, 0, 1));
        app.world_mut().entity_mut(cp).insert(FfdWeight(4.0));
        app.world_mut()
            .get_mut::<FfdLattice>(lattice)
            .unwrap()
            .strength = 0.5;
    }
    app.update();
    if weighted_half {
        assert_eq!(lattice_state(&app, lattice).output_blend(), 0.5);
    }
    let (material, uniform, control) = shader_inputs(&app, mesh);
    // A Bernstein 4×4×4 lattice: cubic on every axis, 4 terms.
    assert_eq!(material.extension.terms, 4);
    let rest = positions(&app, &source);
    let want = predicted(&app, lattice, mesh, &rest);
    let n = vec![compute::normal(); rest.len()];
    let want_n = predicted_normals(&app, lattice, mesh, &rest, &n);
    let Some(gpu) = compute::run(material.extension.terms, &uniform, &control, &rest) else {
        compute::skipped("gpu::the_shader_on_the_plugins_buffers_gives_the_cpu_paths_mesh");
        return;
    };
    let (worst, worst_n) = worst_against(&gpu, &want, &want_n);
    println!(
        "shader on the plugin's buffers vs ffd_core: position {worst:.1e}, normal {worst_n:.1e}"
    );
    assert!(worst < 1e-5 && worst_n < 1e-4, "{worst} {worst_n}");

    // And the CPU path, switched to, writes the same mesh into its copy.
    app.world_mut().entity_mut(lattice).insert(FfdDeformOn::Cpu);
    app.update();
    let cpu = positions(&app, &mesh_handle(&app, mesh));
    for i in 0..rest.len() {
        let got = Vec3::new(gpu[3 * i][0], gpu[3 * i][1], gpu[3 * i][2]);
        assert!(
            got.distance(cpu[i]) < 1e-5,
            "vertex {i}: {got} vs {}",
            cpu[i]
        );
    }
}

#[test]
fn the_bounds_are_the_rest_box_widened_by_the_displacements() {
    let mut app = app();
    let (lattice, mesh, _) = scene(&mut app, Transform::default());
    let rest = *app.world().get::<Aabb>(mesh).unwrap();
    move_point(
        &mut app,
        lattice,
        UVec3::new(3, 3, 3),
        Vec3::new(0.0, 0.7, 0.0),
    );
    move_point(
        &mut app,
        lattice,
        UVec3::new(0, 0, 0),
        Vec3::new(-0.25, 0.0, 0.0),
    );
    app.update();
    let aabb = app.world().get::<Aabb>(mesh).unwrap();
    let (min, max) = (Vec3::from(aabb.min()), Vec3::from(aabb.max()));
    // Σ B = 1, B ≥ 0: every vertex moves by a convex mix of the displacements.
    let want_min = Vec3::from(rest.min()) + Vec3::new(-0.25, 0.0, 0.0);
    let want_max = Vec3::from(rest.max()) + Vec3::new(0.0, 0.7, 0.0);
    assert!(
        min.distance(want_min) < 1e-5 && max.distance(want_max) < 1e-5,
        "{min} {max}"
    );
    let source = app
        .world()
        .get::<FfdMeshState>(mesh)
        .unwrap()
        .source()
        .clone();
    let deformed = predicted(&app, lattice, mesh, &positions(&app, &source));
    assert!(
        deformed
            .iter()
            .all(|p| p.cmpge(min - 1e-5).all() && p.cmple(max + 1e-5).all())
    );
}

#[test]
fn back_on_the_cpu_the_material_returns_and_the_copy_deforms() {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, skewed());
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_some()
    );
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 3, 1),
        Vec3::new(0.1, 0.5, 0.0),
    );
    app.update();
    app.world_mut().entity_mut(lattice).remove::<FfdDeformOn>();
    app.update();
    assert_eq!(material_of::<StandardMaterial>(&app, mesh).base_color, RED);
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_none()
    );
    let rest = positions(&app, &source);
    let copy = mesh_handle(&app, mesh);
    let want = predicted(&app, lattice, mesh, &rest);
    let got = positions(&app, &copy);
    assert!(bevy_ffd::testing::max_distance(&got, &want) < 1e-5);
    // Bevy bounds the copy again.
    let aabb = app.world().get::<Aabb>(mesh).unwrap();
    let from_copy = app
        .world()
        .resource::<Assets<Mesh>>()
        .get(&copy)
        .unwrap()
        .compute_aabb()
        .unwrap();
    assert_eq!(*aabb, from_copy);

    // And to the GPU once more: the copy goes back to rest.
    app.world_mut().entity_mut(mesh).insert(FfdDeformOn::Gpu);
    app.update();
    assert_eq!(positions(&app, &mesh_handle(&app, mesh)), rest);
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_some()
    );
}

#[test]
fn an_unbound_gpu_mesh_gets_its_mesh_and_material_back() {
    let mut app = app();
    let (_, mesh, source) = scene(&mut app, Transform::default());
    app.world_mut().entity_mut(mesh).remove::<FfdTarget>();
    app.update();
    let e = app.world().entity(mesh);
    assert_eq!(e.get::<Mesh3d>().unwrap().0, source);
    assert!(e.get::<MeshMaterial3d<StandardMaterial>>().is_some());
    assert!(e.get::<MeshMaterial3d<FfdMaterial>>().is_none());
    assert!(e.get::<SimplifiedMesh>().is_none());
}

#[test]
fn a_mesh_without_a_standard_material_stays_on_the_cpu() {
    let mut app = app();
    let source = app.world_mut().resource_mut::<Assets<Mesh>>().add(sphere());
    let lattice = app
        .world_mut()
        .spawn((FfdLattice::new(UVec3::splat(2)), FfdDeformOn::Gpu))
        .id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), FfdTarget(lattice)))
        .id();
    app.update();
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 2, 2),
        Vec3::new(0.0, 0.5, 0.0),
    );
    app.update();
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_none()
    );
    let want = predicted(&app, lattice, mesh, &positions(&app, &source));
    let got = positions(&app, &mesh_handle(&app, mesh));
    assert!(bevy_ffd::testing::max_distance(&got, &want) < 1e-5);
    // The game can see why.
    use bevy_ffd::problem::{GpuRefusal, Problem, ProblemKind};
    assert_eq!(
        app.world()
            .resource::<bevy_ffd::FfdProblems>()
            .get(mesh, ProblemKind::NotOnGpu),
        Some(&Problem::NotOnGpu(GpuRefusal::NoStandardMaterial))
    );
}

#[test]
fn the_material_follows_edits_of_the_standard_material() {
    let mut app = app();
    let (_, mesh, _) = scene(&mut app, Transform::default());
    let blue = Color::srgb(0.1, 0.2, 0.9);
    let world = app.world_mut();
    let ids: Vec<AssetId<StandardMaterial>> =
        world.resource::<Assets<StandardMaterial>>().ids().collect();
    for id in ids {
        world
            .resource_mut::<Assets<StandardMaterial>>()
            .get_mut(id)
            .unwrap()
            .base_color = blue;
    }
    // Asset events are sent at the end of the frame: the next one copies the edit.
    app.update();
    app.update();
    assert_eq!(shader_inputs(&app, mesh).0.base.base_color, blue);
}

/// A ray straight down through the lattice's top, in world space.
fn ray_down(app: &mut App, mesh: Entity, camera: Entity) -> Ray3d {
    let centre = app
        .world()
        .get::<GlobalTransform>(mesh)
        .unwrap()
        .translation();
    let ray = Ray3d::new(centre + Vec3::new(0.0, 5.0, 0.0), Dir3::NEG_Y);
    let mut map = RayMap::default();
    map.map.insert(RayId::new(camera, PointerId::Mouse), ray);
    app.insert_resource(map);
    ray
}

#[test]
fn rays_hit_the_deformed_surface() {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, Transform::default());
    // Raise the whole top layer: the pole goes up.
    for i in 0..4 {
        for k in 0..4 {
            move_point(
                &mut app,
                lattice,
                UVec3::new(i, 3, k),
                Vec3::new(0.0, 0.6, 0.0),
            );
        }
    }
    app.update();
    assert!(
        app.world().get::<SimplifiedMesh>(mesh).is_none(),
        "no ray yet, no image"
    );
    let camera = app.world_mut().spawn_empty().id();
    let ray = ray_down(&mut app, mesh, camera);
    app.update();
    assert!(app.world().get::<SimplifiedMesh>(mesh).is_some());
    let hits = app
        .world_mut()
        .run_system_once(move |mut cast: MeshRayCast| {
            cast.cast_ray(
                ray,
                &MeshRayCastSettings::default()
                    .with_visibility(bevy::picking::mesh_picking::ray_cast::RayCastVisibility::Any),
            )
            .to_vec()
        })
        .unwrap();
    let (entity, hit) = hits.first().expect("a hit");
    assert_eq!(*entity, mesh);
    // The sphere's north pole (a vertex on the ray), where the lattice put it.
    let rest = positions(&app, &source);
    let pole = rest
        .iter()
        .position(|p| p.distance(Vec3::Y) < 1e-6)
        .unwrap();
    let global = *app.world().get::<GlobalTransform>(mesh).unwrap();
    let want = global.transform_point(predicted(&app, lattice, mesh, &rest)[pole]);
    assert!(hit.point.distance(want) < 1e-4, "{} vs {want}", hit.point);
    let at_rest = global.transform_point(Vec3::Y);
    assert!(
        want.y > at_rest.y + 0.5,
        "the pole moved up: {want} vs {at_rest}"
    );
}

#[test]
fn the_image_is_deformed_only_when_a_ray_reaches_the_mesh_or_it_asks() {
    let mut app = app();
    let (lattice, mesh, _) = scene(&mut app, Transform::default());
    let camera = app.world_mut().spawn_empty().id();
    let mut map = RayMap::default();
    // Far to the side of the lattice: misses the box.
    let miss = Ray3d::new(Vec3::new(50.0, 0.0, 0.0), Dir3::Y);
    map.map.insert(RayId::new(camera, PointerId::Mouse), miss);
    app.insert_resource(map);
    move_point(
        &mut app,
        lattice,
        UVec3::new(1, 1, 1),
        Vec3::new(0.0, 0.2, 0.0),
    );
    app.update();
    app.update();
    assert!(app.world().get::<SimplifiedMesh>(mesh).is_none());
    // With FfdCpuImage the image follows every change, rays or not.
    app.world_mut().entity_mut(mesh).insert(FfdCpuImage);
    app.update();
    let image = app.world().get::<SimplifiedMesh>(mesh).unwrap().0.clone();
    let source = app
        .world()
        .get::<FfdMeshState>(mesh)
        .unwrap()
        .source()
        .clone();
    let want = predicted(&app, lattice, mesh, &positions(&app, &source));
    assert!(bevy_ffd::testing::max_distance(&positions(&app, &image), &want) < 1e-5);
}

#[test]
fn new_divisions_give_buffers_of_the_new_size() {
    let mut app = app();
    let (lattice, mesh, _) = scene(&mut app, Transform::default());
    app.world_mut()
        .get_mut::<FfdLattice>(lattice)
        .unwrap()
        .divisions = UVec3::new(1, 2, 3);
    app.update();
    let delta = Vec3::new(0.0, 0.3, -0.1);
    move_point(&mut app, lattice, UVec3::new(1, 2, 3), delta);
    app.update();
    let (_, uniform, control) = shader_inputs(&app, mesh);
    // (l, m, n, rational) after the stack's header, X0 and the two 3×3 matrices
    // (16 + 16 + 48 + 48 bytes).
    let divisions: &[u32] = bytemuck::cast_slice(&uniform[128..144]);
    assert_eq!(divisions, [1, 2, 3, 0]);
    let control: &[[f32; 4]] = bytemuck::cast_slice(&control);
    assert_eq!(control.len(), 2 * 3 * 4);
    let moved = control[(3 + 2) * 4 + 3];
    assert!(Vec3::new(moved[0], moved[1], moved[2]).distance(delta) < 1e-6);
}

#[test]
fn a_new_standard_material_on_a_gpu_mesh_is_drawn_with_it() {
    let mut app = app();
    let (lattice, mesh, _) = scene(&mut app, Transform::default());
    let blue = Color::srgb(0.1, 0.2, 0.9);
    let handle = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::from_color(blue));
    app.world_mut()
        .entity_mut(mesh)
        .insert(MeshMaterial3d(handle.clone()));
    app.update();
    assert!(
        app.world()
            .get::<MeshMaterial3d<StandardMaterial>>(mesh)
            .is_none()
    );
    assert_eq!(shader_inputs(&app, mesh).0.base.base_color, blue);
    // Back on the CPU, that material is the mesh's.
    app.world_mut().entity_mut(lattice).insert(FfdDeformOn::Cpu);
    app.update();
    let now = &app
        .world()
        .get::<MeshMaterial3d<StandardMaterial>>(mesh)
        .unwrap()
        .0;
    assert_eq!(*now, handle);
}

#[test]
fn a_mesh_whose_material_is_loading_goes_to_the_gpu_when_it_arrives() {
    let mut app = app();
    let source = app.world_mut().resource_mut::<Assets<Mesh>>().add(sphere());
    let handle = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .reserve_handle();
    let lattice = app
        .world_mut()
        .spawn((FfdLattice::new(UVec3::splat(2)), FfdDeformOn::Gpu))
        .id();
    let mesh = app
        .world_mut()
        .spawn((
            Mesh3d(source),
            MeshMaterial3d(handle.clone()),
            FfdTarget(lattice),
        ))
        .id();
    app.update();
    app.update();
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_none()
    );
    app.world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .insert(&handle, StandardMaterial::from_color(RED))
        .unwrap();
    app.update();
    assert_eq!(shader_inputs(&app, mesh).0.base.base_color, RED);
}

/// A stack on the GPU: the scene's lattice (as `FfdTarget`, under an inverted box mask on
/// the mesh) then a second lattice at `strength` under a sphere mask on its layer
/// entity. The shader on the plugin's buffers, the picking image (`FfdCpuImage`) and the
/// CPU path switched to all give the same mesh, inside the plugin's bounds.
fn stack_on_the_gpu(compose: FfdCompose, strength: f32) {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, skewed());
    // Every rest normal the one the compute entry point transforms.
    let n = compute::normal().to_array();
    let mut meshes = app.world_mut().resource_mut::<Assets<Mesh>>();
    let m = meshes.get_mut(&source).unwrap();
    let count = m.count_vertices();
    m.insert_attribute(Mesh::ATTRIBUTE_NORMAL, vec![n; count]);
    let bulge = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2)),
            Transform::from_xyz(0.6, -0.8, 2.1),
        ))
        .id();
    app.world_mut().entity_mut(mesh).insert((
        compose,
        FfdCpuImage,
        FfdMask {
            source: FfdMaskSource::Box {
                half_extents: Vec3::splat(0.5),
                falloff: 0.4,
            },
            invert: true,
        },
    ));
    app.world_mut().spawn((
        FfdLayer {
            lattice: bulge,
            strength,
        },
        FfdLayerOf(mesh),
        Transform::from_xyz(0.5, -0.6, 2.3),
        FfdMask::new(FfdMaskSource::Sphere {
            center: Vec3::ZERO,
            radius: 0.3,
            falloff: 0.6,
        }),
    ));
    app.update();
    app.update();
    move_point(
        &mut app,
        lattice,
        UVec3::new(3, 3, 3),
        Vec3::new(0.4, 0.6, -0.2),
    );
    move_point(
        &mut app,
        bulge,
        UVec3::new(2, 2, 1),
        Vec3::new(0.3, 0.5, 0.1),
    );
    app.update();
    app.update();
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_some(),
        "on the GPU: {:?}",
        app.world()
            .resource::<FfdProblems>()
            .of(mesh)
            .collect::<Vec<_>>()
    );
    let rest = positions(&app, &source);
    gpu_agrees_with_cpu(
        &mut app,
        lattice,
        mesh,
        &rest,
        &format!("a stack ({compose:?}, strength {strength})"),
    );
}

#[test]
fn a_sequential_stack_with_masks_on_the_gpu_gives_the_cpu_paths_mesh() {
    stack_on_the_gpu(FfdCompose::Sequential, 0.6);
}

/// A layer's strength above 1 extrapolates (as Blender's modifier strength does): the
/// shader, the picking image and the CPU path agree, and the bounds still hold the mesh.
#[test]
fn a_layer_stronger_than_one_on_the_gpu_gives_the_cpu_paths_mesh() {
    stack_on_the_gpu(FfdCompose::Sequential, 1.8);
}

#[test]
fn an_additive_stack_with_masks_on_the_gpu_gives_the_cpu_paths_mesh() {
    stack_on_the_gpu(FfdCompose::Additive, 0.6);
}

/// Eight layers run on the GPU (the target and seven `FfdLayer`s, each at 0.7, two of them
/// under painted weight slots: one in the low half of the slab's two vec4, one in the high
/// half): the shader on the plugin's buffers and the slab's weights gives the CPU path's mesh.
/// A ninth layer keeps the mesh on the CPU.
#[test]
fn eight_layers_on_the_gpu_and_a_ninth_keeps_a_mesh_on_the_cpu() {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, skewed());
    let normal = compute::normal().to_array();
    let mut meshes = app.world_mut().resource_mut::<Assets<Mesh>>();
    let m = meshes.get_mut(&source).unwrap();
    let count = m.count_vertices();
    m.insert_attribute(Mesh::ATTRIBUTE_NORMAL, vec![normal; count]);
    let rest = bevy_ffd::testing::read_vec3(m, Mesh::ATTRIBUTE_POSITION);
    let slot = |f: fn(Vec3) -> f32| {
        rest.iter()
            .map(|p| f(*p).clamp(0.0, 1.0))
            .collect::<Vec<f32>>()
    };
    m.insert_attribute(bevy_ffd::ATTRIBUTE_FFD_WEIGHTS[1], slot(|p| p.x + 0.5));
    m.insert_attribute(bevy_ffd::ATTRIBUTE_FFD_WEIGHTS[2], slot(|p| 0.5 - p.z));
    app.world_mut().entity_mut(mesh).insert(FfdCpuImage);
    let mut lattices = vec![lattice];
    for k in 1..8 {
        let l = app
            .world_mut()
            .spawn((
                FfdLattice::new(UVec3::splat(2)),
                Transform::from_xyz(0.5 + 0.02 * k as f32, -1.0, 2.0),
            ))
            .id();
        let mut layer = app.world_mut().spawn((
            FfdLayer {
                lattice: l,
                strength: 0.7,
            },
            FfdLayerOf(mesh),
        ));
        match k {
            1 => layer.insert(FfdMask::new(FfdMaskSource::WeightSlot(1))),
            6 => layer.insert(FfdMask::new(FfdMaskSource::WeightSlot(2))),
            _ => &mut layer,
        };
        lattices.push(l);
    }
    app.update();
    app.update();
    for (k, l) in lattices.iter().enumerate() {
        let ijk = UVec3::new(k as u32 % 3, 2, (k as u32 + 1) % 3).min(UVec3::splat(2));
        move_point(
            &mut app,
            *l,
            ijk,
            Vec3::new(0.05, 0.08, -0.04) * (1.0 + k as f32 * 0.1),
        );
    }
    app.update();
    app.update();
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_some(),
        "eight layers on the GPU: {:?}",
        app.world()
            .resource::<FfdProblems>()
            .of(mesh)
            .collect::<Vec<_>>()
    );
    let painted = painted_of(&app, mesh, rest.len());
    // Layer 1 in channel 1 of the low half, layer 6 in channel 2 of the high half.
    for (i, p) in rest.iter().enumerate() {
        let (low, high) = (painted[2 * i], painted[2 * i + 1]);
        assert_eq!(
            [low[0], low[2], low[3], high[0], high[1], high[3]],
            [1.0; 6]
        );
        assert!((low[1] - (p.x + 0.5).clamp(0.0, 1.0)).abs() < 1e-6);
        assert!((high[2] - (0.5 - p.z).clamp(0.0, 1.0)).abs() < 1e-6);
    }
    gpu_agrees_with_cpu(&mut app, lattice, mesh, &rest, "eight layers");
    // Back to the GPU, and a ninth layer: one too many.
    app.world_mut().entity_mut(lattice).insert(FfdDeformOn::Gpu);
    app.update();
    app.update();
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_some()
    );
    app.world_mut()
        .spawn((FfdLayer::new(lattice), FfdLayerOf(mesh)));
    app.update();
    app.update();
    let problems = app.world().resource::<FfdProblems>();
    assert!(matches!(
        problems.get(mesh, ProblemKind::NotOnGpu),
        Some(Problem::NotOnGpu(GpuRefusal::TooManyLayers))
    ));
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_none()
    );
}

/// The two-joint bar of `testing::rig` on the GPU path with a world-space lattice (two
/// points moved), joint 1 turned, deformed `skinning`.
fn skinned_on_gpu(app: &mut App, skinning: FfdSkinning) -> (Rig, Entity) {
    let rig = rig(
        app,
        Transform::from_xyz(-1.0, 0.5, 2.0).with_rotation(Quat::from_rotation_y(0.6)),
        Transform::from_xyz(0.5, 0.0, 0.0),
    );
    let lattice = world_lattice(app);
    let red = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::from_color(RED));
    app.world_mut().entity_mut(rig.mesh).insert((
        FfdTarget(lattice),
        skinning,
        FfdDeformOn::Gpu,
        MeshMaterial3d(red),
    ));
    app.update();
    move_point(app, lattice, UVec3::new(2, 2, 2), Vec3::new(0.2, 0.3, -0.1));
    move_point(app, lattice, UVec3::new(0, 1, 1), Vec3::new(-0.1, 0.0, 0.2));
    app.world_mut()
        .get_mut::<Transform>(rig.joints[1])
        .unwrap()
        .rotation = Quat::from_axis_angle(Vec3::new(0.3, 0.2, 1.0).normalize(), 0.8);
    app.update();
    app.update();
    (rig, lattice)
}

#[test]
fn after_skinning_the_shader_deforms_the_posed_vertex_in_world_space() {
    let mut app = app();
    let (rig, lattice) = skinned_on_gpu(&mut app, FfdSkinning::AfterSkinning);
    // Drawn skinned, with the after-skinning shaders, culled by a box from its joints.
    assert!(app.world().get::<SkinnedMesh>(rig.mesh).is_some());
    assert!(app.world().get::<NoFrustumCulling>(rig.mesh).is_none());
    let (material, uniform, control) = shader_inputs(&app, rig.mesh);
    assert!(material.extension.after_skinning);
    // The shader gets the posed vertex Σ wₖJₖ·X (Bevy's skin_model) and must give
    // F(R·X) in the world: the lattice's F where the lattice is now.
    let rest = positions(&app, &rig.source);
    let posed = posed(&app, &rig);
    let state = lattice_state(&app, lattice);
    let f = state.lattice().unwrap();
    let to_world = app
        .world()
        .get::<GlobalTransform>(lattice)
        .unwrap()
        .affine();
    let want: Vec<Vec3> = posed
        .iter()
        .map(|p| deform_world(&app, lattice, *p))
        .collect();
    let a = Mat3::from(to_world.matrix3);
    let want_n: Vec<Vec3> = posed
        .iter()
        .map(|p| {
            let j = a * f.jacobian(to_world.inverse().transform_point3(*p)) * a.inverse();
            ffd_core::transform_normal(j, compute::normal())
        })
        .collect();
    assert!(
        max_distance(&want, &posed) > 0.05,
        "the lattice bends the bar"
    );
    let Some(gpu) = compute::run(material.extension.terms, &uniform, &control, &posed) else {
        compute::skipped("gpu::after_skinning_the_shader_deforms_the_posed_vertex_in_world_space");
        return;
    };
    let (worst, worst_n) = worst_against(&gpu, &want, &want_n);
    println!("after skinning, shader vs ffd_core: position {worst:.1e}, normal {worst_n:.1e}");
    assert!(worst < 1e-5 && worst_n < 1e-4, "{worst} {worst_n}");

    // The CPU path, switched to, draws the same vertices (its unskinned copy).
    app.world_mut()
        .entity_mut(rig.mesh)
        .insert(FfdDeformOn::Cpu);
    app.update();
    let mesh_world = app
        .world()
        .get::<GlobalTransform>(rig.mesh)
        .unwrap()
        .affine();
    let cpu = positions(&app, &mesh_handle(&app, rig.mesh));
    for i in 0..rest.len() {
        let got = Vec3::new(gpu[3 * i][0], gpu[3 * i][1], gpu[3 * i][2]);
        let drawn = mesh_world.transform_point3(cpu[i]);
        assert!(got.distance(drawn) < 1e-5, "vertex {i}: {got} vs {drawn}");
    }
    assert!(app.world().get::<NoFrustumCulling>(rig.mesh).is_none());
}

/// Every vertex an after-skinning GPU mesh draws, F(skin(X)) for X in `bind` (the bind
/// pose, morphed or not; skinned by `testing::skin`, deformed by `ffd_core` where the
/// lattice is), is inside its `Aabb` (in the mesh's space, where Bevy culls it); and how
/// much bigger than those vertices' own box it is, per axis.
fn drawn_inside_the_bounds(
    app: &App,
    rig: &Rig,
    lattice: Entity,
    bind: &[Vec3],
    what: &str,
) -> Vec3 {
    let aabb = *app.world().get::<Aabb>(rig.mesh).unwrap();
    let to_mesh = app
        .world()
        .get::<GlobalTransform>(rig.mesh)
        .unwrap()
        .affine()
        .inverse();
    let joints = joint_matrices(app, rig);
    let drawn: Vec<Vec3> = bind
        .iter()
        .zip(&rig.weights)
        .map(|(x, w)| to_mesh.transform_point3(deform_world(app, lattice, skin(&joints, *w, *x))))
        .collect();
    let (lo, hi) = (Vec3::from(aabb.min()), Vec3::from(aabb.max()));
    for p in &drawn {
        assert!(
            p.cmpge(lo - 1e-5).all() && p.cmple(hi + 1e-5).all(),
            "{what}: {p} outside {lo}..{hi}"
        );
    }
    let (dlo, dhi) = drawn
        .iter()
        .fold((Vec3::MAX, Vec3::MIN), |(a, b), p| (a.min(*p), b.max(*p)));
    (hi - lo) / (dhi - dlo).max(Vec3::splat(1e-3))
}

/// After skinning, the GPU path bounds the mesh from its joints: each joint's bind-pose
/// box of the vertices it weighs, posed, widened by the lattice. The box follows the
/// joints (a pose with the lattice unchanged) and the lattice; weights that Bevy's blend
/// does not keep between the joints (summing past 1) leave the mesh unculled, and fixed,
/// bounded again.
#[test]
fn after_skinning_the_bounds_follow_the_joints_and_the_lattice() {
    let mut app = app();
    let (rig, lattice) = skinned_on_gpu(&mut app, FfdSkinning::AfterSkinning);
    let bind = positions(&app, &rig.source);
    let slack = drawn_inside_the_bounds(&app, &rig, lattice, &bind, "posed");
    println!("the box against the drawn vertices' own: {slack}");
    assert!(slack.max_element() < 3.0, "not much bigger: {slack}");
    // A new pose, the lattice as it was.
    app.world_mut()
        .get_mut::<Transform>(rig.joints[1])
        .unwrap()
        .rotation = Quat::from_axis_angle(Vec3::new(-0.4, 0.1, 1.0).normalize(), -1.1);
    app.update();
    drawn_inside_the_bounds(&app, &rig, lattice, &bind, "posed again");
    // The lattice pulled far out.
    move_point(
        &mut app,
        lattice,
        UVec3::new(2, 2, 2),
        Vec3::new(1.5, 2.0, -1.0),
    );
    app.update();
    drawn_inside_the_bounds(&app, &rig, lattice, &bind, "pulled");
    assert!(app.world().get::<NoFrustumCulling>(rig.mesh).is_none());

    // Weights summing to 2: unbounded, so unculled; back to 1: bounded again.
    let set_weights = |app: &mut App, scale: f32| {
        let mut meshes = app.world_mut().resource_mut::<Assets<Mesh>>();
        let mesh = meshes.get_mut(&rig.source).unwrap();
        let w: Vec<[f32; 4]> = rig.weights.iter().map(|w| w.map(|x| x * scale)).collect();
        mesh.insert_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT, w);
    };
    set_weights(&mut app, 2.0);
    app.update();
    app.update();
    assert!(app.world().get::<NoFrustumCulling>(rig.mesh).is_some());
    set_weights(&mut app, 1.0);
    app.update();
    app.update();
    assert!(app.world().get::<NoFrustumCulling>(rig.mesh).is_none());
    drawn_inside_the_bounds(&app, &rig, lattice, &bind, "fixed");
}

/// Gives the rig's mesh morph targets of these position offsets (one per vertex each).
fn set_morph_targets(app: &mut App, rig: &Rig, targets: &[Vec<Vec3>]) {
    let image = MorphTargetImage::new(
        targets.iter().map(|t| {
            t.iter().map(|d| MorphAttributes {
                position: *d,
                ..default()
            })
        }),
        targets[0].len(),
        RenderAssetUsages::default(),
    )
    .unwrap();
    let image = app.world_mut().resource_mut::<Assets<Image>>().add(image.0);
    app.world_mut()
        .resource_mut::<Assets<Mesh>>()
        .get_mut(&rig.source)
        .unwrap()
        .set_morph_targets(image);
}

/// After skinning, a morphed mesh is bounded with its morphs: every vertex it draws,
/// F(skin(X + Σ wₜΔₜ)), inside its box through weights that grow, turn negative and
/// vanish, each frame's box from that frame's weights.
#[test]
fn after_skinning_a_morphed_mesh_is_bounded_with_its_morphs() {
    let mut app = app();
    let (rig, lattice) = skinned_on_gpu(&mut app, FfdSkinning::AfterSkinning);
    let rest = positions(&app, &rig.source);
    // Two targets: a swelling that varies from vertex to vertex, and a shift.
    let targets: [Vec<Vec3>; 2] = [
        rest.iter()
            .map(|x| Vec3::new(0.6 * x.x, 0.4 * x.y, -0.5 * x.z))
            .collect(),
        vec![Vec3::new(0.0, 0.0, 0.8); rest.len()],
    ];
    set_morph_targets(&mut app, &rig, &targets);
    for weights in [[0.8, 0.0], [1.5, -1.0], [-0.7, 0.4], [0.0, 0.0]] {
        app.world_mut()
            .entity_mut(rig.mesh)
            .insert(MeshMorphWeights::new(weights.to_vec()).unwrap());
        app.update();
        app.update();
        assert!(app.world().get::<NoFrustumCulling>(rig.mesh).is_none());
        let morphed: Vec<Vec3> = rest
            .iter()
            .enumerate()
            .map(|(v, x)| *x + weights[0] * targets[0][v] + weights[1] * targets[1][v])
            .collect();
        let what = format!("weights {weights:?}");
        drawn_inside_the_bounds(&app, &rig, lattice, &morphed, &what);
    }
}

#[test]
fn before_skinning_the_shader_deforms_the_bind_pose_in_mesh_space() {
    let mut app = app();
    let (rig, lattice) = skinned_on_gpu(&mut app, FfdSkinning::BeforeSkinning);
    assert!(app.world().get::<NoFrustumCulling>(rig.mesh).is_none());
    let (material, uniform, control) = shader_inputs(&app, rig.mesh);
    assert!(!material.extension.after_skinning);
    // The shader gets the bind pose X and gives F(X) in mesh space, which Bevy's blend
    // then poses (as it poses the CPU path's copy).
    let rest = positions(&app, &rig.source);
    let want = predicted(&app, lattice, rig.mesh, &rest);
    let n = vec![compute::normal(); rest.len()];
    let want_n = predicted_normals(&app, lattice, rig.mesh, &rest, &n);
    let Some(gpu) = compute::run(material.extension.terms, &uniform, &control, &rest) else {
        compute::skipped("gpu::before_skinning_the_shader_deforms_the_bind_pose_in_mesh_space");
        return;
    };
    let (worst, worst_n) = worst_against(&gpu, &want, &want_n);
    println!("before skinning, shader vs ffd_core: position {worst:.1e}, normal {worst_n:.1e}");
    assert!(worst < 1e-5 && worst_n < 1e-4, "{worst} {worst_n}");
}

/// Painted masks stay on the GPU: a vertex-group weight (`FfdMaskSource::Attribute`) on
/// the mesh's `FfdTarget` and a colour channel on a second layer (sequential, then
/// additive). The arena's weights slab holds the weights the CPU evaluates (one channel
/// per layer), and the copy the mesh draws goes without the colour its mask consumes;
/// the shader on
/// the plugin's buffers and those weights, the picking image and the CPU path switched
/// to all give the same mesh, inside the plugin's bounds.
#[test]
fn painted_masks_on_the_gpu_give_the_cpu_paths_mesh() {
    for compose in [FfdCompose::Sequential, FfdCompose::Additive] {
        painted_on_the_gpu(compose);
    }
}

fn painted_on_the_gpu(compose: FfdCompose) {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, skewed());
    let n_rest = compute::normal().to_array();
    let mut meshes = app.world_mut().resource_mut::<Assets<Mesh>>();
    let m = meshes.get_mut(&source).unwrap();
    let count = m.count_vertices();
    m.insert_attribute(Mesh::ATTRIBUTE_NORMAL, vec![n_rest; count]);
    // Weights that vary over the mesh (and repeat at seams, as a painted group does).
    let rest = bevy_ffd::testing::read_vec3(m, Mesh::ATTRIBUTE_POSITION);
    let group: Vec<f32> = rest.iter().map(|p| (p.y + 0.5).clamp(0.0, 1.0)).collect();
    let colours: Vec<[f32; 4]> = rest
        .iter()
        .map(|p| [0.2, (p.x * 0.8 + 0.5).clamp(0.0, 1.0), 0.3, 1.0])
        .collect();
    m.insert_attribute(bevy_ffd::ATTRIBUTE_FFD_WEIGHT, group.clone());
    m.insert_attribute(Mesh::ATTRIBUTE_COLOR, colours.clone());
    let bulge = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2)),
            Transform::from_xyz(0.6, -0.8, 2.1),
        ))
        .id();
    app.world_mut().entity_mut(mesh).insert((
        compose,
        FfdCpuImage,
        FfdMask::new(FfdMaskSource::Attribute),
    ));
    app.world_mut().spawn((
        FfdLayer::new(bulge),
        FfdLayerOf(mesh),
        FfdMask {
            source: FfdMaskSource::VertexColor(FfdColorChannel::Green),
            invert: true,
        },
    ));
    app.update();
    app.update();
    move_point(
        &mut app,
        lattice,
        UVec3::new(3, 3, 3),
        Vec3::new(0.4, 0.6, -0.2),
    );
    move_point(
        &mut app,
        bulge,
        UVec3::new(2, 2, 1),
        Vec3::new(0.3, 0.5, 0.1),
    );
    app.update();
    app.update();
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_some(),
        "{compose:?} on the GPU: {:?}",
        app.world()
            .resource::<FfdProblems>()
            .of(mesh)
            .collect::<Vec<_>>()
    );
    // The copy: the weights as the CPU reads them (no seam here splits a weight), the
    // colour gone (its mask consumes it), the group's attribute kept (FFD_WEIGHT is
    // consumed too).
    let copy_handle = mesh_handle(&app, mesh);
    let copy = app
        .world()
        .resource::<Assets<Mesh>>()
        .get(&copy_handle)
        .unwrap()
        .clone();
    assert!(
        copy.attribute(Mesh::ATTRIBUTE_COLOR).is_none(),
        "the colour is consumed"
    );
    assert!(
        copy.attribute(bevy_ffd::ATTRIBUTE_FFD_WEIGHT).is_none(),
        "the group is consumed"
    );
    let painted: Vec<[f32; 4]> = painted_of(&app, mesh, rest.len())
        .into_iter()
        .step_by(2)
        .collect();
    let seam_averaged = |values: &[f32], i: usize| {
        let same: Vec<f32> = (0..rest.len())
            .filter(|j| rest[*j] == rest[i])
            .map(|j| values[j])
            .collect();
        same.iter().sum::<f32>() / same.len() as f32
    };
    let green: Vec<f32> = colours.iter().map(|c| c[1]).collect();
    for i in 0..rest.len() {
        assert!(
            (painted[i][0] - seam_averaged(&group, i)).abs() < 1e-6,
            "group at {i}"
        );
        assert!(
            (painted[i][1] - (1.0 - seam_averaged(&green, i))).abs() < 1e-6,
            "inverted green at {i}"
        );
        assert_eq!([painted[i][2], painted[i][3]], [1.0, 1.0]);
    }
    let what = format!("painted masks ({compose:?})");
    gpu_agrees_with_cpu(&mut app, lattice, mesh, &rest, &what);
}

/// A painted mask on one lattice (no layers) stays on the GPU too, and its picking image
/// is the CPU path's mesh.
#[test]
fn a_painted_mask_on_one_lattice_stays_on_the_gpu() {
    let mut app = app();
    let (lattice, mesh, source) = scene(&mut app, skewed());
    let mut meshes = app.world_mut().resource_mut::<Assets<Mesh>>();
    let m = meshes.get_mut(&source).unwrap();
    let count = m.count_vertices();
    m.insert_attribute(
        Mesh::ATTRIBUTE_NORMAL,
        vec![compute::normal().to_array(); count],
    );
    let rest = bevy_ffd::testing::read_vec3(m, Mesh::ATTRIBUTE_POSITION);
    // Half the mesh left out: only the other half is bound.
    let group: Vec<f32> = rest.iter().map(|p| (p.y * 2.0).clamp(0.0, 1.0)).collect();
    m.insert_attribute(bevy_ffd::ATTRIBUTE_FFD_WEIGHT, group);
    app.world_mut()
        .entity_mut(mesh)
        .insert((FfdCpuImage, FfdMask::new(FfdMaskSource::Attribute)));
    app.update();
    move_point(
        &mut app,
        lattice,
        UVec3::new(3, 3, 3),
        Vec3::new(0.4, 0.6, -0.2),
    );
    app.update();
    app.update();
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_some()
    );
    assert!(
        app.world()
            .resource::<FfdProblems>()
            .get(mesh, ProblemKind::NotOnGpu)
            .is_none()
    );
    // The weights reach the shaders through the arena: the mesh draws the shared source.
    assert!(draws(&app, mesh, &source), "no copy of its own");
    let painted = painted_of(&app, mesh, rest.len());
    for (i, p) in rest.iter().enumerate() {
        assert_eq!(painted[2 * i][0], (p.y * 2.0).clamp(0.0, 1.0), "vertex {i}");
        assert_eq!(painted[2 * i + 1], [1.0; 4]);
    }
    gpu_agrees_with_cpu(
        &mut app,
        lattice,
        mesh,
        &rest,
        "a painted mask on one lattice",
    );
}

/// Motion vectors see the lattice move: the prepass deforms each vertex by the previous
/// frame's lattices as well (`ffd_deform_stack_previous`, the control buffer's second
/// half, kept while a camera draws motion vectors). Two frames with a point moved in each: the previous evaluation gives the mesh
/// as ffd_core predicts it a frame before, the current one as now (their difference is
/// the lattice's own motion); a frame without a move settles them (no motion left).
#[test]
fn motion_vectors_see_the_lattice_move() {
    let mut app = app();
    // A camera that draws motion vectors: only then are previous nets kept.
    app.world_mut()
        .spawn(bevy::core_pipeline::prepass::MotionVectorPrepass);
    let (lattice, mesh, source) = scene(&mut app, skewed());
    let rest = positions(&app, &source);
    move_point(
        &mut app,
        lattice,
        UVec3::new(3, 3, 3),
        Vec3::new(0.4, 0.6, -0.2),
    );
    app.update();
    let before = predicted(&app, lattice, mesh, &rest);
    move_point(
        &mut app,
        lattice,
        UVec3::new(0, 1, 2),
        Vec3::new(-0.3, 0.1, 0.2),
    );
    app.update();
    let now = predicted(&app, lattice, mesh, &rest);
    assert!(max_distance(&before, &now) > 0.05, "the lattice moved");
    let (material, uniform, control) = shader_inputs(&app, mesh);
    let terms = material.extension.terms;
    let (Some(current), Some(previous)) = (
        compute::run(terms, &uniform, &control, &rest),
        compute::run_previous(terms, &uniform, &control, &rest),
    ) else {
        compute::skipped("gpu::motion_vectors_see_the_lattice_move");
        return;
    };
    let at = |gpu: &[[f32; 4]]| -> Vec<Vec3> {
        (0..rest.len())
            .map(|i| Vec3::new(gpu[3 * i][0], gpu[3 * i][1], gpu[3 * i][2]))
            .collect()
    };
    assert!(max_distance(&at(&current), &now) < 1e-5, "this frame");
    assert!(
        max_distance(&at(&previous), &before) < 1e-5,
        "the frame before"
    );
    // A frame without a move: the previous frame's lattice is this one's.
    app.update();
    let (_, uniform, control) = shader_inputs(&app, mesh);
    let settled = compute::run_previous(terms, &uniform, &control, &rest).unwrap();
    assert!(max_distance(&at(&settled), &now) < 1e-5, "settled");
    // And a layered, masked mesh carries its previous nets too.
    let bulge = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(2)),
            Transform::from_xyz(0.6, -0.8, 2.1),
        ))
        .id();
    app.world_mut().spawn((
        FfdLayer::new(bulge),
        FfdLayerOf(mesh),
        FfdMask::new(FfdMaskSource::Sphere {
            center: Vec3::new(0.6, -0.8, 2.1),
            radius: 0.4,
            falloff: 0.6,
        }),
    ));
    app.update();
    app.update();
    let (_, uniform, control) = shader_inputs(&app, mesh);
    let first = compute::run(terms, &uniform, &control, &rest).unwrap();
    move_point(
        &mut app,
        bulge,
        UVec3::new(2, 2, 1),
        Vec3::new(0.3, 0.5, 0.1),
    );
    app.update();
    let (material, uniform, control) = shader_inputs(&app, mesh);
    let terms = material.extension.terms;
    let previous = compute::run_previous(terms, &uniform, &control, &rest).unwrap();
    let current = compute::run(terms, &uniform, &control, &rest).unwrap();
    assert!(
        max_distance(&at(&previous), &at(&first)) < 1e-6,
        "the stack a frame before"
    );
    assert!(
        max_distance(&at(&current), &at(&first)) > 1e-3,
        "the stack moved"
    );
}

/// A painted mask taken off a GPU mesh, the last mask in the world: the copy gets back the
/// colour the mask consumed and goes without the painted weights.
#[test]
fn a_painted_mask_taken_off_gives_the_copy_its_attributes_back() {
    let mut app = app();
    let (_, mesh, source) = scene(&mut app, Transform::default());
    let mut meshes = app.world_mut().resource_mut::<Assets<Mesh>>();
    let m = meshes.get_mut(&source).unwrap();
    let count = m.count_vertices();
    m.insert_attribute(Mesh::ATTRIBUTE_COLOR, vec![[0.2, 0.7, 0.3, 1.0]; count]);
    app.world_mut()
        .entity_mut(mesh)
        .insert(FfdMask::new(FfdMaskSource::VertexColor(
            FfdColorChannel::Green,
        )));
    app.update();
    app.update();
    let copy = |app: &App| {
        let handle = mesh_handle(app, mesh);
        app.world()
            .resource::<Assets<Mesh>>()
            .get(&handle)
            .unwrap()
            .clone()
    };
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_some()
    );
    // (A colour mask consumes the colour: the mesh draws a copy without it.)
    assert!(!draws(&app, mesh, &source));
    assert!(copy(&app).attribute(Mesh::ATTRIBUTE_COLOR).is_none());
    let w = painted_of(&app, mesh, count)[0];
    assert!((w[0] - 0.7).abs() < 1e-6 && w[1..] == [1.0; 3], "{w:?}");
    app.world_mut().entity_mut(mesh).remove::<FfdMask>();
    app.update();
    app.update();
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_some()
    );
    assert!(
        copy(&app).attribute(Mesh::ATTRIBUTE_COLOR).is_some(),
        "the colour is back"
    );
    assert!(draws(&app, mesh, &source), "the source again");
    assert_eq!(painted_of(&app, mesh, count), vec![[1.0; 4]; 2 * count]);
}

/// A soft lattice on the GPU path: a few steps after a hit, the shader on the plugin's
/// buffers gives the mesh of the lattice the body shows (its control lattice plus the
/// body's displacements xᵢ − x̄ᵢ⁰, rebuilt here from `FfdSoftBody::simulation`), positions
/// and normals.
#[test]
fn a_soft_lattice_on_the_gpu_gives_the_mesh_it_shows() {
    use bevy::time::TimeUpdateStrategy;
    use bevy_ffd::FfdSoftBody;
    let mut app = app();
    // One fixed step a frame.
    app.insert_resource(TimeUpdateStrategy::ManualDuration(
        std::time::Duration::from_nanos(15_625_000),
    ));
    let (lattice, mesh, source) = scene(&mut app, skewed());
    app.world_mut()
        .entity_mut(lattice)
        .insert(FfdSoftBody::new(0.3, 1.0));
    app.update();
    let top = app
        .world()
        .get::<GlobalTransform>(lattice)
        .unwrap()
        .transform_point(Vec3::new(0.3, 1.0, 0.0));
    app.world_mut()
        .get_mut::<FfdSoftBody>(lattice)
        .unwrap()
        .hit(top, Vec3::new(0.1, -0.8, 0.2));
    for _ in 0..4 {
        app.update();
    }
    let control = lattice_state(&app, lattice)
        .control_lattice()
        .unwrap()
        .clone();
    let (shown, _) = bevy_ffd::testing::with_soft_displacements(&app, lattice, control);
    let rest = positions(&app, &source);
    let to_lattice = mesh_to_lattice(&app, lattice, mesh);
    let a = Mat3::from(to_lattice.matrix3);
    let (want, want_n): (Vec<Vec3>, Vec<Vec3>) = rest
        .iter()
        .map(|x| {
            let (f, j) = shown.deform_point_with_jacobian(to_lattice.transform_point3(*x));
            let j = a.inverse() * j * a;
            (
                to_lattice.inverse().transform_point3(f),
                ffd_core::transform_normal(j, compute::normal()).normalize(),
            )
        })
        .unzip();
    assert!(max_distance(&want, &rest) > 0.02, "the hit deformed it");
    let (material, uniform, control) = shader_inputs(&app, mesh);
    let Some(gpu) = compute::run(material.extension.terms, &uniform, &control, &rest) else {
        compute::skipped("gpu::a_soft_lattice_on_the_gpu_gives_the_mesh_it_shows");
        return;
    };
    let (worst, worst_n) = worst_against(&gpu, &want, &want_n);
    println!("a soft lattice on the GPU vs by hand: position {worst:.1e}, normal {worst_n:.1e}");
    assert!(worst < 1e-5 && worst_n < 1e-4, "{worst} {worst_n}");
}

/// After skinning, the picking image is what the shaders draw, in the mesh entity's
/// space (where Bevy's ray casts place it): F(skin(X + Σ wₜΔₜ)) for every vertex, the
/// lattice's F where it is in the world (`deform_world`), also with a sphere mask in the
/// mesh entity's space (X + m·(F − X), m at the posed point). It follows a new pose with
/// the lattice unchanged, the morph weights and the mask; and a ray down onto a drawn
/// vertex hits the image there.
#[test]
fn after_skinning_the_picking_image_is_the_drawn_mesh() {
    let mut app = app();
    let (rig, lattice) = skinned_on_gpu(&mut app, FfdSkinning::AfterSkinning);
    app.world_mut().entity_mut(rig.mesh).insert(FfdCpuImage);
    app.update();
    let bind = positions(&app, &rig.source);
    // `shown`: a posed point (world) to where it is drawn (world), given the mesh's
    // world → mesh map.
    type Shown<'a> = &'a dyn Fn(&App, Vec3, Affine3A) -> Vec3;
    let check = |app: &App, morphed: &[Vec3], shown: Shown, what: &str| {
        let image = &app.world().get::<SimplifiedMesh>(rig.mesh).expect(what).0;
        let to_mesh = app
            .world()
            .get::<GlobalTransform>(rig.mesh)
            .unwrap()
            .affine()
            .inverse();
        let joints = joint_matrices(app, &rig);
        let want: Vec<Vec3> = morphed
            .iter()
            .zip(&rig.weights)
            .map(|(x, w)| to_mesh.transform_point3(shown(app, skin(&joints, *w, *x), to_mesh)))
            .collect();
        let got = positions(app, image);
        let worst = max_distance(&got, &want);
        println!("{what}: image vs F(skin(X)) {worst:.1e}");
        assert!(worst < 2e-5, "{what}: {worst}");
        // Not the bind pose, nor the bind pose deformed: the posed mesh.
        assert!(max_distance(&got, &bind) > 0.1, "{what}: posed");
        want
    };
    let one = |app: &App, p: Vec3, _: Affine3A| deform_world(app, lattice, p);
    check(&app, &bind, &one, "posed");
    // A new pose, the lattice as it was (no upload): the image follows.
    app.world_mut()
        .get_mut::<Transform>(rig.joints[1])
        .unwrap()
        .rotation = Quat::from_axis_angle(Vec3::new(-0.4, 0.1, 1.0).normalize(), -1.1);
    app.update();
    app.update();
    let drawn = check(&app, &bind, &one, "posed again");

    // Morphed: the image adds this frame's weights before skinning.
    let target: Vec<Vec3> = bind
        .iter()
        .map(|x| Vec3::new(0.5 * x.x, 0.3, -0.4 * x.z))
        .collect();
    set_morph_targets(&mut app, &rig, std::slice::from_ref(&target));
    app.world_mut()
        .entity_mut(rig.mesh)
        .insert(MeshMorphWeights::new(vec![0.7]).unwrap());
    app.update();
    app.update();
    let morphed: Vec<Vec3> = bind
        .iter()
        .zip(&target)
        .map(|(x, d)| *x + 0.7 * *d)
        .collect();
    check(&app, &morphed, &one, "morphed");

    // A sphere mask on the mesh (in its entity's space) about one end of the posed bar:
    // weighed at the posed point.
    let mask = FfdMask::new(FfdMaskSource::Sphere {
        center: drawn[0],
        radius: 0.3,
        falloff: 0.8,
    });
    app.world_mut()
        .entity_mut(rig.mesh)
        .insert((mask, MeshMorphWeights::new(vec![0.0]).unwrap()));
    app.update();
    app.update();
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(rig.mesh)
            .is_some(),
        "still on the GPU"
    );
    let weighed = |app: &App, p: Vec3, to_mesh: Affine3A| {
        let m = mask.weight_at(to_mesh.transform_point3(p)).unwrap();
        p + (deform_world(app, lattice, p) - p) * m
    };
    let masked = check(&app, &bind, &weighed, "masked");
    assert!(max_distance(&masked, &drawn) > 1e-2, "the mask changes it");

    // Ray casts test the mesh's `Aabb` first (in the same space): it holds the image.
    let aabb = *app.world().get::<Aabb>(rig.mesh).unwrap();
    let (lo, hi) = (Vec3::from(aabb.min()), Vec3::from(aabb.max()));
    for p in &masked {
        assert!(
            p.cmpge(lo - 1e-5).all() && p.cmple(hi + 1e-5).all(),
            "{p} outside"
        );
    }

    // A second layer after the target's (a sequential stack), unmasked: F₂(F₁(x)).
    app.world_mut().entity_mut(rig.mesh).remove::<FfdMask>();
    let second = world_lattice(&mut app);
    app.world_mut()
        .spawn((FfdLayer::new(second), FfdLayerOf(rig.mesh)));
    app.update();
    move_point(
        &mut app,
        second,
        UVec3::new(1, 1, 1),
        Vec3::new(0.1, -0.2, 0.15),
    );
    app.update();
    app.update();
    let stacked =
        |app: &App, p: Vec3, _: Affine3A| deform_world(app, second, deform_world(app, lattice, p));
    let two = check(&app, &bind, &stacked, "two layers");
    assert!(
        max_distance(&two, &drawn) > 1e-2,
        "the second layer changes it"
    );
}
