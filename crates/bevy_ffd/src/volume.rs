//! Volume: keeping it ([`FfdKeepVolume`]) and showing how it changes ([`FfdVolumeRatio`]).
//!
//! The keep-volume step runs in `FfdSystems::Sync`, after the control points are read.
//! Reads: the `Hold` that `Sync` (the points the user moved) or a surface drag (its
//! handles and pins) left on the lattice, [`FfdPinned`](crate::FfdPinned) points, the
//! rest data of the lattice's bound meshes. Writes: the corrected control points, into
//! `LatticeShape::control`, a new version, and the control points' `Transform`s (which
//! `Sync` then finds equal to the lattice and ignores).

use std::sync::Arc;

use bevy::math::Affine3A;
use bevy::mesh::Indices;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;

use ffd_core::Layout;

use crate::FfdLattice;
use crate::control_point::{PointQuery, current_control, write_points};
use crate::options::{FfdKeepVolume, FfdVolumeRatio};
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, FfdMeshState, LatticeShape, ShapeChange};
use crate::schedule::{FfdSteps, FfdSystems};

/// Volume keeping ([`FfdKeepVolume`], in [`FfdSystems::Sync`] right after the control
/// points are read) and the det(J) attribute's types ([`FfdVolumeRatio`]). Needs
/// [`FfdCorePlugin`](crate::FfdCorePlugin).
pub struct FfdVolumePlugin;

impl Plugin for FfdVolumePlugin {
    fn build(&self, app: &mut App) {
        FfdSystems::configure(app);
        app.register_type::<FfdKeepVolume>()
            .register_type::<FfdVolumeRatio>()
            .register_type::<crate::FfdPinned>()
            .add_systems(PostUpdate, keep_volume.in_set(FfdSteps::KeepVolume));
    }
}

/// A bound mesh's rest data in lattice space, for the volume step.
#[derive(Component)]
pub(crate) struct VolumeRest {
    layout: Arc<Layout>,
    mesh_to_lattice: Affine3A,
    positions: Vec<Vec3>,
    triangles: Vec<u32>,
    volume: f32,
}

/// Corrects the lattices whose change asked for it.
fn keep_volume(
    mut commands: Commands,
    mut lattices: Query<
        (Entity, &FfdLattice, &mut FfdLatticeState, Option<&Children>),
        With<FfdKeepVolume>,
    >,
    mut points: PointQuery,
    bound: Query<(Entity, &FfdMeshState, Option<&VolumeRest>)>,
    meshes: Option<Res<Assets<Mesh>>>,
    mut problems: ResMut<FfdProblems>,
    mut clock: ResMut<crate::clock::Clock>,
) {
    let _timed = clock.start();
    let Some(meshes) = meshes else {
        return;
    };
    for (entity, settings, mut state, children) in &mut lattices {
        // Read before taking: taking through `Mut` marks the state changed, and Layout
        // looks at changed lattices.
        if state.hold.is_none() {
            continue;
        }
        let Some(hold) = state.hold.take() else {
            continue;
        };
        let Some((mut lattice, mut pinned)) = current_control(&state, children, &points) else {
            continue;
        };
        pinned.extend_from_slice(&hold.pinned);
        let layout = state
            .shape
            .as_ref()
            .expect("laid out")
            .control
            .layout()
            .clone();
        // The lattice's closed meshes, in lattice space.
        let mut rests = Vec::new();
        for (mesh_entity, mesh_state, cached) in &bound {
            if mesh_state.lattice != entity {
                continue;
            }
            let Some(b) = mesh_state.placement.as_ref().filter(|p| p.is_for(&layout)) else {
                continue; // bound in Deform, later this frame
            };
            match cached {
                Some(c)
                    if Arc::ptr_eq(&c.layout, &layout)
                        && c.mesh_to_lattice == b.mesh_to_lattice() =>
                {
                    rests.push((mesh_entity, None));
                }
                _ => match volume_rest(mesh_state, b.mesh_to_lattice(), &layout, &meshes) {
                    Ok(rest) => {
                        problems.clear(mesh_entity, ProblemKind::OpenMesh);
                        rests.push((mesh_entity, Some(rest)));
                    }
                    Err(problem) => problems.raise(mesh_entity, problem),
                },
            }
        }
        let rounds = if rests.len() > 1 { 4 } else { 1 };
        let mut result = Ok(());
        'rounds: for _ in 0..rounds {
            for (mesh_entity, fresh) in &rests {
                let Some(rest) = fresh
                    .as_ref()
                    .or_else(|| bound.get(*mesh_entity).ok().and_then(|(_, _, c)| c))
                else {
                    continue;
                };
                result = lattice.preserve_volume_holding(
                    &rest.positions,
                    &rest.triangles,
                    rest.volume,
                    &pinned,
                    &hold.held,
                );
                if result.is_err() {
                    break 'rounds;
                }
            }
        }
        for (mesh_entity, fresh) in rests {
            if let Some(rest) = fresh {
                commands.entity(mesh_entity).try_insert(rest);
            }
        }
        if let Err(e) = result {
            problems.raise(entity, Problem::VolumeUnreachable(e));
            continue;
        }
        problems.clear(entity, ProblemKind::VolumeUnreachable);
        let shape = state.shape.as_mut().expect("laid out");
        if lattice.points() == shape.control.points() {
            continue;
        }
        write_points(&lattice, children, &mut points);
        if let Some(s) = settings.clamped_strength() {
            let eff = LatticeShape::effective(&lattice, lattice.points(), s);
            shape.publish(eff, ShapeChange::Other);
        }
        shape.control = lattice;
    }
}

/// A mesh's rest positions and triangles in lattice space, with their volume; an error
/// when the mesh is not closed.
fn volume_rest(
    state: &FfdMeshState,
    mesh_to_lattice: Affine3A,
    layout: &Arc<Layout>,
    meshes: &Assets<Mesh>,
) -> Result<VolumeRest, Problem> {
    let mesh = meshes.get(state.deformed()).ok_or(Problem::CopyLost)?;
    let n = state.rest.positions.len() as u32;
    let triangles: Vec<u32> = match mesh
        .try_indices_option()
        .map_err(|_| Problem::CopyUnwritable)?
    {
        Some(Indices::U16(v)) => v.iter().map(|&i| i as u32).collect(),
        Some(Indices::U32(v)) => v.clone(),
        None => (0..n).collect(),
    };
    if !is_closed(&state.rest.positions, &triangles) {
        return Err(Problem::OpenMesh);
    }
    let positions: Vec<Vec3> = state
        .rest
        .positions
        .iter()
        .map(|p| mesh_to_lattice.transform_point3(*p))
        .collect();
    let volume = ffd_core::mesh_volume(&positions, &triangles);
    Ok(VolumeRest {
        layout: layout.clone(),
        mesh_to_lattice,
        positions,
        triangles,
        volume,
    })
}

/// True when the triangles form a closed, consistently oriented surface, with vertices
/// closer than 1e-5 of the mesh's size counted as one (meshes split vertices along UV
/// seams and hard edges, and a seam's two copies may differ by rounding): every edge a→b
/// has exactly one b→a.
pub(crate) fn is_closed(positions: &[Vec3], triangles: &[u32]) -> bool {
    if triangles.is_empty() || !triangles.len().is_multiple_of(3) {
        return false;
    }
    let id = weld(positions);
    // +1 for a→b, −1 for b→a, keyed by the unordered pair.
    let mut edges: HashMap<(u32, u32), i32> = HashMap::default();
    for t in triangles.chunks_exact(3) {
        let Some(v) = t
            .iter()
            .map(|&i| id.get(i as usize).copied())
            .collect::<Option<Vec<u32>>>()
        else {
            return false;
        };
        for (a, b) in [(v[0], v[1]), (v[1], v[2]), (v[2], v[0])] {
            if a == b {
                continue; // a degenerate triangle's collapsed edge
            }
            let key = (a.min(b), a.max(b));
            *edges.entry(key).or_default() += if a < b { 1 } else { -1 };
        }
    }
    edges.values().all(|&c| c == 0)
}

/// For each vertex, the index of the first vertex within 1e-5 × the bounding box's
/// diagonal of it (itself if none): a grid of that cell size, searched 3×3×3 around.
fn weld(positions: &[Vec3]) -> Vec<u32> {
    let (lo, hi) = positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let eps = (1e-5 * (hi - lo).length()).max(f32::MIN_POSITIVE);
    let cell = |p: Vec3| ((p - lo) / eps).floor().as_ivec3();
    let mut grid: HashMap<IVec3, Vec<u32>> = HashMap::default();
    let mut id = Vec::with_capacity(positions.len());
    for (i, p) in positions.iter().enumerate() {
        let c = cell(*p);
        let mut found = None;
        'search: for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = grid.get(&(c + IVec3::new(dx, dy, dz))) else {
                        continue;
                    };
                    if let Some(&j) = list
                        .iter()
                        .find(|&&j| positions[j as usize].distance(*p) <= eps)
                    {
                        found = Some(j);
                        break 'search;
                    }
                }
            }
        }
        match found {
            Some(j) => id.push(j),
            None => {
                grid.entry(c).or_default().push(i as u32);
                id.push(i as u32);
            }
        }
    }
    id
}
