//! Per-mesh and per-lattice options: plain components a game puts on a mesh entity, its
//! target root, a layer or a lattice, and the markers the plugin puts on meshes to say
//! how they are deformed. Data only; the systems that read them are above.

use bevy::ecs::system::SystemParam;
use bevy::mesh::{MeshVertexAttribute, VertexFormat};
use bevy::prelude::*;

use crate::layer::{FfdLayer, FfdStack};

/// A per-mesh setting `T` ([`FfdDeformOn`], [`FfdSkinning`]) as it resolves for a bound
/// mesh, in the one documented order: on the mesh entity, then its target root, then its
/// layers (in stack order), then its lattices (the primary one, then the layers'); the
/// first found wins, else `T::default()`. Every system that reads such a setting asks here.
#[derive(SystemParam)]
pub(crate) struct MeshSetting<'w, 's, T: Component> {
    values: Query<'w, 's, &'static T>,
    stacks: Query<'w, 's, &'static FfdStack>,
    layers: Query<'w, 's, &'static FfdLayer>,
}

impl<T: Component + Copy + Default> MeshSetting<'_, '_, T> {
    /// The setting of mesh `mesh`, bound through `root` to its primary `lattice`.
    pub(crate) fn of(&self, mesh: Entity, root: Entity, lattice: Entity) -> T {
        if self.values.is_empty() {
            return T::default();
        }
        let stack = self
            .stacks
            .get(root)
            .or_else(|_| self.stacks.get(mesh))
            .map_or(&[][..], |s| s.layers());
        let layer_lattices = stack
            .iter()
            .filter_map(|l| self.layers.get(*l).ok().map(|l| l.lattice));
        [mesh, root]
            .into_iter()
            .chain(stack.iter().copied())
            .chain([lattice])
            .chain(layer_lattices)
            .find_map(|e| self.values.get(e).ok().copied())
            .unwrap_or_default()
    }
}

/// Where meshes are deformed: on a mesh entity, its [`FfdTarget`](crate::FfdTarget) root,
/// one of its layers or one of its lattices; the first found in that order decides for
/// the mesh (as for every per-mesh setting: see `MeshSetting`).
///
/// `Gpu` takes effect with [`FfdGpuPlugin`](crate::gpu) (feature `gpu`) and a `StandardMaterial` on
/// the mesh; otherwise the mesh stays on the CPU (and the plugin says why, once).
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component, Default, Debug, Clone)]
pub enum FfdDeformOn {
    /// The CPU rewrites the mesh's own copy (positions, normals, tangents) when the
    /// lattice changes: exact `Aabb`, picking and exports for free, cost O(vertices).
    #[default]
    Cpu,
    /// The vertex shader deforms the rest mesh: the CPU uploads the control points
    /// only, O(control points) per change.
    Gpu,
}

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

/// On a lattice: after any change of its control points, the lattice is corrected so that
/// each bound closed mesh encloses its rest volume again (to 1e-4 relative). The points
/// the user moved in that frame (or a surface drag's handles and pins) and the
/// [`FfdPinned`](crate::FfdPinned) points do not move; the correction is spread over the
/// others ([`ffd_core::Lattice::preserve_volume`]) and written into their `Transform`s.
///
/// Open meshes have no enclosed volume: they are skipped, with a warning. Several meshes
/// on one lattice are corrected in turn, a few rounds, so each ends close to its volume.
/// The volume kept is the one each mesh shows: through its mask, its layer's strength and
/// the other layers of its stack (the lattice's own strength and springs not applied).
/// A mesh on which this lattice is a sequential layer with layers after it is left out
/// ([`Problem::VolumeNotLastLayer`](crate::Problem::VolumeNotLastLayer)).
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component, Default, Debug)]
pub struct FfdKeepVolume;

/// On a mesh entity (or the entity with its [`FfdTarget`](crate::FfdTarget)): its deformed
/// copy gets the vertex attribute [`ATTRIBUTE_FFD_VOLUME_RATIO`], det(J) at each vertex,
/// for shaders (squash-and-stretch shading, fold highlighting). det(J) > 1 where the mesh
/// is stretched, < 1 where squashed, ≤ 0 where it folded through itself; a lattice with
/// a folded mesh logs a warning once while the fold lasts.
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component, Default, Debug)]
pub struct FfdVolumeRatio;

/// det(J) per vertex (Float32), written into deformed copies of meshes with
/// [`FfdVolumeRatio`]. Like normals, it lags behind positions while a large mesh is
/// dragged incrementally (see [`FfdSettings`](crate::FfdSettings)).
pub const ATTRIBUTE_FFD_VOLUME_RATIO: MeshVertexAttribute =
    MeshVertexAttribute::new("Ffd_VolumeRatio", 0x0ffd_0001, VertexFormat::Float32);

/// Marks a control point that surface drags and volume keeping must not move.
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[reflect(Component, Default, Debug)]
pub struct FfdPinned;

/// On a mesh whose deformation the GPU path does (feature `gpu`): the CPU systems leave it
/// alone. Always compiled, so that they filter on it without knowing the GPU path.
#[derive(Component, Default)]
pub(crate) struct OnGpu;
