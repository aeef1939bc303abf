//! The volume readout (enclosed volume as a percentage of the rest volume) and the
//! "volume view": the ball coloured by det(J) from the plugin's
//! `ATTRIBUTE_FFD_VOLUME_RATIO` (blue where squashed, white at 1, red where stretched,
//! black where folded). Both run after the plugin's `Deform`, on what it just wrote.

use bevy::mesh::{Indices, Mesh3d, VertexAttributeValues};
use bevy::picking::mesh_picking::ray_cast::SimplifiedMesh;
use bevy::prelude::*;
use bevy_ffd::{ATTRIBUTE_FFD_VOLUME_RATIO, FfdMeshState, FfdVolumeRatio};

use super::DemoModel;

/// The ball's enclosed volume now and at rest (same units).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct VolumeReadout {
    /// ⅙ Σ X_a·(X_b × X_c) of the rest mesh.
    pub rest: f32,
    /// The same of the deformed copy.
    pub now: f32,
}

impl VolumeReadout {
    /// now / rest × 100 (100 before anything is measured).
    pub fn percent(&self) -> f32 {
        if self.rest == 0.0 {
            100.0
        } else {
            self.now / self.rest * 100.0
        }
    }
}

/// The mesh's triangle list: its indices as u32, or 0, 1, 2, … for `n` unindexed vertices.
pub(crate) fn triangle_list(mesh: &Mesh, n: usize) -> Vec<u32> {
    match mesh.indices() {
        Some(Indices::U16(v)) => v.iter().map(|&i| i as u32).collect(),
        Some(Indices::U32(v)) => v.clone(),
        None => (0..n as u32).collect(),
    }
}

/// Measures the ball's volume whenever the plugin rewrote it (its state changes then),
/// or, deformed on the GPU, every frame from its CPU image.
pub fn measure_volume(
    models: Query<(Ref<FfdMeshState>, &Mesh3d, Option<&SimplifiedMesh>), With<DemoModel>>,
    meshes: Res<Assets<Mesh>>,
    mut readout: ResMut<VolumeReadout>,
    mut rest_of: Local<Option<(AssetId<Mesh>, f32)>>,
) {
    let Ok((state, mesh3d, image)) = models.single() else {
        return;
    };
    // A GPU-deformed ball's CPU image changes without its state: measure every frame.
    if !state.is_changed() && readout.rest != 0.0 && image.is_none() {
        return;
    }
    let shown = super::shown_mesh(mesh3d, image);
    let Some(mesh) = meshes.get(shown) else {
        return;
    };
    let Some(VertexAttributeValues::Float32x3(p)) = mesh.attribute(Mesh::ATTRIBUTE_POSITION) else {
        return;
    };
    let now: Vec<Vec3> = p.iter().map(|p| Vec3::from(*p)).collect();
    let tris = triangle_list(mesh, now.len());
    // The rest volume changes only with the mesh: once per copy.
    let id = shown.id();
    let rest = match *rest_of {
        Some((of, v)) if of == id => v,
        _ => {
            let v = ffd_core::mesh_volume(state.rest_positions(), &tris);
            *rest_of = Some((id, v));
            v
        }
    };
    let next = VolumeReadout {
        rest,
        now: ffd_core::mesh_volume(&now, &tris),
    };
    if *readout != next {
        *readout = next;
    }
}

/// The volume view's colour for det(J) (linear RGBA): white at 1, fully blue at 1/√2 and
/// below, fully red at √2 and above (log scale, so squash and stretch look alike), black
/// at or below 0 (a fold).
pub fn volume_color(det: f32) -> [f32; 4] {
    if det.is_nan() || det <= 0.0 {
        return [0.0, 0.0, 0.0, 1.0];
    }
    let t = (2.0 * det.log2()).clamp(-1.0, 1.0);
    let white = Vec3::ONE;
    let c = if t < 0.0 {
        white.lerp(Vec3::new(0.05, 0.2, 1.0), -t)
    } else {
        white.lerp(Vec3::new(1.0, 0.08, 0.05), t)
    };
    [c.x, c.y, c.z, 1.0]
}

/// Writes vertex colours from det(J) while the ball has `FfdVolumeRatio`, and removes
/// them when it no longer does.
pub fn color_by_volume(
    models: Query<(&Mesh3d, Has<FfdVolumeRatio>), With<DemoModel>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut shown: Local<Vec<f32>>,
) {
    for (mesh3d, on) in &models {
        let Some(mesh) = meshes.get(&mesh3d.0) else {
            continue;
        };
        if !on {
            if mesh.contains_attribute(Mesh::ATTRIBUTE_COLOR) {
                meshes
                    .get_mut(&mesh3d.0)
                    .expect("present")
                    .remove_attribute(Mesh::ATTRIBUTE_COLOR);
                shown.clear();
            }
            continue;
        }
        let Some(VertexAttributeValues::Float32(ratios)) =
            mesh.attribute(ATTRIBUTE_FFD_VOLUME_RATIO)
        else {
            continue; // written by the plugin's next full update
        };
        if *ratios == *shown && mesh.contains_attribute(Mesh::ATTRIBUTE_COLOR) {
            continue;
        }
        shown.clone_from(ratios);
        let colors: Vec<[f32; 4]> = ratios.iter().map(|d| volume_color(*d)).collect();
        meshes
            .get_mut(&mesh3d.0)
            .expect("present")
            .insert_attribute(Mesh::ATTRIBUTE_COLOR, colors);
    }
}
