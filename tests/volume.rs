//! Volume preservation on the demo's ball under its presets: `ffd_core`'s
//! `preserve_volume` brings the deformed ball back to its rest volume.

use bevy::mesh::{Indices, VertexAttributeValues};
use bevy::prelude::*;
use bevy_ffd_examples::demo::obj;
use bevy_ffd_examples::demo::presets::Preset;
use ffd_core::{Binding, Lattice, mesh_volume};

#[test]
fn the_ball_keeps_its_volume_under_twist_taper_and_bulge() {
    let (mesh, _) = obj::load(std::path::Path::new("assets/ball.obj")).unwrap();
    let rest: Vec<Vec3> = match mesh.attribute(Mesh::ATTRIBUTE_POSITION) {
        Some(VertexAttributeValues::Float32x3(p)) => p.iter().map(|p| Vec3::from(*p)).collect(),
        _ => panic!("no positions"),
    };
    let triangles: Vec<u32> = match mesh.indices() {
        Some(Indices::U32(i)) => i.clone(),
        _ => panic!("no u32 indices"),
    };
    // The render mesh is split at its UV seam, but the surface is closed: V ≈ 4π/3.
    let rest_volume = mesh_volume(&rest, &triangles);
    assert!(
        (rest_volume - 4.0 / 3.0 * std::f32::consts::PI).abs() < 0.02,
        "{rest_volume}"
    );
    let mut largest_change = 0.0f32;
    for preset in [Preset::Twist, Preset::Taper, Preset::Bulge] {
        let mut lattice =
            Lattice::from_aabb(Vec3::splat(-1.08), Vec3::splat(1.08), UVec3::splat(3)).unwrap();
        let targets = preset.targets(&lattice);
        lattice.points_mut().copy_from_slice(&targets);
        let binding = Binding::new(&lattice, &rest).unwrap();
        let mut out = vec![Vec3::ZERO; rest.len()];
        binding.deform_positions(&lattice, &mut out).unwrap();
        let before = mesh_volume(&out, &triangles);
        largest_change = largest_change.max((before - rest_volume).abs() / rest_volume);
        // The user holds the top corner points while the volume is corrected.
        let pinned = [UVec3::new(3, 3, 3), UVec3::new(0, 3, 0)];
        let held: Vec<Vec3> = pinned.iter().map(|p| lattice.point(*p)).collect();
        lattice
            .preserve_volume(&rest, &triangles, rest_volume, &pinned)
            .unwrap();
        binding.deform_positions(&lattice, &mut out).unwrap();
        let after = mesh_volume(&out, &triangles);
        assert!(
            (after - rest_volume).abs() / rest_volume < 1e-4,
            "{}: {before} → {after}, rest {rest_volume}",
            preset.name()
        );
        for (p, h) in pinned.iter().zip(&held) {
            assert_eq!(
                lattice.point(*p),
                *h,
                "{}: a pinned point moved",
                preset.name()
            );
        }
    }
    // The presets really change the volume: the correction had work to do.
    assert!(largest_change > 0.01, "{largest_change}");
}
