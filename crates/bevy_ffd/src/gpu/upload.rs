//! `FfdGpuSystems::Upload`: the lattices of GPU meshes into their buffers.
//!
//! Reads: each GPU mesh's lattice (`LatticeShape`), its place in it, its layers and
//! sphere or box masks.
//! Writes: the mesh's rows in the arena (`arena.rs`, which sends the frame's changed
//! bytes to the renderer once, at the end), the shared material it is drawn with (its
//! `terms`), its `Aabb` (unless it is deformed after skinning: `skin_bounds.rs`),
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

use super::arena::GpuArena;
use super::material::{MaterialAssets, MaterialKey};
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
    /// The arena, and the shared materials a new `terms` draws with.
    assets: MaterialAssets<'w>,
    uploads: ResMut<'w, GpuUploads>,
    /// For the copies of meshes whose colour a mask consumes (`painted.rs`).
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
        // and that. (After skinning, `skin_bounds.rs` bounds the mesh.)
        let (min, max) = if self.bounds {
            placed_bounds(
                placement,
                1.0,
                state.rest.min,
                state.rest.max,
                self.mask.is_some(),
            )
        } else {
            (Vec3::ZERO, Vec3::ZERO)
        };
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
                return true;
            }
            Packed::Whole(packed) => packed,
        };
        if mask.is_some() && gpu.packed.as_ref() == Some(&packed) {
            return true;
        }
        gpu.packed = mask.is_some().then(|| packed.clone());
        upload(entity, gpu, packed, sinks, commands);
        set_bounds(commands, entity, aabb, min, max);
        true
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
        // A new rest shape (an edited source) came with a new copy, drawn: what the mesh
        // draws is chosen again (`painted.rs`).
        let new_rest = gpu.rest != state.rest_version;
        if new_rest {
            gpu.rest = state.rest_version;
            gpu.painted = None;
        }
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
            let gpu = &mut *gpu;
            sync_painted(&mut commands, entity, gpu, &painted, &state, &mut sinks);
            if gpu.packed.as_ref() != Some(&packed) {
                gpu.packed = Some(packed.clone());
                upload(entity, gpu, packed, &mut sinks, &mut commands);
                set_bounds(&mut commands, entity, (!in_world).then_some(aabb), lo, hi);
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
        if any_masks || was_painted || new_rest {
            let own = own_mask_painted(entity, state.root, &inputs).then_some(state.mask.as_ref());
            sync_painted(
                &mut commands,
                entity,
                &mut gpu,
                &vec![own],
                &state,
                &mut sinks,
            );
        }
        if mask.is_none() && gpu.packed.is_none() && gpu.uploaded == Some(shape.version) {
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
    let assets = &mut sinks.assets;
    if assets.arena.flush(&mut assets.buffers, &mut sinks.uploads) {
        assets.shared.rebind_all(&mut assets.materials);
    }
    *settled = all_done && !assets.arena.rebinding();
}

/// Whether the mask on mesh `entity` (or its root `root`) is a painted one.
fn own_mask_painted(entity: Entity, root: Entity, inputs: &StackInputs) -> bool {
    [entity, root]
        .iter()
        .find_map(|e| inputs.masks.get(*e).ok())
        .is_some_and(|m| !crate::mask::MaskState::is_spatial(m))
}

/// Writes `packed` into the mesh's rows in the arena (with the previous frame's nets
/// after this frame's where motion vectors are drawn), and draws the mesh with the
/// shared material for its `terms`.
fn upload(
    entity: Entity,
    gpu: &mut GpuTarget,
    packed: GpuStack,
    sinks: &mut Sinks,
    commands: &mut Commands,
) {
    let (control, previous) = if sinks.motion() {
        // The header's z: how far on the previous frame's nets start.
        let half = packed.control.len() as u32;
        (
            with_previous(gpu, &sinks.assets.arena, &packed.control),
            half,
        )
    } else {
        // (z = 0: the previous frame's net is this one's.)
        gpu.moving = false;
        (bytemuck::cast_slice(&packed.control).to_vec(), 0)
    };
    let assets = &mut sinks.assets;
    assets.arena.put(&mut gpu.slot, &packed, &control, previous);
    if gpu.material.0.terms != packed.terms {
        // Another pipeline, with arrays as long as this lattice needs.
        let key = MaterialKey {
            terms: packed.terms,
            ..gpu.material.0
        };
        assets.retarget(commands, entity, &mut gpu.material, &gpu.base, key);
    }
    gpu.serial += 1;
}

/// Writes a control net into the mesh's control range in the arena, the previous
/// frame's kept after it: after a one-point move, the only bytes that changed. False
/// (nothing written) for a net of another size than the range's, which such a move
/// never makes.
fn upload_control(gpu: &mut GpuTarget, control: &[[f32; 4]], sinks: &mut Sinks) -> bool {
    let now: &[u8] = bytemuck::cast_slice(control);
    let halves = if sinks.motion() { 2 } else { 1 };
    let held = sinks.assets.arena.control(&gpu.slot).map(<[u8]>::len);
    if held != Some(halves * now.len()) {
        return false;
    }
    // In place: the net held as this frame's moves to the previous frame's half.
    let Some(data) = sinks.assets.arena.control_mut(&gpu.slot) else {
        return false;
    };
    if halves == 2 {
        data.copy_within(..now.len(), now.len());
    }
    data[..now.len()].copy_from_slice(now);
    (gpu.moving, gpu.fresh) = (halves == 2, true);
    gpu.serial += 1;
    true
}

/// The control range's new bytes: `current`, then the net the range held as current
/// (the previous frame's; `current` again when it held none of that size). Sets
/// `moving` (the two differ) and `fresh`.
fn with_previous(gpu: &mut GpuTarget, arena: &GpuArena, current: &[[f32; 4]]) -> Vec<u8> {
    let now: &[u8] = bytemuck::cast_slice(current);
    let held = arena
        .control(&gpu.slot)
        .filter(|d| d.len() == 2 * now.len());
    let mut bytes = Vec::with_capacity(2 * now.len());
    bytes.extend_from_slice(now);
    bytes.extend_from_slice(held.map_or(now, |d| &d[..now.len()]));
    gpu.moving = bytes[..now.len()] != bytes[now.len()..];
    gpu.fresh = true;
    bytes
}

/// A GPU mesh uploaded in an earlier frame but not in this one, whose range still holds
/// another net as the previous frame's: its lattice stopped, so the net it shows is now
/// the previous frame's too (motion vectors fall to nothing). The picking image is not
/// behind: the positions did not change.
fn settle(gpu: &mut GpuTarget, sinks: &mut Sinks) {
    if std::mem::take(&mut gpu.fresh) || !gpu.moving {
        return;
    }
    gpu.moving = false;
    if let Some(data) = sinks.assets.arena.control_mut(&gpu.slot) {
        let half = data.len() / 2;
        data.copy_within(..half, half);
    }
}

/// Draws `entity` with `mesh` (where that changed).
fn draw(commands: &mut Commands, entity: Entity, mesh: Option<Handle<Mesh>>) {
    if let Some(mesh) = mesh {
        commands.entity(entity).try_insert(Mesh3d(mesh));
    }
}

/// Brings GPU mesh `entity`'s painted weights in step with `layers` (`painted::sync`),
/// and draws what it says to draw.
fn sync_painted(
    commands: &mut Commands,
    entity: Entity,
    gpu: &mut GpuTarget,
    layers: &super::painted::PaintedLayers,
    state: &FfdMeshState,
    sinks: &mut Sinks,
) {
    let drawn = super::painted::sync(
        layers,
        state,
        &mut gpu.slot,
        &mut sinks.assets.arena,
        &mut gpu.painted,
        &mut sinks.meshes,
    );
    draw(commands, entity, drawn);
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
