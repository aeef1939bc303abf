//! The plugin's systems, in the order they run (see [`FfdSystems`](crate::FfdSystems)).

use bevy::asset::AssetEvent;
use bevy::diagnostic::Diagnostics;
use bevy::math::Affine3A;
use bevy::mesh::{Mesh3d, VertexAttributeValues};
use bevy::platform::collections::HashSet;
use bevy::prelude::*;
use ffd_core::{Binding, DeformTargets, Frame, Lattice};

use crate::state::{FfdLatticeState, FfdMeshState, FfdStats, Problem, Warnings};
use crate::{FfdControlPoint, FfdControlPoints, FfdFrame, FfdLattice, FfdTarget, FfdWeight};

/// Finds mesh entities to deform (bound entities and their descendants), gives each its
/// own copy of its mesh once the source asset is loaded, and notices source edits.
#[allow(clippy::too_many_arguments)]
pub(crate) fn track_targets(
    mut commands: Commands,
    roots: Query<(Entity, &FfdTarget)>,
    lattices: Query<(), With<FfdLattice>>,
    mut lattice_states: Query<&mut FfdLatticeState>,
    unbound: Query<&Mesh3d, Without<FfdMeshState>>,
    mut bound: Query<(Entity, &mut FfdMeshState, &Mesh3d)>,
    children: Query<&Children>,
    meshes: Option<ResMut<Assets<Mesh>>>,
    mut events: MessageReader<AssetEvent<Mesh>>,
    mut warnings: ResMut<Warnings>,
    mut missing_mesh_plugin: Local<bool>,
) {
    let Some(mut meshes) = meshes else {
        if !*missing_mesh_plugin {
            *missing_mesh_plugin = true;
            error!(
                "bevy_ffd: Assets<Mesh> is missing; FfdPlugin needs DefaultPlugins or MeshPlugin"
            );
        }
        return;
    };
    // Source assets edited since last frame (our own edits touch only the copies).
    let modified: HashSet<AssetId<Mesh>> = events
        .read()
        .filter_map(|e| match e {
            AssetEvent::Modified { id } => Some(*id),
            _ => None,
        })
        .collect();
    for (entity, mut state, mesh3d) in &mut bound {
        // Replaced handle, or edited source: take the (new) source's rest shape again.
        let replaced = mesh3d.0 != state.copy;
        if replaced || modified.contains(&state.source.id()) {
            let source = if replaced {
                mesh3d.0.clone()
            } else {
                state.source.clone()
            };
            match snapshot(&meshes, &source) {
                Some(Ok((rest, mesh))) => {
                    let copy = meshes.add(mesh);
                    commands.entity(entity).insert(Mesh3d(copy.clone()));
                    state.apply_rest(source, copy, rest);
                    if let Ok(mut ls) = lattice_states.get_mut(state.lattice) {
                        ls.targets_changed = true;
                    }
                }
                Some(Err(why)) => warnings.warn(entity, Problem::BadMesh, || why),
                None => {}
            }
        }
    }

    for (root, target) in &roots {
        let lattice = target.0;
        if !lattices.contains(lattice) {
            warnings.warn(root, Problem::NotALattice, || {
                format!("FfdTarget names {lattice}, which has no FfdLattice; mesh left as it is")
            });
            continue;
        }
        warnings.resolve(root, Problem::NotALattice);
        for entity in std::iter::once(root).chain(children.iter_descendants(root)) {
            let Ok(mesh3d) = unbound.get(entity) else {
                continue;
            };
            // None: not loaded yet, try again next frame.
            match snapshot(&meshes, &mesh3d.0) {
                Some(Ok((rest, mesh))) => {
                    warnings.resolve(entity, Problem::BadMesh);
                    let source = mesh3d.0.clone();
                    let copy = meshes.add(mesh);
                    let mut state = FfdMeshState {
                        lattice,
                        root,
                        source: source.clone(),
                        copy: copy.clone(),
                        rest_positions: Vec::new(),
                        rest_normals: None,
                        rest_tangents: None,
                        rest_bounds: (Vec3::ZERO, Vec3::ZERO),
                        binding: None,
                        bound_layout: 0,
                        bound_transform: Affine3A::IDENTITY,
                        applied_version: None,
                        needs_exact: false,
                    };
                    state.apply_rest(source, copy.clone(), rest);
                    commands.entity(entity).insert((state, Mesh3d(copy)));
                    if let Ok(mut ls) = lattice_states.get_mut(lattice) {
                        ls.targets_changed = true;
                    }
                }
                Some(Err(why)) => warnings.warn(entity, Problem::BadMesh, || why),
                None => {}
            }
        }
    }
}

/// Rest data of a mesh: positions, and normals and tangents where present.
pub(crate) struct Rest {
    positions: Vec<Vec3>,
    normals: Option<Vec<Vec3>>,
    tangents: Option<Vec<Vec4>>,
}

/// Reads the rest data of a loaded mesh, with a copy of it to deform; `None` while it is
/// not loaded, `Err` with a message when it cannot be deformed.
fn snapshot(meshes: &Assets<Mesh>, handle: &Handle<Mesh>) -> Option<Result<(Rest, Mesh), String>> {
    let mesh = meshes.get(handle)?;
    Some(read_rest(mesh).map(|rest| (rest, mesh.clone())))
}

fn read_rest(mesh: &Mesh) -> Result<Rest, String> {
    let positions = match mesh.try_attribute(Mesh::ATTRIBUTE_POSITION) {
        Ok(VertexAttributeValues::Float32x3(p)) => {
            p.iter().map(|p| Vec3::from(*p)).collect::<Vec<_>>()
        }
        Ok(other) => {
            return Err(format!(
                "mesh positions are {:?}, not Float32x3; mesh left as it is",
                other.enum_variant_name()
            ));
        }
        Err(e) => {
            return Err(format!(
                "mesh has no readable positions ({e}); mesh left as it is"
            ));
        }
    };
    if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
        return Err(format!(
            "mesh vertex {i} is NaN or infinite; mesh left as it is"
        ));
    }
    let normals = match mesh.try_attribute(Mesh::ATTRIBUTE_NORMAL) {
        Ok(VertexAttributeValues::Float32x3(n)) if n.len() == positions.len() => {
            Some(n.iter().map(|n| Vec3::from(*n)).collect())
        }
        _ => None,
    };
    let tangents = match mesh.try_attribute(Mesh::ATTRIBUTE_TANGENT) {
        Ok(VertexAttributeValues::Float32x4(t)) if t.len() == positions.len() => {
            Some(t.iter().map(|t| Vec4::from(*t)).collect())
        }
        _ => None,
    };
    Ok(Rest {
        positions,
        normals,
        tangents,
    })
}

impl FfdMeshState {
    fn apply_rest(&mut self, source: Handle<Mesh>, copy: Handle<Mesh>, rest: Rest) {
        let (lo, hi) = rest
            .positions
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(*p), hi.max(*p))
            });
        self.source = source;
        self.copy = copy;
        self.rest_positions = rest.positions;
        self.rest_normals = rest.normals;
        self.rest_tangents = rest.tangents;
        self.rest_bounds = (lo, hi);
        self.binding = None;
        self.applied_version = None;
    }
}

/// Ends a binding: the original handle goes back on the entity and its descendants.
pub(crate) fn restore_on_unbind(
    event: On<Replace, FfdTarget>,
    mut commands: Commands,
    children: Query<&Children>,
    states: Query<(&FfdMeshState, Has<Mesh3d>)>,
    mut lattice_states: Query<&mut FfdLatticeState>,
) {
    let root = event.entity;
    for entity in std::iter::once(root).chain(children.iter_descendants(root)) {
        let Ok((state, _)) = states.get(entity) else {
            continue;
        };
        if state.root != root {
            continue;
        }
        if let Ok(mut ls) = lattice_states.get_mut(state.lattice) {
            ls.targets_changed = true;
        }
        let source = state.source.clone();
        commands.queue(move |world: &mut World| {
            if let Ok(mut e) = world.get_entity_mut(entity) {
                e.remove::<FfdMeshState>();
                e.insert(Mesh3d(source));
            }
        });
    }
}

/// The frame a lattice asks for, in world space.
fn desired_frame(
    lattice_entity: Entity,
    settings: &FfdLattice,
    transform: &GlobalTransform,
    state: &FfdLatticeState,
    meshes: &Query<(&FfdMeshState, &GlobalTransform)>,
) -> Result<Frame, ffd_core::FfdError> {
    let unit_cube = || {
        let a = transform.affine();
        Frame::new(
            a.transform_point3(Vec3::splat(-0.5)),
            a.transform_vector3(Vec3::X),
            a.transform_vector3(Vec3::Y),
            a.transform_vector3(Vec3::Z),
        )
    };
    match settings.frame {
        FfdFrame::EntityTransform => unit_cube(),
        FfdFrame::Explicit { origin, s, t, u } => Frame::new(origin, s, t, u),
        FfdFrame::Fit { padding } => {
            let mut lo = Vec3::INFINITY;
            let mut hi = Vec3::NEG_INFINITY;
            for (m, gt) in meshes.iter().filter(|(m, _)| m.lattice == lattice_entity) {
                let (a, b) = m.rest_bounds;
                if m.rest_positions.is_empty() {
                    continue;
                }
                for i in 0..8 {
                    let corner = Vec3::new(
                        if i & 1 == 0 { a.x } else { b.x },
                        if i & 2 == 0 { a.y } else { b.y },
                        if i & 4 == 0 { a.z } else { b.z },
                    );
                    let w = gt.transform_point(corner);
                    lo = lo.min(w);
                    hi = hi.max(w);
                }
            }
            if lo.x > hi.x {
                // Nothing bound yet: keep the current frame, or use the entity's cube.
                return match &state.raw {
                    Some(raw) => Ok(*raw.frame()),
                    None => unit_cube(),
                };
            }
            Frame::from_aabb_padded(lo, hi, padding)
        }
    }
}

/// Places lattices: computes each frame, and spawns, moves or rebuilds control points
/// when the frame, divisions or bases change (keeping the current shape).
#[allow(clippy::type_complexity)]
pub(crate) fn layout_lattices(
    mut commands: Commands,
    mut lattices: Query<(
        Entity,
        Ref<FfdLattice>,
        &mut FfdLatticeState,
        Ref<GlobalTransform>,
        Option<&FfdControlPoints>,
    )>,
    meshes: Query<(&FfdMeshState, &GlobalTransform)>,
    mut points: Query<(&FfdControlPoint, &mut Transform, &mut FfdWeight)>,
    mut warnings: ResMut<Warnings>,
) {
    for (entity, settings, mut state, transform, cps) in &mut lattices {
        let transform_moved = transform.is_changed() && settings.frame == FfdFrame::EntityTransform;
        let first = state.raw.is_none();
        if !(first || settings.is_changed() || state.targets_changed || transform_moved) {
            continue;
        }
        let fitting = matches!(settings.frame, FfdFrame::Fit { .. });
        if state.targets_changed && !fitting && !first && !settings.is_changed() {
            // Bound meshes changed but the frame does not depend on them.
            state.targets_changed = false;
            continue;
        }
        state.targets_changed = false;
        let frame = match desired_frame(entity, &settings, &transform, &state, &meshes) {
            Ok(f) => f,
            Err(e) => {
                warnings.warn(entity, Problem::BadLattice, || {
                    format!("{e}; lattice not updated")
                });
                continue;
            }
        };
        let bases = settings.bases.map(ffd_core::AxisBasis::from);
        let outside = settings.outside.into();
        let layout_same = state.raw.as_ref().is_some_and(|raw| {
            *raw.frame() == frame && raw.divisions() == settings.divisions && raw.bases() == bases
        });
        if layout_same {
            // Only strength, outside policy or drawing changed.
            let raw = state.raw.as_mut().expect("checked above");
            raw.set_outside_policy(outside);
            let raw = raw.clone();
            state.effective = Some(apply_strength(&raw, settings.strength));
            state.applied = Some(settings.clone());
            state.version += 1;
            warnings.resolve(entity, Problem::BadLattice);
            continue;
        }
        let new = match relayout(state.raw.as_ref(), frame, settings.divisions, bases) {
            Ok(mut l) => {
                l.set_outside_policy(outside);
                l
            }
            Err(e) => {
                warnings.warn(entity, Problem::BadLattice, || {
                    format!("{e}; lattice not updated")
                });
                continue;
            }
        };
        warnings.resolve(entity, Problem::BadLattice);

        // Control points: move them if the grid is the same size, else rebuild.
        let same_grid = state
            .raw
            .as_ref()
            .is_some_and(|r| r.divisions() == new.divisions())
            && cps.is_some_and(|c| c.entities().len() == new.point_count());
        if same_grid {
            for &cp in cps.map(|c| c.entities()).unwrap_or_default() {
                if let Ok((point, mut t, mut w)) = points.get_mut(cp)
                    && let Some(i) = new.index_of(point.index)
                {
                    t.translation = new.points()[i];
                    w.0 = new.weights().map_or(1.0, |ws| ws[i]);
                }
            }
        } else {
            if let Some(cps) = cps {
                for &cp in cps.entities() {
                    commands.entity(cp).despawn();
                }
            }
            for i in 0..new.point_count() {
                commands.spawn((
                    Name::new(format!("FFD control point {}", new.ijk_of(i))),
                    FfdControlPoint {
                        lattice: entity,
                        index: new.ijk_of(i),
                    },
                    Transform::from_translation(new.points()[i]),
                    FfdWeight(new.weights().map_or(1.0, |ws| ws[i])),
                ));
            }
        }
        state.effective = Some(apply_strength(&new, settings.strength));
        state.raw = Some(new);
        state.applied = Some(settings.clone());
        state.layout_version += 1;
        state.version += 1;
    }
}

/// The lattice for a new frame, divisions and bases, carrying the old shape over: the
/// old lattice is resampled (exact for degree elevation), then moved with its frame.
fn relayout(
    old: Option<&Lattice>,
    frame: Frame,
    divisions: UVec3,
    bases: [ffd_core::AxisBasis; 3],
) -> Result<Lattice, ffd_core::FfdError> {
    let Some(old) = old else {
        return Lattice::with_bases(frame, divisions, bases);
    };
    let resampled = if old.divisions() == divisions && old.bases() == bases {
        old.clone()
    } else {
        old.resampled(divisions, bases)?
    };
    // The affine map taking the old frame onto the new one carries control points along.
    let (from, to) = (old.frame(), frame);
    let map = |p: Vec3| to.world(from.local(p));
    let mut out = Lattice::with_bases(frame, divisions, bases)?;
    for (dst, src) in out.points_mut().iter_mut().zip(resampled.points()) {
        *dst = map(*src);
    }
    out.set_weights(resampled.weights().map(<[f32]>::to_vec))?;
    Ok(out)
}

/// P_rest + strength·(P − P_rest).
fn apply_strength(raw: &Lattice, strength: f32) -> Lattice {
    let mut out = raw.clone();
    if strength != 1.0 {
        let s = strength.clamp(0.0, 1.0);
        for (p, r) in out.points_mut().iter_mut().zip(raw.rest_points()) {
            *p = *r + (*p - *r) * s;
        }
    }
    out
}

/// Reads moved control points (and weights) into their lattice.
#[allow(clippy::type_complexity)]
pub(crate) fn sync_control_points(
    mut lattices: Query<(
        Entity,
        &FfdLattice,
        &mut FfdLatticeState,
        Option<&FfdControlPoints>,
    )>,
    changed: Query<&FfdControlPoint, Or<(Changed<Transform>, Changed<FfdWeight>)>>,
    points: Query<(&FfdControlPoint, &Transform, &FfdWeight)>,
    mut removed: RemovedComponents<FfdControlPoint>,
    mut warnings: ResMut<Warnings>,
) {
    let mut dirty: HashSet<Entity> = changed.iter().map(|p| p.lattice).collect();
    let any_removed = removed.read().count() > 0;
    for (entity, settings, mut state, cps) in &mut lattices {
        let Some(raw) = state.raw.as_ref() else {
            continue;
        };
        let count = cps.map_or(0, |c| c.entities().len());
        if any_removed && count < raw.point_count() && count > 0 {
            warnings.warn(entity, Problem::MissingControlPoint, || {
                format!(
                    "{} of {} control points were despawned; they keep their last positions \
                     (reset or change the divisions to respawn them)",
                    raw.point_count() - count,
                    raw.point_count()
                )
            });
        }
        if !dirty.remove(&entity) {
            continue;
        }
        let mut next = raw.clone();
        let mut weights = vec![1.0; next.point_count()];
        if let Some(ws) = next.weights() {
            weights.copy_from_slice(ws);
        }
        let mut bad = None;
        for &cp in cps.map(|c| c.entities()).unwrap_or_default() {
            let Ok((point, t, w)) = points.get(cp) else {
                continue;
            };
            let Some(i) = next.index_of(point.index) else {
                continue;
            };
            if !(t.translation.is_finite() && w.0.is_finite() && w.0 > 0.0) {
                bad = Some(cp);
                continue;
            }
            next.points_mut()[i] = t.translation;
            weights[i] = w.0;
        }
        if let Some(cp) = bad {
            warnings.warn(entity, Problem::NonFiniteControlPoint, || {
                format!(
                    "control point {cp} has a NaN/infinite position or a weight ≤ 0; \
                     the mesh keeps its last good shape"
                )
            });
            continue;
        }
        warnings.resolve(entity, Problem::NonFiniteControlPoint);
        let rational = weights.iter().any(|&w| w != 1.0);
        if next.set_weights(rational.then_some(weights)).is_err() {
            continue;
        }
        let Some(prev) = state.raw.as_ref() else {
            continue;
        };
        if &next == prev {
            continue;
        }
        // One point moved and the map is linear in it: meshes may update incrementally.
        let moved: Vec<usize> = (0..next.point_count())
            .filter(|&i| next.points()[i] != prev.points()[i])
            .collect();
        // At rest the full sum is exact to the bit (X + 0), so a reset never goes the
        // incremental way.
        let at_rest = next.points() == next.rest_points();
        let linear = next.weights() == prev.weights() && !rational && !at_rest;
        let single = (moved.len() == 1 && linear).then(|| {
            let i = moved[0];
            let delta = (next.points()[i] - prev.points()[i]) * settings.strength.clamp(0.0, 1.0);
            (next.ijk_of(i), delta)
        });
        state.effective = Some(apply_strength(&next, settings.strength));
        state.raw = Some(next);
        state.version += 1;
        state.single_move = single.map(|(ijk, d)| (state.version, ijk, d));
    }
}

/// Rewrites the deformed copies whose lattice changed, or that moved relative to it.
pub(crate) fn deform_meshes(
    lattices: Query<&FfdLatticeState>,
    mut states: Query<(Entity, &mut FfdMeshState, &GlobalTransform)>,
    meshes: Option<ResMut<Assets<Mesh>>>,
    mut warnings: ResMut<Warnings>,
    mut stats: ResMut<FfdStats>,
    mut diagnostics: Diagnostics,
) {
    let Some(mut meshes) = meshes else {
        return;
    };
    let start = std::time::Instant::now();
    let (mut deformed, mut vertices, mut bound) = (0, 0, 0);
    for (entity, mut state, transform) in &mut states {
        bound += 1;
        let Ok(lattice_state) = lattices.get(state.lattice) else {
            continue;
        };
        let Some(world) = lattice_state.effective.as_ref() else {
            continue;
        };
        let mesh_to_world = transform.affine();
        let rebind = state.binding.is_none()
            || state.bound_layout != lattice_state.layout_version
            || state.bound_transform != mesh_to_world;
        if rebind {
            match bind(world, mesh_to_world, &state.rest_positions) {
                Ok(b) => {
                    state.binding = Some(b);
                    state.bound_layout = lattice_state.layout_version;
                    state.bound_transform = mesh_to_world;
                    state.applied_version = None;
                    warnings.resolve(entity, Problem::BadTransform);
                }
                Err(e) => {
                    warnings.warn(entity, Problem::BadTransform, || {
                        format!("cannot bind mesh to its lattice: {e}; mesh left as it is")
                    });
                    continue;
                }
            }
        }
        let current = state.applied_version == Some(lattice_state.version);
        if current && !state.needs_exact {
            continue;
        }
        // One control point moved since the version this mesh shows: add its influence
        // instead of re-summing everything. The exact re-sum follows once it stops.
        let incremental = lattice_state
            .single_move
            .filter(|(v, _, _)| {
                !current && *v == lattice_state.version && state.applied_version == Some(v - 1)
            })
            .map(|(_, ijk, d)| (ijk, mesh_to_world.inverse().transform_vector3(d)));
        let Some(mesh) = meshes.get_mut(&state.copy) else {
            continue;
        };
        let state = &mut *state;
        let (binding, local) = state.binding.as_mut().expect("bound above");
        to_mesh_space(world, mesh_to_world, local);
        if let Some((ijk, delta)) = incremental
            && add_influence(binding, local, ijk, delta, mesh).is_ok()
        {
            state.applied_version = Some(lattice_state.version);
            state.needs_exact = true;
            deformed += 1;
            vertices += state.rest_positions.len();
            continue;
        }
        let rest = RestAttributes {
            count: state.rest_positions.len(),
            normals: state.rest_normals.as_deref(),
            tangents: state.rest_tangents.as_deref(),
        };
        match write_mesh(binding, local, rest, mesh) {
            Ok(()) => {
                state.applied_version = Some(lattice_state.version);
                state.needs_exact = false;
                deformed += 1;
                vertices += state.rest_positions.len();
                warnings.resolve(entity, Problem::BadMesh);
            }
            Err(e) => warnings.warn(entity, Problem::BadMesh, || e),
        }
    }
    stats.meshes_bound = bound;
    if deformed > 0 {
        let elapsed = start.elapsed();
        stats.deform_time = elapsed;
        stats.meshes_deformed = deformed;
        stats.vertices_deformed = vertices;
        diagnostics.add_measurement(&crate::FfdPlugin::DEFORM_TIME, || {
            elapsed.as_secs_f64() * 1000.0
        });
    }
}

/// The lattice seen from the mesh's own space, and the binding of its rest vertices.
///
/// FFD commutes with affine maps (partition of unity), so deforming in mesh space with
/// the lattice mapped by world→mesh equals deforming in world space and mapping back,
/// and normals and tangents come out in mesh space directly.
fn bind(
    world: &Lattice,
    mesh_to_world: Affine3A,
    rest: &[Vec3],
) -> Result<(Binding, Lattice), ffd_core::FfdError> {
    let inv = mesh_to_world.inverse();
    if !inv.is_finite() {
        return Err(ffd_core::FfdError::NonFiniteFrame);
    }
    let f = world.frame();
    let axes = f.axes();
    let frame = Frame::new(
        inv.transform_point3(f.origin()),
        inv.transform_vector3(axes.x_axis),
        inv.transform_vector3(axes.y_axis),
        inv.transform_vector3(axes.z_axis),
    )?;
    let mut local = Lattice::with_bases(frame, world.divisions(), world.bases())?;
    to_mesh_space(world, mesh_to_world, &mut local);
    let binding = Binding::new(&local, rest)?;
    Ok((binding, local))
}

/// Copies control points, weights and policy from the world lattice into the
/// mesh-space one.
fn to_mesh_space(world: &Lattice, mesh_to_world: Affine3A, local: &mut Lattice) {
    let inv = mesh_to_world.inverse();
    // Map displacements, not points: a control point at rest stays exactly at rest, so a
    // reset lattice gives back the original vertices bit for bit.
    let n = local.point_count();
    for i in 0..n {
        let d = world.points()[i] - world.rest_points()[i];
        local.points_mut()[i] = local.rest_points()[i] + inv.transform_vector3(d);
    }
    // Weights were validated when they entered the world lattice.
    let _ = local.set_weights(world.weights().map(<[f32]>::to_vec));
    local.set_outside_policy(world.outside_policy());
}

/// Adds one control point's displacement to the copy's positions (normals wait for the
/// exact re-sum).
fn add_influence(
    binding: &Binding,
    lattice: &Lattice,
    ijk: UVec3,
    delta: Vec3,
    mesh: &mut Mesh,
) -> Result<(), ffd_core::FfdError> {
    match mesh.try_attribute_mut(Mesh::ATTRIBUTE_POSITION) {
        Ok(VertexAttributeValues::Float32x3(p)) => {
            binding.add_point_influence(lattice, ijk, delta, bytemuck::cast_slice_mut(p))
        }
        _ => Err(ffd_core::FfdError::LatticeMismatch),
    }
}

/// What a mesh had before deformation.
struct RestAttributes<'a> {
    count: usize,
    normals: Option<&'a [Vec3]>,
    tangents: Option<&'a [Vec4]>,
}

/// Deforms positions, normals and tangents straight into the copy's vertex buffers.
fn write_mesh(
    binding: &Binding,
    lattice: &Lattice,
    rest: RestAttributes<'_>,
    mesh: &mut Mesh,
) -> Result<(), String> {
    let n = rest.count;
    let take = |mesh: &mut Mesh, id| mesh.try_remove_attribute(id).ok();
    let mut positions = match take(mesh, Mesh::ATTRIBUTE_POSITION) {
        Some(VertexAttributeValues::Float32x3(p)) if p.len() == n => p,
        other => {
            if let Some(v) = other {
                mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, v);
            }
            return Err("the deformed copy lost its positions; mesh left as it is".into());
        }
    };
    let mut normals = match (rest.normals, take(mesh, Mesh::ATTRIBUTE_NORMAL)) {
        (Some(_), Some(VertexAttributeValues::Float32x3(v))) if v.len() == n => Some(v),
        (_, other) => {
            if let Some(v) = other {
                mesh.insert_attribute(Mesh::ATTRIBUTE_NORMAL, v);
            }
            None
        }
    };
    let mut tangents = match (rest.tangents, take(mesh, Mesh::ATTRIBUTE_TANGENT)) {
        (Some(_), Some(VertexAttributeValues::Float32x4(v))) if v.len() == n => Some(v),
        (_, other) => {
            if let Some(v) = other {
                mesh.insert_attribute(Mesh::ATTRIBUTE_TANGENT, v);
            }
            None
        }
    };
    let result = binding.deform(
        lattice,
        DeformTargets {
            positions: bytemuck::cast_slice_mut(&mut positions),
            normals: rest.normals.zip(
                normals
                    .as_mut()
                    .map(|v| bytemuck::cast_slice_mut(v.as_mut_slice())),
            ),
            tangents: rest.tangents.zip(
                tangents
                    .as_mut()
                    .map(|v| bytemuck::cast_slice_mut(v.as_mut_slice())),
            ),
            volume_ratios: None,
            jacobians: None,
        },
    );
    mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, positions);
    if let Some(v) = normals {
        mesh.insert_attribute(Mesh::ATTRIBUTE_NORMAL, v);
    }
    if let Some(v) = tangents {
        mesh.insert_attribute(Mesh::ATTRIBUTE_TANGENT, v);
    }
    result.map_err(|e| format!("{e}; mesh keeps its last shape"))
}

/// Puts every control point of the lattice back at its rest position.
pub(crate) fn reset_lattice(
    event: On<crate::FfdReset>,
    lattices: Query<(&FfdLatticeState, Option<&FfdControlPoints>)>,
    mut points: Query<(&FfdControlPoint, &mut Transform)>,
) {
    let Ok((state, Some(cps))) = lattices.get(event.event_target()) else {
        return;
    };
    let Some(raw) = state.raw.as_ref() else {
        return;
    };
    for &cp in cps.entities() {
        if let Ok((point, mut t)) = points.get_mut(cp)
            && let Some(i) = raw.index_of(point.index)
        {
            t.translation = raw.rest_points()[i];
        }
    }
}
