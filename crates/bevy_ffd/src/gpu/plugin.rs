//! `FfdGpuPlugin`, and `FfdGpuSystems::Upload`: uploading lattices. (Switching is in
//! `switch.rs`, picking in `pick.rs`, the render world's writes in `render.rs`.)
//!
//! Reads: each GPU mesh's lattice shape and its place in it (as `FfdSystems::Deform`
//! does); the `StandardMaterial` it was made from.
//! Writes: per GPU mesh, its [`FfdMaterial`] and two storage buffers (only when the
//! lattice's version or the mesh's place changed: written into the renderer's buffers,
//! see `render.rs`), and its `Aabb` (from the control points).

use bevy::asset::AssetEvent;
use bevy::camera::primitives::Aabb;
use bevy::picking::PickingSystems;
use bevy::prelude::*;
use bevy::render::RenderApp;
use bevy::render::renderer::RenderDevice;
use bevy::render::storage::ShaderStorageBuffer;

use super::material::{FfdMaterial, add_shaders};
use super::pick::{PickMesh, refresh_pick_meshes};
use super::render::GpuUploads;
use super::switch::{NewMeshStates, record_new_state, return_on_unbind, switch_devices};
use super::{FfdDeformOn, GpuLattice, GpuLayer, GpuStack};
use crate::FfdSystems;
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdMeshState, ShapeVersion};
use crate::space::Placement;
use crate::stack::{StackInputs, StackState, gpu_mask};

/// Deforms [`FfdDeformOn::Gpu`] meshes in the vertex shader. Add it beside
/// [`FfdPlugin`](crate::FfdPlugin).
///
/// A GPU mesh is drawn with an [`FfdMaterial`] made from its `StandardMaterial` (which
/// comes back when it returns to the CPU or is unbound); the mesh asset it draws stays
/// at rest, and a change of the lattice uploads its control points (16 bytes each) and
/// nothing else. Its `Aabb` is a box around the control points' reach
/// ([`Lattice::deformed_bounds`](ffd_core::Lattice::deformed_bounds)), and ray casts (`MeshRayCast`, `MeshPickingPlugin`)
/// hit the deformed surface through a `SimplifiedMesh` the plugin deforms on the CPU
/// only when a picking ray reaches the mesh's box.
///
/// Without a renderer (headless apps, tests) the plugin still does all of that except
/// drawing.
pub struct FfdGpuPlugin;

/// The GPU plugin's system sets.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FfdGpuSystems {
    /// In `FfdSystems::Deform`, before the CPU deforms: hands meshes to the GPU and back.
    Switch,
    /// In `FfdSystems::Deform`: uploads changed lattices and bounds GPU meshes.
    Upload,
    /// In `PreUpdate`, between `PickingSystems::ProcessInput` and
    /// `PickingSystems::Backend`: deforms the CPU image of GPU meshes a ray reaches.
    Pick,
}

impl Plugin for FfdGpuPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<GpuUploads>()
            .init_resource::<NewMeshStates>()
            .register_type::<FfdDeformOn>()
            .register_type::<super::FfdCpuImage>()
            .init_asset::<ShaderStorageBuffer>()
            .init_asset::<StandardMaterial>()
            .configure_sets(
                PostUpdate,
                (FfdGpuSystems::Switch, FfdGpuSystems::Upload)
                    .chain()
                    .in_set(FfdSystems::Deform),
            )
            .configure_sets(
                PreUpdate,
                FfdGpuSystems::Pick
                    .after(PickingSystems::ProcessInput)
                    .before(PickingSystems::Backend),
            )
            .add_systems(
                PostUpdate,
                (
                    switch_devices
                        .in_set(FfdGpuSystems::Switch)
                        .before(crate::stack::deform_stacks)
                        .before(crate::deform::deform_meshes),
                    (follow_base_materials, upload_lattices).in_set(FfdGpuSystems::Upload),
                ),
            )
            .add_systems(PreUpdate, refresh_pick_meshes.in_set(FfdGpuSystems::Pick))
            .add_observer(return_on_unbind)
            .add_observer(record_new_state);
        if app.get_sub_app(RenderApp).is_some() {
            app.add_plugins(MaterialPlugin::<FfdMaterial>::default());
            super::render::build(app);
            if let Some(mut shaders) = app.world_mut().get_resource_mut::<Assets<Shader>>() {
                add_shaders(&mut shaders);
            }
        } else {
            app.init_asset::<FfdMaterial>();
        }
    }

    fn finish(&self, app: &mut App) {
        let Some(render_app) = app.get_sub_app(RenderApp) else {
            return;
        };
        let Some(device) = render_app.world().get_resource::<RenderDevice>() else {
            return;
        };
        // The material binds two storage buffers to the vertex stage.
        if device.limits().max_storage_buffers_per_shader_stage < 2 {
            warn!(
                "bevy_ffd: this renderer has no storage buffers in vertex shaders (WebGL2?): \
                 FfdDeformOn::Gpu meshes are deformed on the CPU"
            );
            app.insert_resource(NoStorageInVertex);
        }
    }
}

/// The renderer cannot read storage buffers in vertex shaders (WebGL2): every mesh stays
/// on the CPU.
#[derive(Resource)]
pub(super) struct NoStorageInVertex;

/// A mesh drawn by the GPU path.
#[derive(Component)]
pub(crate) struct GpuTarget {
    /// The user's material, put back when the mesh returns to the CPU.
    pub(super) base: Handle<StandardMaterial>,
    pub(super) material: Handle<FfdMaterial>,
    pub(super) lattice_buffer: Handle<ShaderStorageBuffer>,
    pub(super) control_buffer: Handle<ShaderStorageBuffer>,
    /// The lattice version last uploaded (from the mesh's `FfdMeshState::placement`).
    pub(super) uploaded: Option<ShapeVersion>,
    /// For a mesh with layers or a mask: the stack last uploaded (uploaded again only
    /// when it differs).
    pub(super) packed: Option<GpuStack>,
    /// Uploads so far: what the picking image is compared with.
    pub(super) serial: u64,
    /// The sizes of the two buffers as the renderer last made them: writes of the same
    /// sizes go into those buffers, others make new ones.
    pub(super) buffer_sizes: (usize, usize),
    /// The buffers were made anew last frame: prepare the material again now. (The
    /// renderer prepares materials and buffers in no set order, so a material prepared
    /// in the frame of a new buffer may still bind the old one.)
    pub(super) rebind: bool,
    pub(super) pick: PickMesh,
}

/// Keeps each GPU mesh's material in step with the `StandardMaterial` it was made from.
fn follow_base_materials(
    mut events: MessageReader<AssetEvent<StandardMaterial>>,
    targets: Query<&GpuTarget>,
    std_materials: Res<Assets<StandardMaterial>>,
    mut materials: ResMut<Assets<FfdMaterial>>,
    mut clock: ResMut<crate::clock::Clock>,
) {
    let _timed = clock.start();
    let modified: Vec<AssetId<StandardMaterial>> = events
        .read()
        .filter_map(|e| match e {
            AssetEvent::Modified { id } => Some(*id),
            _ => None,
        })
        .collect();
    if modified.is_empty() {
        return;
    }
    for target in &targets {
        if modified.contains(&target.base.id())
            && let Some(base) = std_materials.get(&target.base)
            && let Some(material) = materials.get_mut(&target.material)
        {
            material.base = base.clone();
        }
    }
}

/// Uploads the lattice of every GPU mesh whose lattice changed or that moved in it, and
/// bounds the mesh.
fn upload_lattices(
    mut commands: Commands,
    mut targets: Query<(
        Entity,
        &mut FfdMeshState,
        &mut GpuTarget,
        Ref<GlobalTransform>,
        Option<&mut Aabb>,
        Option<&mut StackState>,
    )>,
    inputs: StackInputs,
    mut buffers: ResMut<Assets<ShaderStorageBuffer>>,
    mut materials: ResMut<Assets<FfdMaterial>>,
    mut uploads: ResMut<GpuUploads>,
    mut problems: ResMut<FfdProblems>,
    mut clock: ResMut<crate::clock::Clock>,
) {
    let _timed = clock.start();
    if !uploads.0.is_empty() {
        uploads.0.clear();
    }
    let any_masks = !inputs.masks.is_empty();
    for (entity, mut state, mut gpu, transform, aabb, stack) in &mut targets {
        let (lattices, spaces) = (&inputs.lattices, &inputs.spaces);
        if let Some(mut stack) = stack {
            // Layers: every slot placed and packed; uploaded when the stack differs.
            let Ok((layers, additive)) = stack.gpu_layers(
                entity,
                state.root,
                transform.is_changed(),
                &inputs,
                &mut problems,
            ) else {
                continue;
            };
            let packed = GpuStack::new(&layers, additive);
            let (lo, hi) = stack.gpu_bounds(state.rest.min, state.rest.max);
            let gpu = &mut *gpu;
            if gpu.packed.as_ref() != Some(&packed) {
                gpu.packed = Some(packed.clone());
                upload(gpu, packed, &mut buffers, &mut materials, &mut uploads);
                set_bounds(&mut commands, entity, aabb, lo, hi);
            } else if gpu.rebind {
                gpu.rebind = false;
                mark_changed(&mut materials, &gpu.material);
            }
            continue;
        }
        let Ok((lattice_state, lattice_transform)) = lattices.get(state.lattice) else {
            continue;
        };
        let Some(shape) = lattice_state.shape.as_ref() else {
            continue;
        };
        let moved = transform.is_changed() || lattice_transform.is_changed();
        let state = &mut *state;
        match Placement::update(
            &mut state.placement,
            shape,
            moved,
            spaces,
            entity,
            state.lattice,
        ) {
            Ok(false) => {}
            Ok(true) => {
                gpu.uploaded = None;
                gpu.pick.placed_anew();
                problems.clear(entity, ProblemKind::BadPlacement);
            }
            Err(e) => {
                problems.raise(entity, Problem::BadPlacement(e));
                continue;
            }
        }
        // A sphere or box mask on the mesh or its root: compared as packed, as a stack.
        let mask = any_masks
            .then(|| gpu_mask(entity, &[entity, state.root], &inputs))
            .flatten();
        if mask.is_none() && gpu.packed.is_none() && gpu.uploaded == Some(shape.version) {
            if gpu.rebind {
                gpu.rebind = false;
                mark_changed(&mut materials, &gpu.material);
            }
            continue;
        }
        let gpu = &mut *gpu;
        let Some(placement) = state.placement.as_mut() else {
            continue;
        };
        placement.refresh(shape);
        let local = placement.lattice();
        let blend = placement.blend();
        let lattice = GpuLattice::with_blend(local, blend);
        let packed = match mask {
            None => GpuStack::single(lattice),
            Some(_) => GpuStack::new(
                &[GpuLayer {
                    lattice,
                    strength: 1.0,
                    mask,
                }],
                false,
            ),
        };
        if mask.is_some() && gpu.packed.as_ref() == Some(&packed) {
            gpu.uploaded = Some(shape.version);
            continue;
        }
        gpu.packed = mask.is_some().then(|| packed.clone());
        upload(gpu, packed, &mut buffers, &mut materials, &mut uploads);
        let (lo, hi) = local.deformed_bounds(state.rest.min, state.rest.max);
        // X + b·(F(X) − X) = (1 − b)·X + b·F(X), with X in the rest box and F(X) in (lo, hi);
        // a mask's m ≤ 1 keeps a vertex between X and that.
        let (mut min, mut max) = (
            state.rest.min * (1.0 - blend) + lo * blend,
            state.rest.max * (1.0 - blend) + hi * blend,
        );
        if mask.is_some() {
            (min, max) = (min.min(state.rest.min), max.max(state.rest.max));
        }
        set_bounds(&mut commands, entity, aabb, min, max);
        gpu.uploaded = Some(shape.version);
    }
}

/// Writes `packed` into the mesh's two buffers (into the renderer's own when the sizes
/// did not change, see `render`), and the material's `terms`.
fn upload(
    gpu: &mut GpuTarget,
    packed: GpuStack,
    buffers: &mut Assets<ShaderStorageBuffer>,
    materials: &mut Assets<FfdMaterial>,
    uploads: &mut GpuUploads,
) {
    let control = bytemuck::cast_slice(&packed.control).to_vec();
    let sizes = (packed.uniform.len(), control.len());
    let terms = packed.terms;
    for (handle, bytes) in [
        (&gpu.lattice_buffer, packed.uniform),
        (&gpu.control_buffer, control),
    ] {
        let same_size = sizes == gpu.buffer_sizes;
        if same_size
            && buffers
                .get(handle)
                .is_some_and(|b| b.data.as_ref() == Some(&bytes))
        {
            // What was last listed (the asset holds it): most moves leave the lattice's
            // uniform as it was and change a few control points.
            continue;
        }
        // Listed: also supersedes a write still waiting in the render world.
        uploads.0.push((handle.id(), bytes.clone()));
        let asset = if same_size {
            // Same sizes: the renderer writes into its buffers (see `render`).
            buffers.get_mut_untracked(handle)
        } else {
            buffers.get_mut(handle)
        };
        if let Some(b) = asset {
            b.data = Some(bytes);
        }
    }
    if let Some(m) = materials.get(&gpu.material)
        && m.extension.terms != terms
        && let Some(m) = materials.get_mut(&gpu.material)
    {
        // Another pipeline, with arrays as long as this lattice needs.
        m.extension.terms = terms;
    }
    if sizes != gpu.buffer_sizes {
        // New buffers: the material is prepared again (and once more in the next
        // frame: see `rebind`).
        gpu.buffer_sizes = sizes;
        mark_changed(materials, &gpu.material);
        gpu.rebind = true;
    }
    gpu.serial += 1;
}

/// Sets (or adds) the mesh's `Aabb`.
fn set_bounds(
    commands: &mut Commands,
    entity: Entity,
    aabb: Option<Mut<Aabb>>,
    min: Vec3,
    max: Vec3,
) {
    let bounds = Aabb::from_min_max(min, max);
    match aabb {
        Some(mut aabb) => *aabb = bounds,
        None => {
            commands.entity(entity).try_insert(bounds);
        }
    }
}

/// Marks `material` changed, so that the renderer prepares it again (its bind group then
/// picks up the storage buffers as they are now) although none of its fields changed:
/// `Assets::get_mut` alone queues `AssetEvent::Modified`, which is what prepares a
/// material again.
fn mark_changed(materials: &mut Assets<FfdMaterial>, material: &Handle<FfdMaterial>) {
    let _ = materials.get_mut(material);
}
