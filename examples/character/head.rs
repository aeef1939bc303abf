//! The big head: a lattice box fitted to the fox's head in its joint's bind space, and
//! its control points moved away from the neck.

use bevy::prelude::*;
use bevy_ffd::prelude::*;

/// How much bigger the head is.
pub const HEAD_GROWTH: f32 = 1.8;

/// The head's box in the head joint's bind space, and where its top is.
#[derive(Clone)]
pub struct HeadFit {
    pub frame: FfdFrame,
    /// The box's axis (0, 1, 2) that points away from the neck, and the sign.
    pub axis: usize,
    pub away: f32,
    /// Top of the head (lattice space), the bind pose's up there, and the box's size.
    pub top: Vec3,
    pub up_rotation: Quat,
    pub size: f32,
}

/// The box around the vertices mostly on joint `joint` (whose inverse bind pose is
/// `inverse_bind`), in that joint's space, padded by 8 %.
pub fn head_fit(mesh: &Mesh, inverse_bind: Mat4, joint: usize) -> Option<HeadFit> {
    use bevy::mesh::VertexAttributeValues as V;
    let (Some(V::Float32x3(p)), Some(V::Uint16x4(j)), Some(V::Float32x4(w))) = (
        mesh.attribute(Mesh::ATTRIBUTE_POSITION),
        mesh.attribute(Mesh::ATTRIBUTE_JOINT_INDEX),
        mesh.attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT),
    ) else {
        return None;
    };
    // Head vertices (mostly on the head joint), in the joint's space.
    let head: Vec<Vec3> = (0..p.len())
        .filter(|&i| (0..4).any(|c| usize::from(j[i][c]) == joint && w[i][c] > 0.5))
        .map(|i| inverse_bind.transform_point3(Vec3::from(p[i])))
        .collect();
    if head.is_empty() {
        return None;
    }
    let (lo, hi) = head
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), q| {
            (lo.min(*q), hi.max(*q))
        });
    let pad = (hi - lo) * 0.08;
    let (lo, hi) = (lo - pad, hi + pad);
    let (center, size) = ((lo + hi) / 2.0, hi - lo);
    // The neck is at the joint's origin: the axis along which the box lies farthest from
    // it points away from the neck.
    let offset = center / size;
    let axis = offset.abs().max_position();
    let away = offset[axis].signum();
    // Up at bind time (the mesh's +Y) seen from the joint.
    let up = inverse_bind.transform_vector3(Vec3::Y).normalize();
    // The crown: above the box's centre, between the ears (whose tips are higher).
    let reach = head
        .iter()
        .map(|v| (*v - center).dot(up))
        .fold(f32::NEG_INFINITY, f32::max);
    let top = center + up * reach * 0.55;
    Some(HeadFit {
        frame: FfdFrame::Explicit {
            origin: lo,
            s: Vec3::X * size.x,
            t: Vec3::Y * size.y,
            u: Vec3::Z * size.z,
        },
        axis,
        away,
        top,
        up_rotation: Quat::from_rotation_arc(Vec3::Y, up),
        size: size.max_element(),
    })
}

/// The head lattice to grow, once its points exist.
#[derive(Resource)]
pub struct HeadGrowth {
    pub lattice: Entity,
    pub fit: HeadFit,
    pub done: bool,
}

/// Grows the head: each control point not on the neck's face moves away from the centre
/// of that face by `HEAD_GROWTH` (the neck's face stays: the head joins the neck).
pub fn grow_head(
    growth: Option<ResMut<HeadGrowth>>,
    mut points: Query<(&FfdControlPoint, &ChildOf, &mut Transform)>,
) {
    let Some(mut growth) = growth else {
        return;
    };
    if growth.done {
        return;
    }
    let FfdFrame::Explicit { origin, s, t, u } = growth.fit.frame else {
        return;
    };
    let size = Vec3::new(s.x, t.y, u.z);
    let (axis, away) = (growth.fit.axis, growth.fit.away);
    let neck_index = if away > 0.0 { 0 } else { 2 };
    let mut neck = origin + size / 2.0;
    neck[axis] = if away > 0.0 {
        origin[axis]
    } else {
        origin[axis] + size[axis]
    };
    let mut any = false;
    for (point, parent, mut transform) in &mut points {
        if parent.parent() != growth.lattice {
            continue;
        }
        any = true;
        if point.index[axis] != neck_index {
            transform.translation = neck + (transform.translation - neck) * HEAD_GROWTH;
        }
    }
    growth.done = any;
}
