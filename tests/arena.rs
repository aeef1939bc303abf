//! The GPU path's arena (`FfdGpuPlugin`): every GPU mesh's lattices in three shared
//! storage buffers, each mesh's row its `MeshTag`, one `FfdMaterial` per
//! `StandardMaterial` and shader variant. Headless (no renderer): the buffers' bytes as
//! the main world holds them, run through the WGSL in a compute shader where a Vulkan
//! adapter exists (lavapipe is enough), against the CPU path.

use bevy::mesh::{Mesh3d, MeshTag};
use bevy::prelude::*;
use bevy::render::storage::ShaderStorageBuffer;
use bevy_ffd::prelude::*;
use bevy_ffd::problem::GpuRefusal;
use bevy_ffd::testing::{
    headless_app_with, max_distance, mesh_handle, move_point, positions, sphere,
};
use bevy_ffd::{FfdProblems, Problem, ProblemKind};

#[path = "support/compute.rs"]
#[allow(dead_code)] // (what tests/arena.rs does not use)
mod compute;

/// A lattice at `x` on the GPU path with a sphere in it drawn with `material`.
fn prop(app: &mut App, x: f32, material: &Handle<StandardMaterial>) -> (Entity, Entity) {
    let source = app.world_mut().resource_mut::<Assets<Mesh>>().add(sphere());
    prop_of(app, x, material, source)
}

/// [`prop`] of the mesh `source`.
fn prop_of(
    app: &mut App,
    x: f32,
    material: &Handle<StandardMaterial>,
    source: Handle<Mesh>,
) -> (Entity, Entity) {
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(3)),
            FfdDeformOn::Gpu,
            Transform::from_xyz(x, 0.0, 0.0),
        ))
        .id();
    let mesh = app
        .world_mut()
        .spawn((
            Mesh3d(source),
            MeshMaterial3d(material.clone()),
            FfdTarget(lattice),
            Transform::default(),
            ChildOf(lattice),
        ))
        .id();
    (lattice, mesh)
}

fn material(app: &mut App, color: Color) -> Handle<StandardMaterial> {
    app.world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::from_color(color))
}

fn ffd_material(app: &App, mesh: Entity) -> AssetId<FfdMaterial> {
    app.world()
        .get::<MeshMaterial3d<FfdMaterial>>(mesh)
        .unwrap()
        .0
        .id()
}

fn tag(app: &App, mesh: Entity) -> u32 {
    app.world().get::<MeshTag>(mesh).unwrap().0
}

/// The arena's buffers as the material binds them, at `mesh`'s row.
fn arena_at(app: &App, mesh: Entity) -> (u32, compute::Arena) {
    let handle = &app
        .world()
        .get::<MeshMaterial3d<FfdMaterial>>(mesh)
        .unwrap()
        .0;
    let material = app
        .world()
        .resource::<Assets<FfdMaterial>>()
        .get(handle)
        .unwrap();
    let bytes = |h: &Handle<ShaderStorageBuffer>| bevy_ffd::testing::arena_bytes(app, h);
    let arena = compute::Arena {
        stacks: bytes(&material.extension.stacks),
        layers: bytes(&material.extension.layers),
        control: bytes(&material.extension.control),
        row: tag(app, mesh),
    };
    (material.extension.terms, arena)
}

#[test]
fn meshes_share_a_material_and_find_their_own_rows() {
    let mut app = headless_app_with(FfdGpuPlugin);
    let (red, blue) = (
        material(&mut app, Color::srgb(0.9, 0.1, 0.1)),
        material(&mut app, Color::srgb(0.1, 0.1, 0.9)),
    );
    let props: Vec<(Entity, Entity)> = (0..5)
        .map(|i| {
            let m = if i == 3 { &blue } else { &red };
            prop(&mut app, 3.0 * i as f32, m)
        })
        .collect();
    app.update();
    app.update();
    // Each lattice bent its own way.
    for (i, (lattice, _)) in props.iter().enumerate() {
        let d = 0.4 + 0.1 * i as f32;
        move_point(
            &mut app,
            *lattice,
            UVec3::new(3, 3, 3),
            Vec3::new(d, 2.0 * d, -d),
        );
        move_point(
            &mut app,
            *lattice,
            UVec3::new(0, i as u32 % 4, 1),
            Vec3::new(-d, 0.0, d),
        );
    }
    app.update();

    // One material per StandardMaterial (one variant here), one row per mesh.
    let red_material = ffd_material(&app, props[0].1);
    for (i, (_, mesh)) in props.iter().enumerate() {
        assert_eq!(
            ffd_material(&app, *mesh) == red_material,
            i != 3,
            "prop {i}"
        );
    }
    assert_eq!(app.world().resource::<Assets<FfdMaterial>>().len(), 2);
    let mut tags: Vec<u32> = props.iter().map(|(_, m)| tag(&app, *m)).collect();
    tags.sort_unstable();
    tags.dedup();
    assert_eq!(tags.len(), props.len(), "distinct rows");

    // The shader at each mesh's row of the shared buffers against the CPU path.
    let rest = positions(&app, &mesh_handle(&app, props[0].1));
    let gpu: Vec<Option<Vec<[f32; 4]>>> = props
        .iter()
        .map(|(_, mesh)| {
            let (terms, arena) = arena_at(&app, *mesh);
            compute::run_arena(terms, &arena, &rest)
        })
        .collect();
    for (lattice, _) in &props {
        app.world_mut()
            .entity_mut(*lattice)
            .insert(FfdDeformOn::Cpu);
    }
    app.update();
    for (i, ((_, mesh), gpu)) in props.iter().zip(gpu).enumerate() {
        let cpu = positions(&app, &mesh_handle(&app, *mesh));
        assert!(
            cpu.iter().zip(&rest).any(|(a, b)| a.distance(*b) > 0.05),
            "prop {i} is bent"
        );
        let Some(gpu) = gpu else {
            compute::skipped("arena::meshes_share_a_material_and_find_their_own_rows");
            return;
        };
        let worst = (0..rest.len())
            .map(|v| Vec3::from_slice(&gpu[3 * v][..3]).distance(cpu[v]))
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "prop {i}: {worst}");
    }
    // Back on the CPU: no mesh keeps a tag, and (once the dropped handles are counted,
    // in the next frame) no shared material is left.
    app.update();
    assert_eq!(app.world().resource::<Assets<FfdMaterial>>().len(), 0);
    assert!(
        props
            .iter()
            .all(|(_, m)| app.world().get::<MeshTag>(*m).is_none())
    );
}

#[test]
fn a_leaving_mesh_gives_back_its_row_and_its_share_of_the_material() {
    let mut app = headless_app_with(FfdGpuPlugin);
    let red = material(&mut app, Color::srgb(0.9, 0.1, 0.1));
    let (a, mesh_a) = prop(&mut app, 0.0, &red);
    let (_, mesh_b) = prop(&mut app, 3.0, &red);
    app.update();
    app.update();
    let (row_a, shared) = (tag(&app, mesh_a), ffd_material(&app, mesh_b));
    app.world_mut().entity_mut(a).despawn();
    app.update();
    assert_eq!(ffd_material(&app, mesh_b), shared, "still drawn with it");
    let (_, mesh_c) = prop(&mut app, 6.0, &red);
    app.update();
    app.update();
    assert_eq!(tag(&app, mesh_c), row_a, "the freed row is taken again");
    assert_eq!(ffd_material(&app, mesh_c), shared);
    assert_eq!(app.world().resource::<Assets<FfdMaterial>>().len(), 1);
}

#[test]
fn a_mesh_with_a_tag_of_its_own_stays_on_the_cpu_and_keeps_it() {
    let mut app = headless_app_with(FfdGpuPlugin);
    let red = material(&mut app, Color::srgb(0.9, 0.1, 0.1));
    let (_, mesh) = prop(&mut app, 0.0, &red);
    app.world_mut().entity_mut(mesh).insert(MeshTag(77));
    app.update();
    app.update();
    assert_eq!(tag(&app, mesh), 77);
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_none()
    );
    let problem = |app: &App| {
        app.world()
            .resource::<FfdProblems>()
            .get(mesh, ProblemKind::NotOnGpu)
            .cloned()
    };
    assert_eq!(
        problem(&app),
        Some(Problem::NotOnGpu(GpuRefusal::MeshTagTaken))
    );
    // Untagged, it goes to the GPU, and the problem is cleared.
    app.world_mut().entity_mut(mesh).remove::<MeshTag>();
    app.update();
    assert!(
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_some()
    );
    assert_eq!(problem(&app), None);
}

/// A game that puts its own `MeshTag` on a mesh already on the GPU path (whose tag is its
/// arena row) keeps that tag: the mesh goes back to the CPU, deformed there, with
/// `MeshTagTaken`; the tag taken off, it returns to the GPU with a row of its own.
#[test]
fn a_tag_put_on_a_gpu_mesh_is_kept_and_the_mesh_goes_to_the_cpu() {
    let mut app = headless_app_with(FfdGpuPlugin);
    let red = material(&mut app, Color::srgb(0.9, 0.1, 0.1));
    let (lattice, mesh) = prop(&mut app, 0.0, &red);
    let (_, other) = prop(&mut app, 3.0, &red);
    app.update();
    app.update();
    let on_gpu = |app: &App| {
        app.world()
            .get::<MeshMaterial3d<FfdMaterial>>(mesh)
            .is_some()
    };
    assert!(on_gpu(&app));
    // The other mesh's row: the shaders would read its lattices.
    let row = tag(&app, other);
    app.world_mut().entity_mut(mesh).insert(MeshTag(row));
    app.update();
    app.update();
    assert_eq!(tag(&app, mesh), row, "the game's tag is kept");
    assert!(!on_gpu(&app));
    assert_eq!(
        app.world()
            .resource::<FfdProblems>()
            .get(mesh, ProblemKind::NotOnGpu),
        Some(&Problem::NotOnGpu(GpuRefusal::MeshTagTaken))
    );
    // Deformed on the CPU: its copy follows the lattice.
    let copy = mesh_handle(&app, mesh);
    let before = positions(&app, &copy);
    move_point(&mut app, lattice, UVec3::ONE, Vec3::new(0.0, 0.3, 0.0));
    app.update();
    let after = positions(&app, &mesh_handle(&app, mesh));
    assert!(max_distance(&before, &after) > 1e-3);
    // Untagged: back on the GPU, its own row again, the problem cleared.
    app.world_mut().entity_mut(mesh).remove::<MeshTag>();
    app.update();
    app.update();
    assert!(on_gpu(&app));
    assert_ne!(tag(&app, mesh), tag(&app, other));
    assert!(
        app.world()
            .resource::<FfdProblems>()
            .get(mesh, ProblemKind::NotOnGpu)
            .is_none()
    );
}

/// The mesh assets' count and their vertex bytes.
fn mesh_assets(app: &App) -> (usize, usize) {
    let meshes = app.world().resource::<Assets<Mesh>>();
    let bytes = meshes
        .iter()
        .map(|(_, m)| m.count_vertices() * m.get_vertex_size() as usize)
        .sum();
    (meshes.len(), bytes)
}

#[test]
fn gpu_meshes_draw_the_shared_source_and_hold_no_copy() {
    let mut app = headless_app_with(FfdGpuPlugin);
    let red = material(&mut app, Color::srgb(0.9, 0.1, 0.1));
    let source = app.world_mut().resource_mut::<Assets<Mesh>>().add(sphere());
    let props: Vec<(Entity, Entity)> = (0..1000)
        .map(|i| prop_of(&mut app, 3.0 * i as f32, &red, source.clone()))
        .collect();
    app.update();
    app.update();
    let (count, bytes) = mesh_assets(&app);
    println!("1,000 GPU props of one mesh: {count} mesh assets, {bytes} vertex bytes");
    assert_eq!(count, 1, "the source alone");
    assert!(props.iter().all(|(_, m)| mesh_handle(&app, *m) == source));
    // An edit of the source binds every prop anew, with a new copy: each draws the
    // source again, and the copies go.
    let _ = app
        .world_mut()
        .resource_mut::<Assets<Mesh>>()
        .get_mut(&source);
    app.update();
    app.update();
    assert_eq!(mesh_assets(&app).0, 1, "after an edit of the source");
    assert!(props.iter().all(|(_, m)| mesh_handle(&app, *m) == source));
    // Bent on the GPU: the source stays at rest.
    let rest = positions(&app, &source);
    move_point(
        &mut app,
        props[0].0,
        UVec3::new(3, 3, 3),
        Vec3::new(0.5, 1.0, -0.5),
    );
    app.update();
    assert_eq!(positions(&app, &source), rest);

    // Back on the CPU, a prop draws a copy of its own, deformed; on the GPU again, the
    // source, and the copy's vertices go.
    app.world_mut()
        .entity_mut(props[0].0)
        .insert(FfdDeformOn::Cpu);
    app.update();
    let copy = mesh_handle(&app, props[0].1);
    assert_ne!(copy, source);
    let bent = positions(&app, &copy);
    assert!(bent.iter().zip(&rest).any(|(a, b)| a.distance(*b) > 0.05));
    assert_eq!(mesh_assets(&app).0, 2);
    app.world_mut()
        .entity_mut(props[0].0)
        .insert(FfdDeformOn::Gpu);
    app.update();
    assert_eq!(mesh_handle(&app, props[0].1), source);
    app.update();
    assert_eq!(mesh_assets(&app).0, 1);
    // Unbound, it draws its own mesh again.
    app.world_mut().entity_mut(props[1].1).remove::<FfdTarget>();
    app.update();
    app.update();
    assert_eq!(mesh_handle(&app, props[1].1), source);
    assert!(
        app.world()
            .get::<MeshMaterial3d<StandardMaterial>>(props[1].1)
            .is_some()
    );
}
