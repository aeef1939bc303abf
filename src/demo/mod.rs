//! The ball demo's logic, free of rendering so that headless tests can drive it, one
//! concern a module: selecting control points by picking events (`selection`), the
//! shortcuts (`keys`), undo/redo (`history`), animated presets (`player`, `presets`), and
//! OBJ loading and export (`files`, `obj`). `examples/ball/main.rs` adds the window, the gizmo and the panel.

pub mod cli;
pub mod files;
mod history;
mod keys;
pub mod layers;
pub mod obj;
mod obj_topology;
mod player;
pub mod presets;
pub mod proxy;
mod selection;
pub mod startup;
pub mod surface;
pub mod view;
pub mod volume;

use bevy::picking::mesh_picking::ray_cast::SimplifiedMesh;
use bevy::prelude::*;
use bevy_ffd::FfdSystems;

pub use history::History;
pub use keys::DemoCommand;
pub use player::PresetPlayer;
pub use selection::{Selected, select_on_click};

/// The demo's lattice.
#[derive(Component)]
pub struct DemoLattice;

/// The mesh being deformed.
#[derive(Component)]
pub struct DemoModel;

/// The mesh that holds the model's deformed shape on the CPU: the plugin's copy, or, for
/// a GPU-deformed model, the image ray casts read (kept current by `FfdCpuImage`).
pub fn shown_mesh<'a>(mesh3d: &'a Mesh3d, image: Option<&'a SimplifiedMesh>) -> &'a Handle<Mesh> {
    image.map_or(&mesh3d.0, |i| &i.0)
}

/// What the interface tells the logic, and what the logic tells the interface.
#[derive(Resource, Default)]
pub struct DemoState {
    /// The pointer is over the panel: clicks there do not pick.
    pub pointer_over_ui: bool,
    /// A gizmo drag is under way: undo steps are recorded when it ends.
    pub dragging: bool,
    /// The panel has keyboard focus: keys do not reach the shortcuts.
    pub keyboard_over_ui: bool,
    /// The last message for the panel (export path, load error, …).
    pub message: Option<String>,
}

/// The demo's logic. Needs [`FfdPlugin`](bevy_ffd::FfdPlugin) and bevy's picking events.
pub struct DemoPlugin;

impl Plugin for DemoPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<DemoState>()
            .init_resource::<History>()
            .init_resource::<view::FrameRequest>()
            .insert_resource(PresetPlayer::with_duration(1.2))
            .add_message::<DemoCommand>()
            .add_message::<files::FileCommand>()
            .add_message::<layers::AddTopLayer>()
            .init_resource::<layers::MaskView>()
            .init_resource::<surface::SurfacePointer>()
            .init_resource::<surface::SurfaceDrag>()
            .init_resource::<volume::VolumeReadout>()
            .add_observer(select_on_click)
            .add_systems(
                PostUpdate,
                (
                    volume::color_by_volume,
                    volume::measure_volume,
                    layers::color_by_mask,
                )
                    .after(FfdSystems::Deform)
                    .before(bevy::asset::AssetEventSystems),
            )
            .add_systems(
                Update,
                (
                    proxy::sync_proxies,
                    surface::surface_drag,
                    keys::keyboard,
                    history::run_commands,
                    player::play_presets,
                    history::record_history,
                    files::run_file_commands,
                    layers::add_top_layer,
                    layers::shape_top_layer,
                )
                    .chain(),
            );
    }
}
