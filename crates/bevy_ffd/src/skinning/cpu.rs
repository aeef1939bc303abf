//! After skinning on the CPU path: the posed mesh as the deformation's rest shape.
//!
//! Reads: [`FfdSkinning`] (on the mesh, its root, layers or lattices), the mesh's
//! `SkinnedMesh`, its joints' `GlobalTransform`s, the inverse bind poses, the source
//! mesh's joint indices and weights, the mesh entity's `GlobalTransform`.
//! Writes: [`CpuSkin`] on the mesh (its bind pose and joint data), `FfdMeshState::rest`
//! (the posed mesh in the mesh entity's space, each frame a joint moved), with the
//! binding, mask and shown version that depended on it dropped; the copy goes without
//! its joint attributes (Bevy draws it unskinned, with the mesh's `GlobalTransform`).
//!
//! Bevy's skinning (`skinning.wgsl`): M = Σ wₖ·Jₖ over the vertex's four joints, Jₖ =
//! joint `GlobalTransform` × inverse bind pose, world position M·X, normal
//! normalize(M^(−T)·n), tangent M·t. Here each Jₖ is premultiplied by the mesh entity's
//! world → mesh map L (the blend is linear, so Σ wₖ·(L·Jₖ) = L·M): the copy holds L·M·X,
//! which Bevy draws at M·X. The deformation then runs on that rest shape exactly as for
//! a static mesh; a frame where no joint matrix changed does no per-vertex work.

use bevy::math::{Affine3A, Mat3A, Vec3A};
use bevy::mesh::VertexAttributeValues;
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::prelude::*;
use rayon::prelude::*;

use super::{FfdSkinning, SkinError};
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdMeshState, RestMesh, Shown};
use crate::stack::StackState;
use crate::{FfdLayer, FfdStack};

/// A mesh the CPU skins before deforming it: its bind pose and joint data, and its
/// `SkinnedMesh`, taken off the entity while the copy is drawn unskinned (Bevy picks a
/// skinned mesh's bind group by the component, its pipeline by the mesh's attributes:
/// the two must agree). Put back when the mesh goes back to before skinning, the GPU,
/// or is unbound.
#[derive(Component)]
pub(crate) struct CpuSkin {
    skinned: SkinnedMesh,
    /// The rest data as read from the source (bind space).
    bind: RestMesh,
    /// Per vertex, four indices into `SkinnedMesh::joints` and their weights.
    joints: Vec<[u16; 4]>,
    weights: Vec<[f32; 4]>,
    /// The premultiplied joint matrices L·Jₖ the rest shape was last skinned with.
    last: Vec<Affine3A>,
}

/// Below this many vertices a mesh is skinned on one thread.
const PARALLEL_VERTICES: usize = 8192;

#[cfg(feature = "gpu")]
type OnGpu = Has<crate::gpu::GpuTarget>;
#[cfg(not(feature = "gpu"))]
type OnGpu = ();

/// Skins the after-skinning meshes of the CPU path whose joints moved, and gives back the
/// bind pose to those that went back to before skinning (or to the GPU).
pub(crate) fn skin_on_cpu(
    mut commands: Commands,
    mut states: Query<
        (
            Entity,
            &mut FfdMeshState,
            &GlobalTransform,
            Option<&SkinnedMesh>,
            Option<&mut CpuSkin>,
            Option<&mut StackState>,
            OnGpu,
        ),
        Or<(With<SkinnedMesh>, With<CpuSkin>)>,
    >,
    modes: Query<&FfdSkinning>,
    stacks: Query<&FfdStack>,
    layers: Query<&FfdLayer>,
    joints: Query<&GlobalTransform>,
    bindposes: Option<Res<Assets<SkinnedMeshInverseBindposes>>>,
    meshes: Option<ResMut<Assets<Mesh>>>,
    mut problems: ResMut<FfdProblems>,
    mut clock: ResMut<crate::clock::Clock>,
) {
    let _timed = clock.start();
    let (Some(bindposes), Some(mut meshes)) = (bindposes, meshes) else {
        return;
    };
    for (entity, mut state, transform, skinned, skin, stack, on_gpu) in &mut states {
        #[cfg(not(feature = "gpu"))]
        let on_gpu = {
            let () = on_gpu;
            false
        };
        let mode = super::skinning_of(&modes, &stacks, &layers, entity, state.root, state.lattice);
        let wanted = mode == FfdSkinning::AfterSkinning && !on_gpu;
        // A `SkinnedMesh` on the entity is new (or the user's replacement of the one kept).
        let skinned = skinned.or(skin.as_ref().map(|s| &s.skinned));
        let (Some(skinned), true) = (skinned.cloned(), wanted) else {
            if let Some(skin) = skin {
                give_back(&mut state, &skin, stack, &mut meshes);
                commands
                    .entity(entity)
                    .remove::<CpuSkin>()
                    .insert((skin.skinned.clone(), Mesh3d(state.copy.clone())));
            }
            problems.clear(entity, ProblemKind::BadSkin);
            continue;
        };
        let Some(inverse) = bindposes.get(&skinned.inverse_bindposes) else {
            continue; // loading
        };
        // L·Jₖ: joint k's bind space → the mesh entity's space, as drawn now.
        let to_mesh = transform.affine().inverse();
        let mut matrices = Vec::with_capacity(skinned.joints.len());
        for (k, joint) in skinned.joints.iter().enumerate() {
            let (Ok(global), Some(ibm)) = (joints.get(*joint), inverse.get(k)) else {
                problems.raise(
                    entity,
                    Problem::BadSkin(SkinError::MissingJoint { index: k }),
                );
                matrices.clear();
                break;
            };
            matrices.push(to_mesh * global.affine() * Affine3A::from_mat4(*ibm));
        }
        if matrices.is_empty() && !skinned.joints.is_empty() {
            continue; // (a joint is missing: the mesh keeps its last shape)
        }
        match skin {
            Some(mut skin) => {
                if skin.skinned.joints != skinned.joints
                    || skin.skinned.inverse_bindposes != skinned.inverse_bindposes
                {
                    skin.skinned = skinned;
                    commands.entity(entity).remove::<SkinnedMesh>();
                }
                if skin.last == matrices {
                    continue;
                }
                pose(&skin, &matrices, &mut state.rest);
                skin.last = matrices;
            }
            None => {
                let made = meshes
                    .get(&state.source)
                    .ok_or(SkinError::NoJointAttributes)
                    .and_then(|source| read_skin(source, &state.rest, &skinned));
                let mut skin = match made {
                    Ok(skin) => skin,
                    Err(e) => {
                        problems.raise(entity, Problem::BadSkin(e));
                        continue;
                    }
                };
                // An unskinned copy, as a new asset: Bevy specializes an entity's
                // pipelines again when its `Mesh3d` changes, not when its asset does.
                let Some(mut copy) = meshes.get(&state.copy).cloned() else {
                    continue;
                };
                copy.remove_attribute(Mesh::ATTRIBUTE_JOINT_INDEX);
                copy.remove_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT);
                state.copy = meshes.add(copy);
                pose(&skin, &matrices, &mut state.rest);
                skin.last = matrices;
                commands
                    .entity(entity)
                    .remove::<SkinnedMesh>()
                    .insert((skin, Mesh3d(state.copy.clone())));
            }
        }
        problems.clear(entity, ProblemKind::BadSkin);
        rest_moved(&mut state, stack);
    }
}

/// Reads the joint data of `source` (whose rest data is `bind`), checked against its
/// skeleton.
fn read_skin(source: &Mesh, bind: &RestMesh, skinned: &SkinnedMesh) -> Result<CpuSkin, SkinError> {
    let joint_count = skinned.joints.len();
    // (Morph targets are only drawn with the renderer, which brings Bevy's `morph`.)
    #[cfg(feature = "gpu")]
    if source.try_has_morph_targets().unwrap_or(false) {
        return Err(SkinError::Morphed);
    }
    let indices = match source.try_attribute_option(Mesh::ATTRIBUTE_JOINT_INDEX) {
        Ok(Some(VertexAttributeValues::Uint16x4(v))) => v.clone(),
        _ => return Err(SkinError::NoJointAttributes),
    };
    let weights = match source.try_attribute_option(Mesh::ATTRIBUTE_JOINT_WEIGHT) {
        Ok(Some(VertexAttributeValues::Float32x4(v))) => v.clone(),
        _ => return Err(SkinError::NoJointAttributes),
    };
    let n = bind.positions.len();
    if indices.len() != n || weights.len() != n {
        return Err(SkinError::NoJointAttributes);
    }
    for (vertex, (ix, w)) in indices.iter().zip(&weights).enumerate() {
        // A joint of weight 0 may name anything (Bevy never reads its matrix's share).
        let bad = ix
            .iter()
            .zip(w)
            .any(|(i, w)| *w != 0.0 && usize::from(*i) >= joint_count);
        if bad || !w.iter().all(|w| w.is_finite()) {
            return Err(SkinError::BadJointIndex { vertex });
        }
    }
    Ok(CpuSkin {
        skinned: skinned.clone(),
        bind: bind.clone(),
        joints: indices,
        weights,
        last: Vec::new(),
    })
}

/// Bevy's blend at vertex `i`: M = Σ wₖ·Jₖ (weights of 0 skipped: their index may be
/// anything).
fn blend(skin: &CpuSkin, matrices: &[Affine3A], i: usize) -> Affine3A {
    let mut m = Mat3A::ZERO;
    let mut t = Vec3A::ZERO;
    for (k, w) in skin.joints[i].iter().zip(skin.weights[i]) {
        if w != 0.0 {
            let j = &matrices[usize::from(*k)];
            m += j.matrix3 * w;
            t += j.translation * w;
        }
    }
    Affine3A::from_mat3_translation(m.into(), t.into())
}

/// normalize(M^(−T)·n), as `cof(M)·n` with the sign of det M (the same direction); `n`
/// where M is singular.
fn skin_normal(m: Mat3A, n: Vec3) -> Vec3 {
    let (c0, c1, c2) = (m.x_axis, m.y_axis, m.z_axis);
    let cof = c1.cross(c2) * n.x + c2.cross(c0) * n.y + c0.cross(c1) * n.z;
    let det = m.determinant();
    (Vec3::from(cof) * det.signum())
        .try_normalize()
        .unwrap_or(n)
}

/// The bind pose of `skin` posed by `matrices`, into `out` (its bounds included).
fn pose(skin: &CpuSkin, matrices: &[Affine3A], out: &mut RestMesh) {
    let bind = &skin.bind;
    let n = bind.positions.len();
    let one = |i: usize, p: &mut Vec3, normal: Option<&mut Vec3>, tangent: Option<&mut Vec4>| {
        let m = blend(skin, matrices, i);
        *p = m.transform_point3(bind.positions[i]);
        if let (Some(out), Some(rest)) = (normal, &bind.normals) {
            *out = skin_normal(m.matrix3, rest[i]);
        }
        if let (Some(out), Some(rest)) = (tangent, &bind.tangents) {
            let t = rest[i];
            let xyz = m.transform_vector3(t.truncate());
            *out = xyz.try_normalize().unwrap_or(t.truncate()).extend(t.w);
        }
    };
    out.positions.resize(n, Vec3::ZERO);
    let normals = out.normals.as_mut().map(|v| &mut v[..]);
    let tangents = out.tangents.as_mut().map(|v| &mut v[..]);
    if n >= PARALLEL_VERTICES {
        const CHUNK: usize = 2048;
        let positions = out.positions.par_chunks_mut(CHUNK);
        let normals = normals.map(|v| v.par_chunks_mut(CHUNK));
        let tangents = tangents.map(|v| v.par_chunks_mut(CHUNK));
        // (Chunked alike, so chunk c of each holds vertices c·CHUNK…)
        let chunks = positions.enumerate();
        match (normals, tangents) {
            (Some(ns), Some(ts)) => chunks.zip(ns).zip(ts).for_each(|(((c, p), n), t)| {
                for (k, ((p, n), t)) in p.iter_mut().zip(n).zip(t).enumerate() {
                    one(c * CHUNK + k, p, Some(n), Some(t));
                }
            }),
            (Some(ns), None) => chunks.zip(ns).for_each(|((c, p), n)| {
                for (k, (p, n)) in p.iter_mut().zip(n).enumerate() {
                    one(c * CHUNK + k, p, Some(n), None);
                }
            }),
            (None, Some(ts)) => chunks.zip(ts).for_each(|((c, p), t)| {
                for (k, (p, t)) in p.iter_mut().zip(t).enumerate() {
                    one(c * CHUNK + k, p, None, Some(t));
                }
            }),
            (None, None) => chunks.for_each(|(c, p)| {
                for (k, p) in p.iter_mut().enumerate() {
                    one(c * CHUNK + k, p, None, None);
                }
            }),
        }
    } else {
        let (mut normals, mut tangents) = (normals, tangents);
        for i in 0..n {
            let normal = normals.as_deref_mut().map(|v| &mut v[i]);
            let tangent = tangents.as_deref_mut().map(|v| &mut v[i]);
            one(i, &mut out.positions[i], normal, tangent);
        }
    }
    let (min, max) = out
        .positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    (out.min, out.max) = (min, max);
}

/// The rest shape moved under the binding: everything computed from it is stale (the
/// binding, a mask's evaluation, what the copy shows).
fn rest_moved(state: &mut FfdMeshState, stack: Option<Mut<StackState>>) {
    if let Some(p) = state.placement.as_mut() {
        p.unbind();
    }
    state.mask = None;
    state.shown = Shown::Stale;
    if let Some(mut stack) = stack {
        stack.rest_moved();
    }
}

/// Back to before skinning (or to the GPU): the bind pose as the rest shape, and a copy
/// with the joint attributes (the caller shows it), so that Bevy skins it again.
fn give_back(
    state: &mut FfdMeshState,
    skin: &CpuSkin,
    stack: Option<Mut<StackState>>,
    meshes: &mut Assets<Mesh>,
) {
    state.rest = skin.bind.clone();
    // A new asset, as for the unskinned copy (see `skin_on_cpu`), made from the source:
    // the bind pose with its joints, which the GPU path draws as it is and the CPU path
    // rewrites in this frame.
    if let Some(copy) = meshes.get(&state.source).map(crate::mesh_io::make_copy) {
        state.copy = meshes.add(copy);
    }
    rest_moved(state, stack);
}

/// A binding made anew (the source mesh changed, say) or ended: the entity gets its
/// `SkinnedMesh` back (with the user's mesh, or a new copy that has its joints), and a
/// new binding starts from the new bind pose.
pub(crate) fn forget_on_rebind(
    event: On<Replace, FfdMeshState>,
    skins: Query<&CpuSkin>,
    mut commands: Commands,
) {
    if let Ok(skin) = skins.get(event.entity) {
        let skinned = skin.skinned.clone();
        commands
            .entity(event.entity)
            .queue_silenced(move |mut e: EntityWorldMut| {
                if e.contains::<CpuSkin>() {
                    e.remove::<CpuSkin>();
                    if !e.contains::<SkinnedMesh>() {
                        e.insert(skinned);
                    }
                }
            });
    }
}
