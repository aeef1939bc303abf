//! Test support shared by the workspace's tests and benchmarks: a headless app, mesh
//! readers, control-point helpers, and exact predictions from `ffd_core`.
//!
//! Not needed to use the plugin; public so that every test in the workspace builds its
//! app the same way.

use bevy::asset::{AssetEvent, AssetEventSystems, RenderAssetUsages};
use bevy::mesh::{Mesh3d, MeshPlugin, PrimitiveTopology, VertexAttributeValues};
use bevy::prelude::*;

use crate::{FfdControlPoint, FfdLatticeState, FfdPlugin};

mod rig;
pub use rig::{
    Rig, bar, bind_space_lattice, deform_world, joint_matrices, posed, rig, skin, world_lattice,
};

/// Counts `AssetEvent::Modified` for meshes, to observe re-uploads.
#[derive(Resource, Default, Debug)]
pub struct ModifiedMeshes(pub usize);

/// The bytes of one of the GPU path's arena buffers as the main world holds them (what
/// a material's `stacks`, `layers` or `control` handle binds, once this frame's writes
/// reach the GPU): the buffer assets' own bytes go to the render world.
#[cfg(feature = "gpu")]
pub fn arena_bytes(
    app: &App,
    buffer: &Handle<bevy::render::storage::ShaderStorageBuffer>,
) -> Vec<u8> {
    app.world()
        .resource::<crate::gpu::GpuArena>()
        .bytes_of(buffer)
        .expect("one of the arena's buffers")
        .to_vec()
}

/// `MinimalPlugins` + assets + meshes + transforms + [`FfdPlugin`], no window, no GPU;
/// with `Aabb`s computed as in a full app, and [`ModifiedMeshes`] counting re-uploads.
pub fn headless_app() -> App {
    headless_app_with(())
}

/// [`headless_app`] with more plugins (for example Bevy's `AnimationPlugin`).
pub fn headless_app_with<M>(extra: impl bevy::app::Plugins<M>) -> App {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        AssetPlugin::default(),
        MeshPlugin,
        TransformPlugin,
        FfdPlugin::default(),
    ))
    .add_plugins(extra);
    app.init_resource::<ModifiedMeshes>();
    app.add_systems(
        PostUpdate,
        bevy::camera::visibility::calculate_bounds.after(AssetEventSystems),
    );
    app.add_systems(
        Last,
        |mut r: MessageReader<AssetEvent<Mesh>>, mut m: ResMut<ModifiedMeshes>| {
            let n = r
                .read()
                .filter(|e| matches!(e, AssetEvent::Modified { .. }))
                .count();
            if n > 0 {
                m.0 += n;
            }
        },
    );
    app.finish();
    app.cleanup();
    app
}

/// A UV sphere of radius 1 with normals and (per-vertex orthogonal) tangents.
pub fn sphere() -> Mesh {
    let mut mesh = Sphere::new(1.0).mesh().uv(24, 12);
    let tangents: Vec<[f32; 4]> = read_vec3(&mesh, Mesh::ATTRIBUTE_NORMAL)
        .iter()
        .map(|n| n.any_orthonormal_vector().extend(1.0).to_array())
        .collect();
    mesh.insert_attribute(Mesh::ATTRIBUTE_TANGENT, tangents);
    mesh
}

/// `n` points on the unit sphere (a Fibonacci lattice, in a mesh-like order) as a point
/// list with normals.
pub fn point_cloud(n: usize) -> Mesh {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    let pts: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let y = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let r = (1.0 - y * y).sqrt();
            let a = golden * i as f32;
            [r * a.cos(), y, r * a.sin()]
        })
        .collect();
    let mut mesh = Mesh::new(PrimitiveTopology::PointList, RenderAssetUsages::default());
    mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, pts.clone());
    mesh.insert_attribute(Mesh::ATTRIBUTE_NORMAL, pts);
    mesh
}

/// Adds a mesh asset.
pub fn add_mesh(app: &mut App, mesh: Mesh) -> Handle<Mesh> {
    app.world_mut().resource_mut::<Assets<Mesh>>().add(mesh)
}

/// A Float32x3 attribute of a mesh (panics if absent: tests know what they built).
pub fn read_vec3(mesh: &Mesh, id: impl Into<bevy::mesh::MeshVertexAttributeId>) -> Vec<Vec3> {
    match mesh.attribute(id) {
        Some(VertexAttributeValues::Float32x3(p)) => p.iter().map(|p| Vec3::from(*p)).collect(),
        other => panic!("expected Float32x3, found {other:?}"),
    }
}

/// The positions of a mesh asset.
pub fn positions(app: &App, handle: &Handle<Mesh>) -> Vec<Vec3> {
    let mesh = app.world().resource::<Assets<Mesh>>().get(handle).unwrap();
    read_vec3(mesh, Mesh::ATTRIBUTE_POSITION)
}

/// The normals of a mesh asset.
pub fn normals(app: &App, handle: &Handle<Mesh>) -> Vec<Vec3> {
    let mesh = app.world().resource::<Assets<Mesh>>().get(handle).unwrap();
    read_vec3(mesh, Mesh::ATTRIBUTE_NORMAL)
}

/// The handle an entity shows now.
pub fn mesh_handle(app: &App, e: Entity) -> Handle<Mesh> {
    app.world().get::<Mesh3d>(e).unwrap().0.clone()
}

/// The control-point entity `ijk` of `lattice` (a child of it).
pub fn control_point(app: &mut App, lattice: Entity, ijk: UVec3) -> Entity {
    let mut q = app
        .world_mut()
        .query::<(Entity, &FfdControlPoint, &ChildOf)>();
    q.iter(app.world())
        .find(|(_, p, c)| c.parent() == lattice && p.index == ijk)
        .unwrap_or_else(|| panic!("no control point {ijk} under {lattice}"))
        .0
}

/// Moves control point `ijk` of `lattice` by `delta` (lattice space).
pub fn move_point(app: &mut App, lattice: Entity, ijk: UVec3, delta: Vec3) {
    let e = control_point(app, lattice, ijk);
    app.world_mut().get_mut::<Transform>(e).unwrap().translation += delta;
}

/// The lattice's state.
pub fn lattice_state(app: &App, lattice: Entity) -> &FfdLatticeState {
    app.world().get::<FfdLatticeState>(lattice).unwrap()
}

/// Mesh space → lattice space, from the two `GlobalTransform`s (independently of the
/// plugin's own composition of local transforms).
pub fn mesh_to_lattice(app: &App, lattice: Entity, mesh: Entity) -> bevy::math::Affine3A {
    let mesh_to_world = app.world().get::<GlobalTransform>(mesh).unwrap().affine();
    let lattice_to_world = app
        .world()
        .get::<GlobalTransform>(lattice)
        .unwrap()
        .affine();
    lattice_to_world.inverse() * mesh_to_world
}

/// Where `ffd_core` puts each rest vertex of `mesh` (mesh space) for the lattice as it is
/// now, computed from the two `GlobalTransform`s: mesh → lattice space, eq. (3) there,
/// and back.
pub fn predicted(app: &App, lattice: Entity, mesh: Entity, rest: &[Vec3]) -> Vec<Vec3> {
    let state = lattice_state(app, lattice);
    let (l, b) = (state.lattice().unwrap(), state.output_blend());
    let to_lattice = mesh_to_lattice(app, lattice, mesh);
    let to_mesh = to_lattice.inverse();
    rest.iter()
        .map(|r| {
            let x = to_lattice.transform_point3(*r);
            to_mesh.transform_point3(x + (l.deform_point(x) - x) * b)
        })
        .collect()
}

/// The unit normals `ffd_core` predicts for rest vertices `rest` with rest normals
/// `normals` (mesh space): the cofactor of the Jacobian, seen from mesh space.
pub fn predicted_normals(
    app: &App,
    lattice: Entity,
    mesh: Entity,
    rest: &[Vec3],
    normals: &[Vec3],
) -> Vec<Vec3> {
    let state = lattice_state(app, lattice);
    let (l, b) = (state.lattice().unwrap(), state.output_blend());
    let to_lattice = mesh_to_lattice(app, lattice, mesh);
    let a = Mat3::from(to_lattice.matrix3);
    rest.iter()
        .zip(normals)
        .map(|(r, n)| {
            // J in mesh space: A⁻¹ · J_lattice · A, of X + b·(F(X) − X).
            let jl = l.jacobian(to_lattice.transform_point3(*r));
            let jl = Mat3::IDENTITY * (1.0 - b) + jl * b;
            let j = a.inverse() * jl * a;
            ffd_core::transform_normal(j, *n).normalize()
        })
        .collect()
}
/// `base` (the lattice's control points, as the test has them) with the displacements
/// xᵢ − x̄ᵢ⁰ of the soft body on `lattice` added: the lattice a soft body shows, rebuilt
/// by hand from `FfdSoftBody::simulation`; and the largest displacement (how far it
/// wobbles).
pub fn with_soft_displacements(
    app: &App,
    lattice: Entity,
    mut base: ffd_core::Lattice,
) -> (ffd_core::Lattice, f32) {
    let body = app.world().get::<crate::FfdSoftBody>(lattice).unwrap();
    let sim = body.simulation().unwrap();
    let mut wobble = 0.0f32;
    for (i, (x, rest)) in sim.positions().iter().zip(sim.original_rest()).enumerate() {
        let ijk = base.ijk_of(i);
        base.set_point(ijk, base.point(ijk) + (*x - *rest));
        wobble = wobble.max(x.distance(*rest));
    }
    (base, wobble)
}

/// The largest distance between corresponding points.
pub fn max_distance(a: &[Vec3], b: &[Vec3]) -> f32 {
    assert_eq!(a.len(), b.len(), "different lengths");
    a.iter()
        .zip(b)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max)
}

/// A lattice at the origin and a sphere bound to it, both spawned, two frames run:
/// (lattice, mesh entity, the sphere's own handle).
pub fn bound_sphere(app: &mut App, lattice: crate::FfdLattice) -> (Entity, Entity, Handle<Mesh>) {
    let source = add_mesh(app, sphere());
    let lattice = app.world_mut().spawn(lattice).id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), crate::FfdTarget(lattice)))
        .id();
    app.update();
    app.update();
    (lattice, mesh, source)
}

/// The plugin's own time ([`FfdCpuTime`](crate::FfdCpuTime)) summed over `iters` frames
/// of `frame`: what the benches report as `plugin_systems`.
pub fn plugin_time(
    app: &mut App,
    iters: u64,
    mut frame: impl FnMut(&mut App),
) -> std::time::Duration {
    let mut total = std::time::Duration::ZERO;
    for _ in 0..iters {
        frame(app);
        // Published at the start of the next frame.
        app.world_mut().run_schedule(First);
        total += app.world().resource::<crate::FfdCpuTime>().last_frame;
    }
    total
}
