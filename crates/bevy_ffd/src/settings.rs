//! The deformation's settings and what it reports: [`FfdSettings`], [`FfdStats`] and the
//! [`DEFORM_TIME`] diagnostic. Read by every system that deforms, written by the game
//! (settings) or by `deform/` (stats).

use std::time::Duration;

use bevy::diagnostic::DiagnosticPath;
use bevy::prelude::*;

/// The deformation system's wall time per frame, in milliseconds (a diagnostic; also
/// [`FfdPlugin::DEFORM_TIME`](crate::FfdPlugin::DEFORM_TIME)).
pub const DEFORM_TIME: DiagnosticPath = DiagnosticPath::const_new("ffd/deform_time");

/// Settings of the deformation, changeable at run time.
#[derive(Resource, Reflect, Clone, Debug, PartialEq)]
#[reflect(Resource, Default, Debug, Clone)]
pub struct FfdSettings {
    /// Per frame, the time full updates (positions, normals, tangents) may take while a
    /// single control point is dragged. Meshes beyond it update their positions
    /// incrementally during the drag (normals and tangents lag until it stops). The
    /// default, 4 ms, covers meshes of about 300k vertices (Bernstein 4×4×4, two
    /// cores: 1.1 ms for 100k vertices with normals).
    pub exact_budget: Duration,
}

impl Default for FfdSettings {
    fn default() -> Self {
        Self {
            exact_budget: Duration::from_millis(4),
        }
    }
}

/// Per-frame numbers from the deformation system, also published as diagnostics
/// ([`FfdPlugin::DEFORM_TIME`](crate::FfdPlugin::DEFORM_TIME)). Written only in frames
/// that deform something or change the number of bound meshes.
#[derive(Resource, Reflect, Default, Debug, Clone, PartialEq)]
#[reflect(Resource, Default, Debug)]
pub struct FfdStats {
    /// Wall time of the deformation system in the last frame that deformed anything.
    pub deform_time: Duration,
    /// Meshes rewritten in that frame.
    pub meshes_deformed: usize,
    /// Of those, meshes updated incrementally (positions only).
    pub meshes_incremental: usize,
    /// Vertices rewritten in that frame.
    pub vertices_deformed: usize,
    /// Meshes currently bound, over all lattices.
    pub meshes_bound: usize,
}
