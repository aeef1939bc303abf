//! After skinning on the CPU path: the posed mesh as the deformation's rest shape.
//!
//! Reads: [`FfdSkinning`] (on the mesh, its root, layers or lattices), the mesh's
//! `SkinnedMesh`, its joints' `GlobalTransform`s, the inverse bind poses, the source
//! mesh's joint indices and weights, the mesh entity's `GlobalTransform`.
//! Writes: [`CpuSkin`] on the mesh (its bind pose and joint data), `FfdMeshState::rest`
//! (the posed mesh in the mesh entity's space, each frame a joint moved), with the
//! binding, mask and shown version that depended on it dropped; the copy's joint
//! attributes and the entity's `SkinnedMesh` ([`RigidSkin`]: Bevy draws the copy rigidly
//! with the mesh entity's `GlobalTransform`).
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

use super::SkinError;
use crate::options::{FfdSkinning, MeshSetting};
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdMeshState, RestMesh, Shown};
use crate::stack::StackState;

/// A mesh the CPU skins before deforming it: its bind pose and joint data, for the copy
/// it was read with (a new copy, made when the mesh is bound anew or its source is
/// edited, is read again).
#[derive(Component)]
pub(crate) struct CpuSkin {
    /// The copy whose joint attributes were made rigid.
    copy: AssetId<Mesh>,
    /// The rest data as read from the source (bind space).
    bind: RestMesh,
    /// Its vertices' joints and weights.
    skin: JointWeights,
    /// The premultiplied joint matrices L·Jₖ the rest shape was last skinned with.
    last: Vec<Affine3A>,
}

/// A CPU-skinned mesh's own `SkinnedMesh`, kept while the entity wears a [`RigidSkin`]
/// instead; put back when it goes back to before skinning, to the GPU, or is unbound.
#[derive(Component)]
pub(crate) struct OwnSkin(SkinnedMesh);

/// The copy whose joint data could not be read ([`SkinError`], raised once): not read
/// again until the copy is made anew.
#[derive(Component)]
pub(crate) struct SkinRefused(AssetId<Mesh>);

/// Per vertex of a skinned mesh, four indices into its `SkinnedMesh::joints` and their
/// weights, read from the source and checked against the skeleton: what Bevy's blend
/// poses a vertex with (the CPU path's skinning, and the GPU path's picking image after
/// skinning, `gpu/pick_posed.rs`).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct JointWeights {
    joints: Vec<[u16; 4]>,
    weights: Vec<[f32; 4]>,
}

impl JointWeights {
    /// The joint data of `source`'s `vertices` vertices, for a skeleton of `joint_count`
    /// joints: `NoJointAttributes` without both attributes (as Bevy's formats) for every
    /// vertex, `BadJointIndex` for a weighed joint past the skeleton or a weight that is
    /// not finite.
    pub(crate) fn read(
        source: &Mesh,
        vertices: usize,
        joint_count: usize,
    ) -> Result<Self, SkinError> {
        let joints = match source.try_attribute_option(Mesh::ATTRIBUTE_JOINT_INDEX) {
            Ok(Some(VertexAttributeValues::Uint16x4(v))) => v.clone(),
            _ => return Err(SkinError::NoJointAttributes),
        };
        let weights = match source.try_attribute_option(Mesh::ATTRIBUTE_JOINT_WEIGHT) {
            Ok(Some(VertexAttributeValues::Float32x4(v))) => v.clone(),
            _ => return Err(SkinError::NoJointAttributes),
        };
        if joints.len() != vertices || weights.len() != vertices {
            return Err(SkinError::NoJointAttributes);
        }
        for (vertex, (ix, w)) in joints.iter().zip(&weights).enumerate() {
            // A joint of weight 0 may name anything: its share is nothing.
            let bad = ix
                .iter()
                .zip(w)
                .any(|(i, w)| *w != 0.0 && usize::from(*i) >= joint_count);
            if bad || !w.iter().all(|w| w.is_finite()) {
                return Err(SkinError::BadJointIndex { vertex });
            }
        }
        Ok(Self { joints, weights })
    }

    /// Bevy's blend at vertex `i`, Σ wₖ·Jₖ from the joint matrices Jₖ (`matrices`),
    /// taken into a space by a map L whose matrices are premultiplied (L·Jₖ), `origin`
    /// being L's translation (the world origin there; zero for the world itself).
    /// Σ wₖ·(L·Jₖ) alone is exact only where the weights sum to 1; the weights are used as
    /// they are, as Bevy's `skin_model` does (a vertex whose weights are all 0 is drawn at
    /// the world origin, one whose weights sum to ½ halfway to its pose from there), so
    /// L's translation is added for the part 1 − Σ wₖ the sum misses. Weights of 0 are
    /// skipped: their index may be anything.
    pub(crate) fn blend(&self, matrices: &[Affine3A], origin: Vec3A, i: usize) -> Affine3A {
        let mut m = Mat3A::ZERO;
        let mut t = Vec3A::ZERO;
        let mut sum = 0.0;
        for (k, w) in self.joints[i].iter().zip(self.weights[i]) {
            if w != 0.0 {
                let j = &matrices[usize::from(*k)];
                m += j.matrix3 * w;
                t += j.translation * w;
                sum += w;
            }
        }
        if sum != 1.0 {
            t += origin * (1.0 - sum);
        }
        Affine3A::from_mat3_translation(m.into(), t.into())
    }
}

/// One inverse bind pose, the identity: with the mesh entity as its only joint, a
/// `SkinnedMesh` that Bevy draws exactly as the entity's `GlobalTransform` (J₀ =
/// `GlobalTransform` × I). A CPU-skinned copy wears it, every vertex fully on joint 0:
/// its vertex layout and Bevy's skinned pipelines and bind groups stay as they are
/// (changing them at run time races Bevy's pipeline specialisation), and the copy is
/// drawn where the mesh entity is, as an unskinned mesh would be.
#[derive(Resource)]
pub(crate) struct RigidSkin(Handle<SkinnedMeshInverseBindposes>);

impl RigidSkin {
    fn on(&self, entity: Entity) -> SkinnedMesh {
        SkinnedMesh {
            inverse_bindposes: self.0.clone(),
            joints: vec![entity],
        }
    }

    fn worn_by(&self, entity: Entity, skinned: &SkinnedMesh) -> bool {
        skinned.inverse_bindposes == self.0 && skinned.joints == [entity]
    }
}

/// Below this many vertices a mesh is skinned on one thread.
const PARALLEL_VERTICES: usize = 8192;

/// Whether the GPU path deforms the mesh (always compiled: see `options::OnGpu`).
type OnGpu = Has<crate::options::OnGpu>;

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
            Option<&OwnSkin>,
            Option<&SkinRefused>,
            Option<&mut StackState>,
            OnGpu,
        ),
        Or<(With<SkinnedMesh>, With<OwnSkin>)>,
    >,
    modes: MeshSetting<FfdSkinning>,
    joints: Query<&GlobalTransform>,
    bindposes: Option<ResMut<Assets<SkinnedMeshInverseBindposes>>>,
    rigid: Option<Res<RigidSkin>>,
    meshes: Option<ResMut<Assets<Mesh>>>,
    mut problems: ResMut<FfdProblems>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    let (Some(mut bindposes), Some(mut meshes)) = (bindposes, meshes) else {
        return;
    };
    if states.is_empty() {
        return;
    }
    let rigid = match rigid {
        Some(r) => RigidSkin(r.0.clone()),
        None => {
            let handle = bindposes.add(SkinnedMeshInverseBindposes::from(vec![Mat4::IDENTITY]));
            commands.insert_resource(RigidSkin(handle.clone()));
            RigidSkin(handle)
        }
    };
    for (entity, mut state, transform, worn, skin, kept, refused, stack, on_gpu) in &mut states {
        let mode = modes.of(entity, state.root, state.lattice);
        let wanted = mode == FfdSkinning::AfterSkinning && !on_gpu;
        // The entity's own skin: the one it wears, unless that is the rigid one (then
        // the one kept); a skin other than the rigid one is new, or the user's.
        let new_skin = worn.filter(|w| !rigid.worn_by(entity, w)).cloned();
        let skinned = new_skin.clone().or(kept.as_ref().map(|k| k.0.clone()));
        let (Some(skinned), true) = (skinned, wanted) else {
            // (A copy made anew is at its bind pose with its own joints already.)
            if let Some(skin) = skin.as_ref().filter(|s| s.copy == state.copy.id()) {
                give_back(&mut state, skin, stack, &mut meshes);
            }
            if let Some(kept) = kept {
                let mut e = commands.entity(entity);
                e.remove::<(CpuSkin, OwnSkin)>();
                if new_skin.is_none() {
                    e.insert(kept.0.clone());
                }
            }
            if refused.is_some() {
                commands.entity(entity).remove::<SkinRefused>();
            }
            problems.clear(entity, ProblemKind::BadSkin);
            continue;
        };
        let Some(inverse) = bindposes.get(&skinned.inverse_bindposes) else {
            continue; // loading
        };
        // L·Jₖ: joint k's bind space → the mesh entity's space, as drawn now.
        let to_mesh = transform.affine().inverse();
        let origin = to_mesh.translation;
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
        // The joint data is read again for a copy made anew (bound anew, source edited)
        // or a new skeleton (the user's new `SkinnedMesh`).
        let current = skin.filter(|s| s.copy == state.copy.id());
        match current {
            Some(mut skin) if new_skin.is_none() => {
                if skin.last == matrices {
                    continue;
                }
                pose(&skin, &matrices, origin, &mut state.rest);
                skin.last = matrices;
            }
            current => {
                // Refused for this copy: said once, tried again with the next one.
                if refused.is_some_and(|r| r.0 == state.copy.id()) && new_skin.is_none() {
                    continue;
                }
                // The bind pose: the rest shape, unless it is posed already.
                let bind = current.as_ref().map_or(&state.rest, |s| &s.bind);
                let made = meshes
                    .get(&state.source)
                    .ok_or(SkinError::NoJointAttributes)
                    .and_then(|source| read_skin(source, bind, &skinned));
                let mut skin = match made {
                    Ok(skin) => skin,
                    Err(e) => {
                        problems.raise(entity, Problem::BadSkin(e));
                        commands.entity(entity).insert(SkinRefused(state.copy.id()));
                        continue;
                    }
                };
                // Every vertex fully on the rigid skin's one joint (same formats).
                let Some(copy) = meshes.get_mut(&state.copy) else {
                    continue;
                };
                let n = skin.bind.positions.len();
                copy.insert_attribute(
                    Mesh::ATTRIBUTE_JOINT_INDEX,
                    VertexAttributeValues::Uint16x4(vec![[0; 4]; n]),
                );
                copy.insert_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT, vec![[1.0, 0.0, 0.0, 0.0]; n]);
                skin.copy = state.copy.id();
                pose(&skin, &matrices, origin, &mut state.rest);
                skin.last = matrices;
                let mut e = commands.entity(entity);
                e.insert(skin).remove::<SkinRefused>();
                if new_skin.is_some() {
                    // The skin to follow (the mesh's, or one the user put on), kept aside
                    // while the entity wears the rigid one.
                    e.insert((OwnSkin(skinned), rigid.on(entity)));
                }
            }
        }
        problems.clear(entity, ProblemKind::BadSkin);
        rest_moved(&mut state, stack);
    }
}

/// Reads the joint data of `source` (whose rest data is `bind`), checked against its
/// skeleton.
fn read_skin(source: &Mesh, bind: &RestMesh, skinned: &SkinnedMesh) -> Result<CpuSkin, SkinError> {
    // (Morph targets are only drawn with the renderer, which brings Bevy's `morph`.)
    #[cfg(feature = "gpu")]
    if source.try_has_morph_targets().unwrap_or(false) {
        return Err(SkinError::Morphed);
    }
    let skin = JointWeights::read(source, bind.positions.len(), skinned.joints.len())?;
    Ok(CpuSkin {
        copy: AssetId::default(),
        bind: bind.clone(),
        skin,
        last: Vec::new(),
    })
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
fn pose(skin: &CpuSkin, matrices: &[Affine3A], origin: Vec3A, out: &mut RestMesh) {
    let bind = &skin.bind;
    let n = bind.positions.len();
    out.positions.resize(n, Vec3::ZERO);
    // Chunk c of every buffer holds vertices c·CHUNK…: the same work on one thread or
    // on all cores.
    const CHUNK: usize = 2048;
    let chunks = n.div_ceil(CHUNK);
    let normals = split(out.normals.as_deref_mut(), CHUNK, chunks);
    let tangents = split(out.tangents.as_deref_mut(), CHUNK, chunks);
    type Chunk<'a> = (
        usize,
        (
            (&'a mut [Vec3], Option<&'a mut [Vec3]>),
            Option<&'a mut [Vec4]>,
        ),
    );
    let work: Vec<Chunk> = out
        .positions
        .chunks_mut(CHUNK)
        .zip(normals)
        .zip(tangents)
        .enumerate()
        .collect();
    let skin_chunk = |(c, ((positions, mut normals), mut tangents)): Chunk| {
        for (k, p) in positions.iter_mut().enumerate() {
            let i = c * CHUNK + k;
            let m = skin.skin.blend(matrices, origin, i);
            *p = m.transform_point3(bind.positions[i]);
            if let (Some(out), Some(rest)) = (normals.as_deref_mut(), &bind.normals) {
                out[k] = skin_normal(m.matrix3, rest[i]);
            }
            if let (Some(out), Some(rest)) = (tangents.as_deref_mut(), &bind.tangents) {
                let t = rest[i];
                let xyz = m.transform_vector3(t.truncate());
                out[k] = xyz.try_normalize().unwrap_or(t.truncate()).extend(t.w);
            }
        }
    };
    if n >= PARALLEL_VERTICES {
        work.into_par_iter().for_each(skin_chunk);
    } else {
        work.into_iter().for_each(skin_chunk);
    }
    let (min, max) = out
        .positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    (out.min, out.max) = (min, max);
}

/// `buffer` in chunks of `size` (`count` of them), or `count` times none.
fn split<T>(buffer: Option<&mut [T]>, size: usize, count: usize) -> Vec<Option<&mut [T]>> {
    match buffer {
        Some(b) => b.chunks_mut(size).map(Some).collect(),
        None => (0..count).map(|_| None).collect(),
    }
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

/// Back to before skinning (or to the GPU): the bind pose as the rest shape, and the
/// source's joint attributes back in the copy (in place: the same formats), so that
/// Bevy skins it with the mesh's own skin again.
fn give_back(
    state: &mut FfdMeshState,
    skin: &CpuSkin,
    stack: Option<Mut<StackState>>,
    meshes: &mut Assets<Mesh>,
) {
    state.rest = skin.bind.clone();
    if let Some(copy) = meshes.get_mut(&state.copy) {
        copy.insert_attribute(
            Mesh::ATTRIBUTE_JOINT_INDEX,
            VertexAttributeValues::Uint16x4(skin.skin.joints.clone()),
        );
        copy.insert_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT, skin.skin.weights.clone());
    }
    rest_moved(state, stack);
}

/// A binding ended: the entity wears its own `SkinnedMesh` again (with the user's mesh,
/// whose joints are its own).
pub(crate) fn give_back_on_unbind(
    event: On<Remove, FfdMeshState>,
    kept: Query<&OwnSkin>,
    mut commands: Commands,
) {
    if let Ok(kept) = kept.get(event.entity) {
        let skinned = kept.0.clone();
        commands
            .entity(event.entity)
            .queue_silenced(move |mut e: EntityWorldMut| {
                if e.take::<OwnSkin>().is_some() {
                    e.remove::<(CpuSkin, SkinRefused)>();
                    e.insert(skinned);
                }
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` vertices on two joints, with or without normals and tangents.
    fn skin(n: usize, attributes: bool) -> CpuSkin {
        let positions: Vec<Vec3> = (0..n)
            .map(|i| Vec3::new((i % 7) as f32, (i % 13) as f32 * 0.1, i as f32 * 1e-3))
            .collect();
        let bind = RestMesh {
            normals: attributes.then(|| vec![Vec3::Y; n]),
            tangents: attributes.then(|| vec![Vec4::new(1.0, 0.0, 0.0, -1.0); n]),
            positions,
            min: Vec3::ZERO,
            max: Vec3::ZERO,
        };
        CpuSkin {
            copy: AssetId::default(),
            skin: JointWeights {
                joints: vec![[0, 1, 0, 0]; n],
                weights: (0..n)
                    .map(|i| {
                        let w = (i % 10) as f32 / 9.0;
                        [1.0 - w, w, 0.0, 0.0]
                    })
                    .collect(),
            },
            bind,
            last: Vec::new(),
        }
    }

    /// The chunked pose (on all cores above `PARALLEL_VERTICES`) is the blend vertex by
    /// vertex, bit for bit, with and without normals and tangents.
    #[test]
    fn the_pose_is_the_blend_of_every_vertex() {
        let matrices = [
            Affine3A::from_rotation_z(0.3),
            Affine3A::from_scale_rotation_translation(
                Vec3::new(1.0, 2.0, 0.5),
                Quat::from_rotation_x(0.7),
                Vec3::new(1.0, -2.0, 3.0),
            ),
        ];
        for n in [100, PARALLEL_VERTICES + 4097] {
            for attributes in [true, false] {
                let skin = skin(n, attributes);
                let mut out = skin.bind.clone();
                let origin = Vec3A::new(0.5, -1.0, 2.0);
                pose(&skin, &matrices, origin, &mut out);
                for i in 0..n {
                    let m = skin.skin.blend(&matrices, origin, i);
                    assert_eq!(out.positions[i], m.transform_point3(skin.bind.positions[i]));
                    if attributes {
                        let normals = out.normals.as_ref().unwrap();
                        assert_eq!(normals[i], skin_normal(m.matrix3, Vec3::Y));
                        let t = out.tangents.as_ref().unwrap()[i];
                        assert_eq!(t, m.transform_vector3(Vec3::X).normalize().extend(-1.0));
                    }
                }
                let far = out
                    .positions
                    .iter()
                    .fold(Vec3::NEG_INFINITY, |a, p| a.max(*p));
                assert_eq!(out.max, far);
            }
        }
    }
}
