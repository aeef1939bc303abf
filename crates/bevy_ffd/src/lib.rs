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
//! ```
//!
//! Moving the lattice entity (or an ancestor) moves the deformation with it; a mesh moved
//! together with it costs nothing, and a mesh the lattice moves through deforms by where
//! it now sits in the lattice. Work happens only in frames where something changed: see
//! [`protocol`] for the order of the [`FfdSystems`] and what each hands to the next.
//!
//! Also here: [`FfdDragSurface`] (grab the surface: direct manipulation),
//! [`FfdKeepVolume`] and [`FfdVolumeRatio`] (volume preservation, det J for shaders),
//! [`FfdPose`] (poses as values and `.pose.ron` assets), [`FfdSpring`]
//! (jelly-like secondary motion), [`FfdGizmoPlugin`] (feature `draw`),
//! [`FfdDeformOn`] and the [`gpu`] module (feature `gpu`: deformation in the vertex
//! shader), and [`testing`] (the headless app the workspace's tests share).
//!
//! The plugin needs `Assets<Mesh>` (from `DefaultPlugins` or `MeshPlugin`) and transform
//! propagation; it logs an error if the mesh assets are missing. With its default
//! features it does not touch the renderer and builds without a window.
#![warn(missing_docs)]

mod clock;
mod control_point;
mod deform;
#[cfg(feature = "draw")]
mod gizmo;
pub mod gpu;
mod lattice;
mod layout;
mod manipulate;
mod mesh_io;
mod pose;
pub mod protocol;
mod space;
mod spring;
mod sync;
pub mod testing;
mod track;
mod volume;
mod warnings;

pub use clock::FfdCpuTime;
pub use control_point::{FfdControlPoint, FfdWeight};
pub use deform::{FfdSettings, FfdStats};
pub use ffd_core;
#[cfg(feature = "draw")]
pub use gizmo::{FfdGizmoPlugin, FfdGizmoSystems, FfdGizmos, ShowFfdLattice};
pub use gpu::FfdDeformOn;
#[cfg(feature = "gpu")]
pub use gpu::{FfdCpuImage, FfdGpuPlugin, FfdGpuSystems, FfdMaterial};
pub use lattice::{FfdBasis, FfdFrame, FfdLattice, FfdOutside};
pub use manipulate::{FfdDragSurface, FfdHandle, FfdPinned};
pub use pose::{FfdApplyPose, FfdPose, FfdPoseLoader, PoseMismatch};
pub use protocol::{FfdLatticeState, FfdMeshState};
pub use spring::FfdSpring;
pub use target::{FfdTarget, FfdTargets};
pub use volume::{ATTRIBUTE_FFD_VOLUME_RATIO, FfdKeepVolume, FfdVolumeRatio};

mod target;

use bevy::asset::AssetEventSystems;
use bevy::diagnostic::{Diagnostic, DiagnosticPath, RegisterDiagnostic};
use bevy::prelude::*;
use bevy::transform::TransformSystems;

/// The usual imports.
pub mod prelude {
    pub use crate::{
        FfdApplyPose, FfdBasis, FfdControlPoint, FfdDeformOn, FfdDragSurface, FfdFrame, FfdHandle,
        FfdKeepVolume, FfdLattice, FfdLatticeState, FfdOutside, FfdPinned, FfdPlugin, FfdPose,
        FfdReset, FfdSpring, FfdSystems, FfdTarget, FfdVolumeRatio, FfdWeight,
    };
    #[cfg(feature = "gpu")]
    pub use crate::{FfdCpuImage, FfdGpuPlugin, FfdMaterial};
    #[cfg(feature = "draw")]
    pub use crate::{FfdGizmoPlugin, ShowFfdLattice};
}

/// Trigger on a lattice entity to put every control point back at its rest position
/// (respawning despawned ones); its meshes return exactly to their original shape.
///
/// ```ignore
/// commands.trigger(FfdReset { entity: lattice });
/// ```
#[derive(EntityEvent, Clone, Copy, Debug)]
pub struct FfdReset {
    /// The lattice.
    pub entity: Entity,
}

/// The plugin's system sets, all in `PostUpdate`, chained in this order after transform
/// propagation (so after animation) and before `AssetEventSystems`, so that a control
/// point moved in `Update`, or by a clip, reshapes the mesh, its `Aabb`
/// (`VisibilitySystems::CalculateBounds`) and what is rendered in the same frame. See
/// [`protocol`] for what each set hands to the next.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FfdSystems {
    /// Binds and unbinds meshes; gives each its own copy of its mesh asset.
    Track,
    /// Reads control-point transforms into the lattices, then keeps the volume of
    /// [`FfdKeepVolume`] lattices.
    Sync,
    /// Places lattices and spawns or moves their control points (after `Sync`, so that a
    /// refit or a change of divisions carries this frame's moves along).
    Layout,
    /// Steps [`FfdSpring`]s.
    Simulate,
    /// Rewrites the deformed meshes.
    Deform,
}

/// Adds free-form deformation. Needs `Assets<Mesh>` (`DefaultPlugins` or `MeshPlugin`).
#[derive(Default)]
pub struct FfdPlugin {
    /// The initial [`FfdSettings`] resource.
    pub settings: FfdSettings,
}

impl FfdPlugin {
    /// Milliseconds spent in the deformation system, in frames that deformed something.
    pub const DEFORM_TIME: DiagnosticPath = DiagnosticPath::const_new("ffd/deform_time");
}

impl Plugin for FfdPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<warnings::Warnings>()
            .init_resource::<track::Pending>()
            .init_resource::<track::Reparented>()
            .init_resource::<FfdStats>()
            .init_resource::<FfdCpuTime>()
            .init_resource::<clock::Clock>()
            .insert_resource(self.settings.clone())
            .register_type::<FfdLattice>()
            .register_type::<FfdBasis>()
            .register_type::<FfdFrame>()
            .register_type::<FfdOutside>()
            .register_type::<FfdControlPoint>()
            .register_type::<FfdWeight>()
            .register_type::<FfdTarget>()
            .register_type::<FfdTargets>()
            .register_type::<FfdSpring>()
            .register_type::<FfdPinned>()
            .register_type::<FfdKeepVolume>()
            .register_type::<FfdVolumeRatio>()
            .register_type::<FfdDeformOn>()
            .register_type::<FfdPose>()
            .register_type::<FfdStats>()
            .register_type::<FfdCpuTime>()
            .register_type::<FfdSettings>()
            .register_diagnostic(Diagnostic::new(Self::DEFORM_TIME).with_suffix("ms"))
            .add_message::<AssetEvent<Mesh>>()
            .configure_sets(
                PostUpdate,
                (
                    FfdSystems::Track,
                    FfdSystems::Sync,
                    FfdSystems::Layout,
                    FfdSystems::Simulate,
                    FfdSystems::Deform,
                )
                    .chain()
                    .after(TransformSystems::Propagate)
                    .before(AssetEventSystems),
            )
            .add_systems(First, clock::publish)
            .add_systems(
                PostUpdate,
                (
                    (track::track_targets, warnings::forget_despawned)
                        .chain()
                        .in_set(FfdSystems::Track),
                    (sync::sync_control_points, volume::keep_volume)
                        .chain()
                        .in_set(FfdSystems::Sync),
                    layout::layout_lattices.in_set(FfdSystems::Layout),
                    spring::simulate_springs.in_set(FfdSystems::Simulate),
                    deform::deform_meshes.in_set(FfdSystems::Deform),
                ),
            )
            .add_observer(track::unbind_on_replace)
            .add_observer(track::record_reparenting)
            .add_observer(track::record_orphaning)
            .add_observer(sync::reset_lattice)
            .add_observer(pose::apply_pose)
            .add_observer(manipulate::drag_surface);
        // Pose files need the asset server (absent in the most minimal apps).
        if app.world().contains_resource::<AssetServer>() {
            app.init_asset::<FfdPose>()
                .init_asset_loader::<FfdPoseLoader>();
        }
    }

    fn finish(&self, app: &mut App) {
        if !app.world().contains_resource::<Assets<Mesh>>() {
            error!("bevy_ffd: FfdPlugin needs Assets<Mesh>: add DefaultPlugins or MeshPlugin");
        }
    }
}
