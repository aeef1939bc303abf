//! Headless tests of the ball demo's logic: picking a control point with a pointer event,
//! moving it, `R`, undo/redo, and the OBJ loader. No window, no GPU.

use std::time::Duration;

use bevy::camera::NormalizedRenderTarget;
use bevy::mesh::{Mesh3d, VertexAttributeValues};
use bevy::picking::backend::HitData;
use bevy::picking::events::{Click, Pointer};
use bevy::picking::pointer::{Location, PointerButton, PointerId};
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd_examples::demo::{DemoLattice, DemoModel, History, Selected, obj};

mod support;
use support::{app, scene};

fn point(app: &mut App, ijk: UVec3) -> Entity {
    let mut q = app.world_mut().query::<(Entity, &FfdControlPoint)>();
    q.iter(app.world()).find(|(_, p)| p.index == ijk).unwrap().0
}

fn click(app: &mut App, target: Entity) {
    let location = Location {
        target: NormalizedRenderTarget::None {
            width: 1,
            height: 1,
        },
        position: Vec2::ZERO,
    };
    let hit = HitData::new(Entity::PLACEHOLDER, 0.0, None, None);
    let event = Click {
        button: PointerButton::Primary,
        hit,
        duration: Duration::from_millis(80),
    };
    app.world_mut()
        .trigger(Pointer::new(PointerId::Mouse, location, event, target));
    app.update();
}

fn positions(app: &App, model: Entity) -> Vec<Vec3> {
    let h = &app.world().get::<Mesh3d>(model).unwrap().0;
    match app
        .world()
        .resource::<Assets<Mesh>>()
        .get(h)
        .unwrap()
        .attribute(Mesh::ATTRIBUTE_POSITION)
    {
        Some(VertexAttributeValues::Float32x3(p)) => p.iter().map(|p| Vec3::from(*p)).collect(),
        _ => panic!("no positions"),
    }
}

fn press(app: &mut App, keys: &[KeyCode]) {
    let mut input = app.world_mut().resource_mut::<ButtonInput<KeyCode>>();
    for k in keys {
        input.press(*k);
    }
    app.update();
    let mut input = app.world_mut().resource_mut::<ButtonInput<KeyCode>>();
    for k in keys {
        input.release(*k);
    }
    input.clear();
    app.update();
    app.update();
}

fn selected(app: &mut App) -> Vec<Entity> {
    let mut q = app.world_mut().query_filtered::<Entity, With<Selected>>();
    q.iter(app.world()).collect()
}

#[test]
fn clicking_selects_and_moving_deforms_and_r_resets() {
    let mut app = app();
    let (_, model) = scene(&mut app);
    let rest = positions(&app, model);
    let cp = point(&mut app, UVec3::new(3, 3, 3));
    click(&mut app, cp);
    assert_eq!(selected(&mut app), vec![cp]);
    // Shift+click adds, a click on something else clears.
    let other = point(&mut app, UVec3::ZERO);
    app.world_mut()
        .resource_mut::<ButtonInput<KeyCode>>()
        .press(KeyCode::ShiftLeft);
    click(&mut app, other);
    assert_eq!(selected(&mut app).len(), 2);
    app.world_mut()
        .resource_mut::<ButtonInput<KeyCode>>()
        .release(KeyCode::ShiftLeft);
    let ground = app.world_mut().spawn_empty().id();
    click(&mut app, ground);
    assert!(selected(&mut app).is_empty());

    // Move the point (as the gizmo would) and the ball deforms.
    app.world_mut()
        .get_mut::<Transform>(cp)
        .unwrap()
        .translation += Vec3::new(0.8, 0.6, 0.0);
    app.update();
    app.update();
    assert_ne!(positions(&app, model), rest);
    press(&mut app, &[KeyCode::KeyR]);
    assert_eq!(positions(&app, model), rest);
}

#[test]
fn undo_and_redo_step_through_moves() {
    let mut app = app();
    let (_, model) = scene(&mut app);
    let rest = positions(&app, model);
    // Fitting the lattice to the ball is not an undo step.
    assert_eq!(app.world().resource::<History>().undo_steps(), 0);
    let cp = point(&mut app, UVec3::new(3, 1, 2));
    app.world_mut()
        .get_mut::<Transform>(cp)
        .unwrap()
        .translation += Vec3::X;
    app.update();
    app.update();
    let moved = positions(&app, model);
    assert_ne!(moved, rest);
    assert_eq!(app.world().resource::<History>().undo_steps(), 1);
    press(&mut app, &[KeyCode::ControlLeft, KeyCode::KeyZ]);
    assert_eq!(positions(&app, model), rest);
    press(
        &mut app,
        &[KeyCode::ControlLeft, KeyCode::ShiftLeft, KeyCode::KeyZ],
    );
    let redone = positions(&app, model);
    let worst = redone
        .iter()
        .zip(&moved)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f32::max);
    assert!(worst < 1e-5, "{worst}");
}

#[test]
fn the_obj_loader_takes_good_files_and_reports_bad_ones() {
    let (ball, source) = obj::load(std::path::Path::new("assets/ball.obj")).unwrap();
    // One render vertex per distinct v/vt/vn corner of the file.
    let text = std::fs::read_to_string("assets/ball.obj").unwrap();
    let corners: std::collections::HashSet<&str> = text
        .lines()
        .filter(|l| l.starts_with("f "))
        .flat_map(|l| l[2..].split_whitespace())
        .collect();
    assert_eq!(ball.count_vertices(), corners.len());
    assert_eq!(source.position_count(), 2665);
    assert!(ball.attribute(Mesh::ATTRIBUTE_NORMAL).is_some());
    assert!(ball.attribute(Mesh::ATTRIBUTE_UV_0).is_some());
    // No normals: they are computed.
    let (flat, _) = obj::parse(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    assert!(flat.attribute(Mesh::ATTRIBUTE_NORMAL).is_some());
    // Broken and missing files give messages, not panics.
    let err = obj::parse(b"v 0 0 zero\nf 1 2 3\n").unwrap_err();
    assert!(err.contains("not a valid OBJ"), "{err}");
    let err = obj::parse(b"v 0 0 0\nf 1 2 3\n").unwrap_err();
    assert!(err.contains("out of range"), "{err}");
    let err = obj::load(std::path::Path::new("assets/no_such.obj")).unwrap_err();
    assert!(err.contains("cannot read"), "{err}");
}

/// A cube with a UV seam on every edge and split normals, as modelling tools write it:
/// 8 positions, 6 quads, 24 render vertices.
const SEAMED_CUBE: &str = "o cube
v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1
vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1
vn 0 0 -1\nvn 0 0 1\nvn 0 -1 0\nvn 0 1 0\nvn -1 0 0\nvn 1 0 0
f 1/1/1 4/4/1 3/3/1 2/2/1
f 5/1/2 6/2/2 7/3/2 8/4/2
f 1/1/3 2/2/3 6/3/3 5/4/3
f 4/1/4 8/2/4 7/3/4 3/4/4
f 1/1/5 5/2/5 8/3/5 4/4/5
f 2/1/6 3/2/6 7/3/6 6/4/6
";

/// Counts `v` lines, `f` lines, and edges used by one face only (open edges).
fn topology(text: &str) -> (usize, usize, usize) {
    let vs = text.lines().filter(|l| l.starts_with("v ")).count();
    let mut edges = std::collections::HashMap::<(u32, u32), u32>::new();
    let mut faces = 0;
    for l in text.lines().filter(|l| l.starts_with("f ")) {
        faces += 1;
        let v: Vec<u32> = l[2..]
            .split_whitespace()
            .map(|c| c.split('/').next().unwrap().parse().unwrap())
            .collect();
        for k in 0..v.len() {
            let (a, b) = (v[k], v[(k + 1) % v.len()]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    (vs, faces, edges.values().filter(|n| **n == 1).count())
}

#[test]
fn a_deformed_mesh_exports_with_the_files_own_indexing() {
    let (mesh, source) = obj::parse(SEAMED_CUBE.as_bytes()).unwrap();
    assert_eq!(
        mesh.count_vertices(),
        24,
        "split at every seam for rendering"
    );
    assert_eq!((source.position_count(), source.face_count()), (8, 6));
    // Deform it through the plugin, then export.
    let mut app = app();
    let handle = app.world_mut().resource_mut::<Assets<Mesh>>().add(mesh);
    let lattice = app
        .world_mut()
        .spawn((FfdLattice::new(UVec3::splat(1)), DemoLattice))
        .id();
    app.world_mut().spawn((
        Mesh3d(handle),
        FfdTarget(lattice),
        DemoModel,
        source.clone(),
    ));
    app.update();
    let corner = point(&mut app, UVec3::splat(1));
    app.world_mut()
        .get_mut::<Transform>(corner)
        .unwrap()
        .translation += Vec3::splat(0.5);
    app.update();
    let out = std::env::temp_dir().join(format!("ffd_seamed_{}.obj", std::process::id()));
    app.world_mut()
        .write_message(bevy_ffd_examples::demo::files::FileCommand::Export(
            out.clone(),
        ));
    app.update();
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        topology(&text),
        (8, 6, 0),
        "8 positions, 6 quads, watertight"
    );
    assert_eq!(topology(SEAMED_CUBE), (8, 6, 0));
    // Every exported `v`, in the file's order, is that source vertex deformed: eq. (3) as a
    // full f64 sum over the lattice (model and lattice at the origin, so mesh space is
    // lattice space).
    let l = app
        .world()
        .get::<FfdLatticeState>(lattice)
        .unwrap()
        .lattice()
        .unwrap();
    let rest_v = |text: &str| -> Vec<Vec3> {
        text.lines()
            .filter_map(|l| l.strip_prefix("v "))
            .map(|xyz| {
                let c: Vec<f32> = xyz.split_whitespace().map(|x| x.parse().unwrap()).collect();
                Vec3::new(c[0], c[1], c[2])
            })
            .collect()
    };
    let (src, exported) = (rest_v(SEAMED_CUBE), rest_v(&text));
    assert_eq!(exported.len(), src.len());
    for (x, e) in src.iter().zip(&exported) {
        let want = ffd_core::reference::literal::literal_map(l, *x);
        assert!(
            want.distance(e.as_dvec3()) < 1e-5,
            "{x} exported as {e}, deforms to {want}"
        );
    }
    assert!(exported[6].distance(src[6]) > 0.4, "the moved corner moved");
    // It re-imports as 24 render vertices again.
    let (again, again_src) = obj::parse(text.as_bytes()).unwrap();
    assert_eq!(again.count_vertices(), 24);
    assert_eq!(again_src.position_count(), 8);
    // The plain exporter would have written one `v` per render vertex: 24, torn.
    let plain = std::env::temp_dir().join(format!("ffd_plain_{}.obj", std::process::id()));
    let (m, _) = obj::parse(SEAMED_CUBE.as_bytes()).unwrap();
    obj::export(&m, &plain).unwrap();
    let (v, _, open) = topology(&std::fs::read_to_string(&plain).unwrap());
    assert_eq!((v, open), (24, 24));
    let _ = std::fs::remove_file(out);
    let _ = std::fs::remove_file(plain);
}

/// The gizmo moves a root-level proxy in world space; the point it stands for must land
/// exactly there, in its rotated, non-uniformly scaled lattice's space.
#[test]
fn a_gizmo_proxy_moves_its_point_in_a_rotated_and_scaled_lattice() {
    use bevy_ffd_examples::demo::proxy::GizmoProxy;
    let mut app = app();
    let (lattice, _) = scene(&mut app);
    let placed = Transform::from_xyz(0.3, -0.2, 0.5)
        .with_rotation(Quat::from_euler(EulerRot::YXZ, 0.7, -0.4, 0.2))
        .with_scale(Vec3::new(1.5, 0.5, 2.0));
    *app.world_mut().get_mut::<Transform>(lattice).unwrap() = placed;
    app.update();
    let p = point(&mut app, UVec3::new(3, 2, 1));
    let world_of = |app: &App| {
        let local = app.world().get::<Transform>(p).unwrap().translation;
        placed.compute_affine().transform_point3(local)
    };
    let start = world_of(&app);
    let (proxy, t) = GizmoProxy::new(p, start);
    let proxy = app.world_mut().spawn((proxy, t)).id();
    app.update();
    assert_eq!(
        app.world().get::<Transform>(proxy).unwrap().translation,
        start
    );
    // The gizmo drags the proxy by a world-space delta.
    let delta = Vec3::new(0.25, 0.4, -0.1);
    app.world_mut()
        .get_mut::<Transform>(proxy)
        .unwrap()
        .translation += delta;
    app.update();
    let d = world_of(&app).distance(start + delta);
    assert!(d < 1e-5, "the point is {d} away from the proxy");
    // An undo moves the point back: the proxy follows it.
    press(&mut app, &[KeyCode::ControlLeft, KeyCode::KeyZ]);
    app.update();
    let back = app.world().get::<Transform>(proxy).unwrap().translation;
    assert!(back.distance(world_of(&app)) < 1e-5);
}

#[test]
fn start_basis_weights_the_top_layer_once_the_points_exist() {
    use bevy_ffd_examples::demo::cli::BasisChoice;
    use bevy_ffd_examples::demo::startup::{BasisStep, StartBasis, start_basis};
    let mut app = app();
    app.insert_resource(StartBasis::new(BasisChoice::Nurbs))
        .add_systems(Update, start_basis);
    let (lattice, _) = scene(&mut app);
    assert_eq!(app.world().resource::<StartBasis>().step, BasisStep::Done);
    let mut q = app
        .world_mut()
        .query::<(&FfdControlPoint, &FfdWeight, &ChildOf)>();
    for (p, w, c) in q.iter(app.world()) {
        assert_eq!(c.parent(), lattice);
        assert_eq!(w.0, if p.index.y == 3 { 3.0 } else { 1.0 }, "{:?}", p.index);
    }
}

#[test]
fn poses_save_and_load_through_file_commands() {
    use bevy_ffd_examples::demo::DemoState;
    use bevy_ffd_examples::demo::files::FileCommand;
    let mut app = app();
    let (lattice, model) = scene(&mut app);
    let dir = std::env::temp_dir().join(format!("bevy_ffd_pose_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bent.pose.ron");
    let p = point(&mut app, UVec3::new(3, 3, 3));
    app.world_mut().get_mut::<Transform>(p).unwrap().translation += Vec3::new(0.3, 0.2, 0.1);
    app.update();
    let bent = positions(&app, model);
    let moved_to = app.world().get::<Transform>(p).unwrap().translation;
    app.world_mut()
        .write_message(FileCommand::SavePose(file.clone()));
    app.update();
    let message = app.world().resource::<DemoState>().message.clone().unwrap();
    assert!(message.starts_with("Saved the pose"), "{message}");
    app.world_mut().trigger(FfdReset { entity: lattice });
    app.update();
    assert_ne!(positions(&app, model), bent);
    app.world_mut()
        .write_message(FileCommand::LoadPose(file.clone()));
    app.update();
    app.update();
    let at = app.world().get::<Transform>(p).unwrap().translation;
    assert!(at.distance(moved_to) < 1e-5, "{at} vs {moved_to}");
    let d = positions(&app, model)
        .iter()
        .zip(&bent)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f32::max);
    assert!(d < 1e-5, "the loaded pose deforms differently by {d}");
    // A file that is not there: a message, nothing moves.
    app.world_mut()
        .write_message(FileCommand::LoadPose(dir.join("missing.pose.ron")));
    app.update();
    let message = app.world().resource::<DemoState>().message.clone().unwrap();
    assert!(message.starts_with("cannot read"), "{message}");
    assert_eq!(app.world().get::<Transform>(p).unwrap().translation, at);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn opening_a_wide_model_frames_it_and_its_lattice() {
    use bevy::camera::CameraProjection;
    use bevy_ffd_examples::demo::files::FileCommand;
    use bevy_ffd_examples::demo::view::{FrameRequest, distance_to_show};
    let mut app = app();
    scene(&mut app);
    app.update();
    // A box 2.7 wide (as Blender's Suzanne), off-centre.
    let dir = std::env::temp_dir().join(format!("ffd_frame_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("wide.obj");
    let wide = SEAMED_CUBE
        .lines()
        .map(|l| match l.strip_prefix("v ") {
            Some(xyz) => {
                let v: Vec<f32> = xyz.split_whitespace().map(|x| x.parse().unwrap()).collect();
                format!("v {} {} {}", 1.35 * v[0] + 0.5, 0.9 * v[1], 0.7 * v[2])
            }
            None => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&file, wide).unwrap();
    app.world_mut()
        .write_message(FileCommand::Open(file.clone()));
    app.update();
    let sphere = app
        .world()
        .resource::<FrameRequest>()
        .0
        .expect("no framing");
    // The model's box is x −0.85..1.85, y ±0.9, z ±0.7; the demo's lattice pads it by
    // 0.05 × 2.7 on each side; the model sits at the origin, unscaled.
    let (lo, hi) = (Vec3::new(-0.85, -0.9, -0.7), Vec3::new(1.85, 0.9, 0.7));
    let pad = 0.05 * 2.7;
    let (lo, hi) = (lo - pad, hi + pad);
    assert!(sphere.center.distance(0.5 * (lo + hi)) < 1e-5);
    assert!((sphere.radius - 0.5 * (hi - lo).length()).abs() < 1e-5);
    // From the distance asked, in any direction, every corner is in view (NDC in ±1).
    let projection = PerspectiveProjection {
        aspect_ratio: 16.0 / 9.0,
        ..default()
    };
    let d = distance_to_show(sphere, projection.fov, projection.aspect_ratio, 0.1);
    for dir in [
        Vec3::Z,
        Vec3::X,
        Vec3::new(1.0, 0.6, -0.4).normalize(),
        Vec3::Y * 0.99 + Vec3::Z * 0.1,
    ] {
        let eye =
            Transform::from_translation(sphere.center + dir * d).looking_at(sphere.center, Vec3::Y);
        let clip = projection.get_clip_from_view() * eye.to_matrix().inverse();
        for i in 0..8 {
            let corner = Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            let ndc = clip.project_point3(corner);
            assert!(
                ndc.x.abs() <= 1.0 && ndc.y.abs() <= 1.0,
                "{dir} {corner}: {ndc}"
            );
        }
    }
    // And not from much farther than needed: the sphere fills ≥ 80 % of the narrower half-angle.
    let half = 0.5 * projection.fov;
    assert!((sphere.radius / d).asin() > 0.8 * half);
    std::fs::remove_dir_all(dir).ok();
}
