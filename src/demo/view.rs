//! Framing: where the orbit camera looks, and from how far, to show a box whole (the
//! model and its lattice after "Open OBJ").

use bevy::prelude::*;

/// What the camera should show: the sphere around a box, in world space. Set by the file
/// commands when a model is opened; the demo's camera takes it.
#[derive(Resource, Default, Debug, Clone, Copy, PartialEq)]
pub struct FrameRequest(pub Option<Sphere3>);

/// A sphere: its centre and radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere3 {
    /// The centre.
    pub center: Vec3,
    /// The radius.
    pub radius: f32,
}

/// The sphere around the eight corners of the box `lo..hi` taken to world space by
/// `to_world`: centred on the box's centre, through its farthest corner.
pub fn bounding_sphere(lo: Vec3, hi: Vec3, to_world: &GlobalTransform) -> Sphere3 {
    let center = to_world.transform_point(0.5 * (lo + hi));
    let radius = (0..8)
        .map(|i| {
            let corner = Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            to_world.transform_point(corner).distance(center)
        })
        .fold(0.0, f32::max);
    Sphere3 { center, radius }
}

/// The distance from a perspective camera (vertical field of view `fov_y`, width/height
/// `aspect`) to the centre of `sphere` at which the whole sphere is in view: the sphere
/// touches the narrower of the two half-angles, plus `margin` (0.1 = 10 %).
pub fn distance_to_show(sphere: Sphere3, fov_y: f32, aspect: f32, margin: f32) -> f32 {
    let half_y = 0.5 * fov_y;
    let half_x = (half_y.tan() * aspect).atan();
    sphere.radius * (1.0 + margin) / half_y.min(half_x).sin()
}
