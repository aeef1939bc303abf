//! `FfdGpuSystems::Upload`, after the uploads: the culling box of GPU meshes deformed
//! after skinning.
//!
//! Reads: each such mesh's source (its bind pose, joint weights and morph targets' image,
//! once per source and again after an edit, `AssetEvent::Modified`), its morph weights
//! (`MeshMorphWeights`), its joints' `GlobalTransform`s and inverse bind poses, its
//! lattices as placed in the world (`FfdMeshState`'s placement or its `StackState`), its
//! own `GlobalTransform`.
//! Writes: its `Aabb` (when it changed), its [`JointBoxes`], and `NoFrustumCulling` while
//! it cannot be bounded (weights Bevy's blend does not keep in the joints' hull, a morph
//! image whose data the main world does not hold, a joint missing, a lattice not laid
//! out yet).
//!
//! Bevy bounds a skinned mesh by its bind pose, and the shaders draw F(skin(X)): the
//! posed vertex where the lattice takes it. The box: each joint's vertices' bind-pose box
//! (those it weighs), taken by that joint's matrix (`GlobalTransform` × inverse bind
//! pose); their union holds every posed vertex, since Bevy's blend Σ wₖMₖ·X with weights
//! ≥ 0 that sum to 1 is a convex combination of the Mₖ·X (weights that sum to s < 1 blend
//! toward the world origin, which the box then takes in). Morph targets move a vertex to
//! X + Σ wₜΔₜ before it is skinned (`mesh_vertex.wgsl`): each joint's box keeps, per
//! target, the box of the offsets Δₜ of its vertices, and is widened by Σ wₜ·(that box)
//! with this frame's weights (a Minkowski sum of boxes, which holds every morphed
//! vertex), before it is posed. The lattices then widen it as for any GPU mesh
//! (`stack::placed_bounds`), and it is taken into the mesh's own space.

use bevy::asset::UntypedAssetId;
use bevy::camera::primitives::Aabb;
use bevy::camera::visibility::NoFrustumCulling;
use bevy::math::Affine3A;
use bevy::mesh::VertexAttributeValues;
use bevy::mesh::morph::MeshMorphWeights;
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::platform::collections::HashSet;
use bevy::prelude::*;

use super::morph::MorphOffsets;
use super::plugin::GpuTarget;
use super::stack::{gpu_bounds, placed_bounds};
use crate::options::DeformsInWorld;
use crate::protocol::FfdMeshState;
use crate::stack::StackState;

/// How far the joint weights of a vertex may sum from 1 and still count as 1 (glTF
/// exporters write them to 8-bit or 16-bit precision).
const WEIGHT_SUM_SLACK: f32 = 2e-3;

/// One joint's share of a skinned mesh, in the mesh's bind space.
#[derive(Debug, Clone, PartialEq)]
struct JointBox {
    /// Its index in the skin.
    joint: usize,
    /// The box of the vertices it weighs.
    lo: Vec3,
    hi: Vec3,
    /// Per morph target, the box of those vertices' position offsets.
    morphs: Vec<(Vec3, Vec3)>,
}

/// The bind-pose boxes of a skinned mesh's joints, read from its source.
#[derive(Component, Debug, Clone, PartialEq)]
pub(crate) struct JointBoxes {
    source: AssetId<Mesh>,
    /// The joints that weigh a vertex. `None`: the mesh cannot be bounded this way.
    boxes: Option<Vec<JointBox>>,
    /// The source's morph targets' image, and whether it was not loaded yet when read
    /// (it is read again once it is).
    morph_image: Option<(AssetId<Image>, bool)>,
    /// Some vertex's weights sum to less than 1: the posed box takes in the origin.
    toward_origin: bool,
    /// `NoFrustumCulling` was put on by this module (and is taken off by it).
    unculled: bool,
}

impl JointBoxes {
    /// Reads `mesh`'s joint boxes: `boxes` is `None` where a vertex has no joint data, a
    /// negative or non-finite weight, weights summing past 1, or a joint index outside the
    /// skin's `joints` joints, and where its morph targets' offsets cannot be read from
    /// `images` (not loaded yet, or not kept in the main world) or are not finite.
    fn read(
        source: AssetId<Mesh>,
        mesh: &Mesh,
        joints: usize,
        images: Option<&Assets<Image>>,
    ) -> Self {
        let mut out = Self {
            source,
            boxes: None,
            morph_image: None,
            toward_origin: false,
            unculled: false,
        };
        let Ok(morphed) = mesh.try_has_morph_targets() else {
            return out;
        };
        let (
            Ok(Some(VertexAttributeValues::Float32x3(positions))),
            Ok(Some(VertexAttributeValues::Uint16x4(indices))),
            Ok(Some(VertexAttributeValues::Float32x4(weights))),
        ) = (
            mesh.try_attribute_option(Mesh::ATTRIBUTE_POSITION),
            mesh.try_attribute_option(Mesh::ATTRIBUTE_JOINT_INDEX),
            mesh.try_attribute_option(Mesh::ATTRIBUTE_JOINT_WEIGHT),
        )
        else {
            return out;
        };
        let offsets = match morphed.then(|| mesh.try_morph_targets()) {
            None => MorphOffsets::NONE,
            Some(Err(_)) => return out,
            Some(Ok(handle)) => {
                let image = images.and_then(|i| i.get(handle));
                out.morph_image = Some((handle.id(), image.is_none()));
                match image.and_then(|i| MorphOffsets::of(i, positions.len())) {
                    Some(offsets) => offsets,
                    None => return out,
                }
            }
        };
        let empty = JointBox {
            joint: 0,
            lo: Vec3::INFINITY,
            hi: Vec3::NEG_INFINITY,
            morphs: vec![(Vec3::INFINITY, Vec3::NEG_INFINITY); offsets.targets],
        };
        let mut boxes: Vec<Option<JointBox>> = vec![None; joints];
        for (v, ((p, index), weight)) in positions.iter().zip(indices).zip(weights).enumerate() {
            let p = Vec3::from(*p);
            let sum: f32 = weight.iter().sum();
            if !sum.is_finite() || sum > 1.0 + WEIGHT_SUM_SLACK || weight.iter().any(|w| *w < 0.0) {
                return out;
            }
            out.toward_origin |= sum < 1.0 - WEIGHT_SUM_SLACK;
            for (k, w) in index.iter().zip(weight) {
                if *w == 0.0 {
                    continue;
                }
                let Some(b) = boxes.get_mut(*k as usize) else {
                    return out;
                };
                let b = b.get_or_insert_with(|| JointBox {
                    joint: *k as usize,
                    ..empty.clone()
                });
                (b.lo, b.hi) = (b.lo.min(p), b.hi.max(p));
                for (t, (lo, hi)) in b.morphs.iter_mut().enumerate() {
                    let d = offsets.at(t, v);
                    (*lo, *hi) = (lo.min(d), hi.max(d));
                }
            }
        }
        let boxes: Vec<JointBox> = boxes.into_iter().flatten().collect();
        let finite = |b: &JointBox| {
            b.morphs
                .iter()
                .all(|(lo, hi)| lo.is_finite() && hi.is_finite())
        };
        if boxes.iter().all(finite) {
            out.boxes = Some(boxes);
        }
        out
    }

    /// Whether the joint boxes are behind their source: another source, the source or its
    /// morph image edited (`edited`), or the morph image loaded since.
    fn behind(
        &self,
        source: AssetId<Mesh>,
        edited: &HashSet<UntypedAssetId>,
        images: Option<&Assets<Image>>,
    ) -> bool {
        self.source != source
            || edited.contains(&source.untyped())
            || self.morph_image.is_some_and(|(image, waiting)| {
                edited.contains(&image.untyped())
                    || (waiting && images.is_some_and(|i| i.contains(image)))
            })
    }

    /// The box in the world of every vertex as Bevy's blend poses it now; `None` where a
    /// joint or its inverse bind pose is missing.
    /// `weights`: the mesh's morph weights (Bevy's shader takes those missing as 0).
    fn posed(
        &self,
        skinned: &SkinnedMesh,
        inverse: &SkinnedMeshInverseBindposes,
        joints: &Query<&GlobalTransform>,
        weights: &[f32],
    ) -> Option<(Vec3, Vec3)> {
        let mut posed: Option<(Vec3, Vec3)> = None;
        for b in self.boxes.as_ref()? {
            let joint = joints.get(*skinned.joints.get(b.joint)?).ok()?;
            let m = joint.affine() * Affine3A::from_mat4(*inverse.get(b.joint)?);
            // X + Σ wₜΔₜ with each Δₜ in its box: in the sum of the boxes wₜ·[lo, hi].
            let (mut lo, mut hi) = (b.lo, b.hi);
            for ((dlo, dhi), w) in b.morphs.iter().zip(weights) {
                let (a, c) = (*dlo * *w, *dhi * *w);
                (lo, hi) = (lo + a.min(c), hi + a.max(c));
            }
            let (a, b) = transformed_box(m, lo, hi);
            posed = Some(posed.map_or((a, b), |(lo, hi)| (lo.min(a), hi.max(b))));
        }
        let (lo, hi) = posed?;
        Some(if self.toward_origin {
            (lo.min(Vec3::ZERO), hi.max(Vec3::ZERO))
        } else {
            (lo, hi)
        })
    }
}

/// The box of `m` applied to the box (`lo`, `hi`): its centre taken by `m`, its half
/// extent by |m|.
fn transformed_box(m: Affine3A, lo: Vec3, hi: Vec3) -> (Vec3, Vec3) {
    let (centre, half) = ((lo + hi) * 0.5, (hi - lo) * 0.5);
    let a = m.matrix3;
    let extent = a.x_axis.abs() * half.x + a.y_axis.abs() * half.y + a.z_axis.abs() * half.z;
    let c = m.transform_point3(centre);
    (c - Vec3::from(extent), c + Vec3::from(extent))
}

/// After-skinning GPU meshes, with what their box is made from.
type SkinnedGpuMeshes<'w, 's> = Query<
    'w,
    's,
    (
        Entity,
        &'static FfdMeshState,
        &'static SkinnedMesh,
        &'static GlobalTransform,
        Option<&'static StackState>,
        Option<&'static mut JointBoxes>,
        Option<&'static mut Aabb>,
        Has<NoFrustumCulling>,
        Option<&'static MeshMorphWeights>,
    ),
    (With<DeformsInWorld>, With<GpuTarget>),
>;

/// Bounds each after-skinning GPU mesh by its posed joints' boxes and its lattices.
pub(super) fn bound_after_skinning(
    mut commands: Commands,
    mut meshes: SkinnedGpuMeshes,
    // Meshes that left the GPU, or went back to before skinning.
    left: Query<(Entity, &JointBoxes), Or<(Without<DeformsInWorld>, Without<GpuTarget>)>>,
    joints: Query<&GlobalTransform>,
    // (Absent from apps without Bevy's mesh plugin, which have no skinned meshes.)
    bindposes: Option<Res<Assets<SkinnedMeshInverseBindposes>>>,
    sources: Res<Assets<Mesh>>,
    // (Absent from apps without Bevy's image plugin.)
    images: Option<Res<Assets<Image>>>,
    mut edits: MessageReader<AssetEvent<Mesh>>,
    mut image_edits: MessageReader<AssetEvent<Image>>,
    mut edited: Local<HashSet<UntypedAssetId>>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    // Sources and morph images edited since the last frame: their joint boxes are read
    // again.
    edited.clear();
    edited.extend(edits.read().filter_map(|e| match e {
        AssetEvent::Modified { id } => Some(id.untyped()),
        _ => None,
    }));
    edited.extend(image_edits.read().filter_map(|e| match e {
        AssetEvent::Modified { id } => Some(id.untyped()),
        _ => None,
    }));
    let images = images.as_deref();
    for (entity, boxes) in &left {
        let mut e = commands.entity(entity);
        e.try_remove::<JointBoxes>();
        if boxes.unculled {
            e.try_remove::<NoFrustumCulling>();
        }
    }
    for (entity, state, skinned, transform, stack, boxes, aabb, no_culling, morph) in &mut meshes {
        let source = state.source.id();
        let read = |mesh: &Mesh| JointBoxes::read(source, mesh, skinned.joints.len(), images);
        let mut boxes = match boxes {
            Some(b) if !b.behind(source, &edited, images) => b,
            Some(mut b) => {
                let Some(mesh) = sources.get(&state.source) else {
                    continue; // loading
                };
                let unculled = b.unculled;
                *b = JointBoxes {
                    unculled,
                    ..read(mesh)
                };
                b
            }
            None => {
                // Unculled until bounded (from the next frame on), unless the app unculled
                // it itself (then left as it is).
                if let Some(mesh) = sources.get(&state.source) {
                    let mut boxes = read(mesh);
                    boxes.unculled = !no_culling;
                    commands
                        .entity(entity)
                        .try_insert((boxes, NoFrustumCulling));
                }
                continue;
            }
        };
        let posed = bindposes
            .as_ref()
            .and_then(|b| b.get(&skinned.inverse_bindposes))
            .and_then(|inverse| {
                let weights = morph.map_or(&[][..], |m| m.weights());
                boxes.posed(skinned, inverse, &joints, weights)
            });
        let shown = posed.and_then(|(lo, hi)| match stack {
            Some(stack) => Some(gpu_bounds(stack, lo, hi)),
            None => state
                .placement
                .as_ref()
                .map(|p| placed_bounds(p, 1.0, lo, hi, true)),
        });
        let Some((lo, hi)) = shown.filter(|(lo, hi)| lo.is_finite() && hi.is_finite()) else {
            if !boxes.unculled && !no_culling {
                boxes.unculled = true;
                commands.entity(entity).try_insert(NoFrustumCulling);
            }
            continue;
        };
        // Into the mesh's own space, where Bevy reads its `Aabb`.
        let (lo, hi) = transformed_box(transform.affine().inverse(), lo, hi);
        let bounds = Aabb::from_min_max(lo, hi);
        match aabb {
            Some(mut aabb) => {
                aabb.set_if_neq(bounds);
            }
            None => {
                commands.entity(entity).try_insert(bounds);
            }
        }
        if boxes.unculled {
            boxes.unculled = false;
            commands.entity(entity).try_remove::<NoFrustumCulling>();
        }
    }
}
