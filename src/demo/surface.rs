//! Grabbing the ball's surface: a left drag with Alt held (or in surface mode) picks the
//! point under the cursor and keeps it under the cursor, in the camera's view plane, by
//! the least-norm change of the control points (`FfdDragSurface`).
//!
//! The example turns the window's cursor and the camera into a [`SurfacePointer`] each
//! frame; tests set it directly. Each frame of a grab also measures how far the grabbed
//! point, as rendered (the deformed copy's triangle), is from the cursor that asked for
//! it, in pixels: [`SurfaceDrag::max_error_px`].

use bevy::math::Ray3d;
use bevy::mesh::{Indices, Mesh3d, VertexAttributeValues};
use bevy::picking::mesh_picking::ray_cast::SimplifiedMesh;
use bevy::prelude::*;
use bevy_ffd::FfdMeshState;
use bevy_ffd::prelude::*;

use super::{DemoLattice, DemoModel, DemoState};

/// The pointer in world terms, this frame.
#[derive(Resource, Clone, Debug, Default)]
pub struct SurfacePointer {
    /// The ray under the cursor (world space), if the cursor is in the window.
    pub ray: Option<Ray3d>,
    /// The cursor, in logical pixels from the window's top left.
    pub cursor: Vec2,
    /// The left button is held.
    pub pressed: bool,
    /// It went down this frame.
    pub just_pressed: bool,
    /// Alt is held: a left drag grabs the surface even outside surface mode.
    pub alt: bool,
    /// The camera's forward direction: grabbed points move in the plane facing it.
    pub forward: Vec3,
    /// World → clip space (projection × view), to measure the grab in pixels.
    pub view_projection: Mat4,
    /// The viewport's size in logical pixels.
    pub viewport: Vec2,
}

impl SurfacePointer {
    /// Where a world point appears, in logical pixels (None behind the camera).
    pub fn project(&self, world: Vec3) -> Option<Vec2> {
        let clip = self.view_projection * world.extend(1.0);
        (clip.w > 0.0).then(|| {
            let ndc = clip.truncate() / clip.w;
            Vec2::new((ndc.x + 1.0) * 0.5, (1.0 - ndc.y) * 0.5) * self.viewport
        })
    }
}

/// A point of the ball held under the cursor.
#[derive(Clone, Debug)]
struct Grab {
    model: Entity,
    triangle: usize,
    barycentric: Vec3,
    /// The grabbed point on the rest mesh (world space): the handle's `rest`.
    rest: Vec3,
    /// The view plane it moves in: a point and the camera's forward direction.
    plane: (Vec3, Vec3),
    /// The cursor the last drag was solved for.
    asked: Vec2,
}

/// Surface mode and the grab under way.
#[derive(Resource, Debug, Default)]
pub struct SurfaceDrag {
    /// Left drags grab the surface without Alt (the panel's "surface" mode); Shift+click
    /// on a control point pins it.
    pub mode: bool,
    grab: Option<Grab>,
    /// Pixels between the cursor and the rendered grabbed point, last frame of the grab.
    pub last_error_px: Option<f32>,
    /// The largest such distance over the current (or last) grab.
    pub max_error_px: f32,
    /// The same for the FFD image of the grabbed rest point (what the solver places;
    /// the rendered point is on the flat deformed triangle, which the curved map does not
    /// keep flat, so the two differ by a fraction of a pixel).
    pub max_image_error_px: f32,
    /// Frames measured in the current (or last) grab.
    pub frames: u32,
}

impl SurfaceDrag {
    /// True while a point of the surface is held.
    pub fn is_grabbing(&self) -> bool {
        self.grab.is_some()
    }
}

/// The nearest hit of `ray` on a triangle mesh (mesh space): triangle index, barycentric
/// coordinates (b.x·A + b.y·B + b.z·C, bevy_picking's convention) and the distance along
/// the ray. Möller–Trumbore, both faces.
pub fn ray_hit(ray: Ray3d, positions: &[[f32; 3]], indices: &[u32]) -> Option<(usize, Vec3, f32)> {
    let (o, d) = (ray.origin, *ray.direction);
    let mut best: Option<(usize, Vec3, f32)> = None;
    for t in 0..indices.len() / 3 {
        let Some([a, b, c]) = corners(indices, t, positions) else {
            continue;
        };
        let (e1, e2) = (b - a, c - a);
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-12 {
            continue;
        }
        let s = o - a;
        let u = s.dot(p) / det;
        let q = s.cross(e1);
        let v = d.dot(q) / det;
        let dist = e2.dot(q) / det;
        if u < 0.0 || v < 0.0 || u + v > 1.0 || dist < 0.0 {
            continue;
        }
        if best.is_none_or(|(_, _, bd)| dist < bd) {
            best = Some((t, Vec3::new(1.0 - u - v, u, v), dist));
        }
    }
    best
}

/// Triangle `t`'s three corners, if its indices are in range.
fn corners(indices: &[u32], t: usize, positions: &[[f32; 3]]) -> Option<[Vec3; 3]> {
    let tri = indices.get(t * 3..t * 3 + 3)?;
    let at = |k: usize| positions.get(tri[k] as usize).map(|p| Vec3::from(*p));
    Some([at(0)?, at(1)?, at(2)?])
}

/// b.x·A + b.y·B + b.z·C.
fn blend([a, b, c]: [Vec3; 3], w: Vec3) -> Vec3 {
    a * w.x + b * w.y + c * w.z
}

/// Triangle `t`'s corners in `mesh`, looked up without copying its index list.
fn mesh_corners(mesh: &Mesh, t: usize) -> Option<[Vec3; 3]> {
    let Some(VertexAttributeValues::Float32x3(p)) = mesh.attribute(Mesh::ATTRIBUTE_POSITION) else {
        return None;
    };
    let at = |k: usize| -> Option<Vec3> {
        let n = t.checked_mul(3)? + k;
        let i = match mesh.indices() {
            Some(Indices::U16(v)) => *v.get(n)? as usize,
            Some(Indices::U32(v)) => *v.get(n)? as usize,
            None => n,
        };
        p.get(i).map(|p| Vec3::from(*p))
    };
    Some([at(0)?, at(1)?, at(2)?])
}

/// The mesh's positions and triangle list (a list without indices is 0, 1, 2, …).
fn triangles(mesh: &Mesh) -> Option<(&[[f32; 3]], Vec<u32>)> {
    let Some(VertexAttributeValues::Float32x3(p)) = mesh.attribute(Mesh::ATTRIBUTE_POSITION) else {
        return None;
    };
    Some((p.as_slice(), super::volume::triangle_list(mesh, p.len())))
}

/// The ball as a surface grab sees it.
type ModelItem = (
    Entity,
    &'static FfdMeshState,
    &'static GlobalTransform,
    &'static Mesh3d,
    Option<&'static SimplifiedMesh>,
);

/// Starts, continues and ends surface grabs.
pub fn surface_drag(
    pointer: Res<SurfacePointer>,
    state: Res<DemoState>,
    mut drag: ResMut<SurfaceDrag>,
    models: Query<ModelItem, With<DemoModel>>,
    lattices: Query<(Entity, &FfdLatticeState, &GlobalTransform), With<DemoLattice>>,
    meshes: Res<Assets<Mesh>>,
    mut commands: Commands,
) {
    let drag = &mut *drag;
    if let Some(g) = &drag.grab
        && let Ok((_, state, global)) = lattices.single()
        && let Some(l) = state.lattice()
    {
        let image = global
            .transform_point(l.deform_point(global.affine().inverse().transform_point3(g.rest)));
        if let Some(seen) = pointer.project(image) {
            drag.max_image_error_px = drag.max_image_error_px.max(seen.distance(g.asked));
        }
    }
    // Measure last frame's solve against the cursor it was asked for.
    if let Some(g) = &drag.grab
        && let Ok((_, _, transform, mesh3d, image)) = models.get(g.model)
        && let Some(tri) = meshes
            .get(super::shown_mesh(mesh3d, image))
            .and_then(|m| mesh_corners(m, g.triangle))
        && let Some(seen) = pointer.project(transform.transform_point(blend(tri, g.barycentric)))
    {
        let e = seen.distance(g.asked);
        drag.last_error_px = Some(e);
        drag.max_error_px = drag.max_error_px.max(e);
        drag.frames += 1;
    }
    if !pointer.pressed {
        if drag.grab.take().is_some() {
            info!(
                "surface drag: {} frames, cursor to grabbed point at most {:.3} px as rendered \
                 (last {:.3} px), {:.4} px as solved",
                drag.frames,
                drag.max_error_px,
                drag.last_error_px.unwrap_or(0.0),
                drag.max_image_error_px
            );
        }
        return;
    }
    let Some(ray) = pointer.ray else { return };
    let Ok((lattice, _, _)) = lattices.single() else {
        return;
    };
    if pointer.just_pressed
        && (drag.mode || pointer.alt)
        && !state.pointer_over_ui
        && !state.dragging
    {
        drag.grab = grab(ray, &pointer, &models, &meshes);
        drag.max_error_px = 0.0;
        drag.max_image_error_px = 0.0;
        drag.last_error_px = None;
        drag.frames = 0;
        return;
    }
    let Some(g) = drag.grab.as_mut() else { return };
    if pointer.cursor == g.asked {
        return; // the point is already there
    }
    let (origin, normal) = g.plane;
    let denom = ray.direction.dot(normal);
    if denom.abs() < 1e-6 {
        return;
    }
    let target = ray.origin + *ray.direction * ((origin - ray.origin).dot(normal) / denom);
    g.asked = pointer.cursor;
    commands.trigger(FfdDragSurface {
        entity: lattice,
        handles: vec![FfdHandle {
            rest: g.rest,
            target,
        }],
        pinned: Vec::new(),
        // What the ball shows: through its mask (the masked preset) and layers.
        mesh: Some(g.model),
    });
}

/// The ball's point under the cursor, if any.
fn grab(
    ray: Ray3d,
    pointer: &SurfacePointer,
    models: &Query<ModelItem, With<DemoModel>>,
    meshes: &Assets<Mesh>,
) -> Option<Grab> {
    let mut best: Option<(f32, Grab)> = None;
    for (entity, state, transform, mesh3d, image) in models {
        let mesh = meshes.get(super::shown_mesh(mesh3d, image))?;
        let (p, idx) = triangles(mesh)?;
        // Cast in mesh space; compare distances in world space.
        let to_mesh = transform.affine().inverse();
        let local = Ray3d::new(
            to_mesh.transform_point3(ray.origin),
            Dir3::new(to_mesh.transform_vector3(*ray.direction)).ok()?,
        );
        let Some((triangle, barycentric, _)) = ray_hit(local, p, &idx) else {
            continue;
        };
        let hit = transform.transform_point(blend(corners(&idx, triangle, p)?, barycentric));
        let dist = hit.distance(ray.origin);
        let rest = transform.transform_point(state.rest_point(mesh, triangle, barycentric)?);
        if best.as_ref().is_none_or(|(d, _)| dist < *d) {
            best = Some((
                dist,
                Grab {
                    model: entity,
                    triangle,
                    barycentric,
                    rest,
                    plane: (hit, pointer.forward),
                    asked: pointer.cursor,
                },
            ));
        }
    }
    best.map(|(_, g)| g)
}
