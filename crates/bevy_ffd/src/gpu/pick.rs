//! `FfdGpuSystems::Pick`: what ray casts see of a GPU-deformed mesh.
//!
//! Bevy's `MeshRayCast` (and so `MeshPickingPlugin`) reads vertex data on the CPU, where a
//! GPU mesh is at rest. So each GPU mesh gets a `SimplifiedMesh`: a main-world-only mesh
//! (never uploaded) with the source's indices and deformed positions. It is deformed
//! lazily: only in a frame where a picking ray (`RayMap`) passes through the mesh's
//! `Aabb` and the lattice changed since it was last deformed. A lattice wobbling far
//! from every pointer costs nothing; one under the cursor costs one position-only
//! deformation per change, as the CPU path would.
//!
//! A mesh with [`FfdCpuImage`] has its image deformed after every change, rays or not,
//! for tools that read positions (exports, wireframes, physics).
//!
//! Skinned meshes: before skinning, the image is the deformed bind pose, which is what
//! Bevy's ray casts test a skinned mesh against. After skinning, it is the posed mesh as
//! the shaders deform it, taken into the mesh entity's space (`pick_posed.rs`), so rays
//! hit what is drawn.
//!
//! Reads: `RayMap`, each GPU mesh's `Aabb`, `GlobalTransform` and placement (as the
//! last upload left it). Writes: the `SimplifiedMesh` asset and component, and the
//! placement's binding (made on the first ray that reaches the mesh).

use bevy::asset::RenderAssetUsages;
use bevy::camera::primitives::Aabb;
use bevy::math::bounding::Aabb3d;
use bevy::mesh::Indices;
use bevy::picking::backend::ray::RayMap;
use bevy::picking::mesh_picking::ray_cast::{SimplifiedMesh, ray_aabb_intersection_3d};
use bevy::prelude::*;

use super::plugin::GpuTarget;
use crate::problem::{FfdProblems, Problem};
use crate::protocol::FfdMeshState;
use crate::stack::{StackInputs, StackState};

/// On a GPU-deformed mesh: keep its `SimplifiedMesh` (the CPU image ray casts read)
/// deformed after every change of the lattice, whether or not a ray reaches it. For
/// tools that read the deformed positions; it costs what the CPU path's positions cost.
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component, Default, Debug, Clone)]
pub struct FfdCpuImage;

/// A GPU mesh's CPU image for ray casts.
#[derive(Default)]
pub(crate) struct PickMesh {
    /// Main world only: the source's indices and the deformed positions, and the source
    /// it was made from.
    mesh: Option<(Handle<Mesh>, AssetId<Mesh>)>,
    /// The upload ([`GpuTarget`]'s serial) its positions show.
    shows: Option<u64>,
    /// After skinning: the pose and upload its positions show (`pick_posed.rs`).
    pub(super) posed: Option<super::pick_posed::Posed>,
}

impl PickMesh {
    /// The mesh was placed anew in its lattice: the image is behind whatever the version.
    pub(super) fn placed_anew(&mut self) {
        self.shows = None;
        self.posed = None;
    }

    /// The image of mesh `entity` (made, and worn as its `SimplifiedMesh`, on the first
    /// call and for a new source); `None` while the source is loading.
    pub(super) fn image(
        &mut self,
        entity: Entity,
        state: &FfdMeshState,
        meshes: &mut Assets<Mesh>,
        commands: &mut Commands,
    ) -> Option<Handle<Mesh>> {
        let source = state.source.id();
        match &self.mesh {
            Some((h, of)) if *of == source && meshes.contains(h) => Some(h.clone()),
            _ => {
                let image = meshes.get(source).map(pick_image)?;
                let h = meshes.add(image);
                commands
                    .entity(entity)
                    .try_insert(SimplifiedMesh(h.clone()));
                self.mesh = Some((h.clone(), source));
                self.posed = None;
                Some(h)
            }
        }
    }
}

/// Deforms the CPU image of every GPU mesh a picking ray reaches, if it is behind.
pub(crate) fn refresh_pick_meshes(
    rays: Option<Res<RayMap>>,
    mut targets: Query<
        (
            Entity,
            &mut FfdMeshState,
            &mut GpuTarget,
            &GlobalTransform,
            &Aabb,
            Has<FfdCpuImage>,
            Option<&mut StackState>,
        ),
        Without<crate::options::DeformsInWorld>,
    >,
    always_wanted: Query<(), With<FfdCpuImage>>,
    inputs: StackInputs,
    mut meshes: ResMut<Assets<Mesh>>,
    mut commands: Commands,
    mut problems: ResMut<FfdProblems>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    let rays = rays.as_deref();
    // No ray and no mesh that wants its image every frame: no image is wanted.
    if rays.is_none_or(|r| r.map.is_empty()) && always_wanted.is_empty() {
        return;
    }
    for (entity, mut state, mut gpu, transform, aabb, always, stack) in &mut targets {
        let version = gpu.serial;
        if version == 0 || gpu.pick.shows == Some(version) {
            continue;
        }
        // (Written only past this point: an idle frame marks no GPU mesh changed.)
        let gpu = &mut *gpu;
        if !(always || reached(rays, aabb, transform)) {
            continue;
        }
        let Some(handle) = gpu.pick.image(entity, &state, &mut meshes, &mut commands) else {
            continue;
        };
        if let Some(mut stack) = stack {
            // The layers evaluated as the CPU path does, into the image.
            if stack
                .update(entity, &state, &inputs, &mut meshes, &handle, &mut problems)
                .is_ok()
            {
                gpu.pick.shows = Some(version);
            }
            continue;
        }
        let Some(mesh) = meshes.get_mut(&handle) else {
            continue;
        };
        let state = &mut *state;
        let Some(placement) = state.placement.as_mut() else {
            continue;
        };
        // The placement's lattice is as the last upload left it: at `version`. Bound as
        // the CPU path binds it: a mask that leaves vertices out binds only the others
        // (`mask::reached`), which stay at rest.
        let mask = state.mask.as_ref();
        let active = mask.and_then(|m| m.active.as_deref());
        let bound = match (mask, active) {
            (Some(m), Some(_)) => &m.active_positions,
            _ => &state.rest.positions,
        };
        let (binding, lattice) = match placement.bound(bound) {
            Ok(bound) => bound,
            Err(e) => {
                problems.raise(entity, Problem::Unbindable(e.clone()));
                continue;
            }
        };
        let mut deformed = vec![Vec3::ZERO; binding.len()];
        if binding.deform_positions(lattice, &mut deformed).is_err() {
            continue;
        }
        let blend = placement.blend();
        let mut positions = state.rest.positions.clone();
        for (k, f) in deformed.iter().enumerate() {
            let i = active.map_or(k, |a| a[k] as usize);
            // The mask's weights (any mask: kept up to date for every mesh).
            let m = mask.map_or(1.0, |m| m.weights[i]);
            positions[i] = if blend != 1.0 || mask.is_some() {
                ffd_core::weighted_point(state.rest.positions[i], *f, blend * m)
            } else {
                *f
            };
        }
        write_positions(mesh, &positions);
        gpu.pick.shows = Some(version);
    }
}

/// Whether a picking ray reaches `aabb` (a mesh's, in its space) placed by `transform`.
pub(super) fn reached(rays: Option<&RayMap>, aabb: &Aabb, transform: &GlobalTransform) -> bool {
    let bounds = Aabb3d::new(aabb.center, aabb.half_extents);
    let affine = transform.affine();
    rays.into_iter()
        .flat_map(|r| &r.map)
        .any(|(_, ray)| ray_aabb_intersection_3d(*ray, &bounds, &affine).is_some())
}

/// The image's positions (in the mesh entity's space).
pub(super) fn write_positions(image: &mut Mesh, positions: &[Vec3]) {
    // The picking image is the plugin's own (MAIN_WORLD), so this cannot fail.
    let _ = image.try_insert_attribute(
        Mesh::ATTRIBUTE_POSITION,
        bytemuck::cast_slice::<Vec3, [f32; 3]>(positions).to_vec(),
    );
}

/// The source's triangles with positions only, kept in the main world.
fn pick_image(source: &Mesh) -> Mesh {
    let mut mesh = Mesh::new(source.primitive_topology(), RenderAssetUsages::MAIN_WORLD);
    if let Ok(Some(indices)) = source.try_indices_option() {
        mesh.insert_indices(match indices {
            Indices::U16(v) => Indices::U16(v.clone()),
            Indices::U32(v) => Indices::U32(v.clone()),
        });
    }
    mesh
}
