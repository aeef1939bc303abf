//! The ball's second layer: a lattice over its top half, masked by a sphere in the layer
//! entity's space and stacked after the ball's own lattice (its `FfdTarget`), its top row
//! pulled up and out. The `layers` preset adds it; the panel lists, weights, reorders and
//! removes the ball's layers.
//!
//! Both sit at the root where the ball sits (at the origin), not below it: what is below
//! a target is deformed with it.

use bevy::prelude::*;
use bevy_ffd::FfdMeshState;
use bevy_ffd::prelude::*;

use crate::demo::DemoModel;

/// The top layer's lattice.
#[derive(Component)]
pub struct TopLattice;

/// Ask for the top layer (sent by the `layers` preset and the panel's button).
#[derive(Message, Clone, Copy, Debug)]
pub struct AddTopLayer;

/// The mask's radius and fade, as fractions of the ball's largest extent.
const MASK_RADIUS: f32 = 0.3;
const MASK_FALLOFF: f32 = 0.3;

/// Adds the top layer to the ball, once.
pub fn add_top_layer(
    mut requests: MessageReader<AddTopLayer>,
    existing: Query<(), With<TopLattice>>,
    models: Query<(Entity, &FfdMeshState), With<DemoModel>>,
    mut commands: Commands,
) {
    if requests.read().count() == 0 || !existing.is_empty() {
        return;
    }
    let Ok((ball, state)) = models.single() else {
        return;
    };
    let (lo, hi) = state
        .rest_positions()
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    if lo.x > hi.x {
        return;
    }
    let size = (hi - lo).max_element();
    let mid = (lo + hi) * 0.5;
    // The box over the top half (a little wider, so the fade stays inside it).
    let pad = 0.05 * size;
    let origin = Vec3::new(lo.x - pad, mid.y, lo.z - pad);
    let extent = Vec3::new(
        hi.x - lo.x + 2.0 * pad,
        hi.y - mid.y + pad,
        hi.z - lo.z + 2.0 * pad,
    );
    let lattice = commands
        .spawn((
            FfdLattice::new(UVec3::splat(2)).with_frame(FfdFrame::Explicit {
                origin,
                s: Vec3::X * extent.x,
                t: Vec3::Y * extent.y,
                u: Vec3::Z * extent.z,
            }),
            ShowFfdLattice::default(),
            TopLattice,
            Name::new("top lattice"),
        ))
        .id();
    commands.spawn((
        FfdLayer::new(lattice),
        FfdLayerOf(ball),
        FfdMask::new(FfdMaskSource::Sphere {
            center: Vec3::ZERO,
            radius: MASK_RADIUS * size,
            falloff: MASK_FALLOFF * size,
        }),
        // The mask's centre: the top of the ball.
        Transform::from_translation(Vec3::new(mid.x, hi.y, mid.z)),
        Name::new("top layer"),
    ));
}

/// Once the top lattice's points exist, pulls its top row up and outwards (a bump).
pub fn shape_top_layer(
    lattices: Query<(&FfdLatticeState, &Children), (With<TopLattice>, Added<Children>)>,
    mut points: Query<(&FfdControlPoint, &mut Transform)>,
) {
    for (state, children) in &lattices {
        let Some(l) = state.control_lattice() else {
            continue;
        };
        let up = l.frame().axes().y_axis;
        let centre = l.frame().world(Vec3::splat(0.5));
        for child in children.iter() {
            if let Ok((point, mut t)) = points.get_mut(child)
                && point.index.y == 2
            {
                let rest = l.rest_point(point.index);
                let out = (rest - centre).with_y(0.0) * 0.25;
                t.translation = rest + up * 0.6 + out;
            }
        }
    }
}

/// The layer whose sphere or box mask the ball shows as vertex colours (the panel sets
/// it): white where the layer does nothing, orange where it acts fully.
#[derive(Resource, Default, PartialEq)]
pub struct MaskView(pub Option<Entity>);

/// Colours the ball by the shown layer's mask weight, m at each rest vertex (where the
/// plugin evaluates it: `FfdMask::weight_at` in the layer entity's space); takes the
/// colours away when nothing is shown.
pub fn color_by_mask(
    view: Res<MaskView>,
    models: Query<(&FfdMeshState, &GlobalTransform), With<DemoModel>>,
    layers: Query<(&FfdMask, &GlobalTransform)>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut shown: Local<Option<(FfdMask, bevy::math::Affine3A, AssetId<Mesh>)>>,
) {
    let Ok((state, ball)) = models.single() else {
        return;
    };
    let copy = state.deformed().id();
    let Some((mask, layer)) = view.0.and_then(|e| layers.get(e).ok()) else {
        if shown.take().is_some()
            && let Some(mesh) = meshes.get_mut(copy)
        {
            mesh.remove_attribute(Mesh::ATTRIBUTE_COLOR);
        }
        return;
    };
    let to_mask = layer.affine().inverse() * ball.affine();
    let key = (*mask, to_mask, copy);
    let has = meshes
        .get(copy)
        .is_some_and(|m| m.contains_attribute(Mesh::ATTRIBUTE_COLOR));
    if has && *shown == Some(key) {
        return;
    }
    let white = Vec3::ONE;
    let orange = Vec3::new(1.0, 0.45, 0.05);
    let colors: Vec<[f32; 4]> = state
        .rest_positions()
        .iter()
        .map(|x| {
            let m = mask.weight_at(to_mask.transform_point3(*x)).unwrap_or(1.0);
            white.lerp(orange, m).extend(1.0).to_array()
        })
        .collect();
    if let Some(mesh) = meshes.get_mut(copy) {
        mesh.insert_attribute(Mesh::ATTRIBUTE_COLOR, colors);
        *shown = Some(key);
    }
}
