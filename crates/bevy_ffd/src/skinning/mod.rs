//! Skinned meshes: whether their lattices act before or after skinning
//! ([`FfdSkinning`]), the CPU's skinning for after-skinning meshes (`cpu.rs`), and
//! [`FfdSkinningPlugin`], which schedules it and [`FfdSocket`]s (`socket.rs`).
//!
//! Before skinning (the default), a lattice deforms the mesh's bind pose: positions,
//! normals and tangents of the copy are rewritten in mesh space, and Bevy's skinning
//! poses the deformed mesh (linear blend skinning is linear, so Σ wᵢMᵢ·F(X) is the
//! deformed bind pose posed, and cof(M·J) = cof(M)·cof(J) keeps the normals exact).
//! The lattice lives in bind space: its place relative to the mesh entity is where the
//! bind pose sits in it, so a lattice that is a child of the mesh entity, or of an
//! ancestor of it (the character's root), fitted to the bind pose, never moves in it:
//! moving the character or playing its animation (which moves joints only) writes no
//! vertex. Morph targets: Bevy adds their deltas in the vertex shader, after the copy
//! is read, so a lattice before skinning adds them unbent (F(X) + Δ, not F(X + Δ)).
//!
//! After skinning, the lattice deforms the posed mesh where it is in the world now:
//! a lattice parented to a joint follows that joint. On the CPU path (`cpu.rs`) the
//! plugin skins the bind pose itself each frame a joint moved (Bevy's blend: joint
//! `GlobalTransform` × inverse bind pose, weighted by the joint weights), deforms the
//! result, and draws it as an unskinned copy (the copy goes without the joint
//! attributes). On the GPU path the vertex shaders skin first, then deform.

mod cpu;
mod socket;

use bevy::prelude::*;

use crate::schedule::FfdSystems;
use crate::{FfdLayer, FfdStack};

pub(crate) use cpu::skin_on_cpu;
pub use socket::{FfdSocket, FfdSocketScale};

/// Whether a skinned mesh's lattices deform its bind pose (before the skeleton poses it)
/// or the posed mesh (after). Put it on the mesh entity, its target root
/// ([`FfdTarget`](crate::FfdTarget)), one of its layers or one of its lattices: the first
/// found in that order decides for the whole mesh (one mesh is deformed wholly before or
/// wholly after skinning). Meshes without a `SkinnedMesh` ignore it.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_ffd::prelude::*;
/// # use bevy_ffd::FfdSkinning;
/// # fn spawn(mut commands: Commands, fox: Entity, head_joint: Entity) {
/// // A big head that follows the head joint through the run cycle.
/// let head = commands
///     .spawn((FfdLattice::new(UVec3::splat(2)), ChildOf(head_joint)))
///     .id();
/// commands.entity(fox).insert((FfdTarget(head), FfdSkinning::AfterSkinning));
/// # }
/// ```
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[reflect(Component, Default, Debug, Clone, PartialEq)]
pub enum FfdSkinning {
    /// Deform the bind pose; the skeleton poses the deformed mesh. Free while only joints
    /// move. Put the lattice in the mesh's space (a child of the mesh entity or of the
    /// character's root), fitted to the bind pose.
    #[default]
    BeforeSkinning,
    /// Deform the posed mesh, in the lattice's place in the world now. CPU path: the
    /// plugin skins the mesh every frame a joint moves (O(vertices) per frame) and draws
    /// an unskinned copy; GPU path ([`FfdDeformOn::Gpu`](crate::FfdDeformOn)): the
    /// vertex shaders skin, then deform.
    AfterSkinning,
}

/// On a mesh whose lattices act on its world-space vertices (after skinning in the vertex
/// shaders): its "mesh space" for placements and masks is the world.
#[derive(Component)]
pub(crate) struct DeformsInWorld;

/// Why a skinned mesh cannot be skinned on the CPU (after skinning); it is drawn as
/// before skinning until fixed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SkinError {
    /// The source mesh has no Uint16x4 joint indices and Float32x4 joint weights, one per
    /// vertex.
    NoJointAttributes,
    /// A vertex names a joint (with a weight other than 0) beyond the skeleton, or has a
    /// weight that is not finite.
    BadJointIndex {
        /// The vertex.
        vertex: usize,
    },
    /// Joint `index` of the `SkinnedMesh` is despawned or has no inverse bind pose: the
    /// mesh keeps its last pose.
    MissingJoint {
        /// Its place in `SkinnedMesh::joints`.
        index: usize,
    },
    /// The mesh has morph targets, which the CPU does not add: it is deformed before
    /// skinning (Bevy adds the morphs on the GPU, unbent).
    Morphed,
}

impl std::fmt::Display for SkinError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoJointAttributes => write!(
                f,
                "the mesh has no Uint16x4 joint indices and Float32x4 joint weights, one per vertex"
            ),
            Self::BadJointIndex { vertex } => write!(
                f,
                "vertex {vertex} names a joint the skeleton lacks, or a weight that is not finite"
            ),
            Self::MissingJoint { index } => write!(
                f,
                "joint {index} of the SkinnedMesh is despawned or has no inverse bind pose"
            ),
            Self::Morphed => write!(
                f,
                "the mesh has morph targets, which only Bevy's shaders add: after skinning is \
                 not available for it"
            ),
        }
    }
}

/// The setting of the mesh `mesh` bound through `root`: on the mesh, its root, its
/// layers (in order) or its lattices (the primary `lattice`, then the layers'), the first
/// found; else the default.
pub(crate) fn skinning_of(
    modes: &Query<&FfdSkinning>,
    stacks: &Query<&FfdStack>,
    layers: &Query<&FfdLayer>,
    mesh: Entity,
    root: Entity,
    lattice: Entity,
) -> FfdSkinning {
    if modes.is_empty() {
        return FfdSkinning::default();
    }
    let stack = stacks
        .get(root)
        .or_else(|_| stacks.get(mesh))
        .map_or(&[][..], |s| s.layers());
    let layer_lattices = stack
        .iter()
        .filter_map(|l| layers.get(*l).ok().map(|l| l.lattice));
    [mesh, root]
        .into_iter()
        .chain(stack.iter().copied())
        .chain([lattice])
        .chain(layer_lattices)
        .find_map(|e| modes.get(e).ok().copied())
        .unwrap_or_default()
}

/// Skinned meshes and sockets: the CPU's skinning of after-skinning meshes (in
/// [`FfdSystems::Deform`], before the deformation), and [`FfdSocket`]s following their
/// lattices ([`FfdSystems::Attach`]). Part of [`FfdPlugins`](crate::FfdPlugins) and
/// [`FfdPlugin`](crate::FfdPlugin).
pub struct FfdSkinningPlugin;

impl Plugin for FfdSkinningPlugin {
    fn build(&self, app: &mut App) {
        FfdSystems::configure(app);
        app.register_type::<FfdSkinning>()
            .register_type::<FfdSocket>()
            .register_type::<FfdSocketScale>()
            .add_systems(
                PostUpdate,
                (
                    skin_on_cpu
                        .in_set(FfdSystems::Deform)
                        .before(crate::mask::update_masks),
                    socket::follow_lattices.in_set(FfdSystems::Attach),
                ),
            )
            .add_observer(cpu::give_back_on_unbind)
            .add_observer(socket::record_rest);
    }
}
