//! Free-Form Deformation lattices for Bevy (Sederberg & Parry 1986), on [`ffd_core`].
//!
//! Add [`FfdPlugin`], spawn an [`FfdLattice`], and bind meshes to it with [`FfdTarget`].
//! The plugin spawns the lattice's control points as ordinary entities
//! ([`FfdControlPoint`]); move their `Transform` (world space) and every bound mesh
//! deforms: positions, normals and tangents (through the exact Jacobian, so hard edges
//! stay hard), and, through Bevy, its `Aabb`. Work happens only in frames where
//! something changed.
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
//! let lattice = app
//!     .world_mut()
//!     .spawn((FfdLattice::new(UVec3::new(1, 2, 3)), Transform::default()))
//!     .id();
//! app.world_mut().spawn((Mesh3d(cube), FfdTarget(lattice)));
//! app.update();
//!
//! // (1+1)(2+1)(3+1) control points, each an entity with a world-space Transform.
//! let mut points = app.world_mut().query::<(&FfdControlPoint, &mut Transform)>();
//! assert_eq!(points.iter(app.world()).count(), 24);
//! for (point, mut transform) in points.iter_mut(app.world_mut()) {
//!     if point.index == UVec3::new(1, 2, 3) {
//!         transform.translation += Vec3::Y; // pull one corner up
//!     }
//! }
//! app.update(); // the cube's own copy of its mesh is now deformed
//! ```
//!
//! The plugin needs `Assets<Mesh>` (from `DefaultPlugins` or `MeshPlugin`) and transform
//! propagation; it logs an error if the mesh assets are missing. It does not touch the
//! renderer and builds without a window.
#![warn(missing_docs)]

mod control_point;
#[cfg(feature = "draw")]
mod draw;
mod lattice;
mod state;
mod systems;
mod target;

pub use control_point::{FfdControlPoint, FfdControlPoints, FfdWeight};
#[cfg(feature = "draw")]
pub use draw::FfdDrawSettings;
pub use ffd_core;
pub use lattice::{FfdBasis, FfdFrame, FfdLattice, FfdOutside};
pub use state::{FfdLatticeState, FfdMeshState, FfdStats};
pub use target::{FfdTarget, FfdTargets};

use bevy::asset::AssetEventSystems;
use bevy::diagnostic::{Diagnostic, DiagnosticPath, RegisterDiagnostic};
use bevy::prelude::*;
use bevy::transform::TransformSystems;

/// The usual imports.
pub mod prelude {
    pub use crate::{
        FfdBasis, FfdControlPoint, FfdControlPoints, FfdFrame, FfdLattice, FfdLatticeState,
        FfdOutside, FfdPlugin, FfdReset, FfdSystems, FfdTarget, FfdWeight,
    };
}

/// Trigger on a lattice entity to put every control point back at its rest position;
/// its meshes return to their original shape.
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
/// propagation and before `AssetEventSystems`, so that a control point moved in `Update`
/// (or earlier) reshapes the mesh, its `Aabb` (`VisibilitySystems::CalculateBounds`) and
/// what is rendered in the same frame.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FfdSystems {
    /// Finds bound meshes and gives each its own copy of its mesh asset.
    Track,
    /// Reads control-point transforms into the lattices.
    Sync,
    /// Places lattices and spawns or moves their control points (after `Sync`, so that a
    /// refit or a change of divisions carries this frame's moves along).
    Layout,
    /// Rewrites the deformed meshes.
    Deform,
}

/// Adds free-form deformation. Needs `Assets<Mesh>` (`DefaultPlugins` or `MeshPlugin`).
#[derive(Default)]
pub struct FfdPlugin {
    /// How lattices are drawn (feature `draw`, needs Bevy's gizmo plugin).
    #[cfg(feature = "draw")]
    pub draw: FfdDrawSettings,
}

impl FfdPlugin {
    /// Milliseconds spent in the deformation system, in frames that deformed something.
    pub const DEFORM_TIME: DiagnosticPath = DiagnosticPath::const_new("ffd/deform_time");
}

impl Plugin for FfdPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<state::Warnings>()
            .init_resource::<FfdStats>()
            .register_type::<FfdLattice>()
            .register_type::<FfdBasis>()
            .register_type::<FfdFrame>()
            .register_type::<FfdOutside>()
            .register_type::<FfdControlPoint>()
            .register_type::<FfdControlPoints>()
            .register_type::<FfdWeight>()
            .register_type::<FfdTarget>()
            .register_type::<FfdTargets>()
            .register_type::<FfdStats>()
            .register_diagnostic(Diagnostic::new(Self::DEFORM_TIME).with_suffix("ms"))
            .add_message::<AssetEvent<Mesh>>()
            .configure_sets(
                PostUpdate,
                (
                    FfdSystems::Track,
                    FfdSystems::Sync,
                    FfdSystems::Layout,
                    FfdSystems::Deform,
                )
                    .chain()
                    .after(TransformSystems::Propagate)
                    .before(AssetEventSystems),
            )
            .add_systems(
                PostUpdate,
                (
                    systems::track_targets.in_set(FfdSystems::Track),
                    systems::layout_lattices.in_set(FfdSystems::Layout),
                    systems::sync_control_points.in_set(FfdSystems::Sync),
                    systems::deform_meshes.in_set(FfdSystems::Deform),
                ),
            )
            .add_observer(systems::restore_on_unbind)
            .add_observer(systems::reset_lattice);
        #[cfg(feature = "draw")]
        app.insert_resource(self.draw.clone())
            .register_type::<FfdDrawSettings>();
    }

    fn finish(&self, app: &mut App) {
        if !app.world().contains_resource::<Assets<Mesh>>() {
            error!("bevy_ffd: FfdPlugin needs Assets<Mesh>: add DefaultPlugins or MeshPlugin");
        }
        // Drawing needs Bevy's gizmo plugin; headless apps without it simply do not draw.
        #[cfg(feature = "draw")]
        if app
            .world()
            .contains_resource::<bevy::gizmos::config::GizmoConfigStore>()
        {
            app.add_systems(PostUpdate, draw::draw_lattices.after(FfdSystems::Layout));
        }
    }
}
