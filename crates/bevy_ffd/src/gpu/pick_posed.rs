//! `FfdGpuSystems::Pick`, after skinning: the picking image of a mesh the shaders skin and
//! then deform in the world (`mesh_vertex.wgsl`: F(skin(X + Δ))).
//!
//! Bevy's ray casts do not skin: they test a mesh's vertices placed by its entity's
//! `GlobalTransform`. So the image holds what is drawn, taken into the mesh entity's
//! space: each bind-pose vertex X morphed by this frame's weights (X + Σ wₜΔₜ), posed by
//! Bevy's blend (Σ wₖJₖ, `skinning::JointWeights`), deformed by the mesh's layers where
//! they are in the world, as the shaders evaluate them (`ffd_deform_stack`, positions
//! only: Y_k = Y + s·m(x)·(F_k(Y) − Y) in sequence, or x + Σ s·m(x)·(F_k(x) − x), with
//! m a sphere's or box's weight at the posed point x or the vertex's painted weight),
//! and mapped by the inverse of the mesh's `GlobalTransform`. As for every GPU mesh, it
//! is made only in a frame where a picking ray reaches the mesh's box (or every frame
//! something moved, with [`FfdCpuImage`](super::FfdCpuImage)); here "something moved"
//! is the upload, a joint, a morph weight or the mesh entity.
//!
//! Reads: `RayMap`, each after-skinning GPU mesh's `Aabb`, `GlobalTransform`,
//! `SkinnedMesh` (its joints' `GlobalTransform`s, its inverse bind poses), morph weights
//! and source (joint data, morph image), its placements as the last upload left them and
//! its masks. Writes: the `SimplifiedMesh` asset and component.

use bevy::camera::primitives::Aabb;
use bevy::math::{Affine3A, Vec3A};
use bevy::mesh::morph::MeshMorphWeights;
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::picking::backend::ray::RayMap;
use bevy::prelude::*;
use ffd_core::Binding;

use super::FfdCpuImage;
use super::morph::MorphOffsets;
use super::pick::{reached, write_positions};
use super::plugin::GpuTarget;
use super::stack::gpu_mask;
use crate::FfdMaskSource;
use crate::mask::MaskState;
use crate::options::DeformsInWorld;
use crate::protocol::FfdMeshState;
use crate::skinning::{JointWeights, SkinError};
use crate::space::Placement;
use crate::stack::{StackInputs, StackState};

/// What an after-skinning image shows: the upload, the joint matrices, the morph weights
/// and the mesh's place it was made with; and the joint data it was posed with.
pub(crate) struct Posed {
    serial: u64,
    joints: Vec<Affine3A>,
    morphs: Vec<f32>,
    to_mesh: Affine3A,
    /// The source and rest version the joint data was read for, and that data (or why
    /// it cannot be: then no image is made until the source changes).
    skin: (AssetId<Mesh>, u32, Result<JointWeights, SkinError>),
}

/// One layer as the shaders evaluate it.
struct Layer<'a> {
    placement: &'a Placement,
    strength: f32,
    /// A sphere or box evaluated at the posed point, or painted weights per vertex
    /// (`None`: not evaluated, or refused).
    mask: Mask<'a>,
}

enum Mask<'a> {
    None,
    Shape {
        source: FfdMaskSource,
        invert: bool,
        world_to_mask: Affine3A,
    },
    Painted(Option<&'a [f32]>),
}

impl Mask<'_> {
    /// m at vertex `i`, posed at `x` (as `ffd.wgsl`'s `ffd_mask`; painted weights come
    /// inverted already, and are 0 where the mask was not evaluated, as `painted.rs`
    /// writes them for the shaders).
    fn at(&self, i: usize, x: Vec3) -> f32 {
        match self {
            Mask::None => 1.0,
            Mask::Shape {
                source,
                invert,
                world_to_mask,
            } => {
                let (w, _) = source
                    .shape_weight(world_to_mask.transform_point3(x))
                    .unwrap_or((1.0, Vec3::ZERO));
                if *invert { 1.0 - w } else { w }
            }
            Mask::Painted(weights) => weights.and_then(|w| w.get(i)).copied().unwrap_or(0.0),
        }
    }
}

/// The image's inputs for one after-skinning GPU mesh.
type PosedGpuMeshes<'w, 's> = Query<
    'w,
    's,
    (
        Entity,
        &'static FfdMeshState,
        &'static mut GpuTarget,
        &'static GlobalTransform,
        &'static Aabb,
        Has<FfdCpuImage>,
        Option<&'static StackState>,
        &'static SkinnedMesh,
        Option<&'static MeshMorphWeights>,
    ),
    With<DeformsInWorld>,
>;

/// Makes the picking image of every after-skinning GPU mesh a ray reaches (or that asks
/// for it), where what it shows moved.
pub(crate) fn refresh_posed_pick_meshes(
    rays: Option<Res<RayMap>>,
    mut targets: PosedGpuMeshes,
    always_wanted: Query<(), (With<FfdCpuImage>, With<DeformsInWorld>)>,
    joints: Query<&GlobalTransform>,
    bindposes: Option<Res<Assets<SkinnedMeshInverseBindposes>>>,
    images: Option<Res<Assets<Image>>>,
    inputs: StackInputs,
    mut meshes: ResMut<Assets<Mesh>>,
    mut commands: Commands,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    let rays = rays.as_deref();
    if rays.is_none_or(|r| r.map.is_empty()) && always_wanted.is_empty() {
        return;
    }
    let Some(bindposes) = bindposes else {
        return;
    };
    for (entity, state, mut gpu, transform, aabb, always, stack, skinned, morph) in &mut targets {
        if gpu.serial == 0 || !(always || reached(rays, aabb, transform)) {
            continue;
        }
        let Some(inverse) = bindposes.get(&skinned.inverse_bindposes) else {
            continue; // loading
        };
        // Jₖ = joint `GlobalTransform` × inverse bind pose, as Bevy's `skin_model`.
        let matrices: Option<Vec<Affine3A>> = skinned
            .joints
            .iter()
            .enumerate()
            .map(|(k, j)| {
                let global = joints.get(*j).ok()?;
                Some(global.affine() * Affine3A::from_mat4(*inverse.get(k)?))
            })
            .collect();
        let Some(matrices) = matrices else {
            continue; // a joint missing: the image keeps its last shape
        };
        let weights = morph.map_or(Vec::new(), |m| m.weights().to_vec());
        let to_mesh = transform.affine().inverse();
        let serial = gpu.serial;
        let source = state.source.id();
        let gpu = &mut *gpu;
        // The joint data, read once per source and rest version.
        let skin = match gpu.pick.posed.take() {
            Some(p) if p.skin.0 == source && p.skin.1 == state.rest_version => {
                if p.serial == serial
                    && p.joints == matrices
                    && p.morphs == weights
                    && p.to_mesh == to_mesh
                {
                    gpu.pick.posed = Some(p);
                    continue; // shows this already
                }
                p.skin
            }
            _ => {
                let read = meshes.get(source).map(|mesh| {
                    JointWeights::read(mesh, state.rest.positions.len(), skinned.joints.len())
                });
                let Some(read) = read else {
                    continue; // loading
                };
                (source, state.rest_version, read)
            }
        };
        let shown = match &skin.2 {
            Ok(joint_weights) => shown_positions(
                entity,
                state,
                stack,
                &inputs,
                &meshes,
                images.as_deref(),
                joint_weights,
                &matrices,
                &weights,
            ),
            Err(_) => None,
        };
        if let Some(positions) = shown
            && let Some(handle) = gpu.pick.image(entity, state, &mut meshes, &mut commands)
            && let Some(image) = meshes.get_mut(&handle)
        {
            let local: Vec<Vec3> = positions
                .iter()
                .map(|p| to_mesh.transform_point3(*p))
                .collect();
            write_positions(image, &local);
        }
        // (Not made, as for a morph image the main world does not hold: the image keeps
        // its last shape, and is tried again with the next change.)
        gpu.pick.posed = Some(Posed {
            serial,
            joints: matrices,
            morphs: weights,
            to_mesh,
            skin,
        });
    }
}

/// The mesh's vertices as the shaders draw them, in the world; `None` where they cannot
/// be evaluated now (a morph image not in the main world, a layer not placed, points the
/// lattice cannot bind).
#[allow(clippy::too_many_arguments)]
fn shown_positions(
    entity: Entity,
    state: &FfdMeshState,
    stack: Option<&StackState>,
    inputs: &StackInputs,
    meshes: &Assets<Mesh>,
    images: Option<&Assets<Image>>,
    joint_weights: &JointWeights,
    matrices: &[Affine3A],
    morph_weights: &[f32],
) -> Option<Vec<Vec3>> {
    let bind = &state.rest.positions;
    // X + Σ wₜΔₜ (`ffd_morph`), then Σ wₖJₖ (`skin_model`).
    let source = meshes.get(&state.source)?;
    let offsets = match source.try_has_morph_targets() {
        Ok(false) => MorphOffsets::NONE,
        Ok(true) => {
            let handle = source.try_morph_targets().ok()?;
            MorphOffsets::of(images?.get(handle)?, bind.len())?
        }
        Err(_) => return None,
    };
    let posed: Vec<Vec3> = bind
        .iter()
        .enumerate()
        .map(|(i, x)| {
            let morphed = morph_weights
                .iter()
                .take(offsets.targets)
                .enumerate()
                .fold(*x, |p, (t, w)| p + offsets.at(t, i) * *w);
            joint_weights
                .blend(matrices, Vec3A::ZERO, i)
                .transform_point3(morphed)
        })
        .collect();
    let mask_of = |owners: &[Entity], weights| mask_of(entity, owners, inputs, weights);
    let own = [entity, state.root];
    let (layers, additive): (Vec<Layer>, bool) = match stack {
        Some(stack) => {
            let layers = stack
                .layers()
                .map(|(layer, placement, strength, mask)| {
                    Some(Layer {
                        placement: placement?,
                        strength,
                        mask: match layer {
                            Some(l) => mask_of(&[l], mask),
                            None => mask_of(&own, state.mask.as_ref()),
                        },
                    })
                })
                .collect::<Option<_>>()?;
            (layers, stack.compose() == crate::FfdCompose::Additive)
        }
        None => {
            let layer = Layer {
                placement: state.placement.as_ref()?,
                strength: 1.0,
                mask: mask_of(&own, state.mask.as_ref()),
            };
            (vec![layer], false)
        }
    };
    evaluate(&layers, additive, posed)
}

/// The mask of the first of `owners` that has one, as the shaders evaluate it for mesh
/// `entity` (`gpu_mask`); a painted one's weights are `weights`'.
fn mask_of<'a>(
    entity: Entity,
    owners: &[Entity],
    inputs: &StackInputs,
    weights: Option<&'a MaskState>,
) -> Mask<'a> {
    match gpu_mask(entity, owners, inputs) {
        None => Mask::None,
        Some(m)
            if matches!(
                m.source,
                FfdMaskSource::Sphere { .. } | FfdMaskSource::Box { .. }
            ) =>
        {
            Mask::Shape {
                source: m.source,
                invert: m.invert,
                world_to_mask: m.mesh_to_mask,
            }
        }
        Some(_) => Mask::Painted(weights.map(|w| &w.weights[..])),
    }
}

/// `ffd_deform_stack`'s positions at the posed points `x`.
fn evaluate(layers: &[Layer], additive: bool, x: Vec<Vec3>) -> Option<Vec<Vec3>> {
    let mut y = x.clone();
    let mut f = vec![Vec3::ZERO; x.len()];
    for layer in layers {
        let input = if additive { &x } else { &y };
        let lattice = layer.placement.lattice();
        let binding = Binding::new(lattice, input).ok()?;
        binding.deform_positions(lattice, &mut f).ok()?;
        // The falloff's blend is packed into the shader's lattice (`GpuLattice::with_blend`).
        let s = layer.strength * layer.placement.blend();
        for (i, (y, f)) in y.iter_mut().zip(&f).enumerate() {
            let w = s * layer.mask.at(i, x[i]);
            *y = if additive {
                *y + (*f - x[i]) * w
            } else {
                ffd_core::weighted_point(*y, *f, w)
            };
        }
    }
    Some(y)
}
