//! `FfdGpuSystems::Upload`: the lattices of GPU meshes into their buffers.
//!
//! Reads: each GPU mesh's lattice (`LatticeShape`), its place in it, its layers and
//! sphere or box masks.
//! Writes: the mesh's two storage buffers (and [`GpuUploads`], the writes the render
//! world applies to its own buffers), its material's `terms`, its `Aabb` (unless it is
//! deformed after skinning: `skin_bounds.rs`),
//! `GpuTarget::{uploaded, packed, serial}`.
//!
//! A mesh is looked at only when something it reads changed. (Packing on all cores was
//! tried and measured slower: 1.13 against 0.95 ms for 1,000 lattices of 64 points; the
//! work is a few reads per control point that miss the cache, and the buffers made on
//! one thread and freed on another cost the allocator more than the split saves.)

use bevy::camera::primitives::Aabb;
use bevy::core_pipeline::prepass::MotionVectorPrepass;
use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy::render::storage::ShaderStorageBuffer;

use super::material::FfdMaterial;
use super::plugin::GpuTarget;
use super::render::GpuUploads;
use super::stack::{gpu_bounds, gpu_layers, gpu_mask, placed_bounds};
use super::{GpuLattice, GpuLayer, GpuMask, GpuStack};
use crate::options::DeformsInWorld;
use crate::problem::FfdProblems;
use crate::protocol::{FfdLatticeState, FfdMeshState, LatticeShape, ShapeChange, laid_out};
use crate::space::Placement;
use crate::stack::{StackInputs, StackState};

/// GPU meshes that moved, changed state (bound anew, masked, switched path) or came to
/// the GPU path since the last frame.
type ChangedGpuMeshes = Query<
    'static,
    'static,
    (),
    (
        With<GpuTarget>,
        Or<(
            Changed<FfdMeshState>,
            Added<GpuTarget>,
            Changed<GlobalTransform>,
        )>,
    ),
>;

/// GPU meshes with everything an upload writes.
type GpuMeshes = Query<
    'static,
    'static,
    (
        Entity,
        &'static mut FfdMeshState,
        &'static mut GpuTarget,
        Ref<'static, GlobalTransform>,
        Option<&'static mut Aabb>,
        Option<&'static mut StackState>,
        // (Bounded by `skin_bounds`, from its joints.)
        Has<DeformsInWorld>,
    ),
>;

/// Where the uploads go.
#[derive(SystemParam)]
pub(super) struct Sinks<'w, 's> {
    buffers: ResMut<'w, Assets<ShaderStorageBuffer>>,
    materials: ResMut<'w, Assets<FfdMaterial>>,
    uploads: ResMut<'w, GpuUploads>,
    /// For painted masks' weights in the copies (`painted.rs`).
    meshes: ResMut<'w, Assets<Mesh>>,
    /// Cameras that draw motion vectors: only with one do the control buffers keep the
    /// previous frame's nets (twice the bytes a move uploads).
    motion_cameras: Query<'w, 's, (), With<MotionVectorPrepass>>,
}

impl Sinks<'_, '_> {
    /// Whether the control buffers keep the previous frame's nets.
    fn motion(&self) -> bool {
        !self.motion_cameras.is_empty()
    }
}

/// A single-lattice (or masked) mesh to upload, and what packing gave.
struct Job<'w, 'a> {
    entity: Entity,
    shape: &'a LatticeShape,
    state: Mut<'w, FfdMeshState>,
    gpu: Mut<'w, GpuTarget>,
    aabb: Option<Mut<'w, Aabb>>,
    /// Whether this upload bounds the mesh (not one deformed after skinning).
    bounds: bool,
    mask: Option<GpuMask>,
    /// One point moved since the last upload, nothing else: only the control net is
    /// packed and written (the uniform is as it was).
    only_control: bool,
    /// What was packed, and the mesh's bounds (min, max).
    packed: Option<(Packed, Vec3, Vec3)>,
}

/// What [`Job::pack`] packed.
enum Packed {
    /// The lattice and its control net, for both buffers.
    Whole(GpuStack),
    /// The control net alone ([`GpuLattice::control_of`]).
    Control(Vec<[f32; 4]>),
}

impl Job<'_, '_> {
    /// Refreshes the placement's lattice and packs it with the mesh's bounds.
    fn pack(&mut self) {
        let state = &mut *self.state;
        let Some(placement) = state.placement.as_mut() else {
            return;
        };
        placement.refresh(self.shape);
        let local = placement.lattice();
        let blend = placement.blend();
        let packed = if self.only_control {
            Packed::Control(GpuLattice::control_of(local))
        } else {
            let lattice = GpuLattice::with_blend(local, blend);
            Packed::Whole(match self.mask {
                None => GpuStack::single(lattice),
                Some(_) => GpuStack::new(
                    &[GpuLayer {
                        lattice,
                        strength: 1.0,
                        mask: self.mask,
                    }],
                    false,
                ),
            })
        };
        // X + b·(F(X) − X), X in the rest box; a mask's m ≤ 1 keeps a vertex between X
        // and that.
        let (min, max) = placed_bounds(
            placement,
            1.0,
            state.rest.min,
            state.rest.max,
            self.mask.is_some(),
        );
        self.packed = Some((packed, min, max));
    }

    /// Uploads what [`Job::pack`] packed and sets the bounds: false while the material
    /// waits to be prepared again (or nothing was packed).
    fn finish(self, sinks: &mut Sinks, commands: &mut Commands) -> bool {
        let Self {
            entity,
            shape,
            mut gpu,
            aabb,
            bounds,
            mask,
            packed,
            ..
        } = self;
        let aabb = bounds.then_some(aabb);
        let Some((packed, min, max)) = packed else {
            return false;
        };
        let gpu = &mut *gpu;
        gpu.uploaded = Some(shape.version);
        let packed = match packed {
            Packed::Control(control) => {
                if !upload_control(gpu, &control, sinks) {
                    gpu.uploaded = None; // packed whole next frame
                    return false;
                }
                set_bounds(commands, entity, aabb, min, max);
                return !gpu.rebind;
            }
            Packed::Whole(packed) => packed,
        };
        if mask.is_some() && gpu.packed.as_ref() == Some(&packed) {
            return true;
        }
        gpu.packed = mask.is_some().then(|| packed.clone());
        upload(gpu, packed, sinks);
        set_bounds(commands, entity, aabb, min, max);
        !gpu.rebind
    }
}

/// Uploads the lattice of every GPU mesh whose lattice changed or that moved in it, and
/// bounds the mesh.
pub(super) fn upload_lattices(
    mut commands: Commands,
    mut targets: ParamSet<(GpuMeshes, ChangedGpuMeshes, Query<&mut GpuTarget>)>,
    changed_lattices: Query<
        (),
        (
            With<FfdLatticeState>,
            Or<(Changed<FfdLatticeState>, Changed<GlobalTransform>)>,
        ),
    >,
    inputs: StackInputs,
    mut sinks: Sinks,
    mut problems: ResMut<FfdProblems>,
    mut settled: Local<bool>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    if !sinks.uploads.0.is_empty() {
        sinks.uploads.0.clear();
    }
    let any_masks = !inputs.masks.is_empty();
    // After a frame that left every mesh uploaded, with nothing they read changed since
    // (no lattice published or moved, no mesh moved, changed state or path), no mesh is
    // looked at. Layers and masks read more: with either anywhere, all are looked at.
    if *settled && !any_masks && changed_lattices.is_empty() && targets.p1().is_empty() {
        return;
    }
    // Stays true while every mesh looked at is a single, unmasked lattice uploaded as
    // it is now, and no material waits to be prepared again.
    let mut all_done = !any_masks;
    let mut meshes = targets.p0();
    for (entity, mut state, mut gpu, transform, aabb, stack, in_world) in &mut meshes {
        let (lattices, spaces) = (&inputs.lattices, &inputs.spaces);
        if let Some(mut stack) = stack {
            all_done = false;
            // Layers: every slot placed and packed; uploaded when the stack differs.
            let Ok((layers, additive)) = gpu_layers(
                &mut stack,
                entity,
                state.root,
                transform.is_changed(),
                &inputs,
                &mut problems,
            ) else {
                continue;
            };
            let packed = GpuStack::new(&layers, additive);
            let (lo, hi) = gpu_bounds(&stack, state.rest.min, state.rest.max);
            let own_painted = own_mask_painted(entity, state.root, &inputs);
            let painted = stack.painted_masks(
                entity,
                &state,
                own_painted,
                &inputs,
                &sinks.meshes,
                &mut problems,
            );
            super::painted::sync(&painted, &state, &mut gpu.painted, &mut sinks.meshes);
            let gpu = &mut *gpu;
            if gpu.packed.as_ref() != Some(&packed) {
                gpu.packed = Some(packed.clone());
                upload(gpu, packed, &mut sinks);
                set_bounds(&mut commands, entity, (!in_world).then_some(aabb), lo, hi);
            } else if gpu.rebind {
                gpu.rebind = false;
                mark_changed(&mut sinks.materials, &gpu.material);
            }
            continue;
        }
        let Some((shape, moved)) = laid_out(lattices, state.lattice, transform.is_changed()) else {
            all_done = false;
            continue;
        };
        let state_ref = &mut *state;
        match Placement::place(
            &mut state_ref.placement,
            shape,
            moved,
            spaces,
            entity,
            state_ref.lattice,
            &mut problems,
        ) {
            Some(false) => {}
            Some(true) => {
                gpu.uploaded = None;
                gpu.pick.placed_anew();
            }
            None => {
                all_done = false;
                continue;
            }
        }
        // A sphere or box mask on the mesh or its root: compared as packed, as a stack.
        let mask = any_masks
            .then(|| gpu_mask(entity, &[entity, state.root], &inputs))
            .flatten();
        // (Looked at where a mask is, or its weights were written: a crowd without masks
        // pays nothing here.)
        let was_painted = gpu
            .painted
            .as_ref()
            .is_some_and(|k| k.iter().any(Option::is_some));
        if any_masks || was_painted {
            let own = own_mask_painted(entity, state.root, &inputs).then_some(state.mask.as_ref());
            super::painted::sync(&vec![own], &state, &mut gpu.painted, &mut sinks.meshes);
        }
        if mask.is_none() && gpu.packed.is_none() && gpu.uploaded == Some(shape.version) {
            if gpu.rebind {
                gpu.rebind = false;
                mark_changed(&mut sinks.materials, &gpu.material);
            }
            continue;
        }
        if state.placement.is_none() {
            all_done = false;
            continue;
        }
        let only_control = mask.is_none()
            && gpu.packed.is_none()
            && gpu.serial > 0
            && gpu.uploaded == Some(shape.previous_version())
            && matches!(shape.change, ShapeChange::OnePoint { .. });
        let mut job = Job {
            entity,
            shape,
            state,
            gpu,
            aabb,
            bounds: !in_world,
            mask,
            only_control,
            packed: None,
        };
        job.pack();
        all_done &= job.finish(&mut sinks, &mut commands);
    }
    // Meshes whose lattice stopped: their previous frame's net is this one's now.
    for mut gpu in &mut targets.p2() {
        if gpu.fresh || gpu.moving {
            let gpu = &mut *gpu;
            settle(gpu, &mut sinks);
            // Uploaded with another net this frame: to settle in the next.
            all_done &= !gpu.moving;
        }
    }
    *settled = all_done;
}

/// Whether the mask on mesh `entity` (or its root `root`) is a painted one.
fn own_mask_painted(entity: Entity, root: Entity, inputs: &StackInputs) -> bool {
    [entity, root]
        .iter()
        .find_map(|e| inputs.masks.get(*e).ok())
        .is_some_and(|m| !crate::mask::MaskState::is_spatial(m))
}

/// Writes `packed` into the mesh's two buffers (into the renderer's own when the sizes
/// did not change, see `render`), and the material's `terms`.
fn upload(gpu: &mut GpuTarget, packed: GpuStack, sinks: &mut Sinks) {
    let sinks_motion = sinks.motion();
    let Sinks {
        buffers,
        materials,
        uploads,
        ..
    } = sinks;
    let mut uniform = packed.uniform;
    let control = if sinks_motion {
        // The header's z: where the previous frame's net starts (`ffd.wgsl`'s `FfdStack`).
        let half = packed.control.len() as u32;
        uniform[8..12].copy_from_slice(&half.to_le_bytes());
        with_previous(gpu, buffers, &packed.control)
    } else {
        // (z = 0: the previous frame's net is this one's.)
        gpu.moving = false;
        bytemuck::cast_slice(&packed.control).to_vec()
    };
    let sizes = (uniform.len(), control.len());
    let terms = packed.terms;
    for (handle, bytes) in [
        (&gpu.lattice_buffer, uniform),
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

/// Writes a control net into the mesh's control buffer (into the renderer's own, see
/// `render`), the previous frame's kept after it: after a one-point move, the only
/// buffer that changed. False (nothing written) for a net of another size than the
/// buffer's, which such a move never makes.
fn upload_control(gpu: &mut GpuTarget, control: &[[f32; 4]], sinks: &mut Sinks) -> bool {
    let now: &[u8] = bytemuck::cast_slice(control);
    let halves = if sinks.motion() { 2 } else { 1 };
    if halves * now.len() != gpu.buffer_sizes.1 {
        return false;
    }
    // In place: the net held as this frame's moves to the previous frame's half.
    let Some(data) = sinks
        .buffers
        .get_mut_untracked(&gpu.control_buffer)
        .and_then(|b| b.data.as_mut())
        .filter(|d| d.len() == halves * now.len())
    else {
        return false;
    };
    if halves == 2 {
        data.copy_within(..now.len(), now.len());
    }
    data[..now.len()].copy_from_slice(now);
    sinks
        .uploads
        .0
        .push((gpu.control_buffer.id(), data.clone()));
    (gpu.moving, gpu.fresh) = (halves == 2, true);
    gpu.serial += 1;
    true
}

/// The control buffer's new bytes: `current`, then the net this buffer held as current
/// (the previous frame's; `current` again when it held none of that size). Sets
/// `moving` (the two differ) and `fresh`.
fn with_previous(
    gpu: &mut GpuTarget,
    buffers: &Assets<ShaderStorageBuffer>,
    current: &[[f32; 4]],
) -> Vec<u8> {
    let now: &[u8] = bytemuck::cast_slice(current);
    let held = buffers
        .get(&gpu.control_buffer)
        .and_then(|b| b.data.as_deref())
        .filter(|d| d.len() == 2 * now.len());
    let mut bytes = Vec::with_capacity(2 * now.len());
    bytes.extend_from_slice(now);
    bytes.extend_from_slice(held.map_or(now, |d| &d[..now.len()]));
    gpu.moving = bytes[..now.len()] != bytes[now.len()..];
    gpu.fresh = true;
    bytes
}

/// A GPU mesh uploaded in an earlier frame but not in this one, whose buffer still holds
/// another net as the previous frame's: its lattice stopped, so the net it shows is now
/// the previous frame's too (motion vectors fall to nothing). The picking image is not
/// behind: the positions did not change.
fn settle(gpu: &mut GpuTarget, sinks: &mut Sinks) {
    if std::mem::take(&mut gpu.fresh) || !gpu.moving {
        return;
    }
    gpu.moving = false;
    let Some(data) = sinks
        .buffers
        .get_mut_untracked(&gpu.control_buffer)
        .and_then(|b| b.data.as_mut())
        .filter(|d| d.len() == gpu.buffer_sizes.1)
    else {
        return;
    };
    let half = data.len() / 2;
    data.copy_within(..half, half);
    sinks
        .uploads
        .0
        .push((gpu.control_buffer.id(), data.clone()));
}

/// Sets (or adds) the mesh's `Aabb` (`aabb`: the one it has), unless `aabb` is `None`:
/// another system bounds it.
fn set_bounds(
    commands: &mut Commands,
    entity: Entity,
    aabb: Option<Option<Mut<Aabb>>>,
    min: Vec3,
    max: Vec3,
) {
    let bounds = Aabb::from_min_max(min, max);
    match aabb {
        None => {}
        Some(Some(mut aabb)) => *aabb = bounds,
        Some(None) => {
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
