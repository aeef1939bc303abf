//! Skinned meshes with morph targets: what a lattice does to them, on each path. Bevy adds
//! morph deltas in its vertex shader, before skinning, to the vertex buffer it is given;
//! the plugin decides (README, "Characters") that before skinning they are added unbent
//! to the deformed copy (F(X) + Δ). On the CPU path such meshes are deformed before
//! skinning whatever they ask for (the CPU does not add morphs); the GPU path's shaders
//! add them as Bevy's do, before skinning and after (there to the bind pose, which is
//! then skinned and deformed: F(skin(X + Δ))).

use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::{
    bind_space_lattice, headless_app_with, max_distance, mesh_handle, move_point, positions,
    predicted, rig,
};
use bevy_ffd::{FfdProblems, FfdSkinning, Problem, ProblemKind, SkinError};

/// The two-joint bar with morph targets, a lattice
/// beside it in bind space with one point moved, `skinning` and `on`.
fn morphed(
    app: &mut App,
    skinning: FfdSkinning,
    on: FfdDeformOn,
) -> (Entity, Entity, Handle<Mesh>) {
    let bar = rig(app, Transform::IDENTITY, Transform::IDENTITY);
    // (Not drawn: a handle is all the plugin looks at.)
    let morphs = Handle::<Image>::default();
    app.world_mut()
        .resource_mut::<Assets<Mesh>>()
        .get_mut(&bar.source)
        .unwrap()
        .set_morph_targets(morphs);
    let lattice = bind_space_lattice(app, &bar);
    let red = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    app.world_mut().entity_mut(bar.mesh).insert((
        FfdTarget(lattice),
        skinning,
        on,
        MeshMaterial3d(red),
    ));
    app.update();
    move_point(app, lattice, UVec3::new(2, 2, 1), Vec3::new(0.3, 0.1, -0.2));
    app.update();
    app.update();
    (bar.mesh, lattice, bar.source)
}

/// The copy is F(X) of the bind pose, skinned by Bevy, with the source's morph targets:
/// Bevy adds them to it unbent.
fn deformed_before_skinning(app: &App, mesh: Entity, lattice: Entity, source: &Handle<Mesh>) {
    let copy = mesh_handle(app, mesh);
    let meshes = app.world().resource::<Assets<Mesh>>();
    let (copy_mesh, source_mesh) = (meshes.get(&copy).unwrap(), meshes.get(source).unwrap());
    assert_eq!(copy_mesh.morph_targets(), source_mesh.morph_targets());
    assert!(copy_mesh.contains_attribute(Mesh::ATTRIBUTE_JOINT_INDEX));
    let rest = positions(app, source);
    let f_of_x = predicted(app, lattice, mesh, &rest);
    assert!(max_distance(&positions(app, &copy), &f_of_x) < 1e-5);
    assert!(max_distance(&f_of_x, &rest) > 0.01);
}

#[test]
fn before_skinning_morph_targets_are_added_unbent() {
    let mut app = headless_app_with(FfdGpuPlugin);
    let (mesh, lattice, source) = morphed(&mut app, FfdSkinning::BeforeSkinning, FfdDeformOn::Cpu);
    deformed_before_skinning(&app, mesh, lattice, &source);
}

#[test]
fn after_skinning_a_morphed_mesh_is_refused_on_the_cpu_and_deformed_before() {
    let mut app = headless_app_with(FfdGpuPlugin);
    let (mesh, lattice, source) = morphed(&mut app, FfdSkinning::AfterSkinning, FfdDeformOn::Cpu);
    let problems = app.world().resource::<FfdProblems>();
    assert_eq!(
        problems.get(mesh, ProblemKind::BadSkin),
        Some(&Problem::BadSkin(SkinError::Morphed))
    );
    deformed_before_skinning(&app, mesh, lattice, &source);
}

/// `mesh` is on the GPU path (no `NotOnGpu`): its `FfdMaterial`.
fn on_the_gpu(app: &App, mesh: Entity) -> &FfdMaterial {
    let problems = app.world().resource::<FfdProblems>();
    assert_eq!(problems.get(mesh, ProblemKind::NotOnGpu), None);
    let material = &app
        .world()
        .get::<MeshMaterial3d<FfdMaterial>>(mesh)
        .unwrap()
        .0;
    app.world()
        .resource::<Assets<FfdMaterial>>()
        .get(material)
        .unwrap()
}

/// The GPU path takes a morphed mesh: the vertex shaders add its morphs (F(X) + Δ before
/// skinning, as Bevy adds them to the CPU path's copy; `scripts/gpu_parity.sh` compares
/// the two pictures). It draws its copy at rest, which keeps the source's morph targets.
#[test]
fn a_morphed_mesh_is_deformed_on_the_gpu() {
    let mut app = headless_app_with(FfdGpuPlugin);
    let (mesh, _, source) = morphed(&mut app, FfdSkinning::BeforeSkinning, FfdDeformOn::Gpu);
    assert!(!on_the_gpu(&app, mesh).extension.after_skinning);
    let copy = mesh_handle(&app, mesh);
    let meshes = app.world().resource::<Assets<Mesh>>();
    let (copy_mesh, source_mesh) = (meshes.get(&copy).unwrap(), meshes.get(&source).unwrap());
    assert_eq!(copy_mesh.morph_targets(), source_mesh.morph_targets());
    assert_eq!(positions(&app, &copy), positions(&app, &source));
}

/// After skinning, the GPU path keeps a morphed mesh too (no `SkinError::Morphed`: that
/// is the CPU's skinning), with the after-skinning shaders.
#[test]
fn after_skinning_a_morphed_mesh_stays_on_the_gpu() {
    let mut app = headless_app_with(FfdGpuPlugin);
    let (mesh, _, _) = morphed(&mut app, FfdSkinning::AfterSkinning, FfdDeformOn::Gpu);
    assert!(on_the_gpu(&app, mesh).extension.after_skinning);
    let problems = app.world().resource::<FfdProblems>();
    assert_eq!(problems.get(mesh, ProblemKind::BadSkin), None);
    // Unculled: its morph image (a default handle here) holds no offsets to bound it by
    // (`tests/gpu.rs` bounds a mesh whose image does).
    assert!(
        app.world()
            .get::<bevy::camera::visibility::NoFrustumCulling>(mesh)
            .is_some()
    );
}
