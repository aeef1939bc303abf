//! `ffd_core::blender` under bad input: files and scenes built in code that once panicked,
//! were read as something else, or gave NaN vertices. Each is refused with the path of the
//! bad value, or evaluated without overflow. (The reading policy is in
//! `ffd_core::blender`'s docs.)

use ffd_core::blender::{BlenderLattice, BlenderScene, Interpolation, LatticeAnimation};
use glam::{Mat4, UVec3, Vec3};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/blender");

fn read(name: &str) -> String {
    let path = format!("{DATA}/{name}");
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn problem(text: &str) -> String {
    match BlenderScene::from_json(text) {
        Err(ffd_core::FfdError::BlenderScene { problem }) => problem,
        other => panic!("expected a BlenderScene error, got {other:?}"),
    }
}

/// `good` with its first `from` replaced by `to` (which must be there).
fn edit(good: &str, from: &str, to: &str) -> String {
    assert!(good.contains(from), "{from} not in the file");
    good.replacen(from, to, 1)
}

#[test]
fn non_finite_strengths_weights_and_fps_are_refused_with_their_path() {
    let good = read("weights.ffd.json");
    BlenderScene::from_json(&good).unwrap();
    for bad in ["NaN", "Infinity", "-Infinity", "1e39", "-1e39"] {
        let p = problem(&edit(
            &good,
            "\"strength\":1.0",
            &format!("\"strength\":{bad}"),
        ));
        assert!(p.contains("objects[0].modifiers[0]"), "{bad}: {p}");
        let p = problem(&edit(&good, "\"fps\":24.0", &format!("\"fps\":{bad}")));
        assert!(p.contains("fps"), "{bad}: {p}");
    }
    // A vertex-group weight: 1e39 put in as the first modifier's fourth.
    let at = good.find("\"weights\":[").unwrap();
    let third = at + good[at..].match_indices(',').nth(2).unwrap().0 + 1;
    let p = problem(&(good[..third].to_owned() + "1e39," + &good[third..]));
    assert!(p.contains("objects[0].modifiers[0].weights[3]"), "{p}");
    for fps in ["0", "0.0", "-24.0"] {
        let p = problem(&edit(&good, "\"fps\":24.0", &format!("\"fps\":{fps}")));
        assert!(p.contains("fps"), "{fps}: {p}");
    }
}

#[test]
fn fractional_counts_and_frames_are_refused() {
    let good = read("weights.ffd.json");
    for count in ["2.5", "2.0001", "2.9999999", "3.0"] {
        let p = problem(&edit(
            &good,
            "\"points\":[3,4,3]",
            &format!("\"points\":[{count},4,3]"),
        ));
        assert!(
            p.contains("objects[0].modifiers[0].lattice.points[0]"),
            "{count}: {p}"
        );
    }
    let p = problem(&edit(&good, "\"points\":[3,4,3]", "\"points\":[66,4,3]"));
    assert!(p.contains("points[0]: 66 points"), "{p}");
    // A frame beyond i32 (the file's −3e9 was once read as i32::MIN).
    for frame in ["-3000000000", "3000000000", "1.5"] {
        let p = problem(&edit(
            &good,
            "\"frame_start\":1",
            &format!("\"frame_start\":{frame}"),
        ));
        assert!(p.contains("frame_start"), "{frame}: {p}");
    }
}

#[test]
fn invalid_escapes_and_duplicate_members_are_refused() {
    let good = read("weights.ffd.json");
    for name in ["\\ud800\\u0041", "\\x41", "\\u+041", "\\ud800"] {
        let p = problem(&edit(
            &good,
            "\"name\":\"Cloud\"",
            &format!("\"name\":\"{name}\""),
        ));
        assert!(p.starts_with("JSON"), "{name}: {p}");
    }
    // A correct pair is one character.
    let scene = BlenderScene::from_json(&edit(
        &good,
        "\"name\":\"Cloud\"",
        "\"name\":\"\\ud83d\\ude00A\"",
    ))
    .unwrap();
    assert_eq!(scene.objects[0].name, "😀A");
    // Python's json takes the last of two members, a first-wins reader the first.
    let p = problem(&edit(
        &good,
        "\"strength\":1.0",
        "\"strength\":1.0,\"strength\":0.5",
    ));
    assert!(p.contains("duplicate") && p.contains("strength"), "{p}");
    let p = problem(&edit(&good, "\"fps\":24.0", "\"fps\":24.0,\"fps\":30.0"));
    assert!(p.contains("duplicate"), "{p}");
}

fn lattice(points: UVec3) -> BlenderLattice {
    BlenderLattice {
        name: "L".into(),
        matrix_world: Mat4::IDENTITY,
        points,
        interpolation: [Interpolation::Linear; 3],
        outside: false,
        point_weights: None,
        rest: vec![Vec3::ZERO; 8],
        deformed: vec![Vec3::ZERO; 8],
        animation: None,
    }
}

#[test]
fn point_counts_that_overflow_u32_are_an_error() {
    for n in [
        UVec3::new(70000, 70000, 1),
        UVec3::new(u32::MAX, 2, 2),
        UVec3::new(65536, 65536, 65536),
    ] {
        let l = lattice(n);
        assert!(
            l.grid()
                .unwrap_err()
                .to_string()
                .contains("points per axis")
        );
        assert!(l.lattice_in(Mat4::IDENTITY, None).is_err());
    }
}

#[test]
fn frames_at_the_ends_of_i32_do_not_overflow() {
    let frames = vec![vec![Vec3::X], vec![Vec3::Y], vec![Vec3::Z]];
    let a = LatticeAnimation {
        frame_start: i32::MIN,
        frame_end: i32::MIN + 2,
        frames: frames.clone(),
    };
    assert_eq!(a.at(i32::MAX), Some(&[Vec3::Z][..]));
    assert_eq!(a.at(i32::MIN + 1), Some(&[Vec3::Y][..]));
    let a = LatticeAnimation {
        frame_start: i32::MAX,
        frame_end: i32::MAX,
        frames,
    };
    assert_eq!(a.at(i32::MIN), Some(&[Vec3::X][..]));
    // `blender_apply --frame 2147483647` on an animated scene: the last frame.
    let scene = BlenderScene::from_json(&read("shape_keys.ffd.json")).unwrap();
    let o = &scene.objects[0];
    let last = o.evaluate_at(12).unwrap();
    assert_eq!(o.evaluate_at(i32::MAX).unwrap(), last);
    assert_eq!(o.evaluate_at(i32::MIN).unwrap(), o.evaluate_at(1).unwrap());
}

/// A scene made in code with a NaN or infinite strength or weight (the reader refuses them
/// in a file) is refused when evaluated, not evaluated to NaN vertices.
#[test]
fn non_finite_strengths_and_weights_made_in_code_are_refused_when_evaluated() {
    let good = BlenderScene::from_json(&read("weights.ffd.json")).unwrap();
    assert!(good.objects[0].evaluate().is_ok());
    for bad in [f32::NAN, f32::INFINITY] {
        let mut scene = good.clone();
        scene.objects[0].modifiers[0].strength = bad;
        let e = scene.objects[0].evaluate().unwrap_err();
        assert!(e.to_string().contains("modifier strength"), "{e}");
        let mut scene = good.clone();
        scene.objects[0].modifiers[0].weights.as_mut().unwrap()[5] = bad;
        let e = scene.objects[0].evaluate().unwrap_err();
        assert!(e.to_string().contains("vertex-group weight 5"), "{e}");
    }
}
