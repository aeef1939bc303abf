//! Volume: keeping it ([`FfdKeepVolume`]) and showing how it changes ([`FfdVolumeRatio`]).
//!
//! The keep-volume step runs in `FfdSystems::Sync`, after the control points are read.
//! Reads: the `Hold` that `Sync` (the points the user moved) or a surface drag (its
//! handles and pins) left on the lattice, [`FfdPinned`](crate::FfdPinned) points, the
//! rest data of the lattice's bound meshes. Writes: the corrected control points, into
//! `LatticeShape::control`, a new version, and the control points' `Transform`s (which
//! `Sync` then finds equal to the lattice and ignores).
//!
//! Each closed mesh keeps the volume it shows, not the control lattice's: a mesh under a
//! mask, at a layer's strength, or in a stack shows c + w·F(y) of this lattice (w its
//! share, c what the rest of its deformation adds), whose volume is still linear in each
//! axis' control coordinates, so the solve stays exact
//! (`ffd_core::Lattice::preserve_shown_volume`). A sequential layer with layers after
//! it is refused on the mesh ([`Problem::VolumeNotLastLayer`]): they bend its output.

use bevy::math::Affine3A;
use bevy::mesh::Indices;
use bevy::platform::collections::HashMap;
use bevy::prelude::*;

use crate::FfdLattice;
use crate::control_point::{PointQuery, current_control, write_points};
use crate::options::{FfdKeepVolume, FfdVolumeRatio};
use crate::problem::{FfdProblems, Problem, ProblemKind};
use crate::protocol::{FfdLatticeState, FfdMeshState, LatticeShape, ShapeChange};
use crate::schedule::{FfdSteps, FfdSystems};
use crate::stack::StackState;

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

/// A bound mesh's closed surface and rest volume (mesh space), for the volume step: kept
/// while the mesh shows the same copy.
#[derive(Component)]
pub(crate) struct VolumeRest {
    copy: AssetId<Mesh>,
    triangles: Vec<u32>,
    volume: f32,
}

/// How one mesh shows the lattice being corrected, in the lattice's space: what
/// `Lattice::preserve_shown_volume` solves with.
struct Shows {
    points: Vec<Vec3>,
    weights: Option<Vec<f32>>,
    offsets: Option<Vec<Vec3>>,
    /// The rest volume, in the lattice's space.
    target: f32,
}

impl Shows {
    /// From a view in mesh space (`to_lattice` maps it): y_L = A(y), c_L = (1 − w)·y_L +
    /// M·others (the other layers' displacements turn with the linear part M alone), and
    /// the rest volume times det M.
    fn new(
        to_lattice: Affine3A,
        points: &[Vec3],
        weights: Option<Vec<f32>>,
        others: Option<&[Vec3]>,
        rest_volume: f32,
    ) -> Self {
        let points: Vec<Vec3> = points
            .iter()
            .map(|p| to_lattice.transform_point3(*p))
            .collect();
        let offsets = (weights.is_some() || others.is_some()).then(|| {
            points
                .iter()
                .enumerate()
                .map(|(v, y)| {
                    let w = weights.as_ref().map_or(1.0, |w| w[v]);
                    let other = others.map_or(Vec3::ZERO, |o| to_lattice.transform_vector3(o[v]));
                    *y * (1.0 - w) + other
                })
                .collect()
        });
        Self {
            points,
            weights,
            offsets,
            target: rest_volume * to_lattice.matrix3.determinant(),
        }
    }
}

/// Corrects the lattices whose change asked for it, so that each closed mesh shows its
/// rest volume: through its mask, its layer's strength and the other layers of its stack.
fn keep_volume(
    mut commands: Commands,
    mut lattices: Query<
        (Entity, &FfdLattice, &mut FfdLatticeState, Option<&Children>),
        With<FfdKeepVolume>,
    >,
    mut points: PointQuery,
    bound: Query<(
        Entity,
        &FfdMeshState,
        Option<&VolumeRest>,
        Option<&StackState>,
    )>,
    kept: Query<(), With<FfdKeepVolume>>,
    mut unkept: RemovedComponents<FfdKeepVolume>,
    meshes: Option<Res<Assets<Mesh>>>,
    mut problems: ResMut<FfdProblems>,
    clock: Res<crate::clock::Clock>,
) {
    let _timed = clock.start();
    // A lattice no longer kept: the meshes it was an inner layer of may be fine now
    // (decided as below, from the mesh's stack; otherwise only a kept lattice's next
    // step would clear it).
    for gone in unkept.read() {
        for (mesh_entity, _, _, stack) in &bound {
            if let Some(stack) = stack
                && stack.lattices().any(|l| l == gone)
                && !stack.inner_lattices().any(|l| kept.contains(l))
            {
                problems.clear(mesh_entity, ProblemKind::VolumeNotLastLayer);
            }
        }
    }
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
        // The meshes that show this lattice, as each shows it.
        let mut shown = Vec::new();
        for (mesh_entity, mesh_state, cached, stack) in &bound {
            let rest = &mesh_state.rest.positions;
            let own = mesh_state.mask.as_ref();
            let (placement, points, weights, others) = match stack {
                None if mesh_state.lattice == entity => {
                    let Some(p) = mesh_state.placement.as_ref() else {
                        continue; // bound in Deform, later this frame
                    };
                    (p, &rest[..], own.map(|m| m.weights.clone()), None)
                }
                None => continue,
                Some(stack) => {
                    let view = stack.view_of(entity, rest, own);
                    if view.is_none() {
                        continue;
                    }
                    // The mesh's own condition, whichever of its lattices steps now: an
                    // inner sequential layer keeps volume.
                    if stack.inner_lattices().any(|l| kept.contains(l)) {
                        problems.raise(mesh_entity, Problem::VolumeNotLastLayer);
                    } else {
                        problems.clear(mesh_entity, ProblemKind::VolumeNotLastLayer);
                    }
                    match view {
                        Some(Ok(v)) => (v.placement, v.points, v.weights, v.others),
                        _ => continue,
                    }
                }
            };
            if !placement.is_for(&layout) {
                continue; // placed anew in Deform, later this frame
            }
            let fresh = match cached {
                Some(c) if c.copy == mesh_state.deformed().id() => None,
                _ => match volume_rest(mesh_state, &meshes) {
                    Ok(rest) => {
                        problems.clear(mesh_entity, ProblemKind::OpenMesh);
                        Some(rest)
                    }
                    Err(problem) => {
                        problems.raise(mesh_entity, problem);
                        continue;
                    }
                },
            };
            let volume = fresh.as_ref().or(cached).expect("one of them").volume;
            let view = Shows::new(
                placement.mesh_to_lattice(),
                points,
                weights,
                others.as_deref(),
                volume,
            );
            shown.push((mesh_entity, fresh, view));
        }
        let rounds = if shown.len() > 1 { 4 } else { 1 };
        let mut result = Ok(());
        'rounds: for _ in 0..rounds {
            for (mesh_entity, fresh, view) in &shown {
                let Some(rest) = fresh
                    .as_ref()
                    .or_else(|| bound.get(*mesh_entity).ok().and_then(|(_, _, c, _)| c))
                else {
                    continue;
                };
                let target = ffd_core::Shown {
                    points: &view.points,
                    weights: view.weights.as_deref(),
                    offsets: view.offsets.as_deref(),
                };
                result = lattice.preserve_shown_volume(
                    &target,
                    &rest.triangles,
                    view.target,
                    &pinned,
                    &hold.held,
                );
                if result.is_err() {
                    break 'rounds;
                }
            }
        }
        for (mesh_entity, fresh, _) in shown {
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

/// A mesh's triangles (from its copy) and rest volume (mesh space); an error when the
/// mesh is not closed.
fn volume_rest(state: &FfdMeshState, meshes: &Assets<Mesh>) -> Result<VolumeRest, Problem> {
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
    let volume = ffd_core::mesh_volume(&state.rest.positions, &triangles);
    Ok(VolumeRest {
        copy: state.deformed().id(),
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
