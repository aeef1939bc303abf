//! `FfdGpuPlugin`: handing meshes to the vertex shader and back, and uploading lattices.
//!
//! Reads: [`FfdDeformOn`] on meshes, targets and lattices; each lattice's shape and the
//! mesh's place in it (as `FfdSystems::Deform` does); the mesh's `StandardMaterial`.
//! Writes: per GPU mesh, its [`FfdMaterial`] and two storage buffers (only when the
//! lattice's version or the mesh's place changed: written into the renderer's buffers,
//! see `render.rs`), its `Aabb` (from the control points), and [`FfdMeshState`]'s copy,
//! put back at rest while the GPU draws it.

use bevy::asset::AssetEvent;
use bevy::asset::RenderAssetUsages;
use bevy::camera::primitives::Aabb;
use bevy::camera::visibility::NoAutoAabb;
use bevy::math::Affine3A;
use bevy::picking::PickingSystems;
use bevy::picking::mesh_picking::ray_cast::SimplifiedMesh;
use bevy::prelude::*;
use bevy::render::RenderApp;
use bevy::render::render_resource::BufferUsages;
use bevy::render::renderer::RenderDevice;
use bevy::render::storage::ShaderStorageBuffer;
use ffd_core::Lattice;

use super::material::{FfdExtension, FfdMaterial, add_shaders};
use super::pick::{PickMesh, refresh_pick_meshes};
use super::render::GpuUploads;
use super::{FfdDeformOn, GpuLattice};
use crate::FfdSystems;
use crate::deform::{mesh_space_lattice, refresh_mesh_lattice};
use crate::mesh_io::make_copy;
use crate::protocol::{FfdLatticeState, FfdMeshState, LayoutId, ShapeVersion, Shown};
use crate::space::Spaces;
use crate::warnings::{Problem, Warnings};

/// Deforms [`FfdDeformOn::Gpu`] meshes in the vertex shader. Add it beside
/// [`FfdPlugin`](crate::FfdPlugin).
///
/// A GPU mesh is drawn with an [`FfdMaterial`] made from its `StandardMaterial` (which
/// comes back when it returns to the CPU or is unbound); the mesh asset it draws stays
/// at rest, and a change of the lattice uploads its control points (16 bytes each) and
/// nothing else. Its `Aabb` is a box around the control points' reach
/// ([`Lattice::deformed_bounds`]), and ray casts (`MeshRayCast`, `MeshPickingPlugin`)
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
                        .before(crate::deform::deform_meshes),
                    (follow_base_materials, upload_lattices).in_set(FfdGpuSystems::Upload),
                ),
            )
            .add_systems(PreUpdate, refresh_pick_meshes.in_set(FfdGpuSystems::Pick))
            .add_observer(return_on_unbind);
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
struct NoStorageInVertex;

/// A mesh drawn by the GPU path.
#[derive(Component)]
pub(crate) struct GpuTarget {
    /// The user's material, put back when the mesh returns to the CPU.
    base: Handle<StandardMaterial>,
    material: Handle<FfdMaterial>,
    lattice_buffer: Handle<ShaderStorageBuffer>,
    control_buffer: Handle<ShaderStorageBuffer>,
    /// The lattice in mesh space, for the layout and place it was made for.
    pub(super) local: Option<LocalLattice>,
    /// The lattice version last uploaded.
    pub(super) uploaded: Option<ShapeVersion>,
    /// The sizes of the two buffers as the renderer last made them: writes of the same
    /// sizes go into those buffers, others make new ones.
    buffer_sizes: (usize, usize),
    /// The buffers were made anew last frame: prepare the material again now. (The
    /// renderer prepares materials and buffers in no set order, so a material prepared
    /// in the frame of a new buffer may still bind the old one.)
    rebind: bool,
    pub(super) pick: PickMesh,
}

/// A lattice mapped into a mesh's space.
pub(super) struct LocalLattice {
    pub(super) layout: LayoutId,
    pub(super) mesh_to_lattice: Affine3A,
    pub(super) lattice: Lattice,
}

/// What a mesh should be deformed on: its own setting, its target's, its lattice's.
fn wanted(state: &FfdMeshState, entity: Entity, modes: &Query<&FfdDeformOn>) -> FfdDeformOn {
    [entity, state.root, state.lattice]
        .into_iter()
        .find_map(|e| modes.get(e).ok().copied())
        .unwrap_or_default()
}

/// Hands meshes whose wanted device changed to the GPU or back to the CPU.
#[allow(clippy::too_many_arguments)]
fn switch_devices(
    mut commands: Commands,
    mut states: Query<(Entity, &mut FfdMeshState, Option<&GpuTarget>)>,
    changed: Query<Entity, Changed<FfdDeformOn>>,
    mut removed: RemovedComponents<FfdDeformOn>,
    modes: Query<&FfdDeformOn>,
    standard: Query<&MeshMaterial3d<StandardMaterial>>,
    mut meshes: ResMut<Assets<Mesh>>,
    std_materials: Res<Assets<StandardMaterial>>,
    mut materials: ResMut<Assets<FfdMaterial>>,
    mut buffers: ResMut<Assets<ShaderStorageBuffer>>,
    no_storage: Option<Res<NoStorageInVertex>>,
    mut warnings: ResMut<Warnings>,
    mut clock: ResMut<crate::clock::Clock>,
) {
    let _timed = clock.start();
    if no_storage.is_some() {
        return; // said once, in `finish`
    }
    let mut touched: Vec<Entity> = changed.iter().chain(removed.read()).collect();
    touched.sort_unstable();
    for (entity, mut state, gpu) in &mut states {
        let relevant = state.is_added()
            || [entity, state.root, state.lattice]
                .iter()
                .any(|e| touched.binary_search(e).is_ok());
        if !relevant {
            continue;
        }
        match (wanted(&state, entity, &modes), gpu) {
            (FfdDeformOn::Gpu, None) => {
                let Some(base) = standard.get(entity).ok().map(|m| m.0.clone()) else {
                    warnings.warn(entity, Problem::GpuMaterial, || {
                        "FfdDeformOn::Gpu needs a MeshMaterial3d<StandardMaterial> on the \
                         mesh; it stays on the CPU"
                            .into()
                    });
                    continue;
                };
                let Some(base_material) = std_materials.get(&base).cloned() else {
                    warnings.warn(entity, Problem::GpuMaterial, || {
                        "the mesh's StandardMaterial is not in Assets<StandardMaterial>; \
                         it stays on the CPU"
                            .into()
                    });
                    continue;
                };
                // The vertex shaders do not skin or morph (the CPU path's copy does both).
                let animated = meshes.get(&state.source).is_some_and(|m| {
                    m.contains_attribute(Mesh::ATTRIBUTE_JOINT_INDEX) || m.has_morph_targets()
                });
                if animated {
                    warnings.warn(entity, Problem::GpuMaterial, || {
                        "skinned and morphed meshes are deformed on the CPU only; this one \
                         stays there"
                            .into()
                    });
                    continue;
                }
                warnings.resolve(entity, Problem::GpuMaterial);
                // The GPU deforms the rest shape: put the copy back at rest.
                if state.shown != Shown::Stale
                    && let Some(source) = meshes.get(&state.source).map(make_copy)
                {
                    let _ = meshes.insert(&state.copy, source);
                }
                state.shown = Shown::Stale;
                // Filled by `upload_lattices` in this frame; never bound empty.
                let lattice_buffer = buffers.add(new_buffer(176));
                let control_buffer = buffers.add(new_buffer(16));
                let material = materials.add(FfdMaterial {
                    base: base_material,
                    extension: FfdExtension {
                        lattice: lattice_buffer.clone(),
                        control: control_buffer.clone(),
                    },
                });
                commands
                    .entity(entity)
                    .remove::<MeshMaterial3d<StandardMaterial>>()
                    .insert((
                        MeshMaterial3d(material.clone()),
                        NoAutoAabb,
                        GpuTarget {
                            base,
                            material,
                            lattice_buffer,
                            control_buffer,
                            local: None,
                            uploaded: None,
                            buffer_sizes: (0, 0),
                            rebind: false,
                            pick: PickMesh::default(),
                        },
                    ));
            }
            (FfdDeformOn::Cpu, Some(gpu)) => {
                // The CPU rewrites the copy in this frame, and Bevy bounds it again.
                state.shown = Shown::Stale;
                return_to_cpu(&mut commands, entity, gpu.base.clone());
            }
            _ => {}
        }
    }
}

/// A storage buffer of `len` zero bytes that the renderer can also write into (`render`).
fn new_buffer(len: usize) -> ShaderStorageBuffer {
    let mut buffer = ShaderStorageBuffer::new(&vec![0; len], RenderAssetUsages::default());
    buffer.buffer_description.usage |= BufferUsages::COPY_DST;
    buffer
}

/// Takes the GPU path's components off `entity` and gives it back its material.
fn return_to_cpu(commands: &mut Commands, entity: Entity, base: Handle<StandardMaterial>) {
    commands.queue(move |world: &mut World| {
        let Ok(mut e) = world.get_entity_mut(entity) else {
            return;
        };
        e.remove::<(
            GpuTarget,
            NoAutoAabb,
            SimplifiedMesh,
            MeshMaterial3d<FfdMaterial>,
        )>()
        .insert(MeshMaterial3d(base));
    });
}

/// A GPU mesh that is unbound gets its own material back.
fn return_on_unbind(
    event: On<Remove, FfdMeshState>,
    gpu: Query<&GpuTarget>,
    mut commands: Commands,
) {
    if let Ok(target) = gpu.get(event.entity) {
        return_to_cpu(&mut commands, event.entity, target.base.clone());
    }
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
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
fn upload_lattices(
    mut commands: Commands,
    mut targets: Query<(
        Entity,
        &FfdMeshState,
        &mut GpuTarget,
        Ref<GlobalTransform>,
        Option<&mut Aabb>,
    )>,
    lattices: Query<(&FfdLatticeState, Ref<GlobalTransform>)>,
    spaces: Spaces,
    mut buffers: ResMut<Assets<ShaderStorageBuffer>>,
    mut materials: ResMut<Assets<FfdMaterial>>,
    mut uploads: ResMut<GpuUploads>,
    mut warnings: ResMut<Warnings>,
    mut clock: ResMut<crate::clock::Clock>,
) {
    let _timed = clock.start();
    if !uploads.0.is_empty() {
        uploads.0.clear();
    }
    for (entity, state, mut gpu, transform, aabb) in &mut targets {
        let Ok((lattice_state, lattice_transform)) = lattices.get(state.lattice) else {
            continue;
        };
        let Some(shape) = lattice_state.shape.as_ref() else {
            continue;
        };
        let moved = transform.is_changed() || lattice_transform.is_changed();
        let same_layout = gpu.local.as_ref().is_some_and(|l| l.layout == shape.layout);
        if !same_layout || moved {
            let mesh_to_lattice = spaces.mesh_to_lattice(entity, state.lattice);
            let same_place = gpu
                .local
                .as_ref()
                .is_some_and(|l| l.mesh_to_lattice == mesh_to_lattice);
            if !(same_layout && same_place) {
                match mesh_space_lattice(&shape.effective, mesh_to_lattice) {
                    Ok(lattice) => {
                        gpu.local = Some(LocalLattice {
                            layout: shape.layout,
                            mesh_to_lattice,
                            lattice,
                        });
                        gpu.uploaded = None;
                        warnings.resolve(entity, Problem::BadTransform);
                    }
                    Err(e) => {
                        warnings.warn(entity, Problem::BadTransform, || {
                            format!("cannot place mesh in its lattice: {e}; left as drawn")
                        });
                        continue;
                    }
                }
            }
        }
        if gpu.uploaded == Some(shape.version) {
            if gpu.rebind {
                gpu.rebind = false;
                let _ = materials.get_mut(&gpu.material);
            }
            continue;
        }
        let gpu = &mut *gpu;
        let Some(local) = gpu.local.as_mut() else {
            continue;
        };
        refresh_mesh_lattice(&shape.effective, local.mesh_to_lattice, &mut local.lattice);
        let packed = GpuLattice::new(&local.lattice);
        let control = bytemuck::cast_slice(&packed.control).to_vec();
        let sizes = (packed.uniform.len(), control.len());
        for (handle, bytes) in [
            (&gpu.lattice_buffer, packed.uniform),
            (&gpu.control_buffer, control),
        ] {
            // Always listed: also supersedes a write still waiting in the render world.
            uploads.0.push((handle.id(), bytes.clone()));
            let asset = if sizes == gpu.buffer_sizes {
                // Same sizes: the renderer writes into its buffers (see `render`).
                buffers.get_mut_untracked(handle)
            } else {
                buffers.get_mut(handle)
            };
            if let Some(b) = asset {
                b.data = Some(bytes);
            }
        }
        if sizes != gpu.buffer_sizes {
            // New buffers: the material is prepared again (and once more in the next
            // frame: see `rebind`).
            gpu.buffer_sizes = sizes;
            let _ = materials.get_mut(&gpu.material);
            gpu.rebind = true;
        }
        let (min, max) = local
            .lattice
            .deformed_bounds(state.rest.min, state.rest.max);
        let bounds = Aabb::from_min_max(min, max);
        match aabb {
            Some(mut aabb) => *aabb = bounds,
            None => {
                commands.entity(entity).try_insert(bounds);
            }
        }
        gpu.uploaded = Some(shape.version);
    }
}
