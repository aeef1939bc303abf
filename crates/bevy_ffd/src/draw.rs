//! Drawing lattice edges with gizmos (cargo feature `draw`).

use bevy::prelude::*;

use crate::{FfdLattice, state::FfdLatticeState};

/// How lattices are drawn.
#[derive(Resource, Reflect, Clone, Debug)]
#[reflect(Resource, Default, Debug)]
pub struct FfdDrawSettings {
    /// Colour of the edges between neighbouring control points.
    pub edge_color: Color,
}

impl Default for FfdDrawSettings {
    fn default() -> Self {
        Self {
            edge_color: Color::WHITE,
        }
    }
}

/// Lines between neighbouring control points, where they are now.
pub(crate) fn draw_lattices(
    lattices: Query<(&FfdLattice, &FfdLatticeState)>,
    settings: Res<FfdDrawSettings>,
    mut gizmos: Gizmos,
) {
    for (lattice, state) in &lattices {
        let Some(raw) = state.control_lattice().filter(|_| lattice.draw) else {
            continue;
        };
        let d = raw.point_dims();
        let p = raw.points();
        let at = |i: u32, j: u32, k: u32| p[((i * d.y + j) * d.z + k) as usize];
        for i in 0..d.x {
            for j in 0..d.y {
                for k in 0..d.z {
                    let here = at(i, j, k);
                    if i + 1 < d.x {
                        gizmos.line(here, at(i + 1, j, k), settings.edge_color);
                    }
                    if j + 1 < d.y {
                        gizmos.line(here, at(i, j + 1, k), settings.edge_color);
                    }
                    if k + 1 < d.z {
                        gizmos.line(here, at(i, j, k + 1), settings.edge_color);
                    }
                }
            }
        }
    }
}
