//! The plugins: [`FfdCorePlugin`] (bind, read control points, lay out, deform), one
//! plugin per optional feature, the [`FfdPlugins`] group of them all, and [`FfdPlugin`],
//! today's one-plugin form of the group without the gizmo and GPU plugins.

use bevy::app::{PluginGroup, PluginGroupBuilder};
use bevy::diagnostic::{Diagnostic, DiagnosticPath, RegisterDiagnostic};
use bevy::prelude::*;

use crate::schedule::{FfdSteps, FfdSystems};
use crate::{
    FfdBasis, FfdControlPoint, FfdCpuTime, FfdDeformOn, FfdFrame, FfdLattice, FfdOutside,
    FfdSettings, FfdStats, FfdTarget, FfdTargets, FfdWeight, clock, deform, layout, problem, sync,
    track,
};

/// Every plugin of the crate, to add instead of [`FfdPlugin`] when a game wants to
/// leave some out:
///
/// ```
/// use bevy::prelude::*;
/// use bevy_ffd::{FfdPlugins, FfdSpringPlugin};
///
/// let mut app = App::new();
/// app.add_plugins((
///     // DefaultPlugins in a game.
///     MinimalPlugins,
///     AssetPlugin::default(),
///     bevy::mesh::MeshPlugin,
///     TransformPlugin,
///     FfdPlugins.build().disable::<FfdSpringPlugin>(),
/// ));
/// app.update();
/// ```
///
/// [`FfdCorePlugin`], [`FfdSpringPlugin`](crate::FfdSpringPlugin),
/// [`FfdVolumePlugin`](crate::FfdVolumePlugin), [`FfdPosePlugin`](crate::FfdPosePlugin),
/// [`FfdSurfaceDragPlugin`](crate::FfdSurfaceDragPlugin),
/// [`FfdBlenderPlugin`](crate::FfdBlenderPlugin),
/// [`FfdSkinningPlugin`](crate::FfdSkinningPlugin), and with their features
/// `FfdGizmoPlugin` (`draw`) and `FfdGpuPlugin` (`gpu`).
pub struct FfdPlugins;

impl PluginGroup for FfdPlugins {
    fn build(self) -> PluginGroupBuilder {
        let group = PluginGroupBuilder::start::<Self>()
            .add(FfdCorePlugin::default())
            .add(crate::FfdSpringPlugin)
            .add(crate::FfdSoftPlugin)
            .add(crate::FfdVolumePlugin)
            .add(crate::FfdPosePlugin)
            .add(crate::FfdSurfaceDragPlugin)
            .add(crate::FfdBlenderPlugin)
            .add(crate::FfdSkinningPlugin);
        #[cfg(feature = "draw")]
        let group = group.add(crate::FfdGizmoPlugin);
        #[cfg(feature = "gpu")]
        let group = group.add(crate::FfdGpuPlugin);
        group
    }
}

/// Free-form deformation in one plugin: [`FfdCorePlugin`] with springs, volume, poses,
/// surface drags, Blender scenes, skinned meshes and sockets (what [`FfdPlugins`] holds, less the gizmo and GPU plugins, which
/// are added beside it). Needs `Assets<Mesh>` (`DefaultPlugins` or `MeshPlugin`).
#[derive(Default)]
pub struct FfdPlugin {
    /// The initial [`FfdSettings`] resource.
    pub settings: FfdSettings,
}

impl FfdPlugin {
    /// Milliseconds spent in the deformation system, in frames that deformed something.
    pub const DEFORM_TIME: DiagnosticPath = crate::settings::DEFORM_TIME;
}

impl Plugin for FfdPlugin {
    fn build(&self, app: &mut App) {
        // The one plugin list is `FfdPlugins`'s: this is it with these settings, less the
        // gizmo and GPU plugins.
        let group = FfdPlugins.build().set(FfdCorePlugin {
            settings: self.settings.clone(),
        });
        #[cfg(feature = "draw")]
        let group = group.disable::<crate::FfdGizmoPlugin>();
        #[cfg(feature = "gpu")]
        let group = group.disable::<crate::FfdGpuPlugin>();
        app.add_plugins(group);
    }
}

/// Lattices, control points, bound meshes and their deformation: the sets
/// [`FfdSystems::Track`], `Sync`, `Layout` and `Deform`, and [`FfdReset`](crate::FfdReset).
/// Every other plugin of the crate needs it.
#[derive(Default)]
pub struct FfdCorePlugin {
    /// The initial [`FfdSettings`] resource.
    pub settings: FfdSettings,
}

impl Plugin for FfdCorePlugin {
    fn build(&self, app: &mut App) {
        FfdSystems::configure(app);
        app.init_resource::<problem::FfdProblems>()
            .init_resource::<track::Pending>()
            .init_resource::<track::Reparented>()
            .init_resource::<track::NewLattices>()
            .init_resource::<sync::PointsAdded>()
            .init_resource::<sync::WeightsSet>()
            .init_resource::<FfdStats>()
            .init_resource::<FfdCpuTime>()
            .init_resource::<clock::Clock>()
            .insert_resource(self.settings.clone())
            .register_type::<FfdLattice>()
            .register_required_components::<FfdLattice, crate::FfdLatticeState>()
            .register_type::<FfdBasis>()
            .register_type::<FfdFrame>()
            .register_type::<FfdOutside>()
            .register_type::<FfdControlPoint>()
            .register_type::<FfdWeight>()
            .register_type::<FfdTarget>()
            .register_type::<crate::FfdLayer>()
            .register_type::<crate::FfdLayerOf>()
            .register_type::<crate::FfdStack>()
            .register_type::<crate::FfdCompose>()
            .register_type::<crate::FfdMask>()
            .register_type::<crate::FfdMaskSource>()
            .register_type::<crate::FfdColorChannel>()
            .register_type::<FfdTargets>()
            .register_type::<FfdDeformOn>()
            .register_type::<FfdStats>()
            .register_type::<FfdCpuTime>()
            .register_type::<FfdSettings>()
            .register_diagnostic(Diagnostic::new(FfdPlugin::DEFORM_TIME).with_suffix("ms"))
            .add_message::<AssetEvent<Mesh>>()
            .add_systems(First, clock::publish)
            .add_systems(Last, problem::announce)
            .add_systems(
                PostUpdate,
                (
                    (
                        crate::layer::follow_layer_lattices,
                        track::track_targets,
                        crate::stack::sync_stacks,
                        problem::forget_despawned,
                    )
                        .chain()
                        .in_set(FfdSystems::Track),
                    sync::sync_control_points.in_set(FfdSteps::ReadPoints),
                    layout::layout_lattices.in_set(FfdSystems::Layout),
                    crate::masks::update_masks.in_set(FfdSteps::Mask),
                    deform::deform_meshes.in_set(FfdSteps::Write),
                ),
            )
            .add_observer(track::unbind_on_replace)
            .add_observer(track::unbind_on_lattice_removal)
            .add_observer(crate::layer::remove_layers_of_lattice)
            .add_observer(crate::layer::link_layer)
            .add_observer(crate::layer::unlink_layer)
            .add_observer(track::unbind_on_stack_removal)
            .add_observer(track::unbind_on_last_layer_removal)
            .add_observer(track::record_new_lattice)
            .add_observer(sync::record_point_added)
            .add_observer(sync::record_weight_set)
            .add_observer(track::record_reparenting)
            .add_observer(track::record_orphaning)
            .add_observer(sync::reset_lattice);
    }

    fn finish(&self, app: &mut App) {
        #[cfg(feature = "gpu")]
        let gpu_path = app.is_plugin_added::<crate::FfdGpuPlugin>();
        #[cfg(not(feature = "gpu"))]
        let gpu_path = false;
        if !gpu_path {
            app.add_systems(
                PostUpdate,
                crate::gpu::report_no_gpu_path.in_set(FfdSteps::Route),
            );
        }
        if !app.world().contains_resource::<Assets<Mesh>>() {
            error!("bevy_ffd: FfdPlugin needs Assets<Mesh>: add DefaultPlugins or MeshPlugin");
        }
    }
}
