//! Free-Form Deformation lattices for Bevy (Sederberg & Parry 1986), on [`ffd_core`].
//!
//! Add [`FfdPlugin`], spawn an [`FfdLattice`], and bind meshes to it with [`FfdTarget`].
//! The plugin spawns the lattice's control points as **children** of the lattice entity
//! ([`FfdControlPoint`], named `P[i,j,k]`); move their `Transform` (in the lattice's
//! local space) and every bound mesh deforms: positions, normals and tangents (through
//! the exact Jacobian, so hard edges stay hard), and, through Bevy, its `Aabb`.
//!
//! ```
//! use bevy::prelude::*;
//! use bevy_ffd::prelude::*;
//!
//! let mut app = App::new();
//! // DefaultPlugins in a game; headless, the mesh, asset and transform plugins suffice.
//! app.add_plugins((
//!     MinimalPlugins,
//!     AssetPlugin::default(),
//!     bevy::mesh::MeshPlugin,
//!     TransformPlugin,
//!     FfdPlugin::default(),
//! ));
//! let cube = app
//!     .world_mut()
//!     .resource_mut::<Assets<Mesh>>()
//!     .add(Cuboid::new(1.0, 1.0, 1.0));
//! // A lattice placed in the world like any entity; its frame is fitted to the cube.
//! let lattice = app
//!     .world_mut()
//!     .spawn((FfdLattice::new(UVec3::new(1, 2, 3)), Transform::from_xyz(0.0, 1.0, 0.0)))
//!     .id();
//! // The cube moves with the lattice: a child of it (or of the same parent).
//! app.world_mut()
//!     .spawn((Mesh3d(cube), FfdTarget(lattice), ChildOf(lattice)));
//! app.update();
//!
//! // (1+1)(2+1)(3+1) control points, children of the lattice.
//! let mut points = app.world_mut().query::<(&FfdControlPoint, &ChildOf, &mut Transform)>();
//! assert_eq!(points.iter(app.world()).count(), 24);
//! for (point, parent, mut transform) in points.iter_mut(app.world_mut()) {
//!     assert_eq!(parent.parent(), lattice);
//!     if point.index == UVec3::new(1, 2, 3) {
//!         transform.translation += Vec3::Y; // pull one corner up, in lattice space
//!     }
//! }
//! app.update(); // the cube's own copy of its mesh is now deformed
//!
//! // The fitted box is the cube grown by 5 % a side: [−0.55, 0.55]³. The cube's corner
//! // (½, ½, ½) sits at s = t = u = 1.05 / 1.1 = 21/22, where the pulled point's weight is
//! // B₁¹(s)·B₂²(t)·B₃³(u) = (21/22)⁶ (eq. 3): it rises by that much.
//! let mesh = app.world_mut().query::<&Mesh3d>().single(app.world()).unwrap().0.clone();
//! let meshes = app.world().resource::<Assets<Mesh>>();
//! let Some(bevy::mesh::VertexAttributeValues::Float32x3(p)) =
//!     meshes.get(&mesh).unwrap().attribute(Mesh::ATTRIBUTE_POSITION)
//! else {
//!     unreachable!()
//! };
//! let corner = p.iter().find(|v| v[0] == 0.5 && v[2] == 0.5 && v[1] > 0.5).unwrap();
//! assert!((corner[1] - (0.5 + (21.0f32 / 22.0).powi(6))).abs() < 1e-5);
//! ```
//!
//! Moving the lattice entity (or an ancestor) moves the deformation with it; a mesh moved
//! together with it costs nothing, and a mesh the lattice moves through deforms by where
//! it now sits in the lattice. Work happens only in frames where something changed: see
//! [`protocol`] for the order of the [`FfdSystems`] and what each hands to the next.
//!
//! [`FfdPlugin`] is the whole plugin in one; [`FfdPlugins`] is the same as a group of
//! feature plugins ([`FfdCorePlugin`], [`FfdSpringPlugin`], [`FfdVolumePlugin`],
//! [`FfdPosePlugin`], [`FfdSurfaceDragPlugin`], and the gizmo and GPU plugins with their
//! features), for a game that leaves some out. Each schedules its systems against the
//! public sets of [`schedule`].
//!
//! Several lattices on one mesh: layer entities with [`FfdLayer`] and [`FfdLayerOf`],
//! in the mesh's [`FfdStack`] order, composed by [`FfdCompose`]; [`FfdMask`] weights a
//! layer per vertex (a painted attribute, a vertex colour, a sphere or a box), and
//! [`FfdOutside::Falloff`] fades a lattice out beyond its box.
//!
//! Characters: [`FfdSkinning`] says whether a skinned mesh's lattices deform its bind
//! pose (before skinning, the default: free while only joints move) or the posed mesh
//! where it is now (after skinning: a lattice on a joint follows it); [`FfdSocket`] makes
//! an entity ride a lattice's deformation (a helmet on a deformed head).
//!
//! From Blender: [`FfdFromBlender`] on the root of a glTF scene applies the `.ffd.json`
//! that `tools/blender/bevy_ffd_export.py` wrote for it ([`blender`]): lattices,
//! modifier stacks, vertex groups and lattice animation, as Blender computes them.
//!
//! Also here: [`FfdDragSurface`] (grab the surface: direct manipulation),
//! [`FfdKeepVolume`] and [`FfdVolumeRatio`] (volume preservation, det J for shaders),
//! [`FfdPose`] (poses as values and `.pose.ron` assets), [`FfdSpring`]
//! (jelly-like secondary motion), [`FfdGizmoPlugin`] (feature `draw`),
//! [`FfdDeformOn`] and the [`gpu`] module (feature `gpu`: deformation in the vertex
//! shader).
//!
//! **How the crate is built.** Its modules sit in layers, and a module imports only from
//! its own layer or a lower one (checked by `scripts/module_layers.py` in CI):
//!
//! | layer | modules | owns |
//! |---|---|---|
//! | 0 base | `schedule`, `problem` (with every error enum it names), `settings`, `clock`, `text_asset` | system sets and steps, problems, settings and stats, the plugin's clock |
//! | 1 components | `lattice`, `target`, `layer`, `mask`, `options` | what a game puts on entities; a mask's pure evaluation |
//! | 2 state | `shape`, `space`, `protocol`, `control_point` | a lattice's versioned shape, a mesh's placement, a mesh's state, the control-point entities |
//! | 3 evaluation | `mesh_io`, `stack` | mesh reads and writes; placing, masking and composing a mesh's layers |
//! | 4 systems | `track`, `sync`, `layout`, `spring`, `soft`, `volume`, `manipulate`, `pose`, `masks`, `deform`, `skinning` | one system set step each |
//! | 5 backends | `gpu`, `blender`, `gizmo`, `physics` | the GPU path, Blender scenes, drawing, avian physics |
//! | 6 assembly | `plugin`, `testing` | the plugins, test support |
//!
//! Systems are ordered only through the sets of [`schedule`] ([`FfdSystems`],
//! [`FfdSteps`]); which device deforms a mesh is an always-compiled marker, so the CPU
//! systems know nothing of the GPU path.
//!
//! Bad input never panics and never loses the user's data: the mesh keeps its last good
//! shape, and the [`problem`] is logged once, triggered on the entity as an
//! [`FfdProblem`] event ([`FfdProblemCleared`] when fixed) and listed in [`FfdProblems`].
//!
//! The plugin needs `Assets<Mesh>` (from `DefaultPlugins` or `MeshPlugin`) and transform
//! propagation; it logs an error if the mesh assets are missing. With its default
//! features it does not touch the renderer and builds without a window.
#![warn(missing_docs)]

pub mod blender;
mod clock;
mod control_point;
mod deform;
#[cfg(feature = "draw")]
mod gizmo;
pub mod gpu;
mod lattice;
mod layer;
mod layout;
mod manipulate;
mod mask;
mod masks;
mod mesh_io;
mod options;
#[cfg(feature = "physics")]
mod physics;
mod plugin;
mod pose;
pub mod problem;
pub mod protocol;
pub mod schedule;
mod settings;
mod shape;
mod skinning;
mod socket;
mod soft;
mod space;
mod spring;
mod stack;
mod sync;
mod target;
#[cfg(feature = "testing")]
#[doc(hidden)]
pub mod testing;
mod text_asset;
mod track;
mod volume;

#[cfg(feature = "physics")]
pub use avian3d;
pub use blender::{FfdBlenderPlugin, FfdBlenderScene, FfdFromBlender};
pub use clock::FfdCpuTime;
pub use control_point::{FfdControlPoint, FfdWeight};
pub use ffd_core;
#[cfg(feature = "draw")]
pub use gizmo::{FfdGizmoPlugin, FfdGizmoSystems, FfdGizmos, ShowFfdLattice};
#[cfg(feature = "gpu")]
pub use gpu::{FfdCpuImage, FfdGpuPlugin, FfdGpuSystems, FfdMaterial};
pub use lattice::{FfdBasis, FfdFrame, FfdInterpolation, FfdLattice, FfdOutside};
pub use layer::{FfdCompose, FfdLayer, FfdLayerOf, FfdStack};
pub use manipulate::{FfdDragSurface, FfdHandle, FfdSurfaceDragPlugin};
pub use mask::{
    ATTRIBUTE_FFD_WEIGHT, ATTRIBUTE_FFD_WEIGHTS, FfdColorChannel, FfdMask, FfdMaskSource,
};
pub use options::{
    ATTRIBUTE_FFD_VOLUME_RATIO, FfdDeformOn, FfdKeepVolume, FfdPinned, FfdSkinning, FfdVolumeRatio,
};
#[cfg(feature = "physics")]
pub use physics::{CONTACT_SKIN, FfdPhysicsPlugin, HULL_EVERY, HULL_TOLERANCE};
pub use plugin::{FfdCorePlugin, FfdPlugin, FfdPlugins};
pub use pose::{FfdApplyPose, FfdPose, FfdPoseLoader, FfdPosePlugin};
pub use problem::{
    DragError, FfdProblem, FfdProblemCleared, FfdProblems, MaskError, PoseError, Problem,
    ProblemKind, SkinError,
};
pub use protocol::{FfdLatticeState, FfdMeshState};
pub use schedule::{FfdReset, FfdSoftSystems, FfdSteps, FfdSystems};
pub use settings::{FfdSettings, FfdStats};
pub use skinning::FfdSkinningPlugin;
pub use socket::{FfdSocket, FfdSocketScale, FfdVertexSocket};
pub use soft::{FfdSoftBody, FfdSoftPlugin};
pub use spring::{FfdSpring, FfdSpringPlugin};
pub use target::{FfdTarget, FfdTargets};
pub use volume::FfdVolumePlugin;

/// The usual imports.
pub mod prelude {
    pub use crate::{
        FfdApplyPose, FfdBasis, FfdCompose, FfdControlPoint, FfdDeformOn, FfdDragSurface, FfdFrame,
        FfdHandle, FfdKeepVolume, FfdLattice, FfdLatticeState, FfdLayer, FfdLayerOf, FfdMask,
        FfdMaskSource, FfdOutside, FfdPinned, FfdPlugin, FfdPlugins, FfdPose, FfdProblem,
        FfdProblemCleared, FfdProblems, FfdReset, FfdSkinning, FfdSocket, FfdSpring, FfdStack,
        FfdSystems, FfdTarget, FfdVolumeRatio, FfdWeight,
    };
    #[cfg(feature = "gpu")]
    pub use crate::{FfdCpuImage, FfdGpuPlugin, FfdMaterial};
    #[cfg(feature = "draw")]
    pub use crate::{FfdGizmoPlugin, ShowFfdLattice};
}
