//! Blender's own output, reproduced: every scene that `tools/blender/make_reference.py`
//! built in Blender 5.0.1 (`tests/data/blender/cases.txt`: each interpolation type, 1 to 8
//! points along each axis, mixed axes, "Outside" on and off, strength and vertex groups
//! with invert, two modifiers on one mesh, rotated, non-uniformly scaled and sheared
//! objects, vertices outside the lattice, shape-keyed lattices), read from the exporter's
//! `.ffd.json` and evaluated by `ffd_core::blender`, against Blender's evaluated mesh.
//! The target: 1e-5 of the mesh's bounding-box diagonal on every vertex.

use ffd_core::blender::{BlenderScene, MeshVertices, diagonal_error};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/blender");

fn read(path: &str) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

#[test]
fn every_blender_case_is_reproduced_to_1e5_of_the_diagonal() {
    let cases = read(&format!("{DATA}/cases.txt"));
    let mut worst = (0.0f32, String::new());
    let mut count = 0;
    for line in cases
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
    {
        let (name, what) = line.split_once('\t').unwrap();
        let scene = BlenderScene::from_json(&read(&format!("{DATA}/{name}.ffd.json"))).unwrap();
        let blender =
            MeshVertices::from_json(&read(&format!("{DATA}/{name}.blender.json"))).unwrap();
        for (mesh, want) in &blender.0 {
            let object = scene.objects.iter().find(|o| &o.name == mesh).unwrap();
            let got = object.evaluate().unwrap();
            let err = diagonal_error(&got, want).expect("one vertex each");
            // The mesh really moved (a case that deforms nothing proves nothing).
            let moved = diagonal_error(&object.vertices, want).unwrap();
            println!(
                "{name:>18} {mesh:>6}: worst {err:.1e} of the diagonal (moved up to {moved:.1e}) — {what}"
            );
            assert!(moved > 1e-3, "{name}: Blender moved nothing");
            assert!(
                err <= 1e-5,
                "{name} ({what}), {mesh}: {err:e} of the diagonal"
            );
            if err > worst.0 {
                worst = (err, format!("{name} {mesh}"));
            }
            count += 1;
        }
    }
    assert!(count >= 50, "only {count} meshes checked");
    println!(
        "{count} meshes; worst {:.2e} of the diagonal ({})",
        worst.0, worst.1
    );
}

/// A lattice whose points are animated (a keyframed shape key): every frame of the scene
/// played from the exported animation matches Blender's mesh at that frame.
#[test]
fn lattice_animation_plays_every_frame_as_blender_does() {
    let scene = BlenderScene::from_json(&read(&format!("{DATA}/shape_keys.ffd.json"))).unwrap();
    let frames =
        MeshVertices::frames_from_json(&read(&format!("{DATA}/shape_keys.blender.json"))).unwrap();
    assert_eq!(frames.len(), 12);
    let object = &scene.objects[0];
    let animation = object.modifiers[0].lattice.animation.as_ref().unwrap();
    assert_eq!(
        (
            animation.frame_start,
            animation.frame_end,
            animation.frames.len()
        ),
        (1, 12, 12)
    );
    let mut worst = 0.0f32;
    let mut first_and_last = Vec::new();
    for (frame, meshes) in &frames {
        let frame = *frame;
        let got = object.evaluate_at(frame).unwrap();
        let err = diagonal_error(&got, meshes.get("Cloud").unwrap()).unwrap();
        assert!(err <= 1e-5, "frame {frame}: {err:e}");
        worst = worst.max(err);
        if frame == 1 || frame == 9 {
            first_and_last.push(got);
        }
    }
    // The key goes 0 → 1 between frames 1 and 9: the two poses differ.
    let apart = first_and_last[0]
        .iter()
        .zip(&first_and_last[1])
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f32::max);
    assert!(apart > 0.05, "{apart}");
    println!("12 frames, worst {worst:.1e} of the diagonal");
}

/// Bad files get typed errors naming the problem, never a panic.
#[test]
fn malformed_files_are_refused_with_the_reason() {
    let good = read(&format!("{DATA}/weights.ffd.json"));
    let problem = |text: &str| match BlenderScene::from_json(text) {
        Err(ffd_core::FfdError::BlenderScene { problem }) => problem,
        other => panic!("expected a BlenderScene error, got {other:?}"),
    };
    assert!(
        problem("{\"format\": \"something else\", \"version\": 1}")
            .contains("not a bevy_ffd lattices file")
    );
    assert!(problem(&good.replace("\"version\":1", "\"version\":7")).contains("version 7"));
    assert!(problem(&good[..good.len() / 2]).starts_with("JSON"));
    assert!(
        problem(
            &good
                .replace("\"KEY_", "\"")
                .replace("\"CATMULL_ROM\"", "\"SMOOTH\"")
        )
        .contains("interpolation \"SMOOTH\"")
    );
    // One vertex weight too few: read, then refused when evaluated.
    let mut scene = BlenderScene::from_json(&good).unwrap();
    scene.objects[0].modifiers[0]
        .weights
        .as_mut()
        .unwrap()
        .pop();
    let err = scene.objects[0].evaluate().unwrap_err();
    assert!(err.to_string().contains("weights for"), "{err}");
    // A deformed point list of the wrong length.
    let mut scene = BlenderScene::from_json(&good).unwrap();
    scene.objects[0].modifiers[0].lattice.deformed.pop();
    assert!(
        scene.objects[0]
            .evaluate()
            .unwrap_err()
            .to_string()
            .contains("deformed points")
    );
}

/// "Outside": Blender derived the inner points of `outside_on` from its outer ones, so
/// `outside_points` on the exported points changes nothing there (to f32 rounding), while
/// on `outside_off` (inner points moved freely) it moves the inner points.
#[test]
fn outside_rebuilds_the_inner_points_as_blender_does() {
    for (name, derived) in [("outside_on", true), ("outside_off", false)] {
        let scene = BlenderScene::from_json(&read(&format!("{DATA}/{name}.ffd.json"))).unwrap();
        let l = &scene.objects[0].modifiers[0].lattice;
        assert_eq!(l.outside, derived);
        let mut points = l.deformed.clone();
        ffd_core::blender::outside_points(l.points, &mut points);
        let change = points
            .iter()
            .zip(&l.deformed)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f32::max);
        if derived {
            assert!(change < 1e-6, "{name}: {change}");
        } else {
            assert!(change > 1e-2, "{name}: {change}");
        }
    }
}
