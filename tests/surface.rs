//! Headless tests of the demo's surface drag, pins, volume readout and volume colours.

use bevy::math::Ray3d;
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd_examples::demo::History;
use bevy_ffd_examples::demo::surface::{SurfaceDrag, SurfacePointer, ray_hit};
use bevy_ffd_examples::demo::volume::{VolumeReadout, volume_color};

mod support;
use support::{app, scene};

const VIEWPORT: Vec2 = Vec2::new(1280.0, 720.0);

/// A camera at (0.4, 0.3, 5) looking at the origin, as the example would report it.
fn pointer(cursor: Vec2, pressed: bool, just_pressed: bool) -> SurfacePointer {
    let eye = Vec3::new(0.4, 0.3, 5.0);
    let view = Mat4::look_at_rh(eye, Vec3::ZERO, Vec3::Y);
    let proj = Mat4::perspective_rh(0.8, VIEWPORT.x / VIEWPORT.y, 0.1, 100.0);
    let vp = proj * view;
    let ndc = Vec2::new(
        cursor.x / VIEWPORT.x * 2.0 - 1.0,
        1.0 - cursor.y / VIEWPORT.y * 2.0,
    );
    let far = vp.inverse().project_point3(ndc.extend(0.5));
    SurfacePointer {
        ray: Some(Ray3d::new(eye, Dir3::new(far - eye).unwrap())),
        cursor,
        pressed,
        just_pressed,
        alt: true,
        forward: (Vec3::ZERO - eye).normalize(),
        view_projection: vp,
        viewport: VIEWPORT,
    }
}

fn set_pointer(app: &mut App, p: SurfacePointer) {
    app.insert_resource(p);
    app.update();
}

/// Alt-drags from `from` along `path`, then releases; returns the drag's report.
fn drag(app: &mut App, from: Vec2, path: &[Vec2]) -> (f32, f32, u32) {
    set_pointer(app, pointer(from, true, true));
    for c in path {
        set_pointer(app, pointer(*c, true, false));
    }
    set_pointer(app, pointer(*path.last().unwrap(), true, false)); // measured, not re-solved
    set_pointer(app, pointer(*path.last().unwrap(), false, false));
    let d = app.world().resource::<SurfaceDrag>();
    (d.max_error_px, d.max_image_error_px, d.frames)
}

fn path(from: Vec2, to: Vec2, steps: usize) -> Vec<Vec2> {
    (1..=steps)
        .map(|k| from.lerp(to, k as f32 / steps as f32))
        .collect()
}

#[test]
fn an_alt_drag_keeps_the_grabbed_point_under_the_cursor() {
    let mut app = app();
    let (lattice, _) = scene(&mut app);
    let start = VIEWPORT / 2.0 + Vec2::new(-40.0, 30.0);
    let end = start + Vec2::new(150.0, -90.0);
    let (rendered, solved, frames) = drag(&mut app, start, &path(start, end, 12));
    // Each frame after the press is measured: the path, the still frame, the release.
    assert_eq!(frames, 14);
    // The FFD image of the grabbed point is on the cursor to rounding; the rendered
    // (flat) triangle's point within a fraction of a pixel.
    assert!(
        solved < 0.01,
        "grabbed point solved {solved} px from the cursor"
    );
    assert!(
        rendered < 0.5,
        "grabbed point rendered {rendered} px from the cursor"
    );
    // The lattice really moved, and one undo step was recorded for the whole drag.
    let l = app
        .world()
        .get::<FfdLatticeState>(lattice)
        .unwrap()
        .control_lattice()
        .unwrap()
        .clone();
    assert!(!l.is_undeformed());
    assert_eq!(app.world().resource::<History>().undo_steps(), 1);
    assert!(!app.world().resource::<SurfaceDrag>().is_grabbing());
}

#[test]
fn without_alt_or_surface_mode_a_left_drag_grabs_nothing() {
    let mut app = app();
    let (lattice, _) = scene(&mut app);
    let start = VIEWPORT / 2.0;
    let mut p = pointer(start, true, true);
    p.alt = false;
    set_pointer(&mut app, p);
    let mut p = pointer(start + Vec2::new(100.0, 0.0), true, false);
    p.alt = false;
    set_pointer(&mut app, p);
    assert!(!app.world().resource::<SurfaceDrag>().is_grabbing());
    let state = app.world().get::<FfdLatticeState>(lattice).unwrap();
    assert!(state.control_lattice().unwrap().is_undeformed());
}

#[test]
fn pinned_points_stay_and_keep_volume_holds_the_volume_while_dragging() {
    let mut app = app();
    let (lattice, _) = scene(&mut app);
    app.world_mut().entity_mut(lattice).insert(FfdKeepVolume);
    let mut q = app
        .world_mut()
        .query::<(Entity, &FfdControlPoint, &Transform)>();
    let (pin, pin_at) = q
        .iter(app.world())
        .find(|(_, p, _)| p.index == UVec3::new(3, 3, 3))
        .map(|(e, _, t)| (e, t.translation))
        .unwrap();
    app.world_mut().entity_mut(pin).insert(FfdPinned);
    app.update();
    let start = VIEWPORT / 2.0 + Vec2::new(20.0, -20.0);
    let end = start + Vec2::new(120.0, -100.0);
    set_pointer(&mut app, pointer(start, true, true));
    for c in path(start, end, 8) {
        set_pointer(&mut app, pointer(c, true, false));
        let v = *app.world().resource::<VolumeReadout>();
        assert!(
            (v.percent() - 100.0).abs() < 0.01,
            "volume {:.4} % while dragging",
            v.percent()
        );
    }
    set_pointer(&mut app, pointer(end, true, false));
    let d = app.world().resource::<SurfaceDrag>();
    assert!(d.max_image_error_px < 0.01, "{} px", d.max_image_error_px);
    assert!(d.max_error_px < 0.5, "{} px", d.max_error_px);
    let at = app.world().get::<Transform>(pin).unwrap().translation;
    assert_eq!(at, pin_at);
}

#[test]
fn ray_hit_finds_the_nearest_triangle_with_bevy_barycentrics() {
    let positions = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, -2.0],
        [1.0, 0.0, -2.0],
        [0.0, 1.0, -2.0],
    ];
    let ray = Ray3d::new(Vec3::new(0.25, 0.5, 3.0), Dir3::NEG_Z);
    // Far triangle listed first: the near one (index 1) wins.
    let (t, b, d) = ray_hit(ray, &positions, &[3, 4, 5, 0, 1, 2]).unwrap();
    assert_eq!(t, 1);
    assert!((b - Vec3::new(0.25, 0.25, 0.5)).length() < 1e-6, "{b}");
    assert!((d - 3.0).abs() < 1e-6);
    assert_eq!(ray_hit(ray, &positions, &[0, 1, 9]), None);
}

#[test]
fn volume_colours_are_white_at_one_blue_squashed_red_stretched_black_folded() {
    let near = |det: f32, want: [f32; 4]| {
        let got = volume_color(det);
        assert!(
            got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-6),
            "det {det}: {got:?}, expected {want:?}"
        );
    };
    let (white, blue, red, black) = (
        [1.0, 1.0, 1.0, 1.0],
        [0.05, 0.2, 1.0, 1.0],
        [1.0, 0.08, 0.05, 1.0],
        [0.0, 0.0, 0.0, 1.0],
    );
    near(1.0, white);
    near(0.5, blue);
    near(0.1, blue);
    near(1.5, red);
    near(2.0, red);
    near(0.0, black);
    near(-0.3, black);
    near(f32::NAN, black);
    // Halfway (in log2, ×2^¼) is halfway between white and red.
    near(2f32.powf(0.25), [1.0, 0.54, 0.525, 1.0]);
}
