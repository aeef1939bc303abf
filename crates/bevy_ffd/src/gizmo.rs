//! Drawing lattices with Bevy's gizmos (cargo feature `draw`): a separate plugin, a
//! gizmo config group, and a per-lattice opt-in component, so drawing never touches the
//! deformation it shows.

use bevy::prelude::*;

use crate::FfdSystems;
use crate::protocol::FfdLatticeState;

/// Draws the edges of every lattice with [`ShowFfdLattice`], where its points act now
/// (springs and strength included). Needs Bevy's gizmo plugin (in `DefaultPlugins`).
pub struct FfdGizmoPlugin;

/// The lattice gizmos' config group: turn them all off with
/// `GizmoConfigStore::config_mut::<FfdGizmos>().0.enabled = false`, or set line width and
/// depth bias there.
#[derive(Default, Reflect, GizmoConfigGroup, Clone, Debug)]
#[reflect(Default, Debug)]
pub struct FfdGizmos {
    /// Colour of the edges between neighbouring control points.
    pub edge_color: Color,
}

/// Put on a lattice entity to draw it.
#[derive(Component, Reflect, Clone, Copy, Debug, Default, PartialEq)]
#[reflect(Component, Default, Debug, Clone)]
pub struct ShowFfdLattice {
    /// Overrides [`FfdGizmos::edge_color`] for this lattice.
    pub color: Option<Color>,
}

/// The set the lattice gizmos are drawn in: `PostUpdate`, after [`FfdSystems::Deform`].
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FfdGizmoSystems;

impl Plugin for FfdGizmoPlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<ShowFfdLattice>()
            .configure_sets(PostUpdate, FfdGizmoSystems.after(FfdSystems::Deform));
    }

    /// Gizmos need Bevy's `GizmoPlugin` (in `DefaultPlugins`, which may be added after
    /// this plugin); a headless app without it gets a warning, not a panic.
    fn finish(&self, app: &mut App) {
        if !app
            .world()
            .contains_resource::<Assets<bevy::gizmos::GizmoAsset>>()
        {
            warn!(
                "bevy_ffd: FfdGizmoPlugin needs Bevy's GizmoPlugin (DefaultPlugins); \
                 lattices are not drawn"
            );
            return;
        }
        app.insert_gizmo_config(
            FfdGizmos {
                edge_color: Color::WHITE,
            },
            GizmoConfig::default(),
        )
        .add_systems(PostUpdate, draw_lattices.in_set(FfdGizmoSystems));
    }
}

/// Lines between neighbouring control points, in world space.
fn draw_lattices(
    lattices: Query<(&FfdLatticeState, &GlobalTransform, &ShowFfdLattice)>,
    mut gizmos: Gizmos<FfdGizmos>,
) {
    for (state, transform, show) in &lattices {
        let Some(lattice) = state.lattice() else {
            continue;
        };
        let color = show.color.unwrap_or(gizmos.config_ext.edge_color);
        let d = lattice.point_dims();
        let p: Vec<Vec3> = lattice
            .points()
            .iter()
            .map(|p| transform.transform_point(*p))
            .collect();
        let at = |i: u32, j: u32, k: u32| p[((i * d.y + j) * d.z + k) as usize];
        for i in 0..d.x {
            for j in 0..d.y {
                for k in 0..d.z {
                    let here = at(i, j, k);
                    if i + 1 < d.x {
                        gizmos.line(here, at(i + 1, j, k), color);
                    }
                    if j + 1 < d.y {
                        gizmos.line(here, at(i, j + 1, k), color);
                    }
                    if k + 1 < d.z {
                        gizmos.line(here, at(i, j, k + 1), color);
                    }
                }
            }
        }
    }
}
