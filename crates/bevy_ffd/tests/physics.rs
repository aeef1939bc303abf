//! Soft lattices in avian3d (`FfdPhysicsPlugin`), headless under `MinimalPlugins`, one
//! fixed step per frame: a body dropped on a floor lands, squashes, comes to rest on it
//! and sleeps; in free flight the points keep their momentum; the squash grows with the
//! impact speed, a soft landing leaves no dent and a hard one a dent that stays; two runs
//! are identical; a sleeping body publishes nothing.
#![cfg(feature = "physics")]

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_ffd::avian3d::prelude::*;
use bevy_ffd::ffd_core::soft::Plasticity;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{FfdPhysicsPlugin, FfdSoftBody};

/// 64 Hz: one frame is one fixed step.
const H: f32 = 1.0 / 64.0;

fn app() -> App {
    let mut app = headless_app_with((PhysicsPlugins::default(), FfdPhysicsPlugin));
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_nanos(
        15_625_000,
    )));
    app
}

/// A floor (the plane y = 0) and a soft sphere (a 4×4×4-point lattice around a unit
/// sphere, the mesh its child) with its centre at `height`, falling at `speed`.
fn drop(app: &mut App, body: FfdSoftBody, height: f32, speed: f32) -> (Entity, Entity) {
    app.world_mut()
        .spawn((RigidBody::Static, Collider::half_space(Vec3::Y)));
    let source = add_mesh(app, sphere());
    let lattice = app
        .world_mut()
        .spawn((
            FfdLattice::new(UVec3::splat(3)).with_frame(FfdFrame::Fit { padding: 0.0 }),
            body,
            Transform::from_xyz(0.0, height, 0.0),
            LinearVelocity(Vec3::new(0.0, -speed, 0.0)),
        ))
        .id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source), FfdTarget(lattice), ChildOf(lattice)))
        .id();
    app.update();
    app.update();
    (lattice, mesh)
}

fn body(app: &App, lattice: Entity) -> &FfdSoftBody {
    app.world().get::<FfdSoftBody>(lattice).unwrap()
}

/// The points the lattice shows, in world space.
fn world_points(app: &App, lattice: Entity) -> Vec<Vec3> {
    let to_world = app
        .world()
        .get::<GlobalTransform>(lattice)
        .unwrap()
        .affine();
    lattice_state(app, lattice)
        .lattice()
        .unwrap()
        .points()
        .iter()
        .map(|p| to_world.transform_point3(*p))
        .collect()
}

/// The deformed mesh's vertices in world space.
fn world_vertices(app: &App, mesh: Entity) -> Vec<Vec3> {
    let to_world = app.world().get::<GlobalTransform>(mesh).unwrap().affine();
    positions(app, &mesh_handle(app, mesh))
        .iter()
        .map(|p| to_world.transform_point3(*p))
        .collect()
}

/// The shown lattice's height over its rest height (1 at rest, < 1 squashed), in its
/// own frame.
fn squash(app: &App, lattice: Entity) -> f32 {
    let l = lattice_state(app, lattice).lattice().unwrap();
    let (lo, hi) = l.points().iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| {
        (lo.min(p.y), hi.max(p.y))
    });
    (hi - lo) / 2.0
}

fn lowest(points: &[Vec3]) -> f32 {
    points.iter().map(|p| p.y).fold(f32::MAX, f32::min)
}

/// Dropped from 1 m above its resting height: lands, squashes, rests on the floor (no
/// control point and no vertex more than 2 cm below it at any time), sleeps within 6 s.
#[test]
fn a_dropped_body_lands_squashes_rests_and_sleeps() {
    let mut app = app();
    let (lattice, mesh) = drop(&mut app, FfdSoftBody::default(), 2.0, 0.0);
    let (mut least, mut deepest, mut asleep_at) = (1.0f32, 0.0f32, None);
    for frame in 0..64 * 8 {
        app.update();
        least = least.min(squash(&app, lattice));
        deepest = deepest
            .max(-lowest(&world_points(&app, lattice)))
            .max(-lowest(&world_vertices(&app, mesh)));
        if asleep_at.is_none() && app.world().get::<Sleeping>(lattice).is_some() {
            asleep_at = Some(frame);
        }
    }
    // (Measured: 6.7 % squash, 3e-5 m below the floor at worst, asleep after 3.6 s,
    // 0.2 mm above the floor at rest.)
    assert!(least < 0.95, "it squashed on landing: {least}");
    assert!(deepest < 1e-3, "sank {deepest} below the floor");
    let asleep_at = asleep_at.expect("asleep within 8 s");
    assert!(asleep_at < 64 * 5, "asleep after {asleep_at} frames");
    assert!(body(&app, lattice).is_asleep());
    // At rest on the floor (the lowest vertex within 1 mm of it), in its rest shape.
    let bottom = lowest(&world_vertices(&app, mesh));
    assert!(bottom.abs() < 1e-3, "{bottom}");
    let sim = body(&app, lattice).simulation().unwrap();
    assert_eq!(sim.positions(), sim.rest());
    // Asleep, it publishes nothing and its collider stays.
    let version = lattice_state(&app, lattice).version();
    for _ in 0..30 {
        app.update();
    }
    assert_eq!(lattice_state(&app, lattice).version(), version);
}

/// In free flight (no gravity, no contact), spinning and wobbling after a hit, the
/// points' linear and angular momentum (world space, velocities by finite differences of
/// the shown points) stay what they were.
#[test]
fn free_flight_keeps_the_points_momentum() {
    let mut app = app();
    app.insert_resource(Gravity(Vec3::ZERO));
    let (lattice, _) = drop(&mut app, FfdSoftBody::new(0.3, 0.5), 10.0, 0.0);
    app.world_mut().entity_mut(lattice).insert((
        LinearVelocity(Vec3::new(1.0, 0.5, -0.3)),
        AngularVelocity(Vec3::new(0.2, 1.0, 0.4)),
    ));
    app.world_mut()
        .get_mut::<FfdSoftBody>(lattice)
        .unwrap()
        .hit(Vec3::new(0.0, 11.0, 0.0), Vec3::new(0.3, -0.4, 0.0));
    let m = 1.0 / 64.0;
    let momentum = |a: &[Vec3], b: &[Vec3]| {
        a.iter()
            .zip(b)
            .fold((Vec3::ZERO, Vec3::ZERO), |(p, l), (x0, x1)| {
                let (v, x) = ((*x1 - *x0) / H, (*x0 + *x1) * 0.5);
                (p + v * m, l + x.cross(v) * m)
            })
    };
    app.update();
    let mut before = world_points(&app, lattice);
    app.update();
    let mut now = world_points(&app, lattice);
    let (p0, l0) = momentum(&before, &now);
    let (mut worst_p, mut worst_l) = (0.0f32, 0.0f32);
    for _ in 0..128 {
        app.update();
        (before, now) = (now, world_points(&app, lattice));
        let (p, l) = momentum(&before, &now);
        worst_p = worst_p.max(p.distance(p0));
        worst_l = worst_l.max(l.distance(l0));
    }
    assert!(body(&app, lattice).simulation().unwrap().kinetic_energy() > 0.0);
    // (Measured: 1e-5 of 1.16 and 0.036 of 10.0.)
    assert!(worst_p < 1e-3 * p0.length(), "{worst_p} of {p0}");
    assert!(worst_l < 0.01 * l0.length(), "{worst_l} of {l0}");
}

/// The landing's squash grows with the impact speed; a tin can (stiff, plastic) keeps no
/// dent from a soft landing and a dent that stays from a hard one.
#[test]
fn harder_landings_squash_more_and_dent_past_the_yield() {
    let can = FfdSoftBody::new(0.6, 6.0).with_plasticity(Plasticity {
        yield_strain: 0.08,
        creep: 60.0,
        max: 0.5,
    });
    let mut squashes = Vec::new();
    for speed in [1.0, 3.0, 6.0, 12.0] {
        let mut app = app();
        let (lattice, _) = drop(&mut app, can.clone(), 1.1, speed);
        let mut least = 1.0f32;
        for _ in 0..64 * 5 {
            app.update();
            least = least.min(squash(&app, lattice));
        }
        squashes.push(1.0 - least);
        let dent = body(&app, lattice).dent();
        // (Measured: squash 2.1, 4.2, 7.8, 15.7 %; dents 0, 0, 0.009, 0.098, of a spacing
        // of 2/3; at most 0.33.)
        if speed <= 3.0 {
            assert_eq!(dent, 0.0, "a soft landing leaves no dent");
            // Settled back into its rest shape (asleep: exactly).
            let sim = body(&app, lattice).simulation().unwrap();
            let off = sim
                .positions()
                .iter()
                .zip(sim.rest())
                .map(|(x, r)| x.distance(*r))
                .fold(0.0f32, f32::max);
            assert!(off < 1e-4, "{off}");
        }
        if speed >= 12.0 {
            assert!(
                dent > 0.05 && dent <= 0.5 * 2.0 / 3.0 + 1e-4,
                "a hard landing dents: {dent}"
            );
            for _ in 0..64 {
                app.update();
            }
            assert_eq!(body(&app, lattice).dent(), dent, "the dent stays");
        }
    }
    assert!(squashes.windows(2).all(|w| w[1] > w[0]), "{squashes:?}");
}

/// Two runs of 1,000 steps from the same inputs end bit for bit alike.
#[test]
fn runs_repeat_exactly() {
    let run = || {
        let mut app = app();
        let (lattice, _) = drop(&mut app, FfdSoftBody::new(0.4, 1.0), 3.0, 2.0);
        for _ in 0..1000 {
            app.update();
        }
        let sim = body(&app, lattice).simulation().unwrap().clone();
        let at = *app.world().get::<Position>(lattice).unwrap();
        (sim.positions().to_vec(), sim.velocities().to_vec(), at)
    };
    assert_eq!(run(), run());
}

/// The mean of `measure(shown point, control point)` over the shown lattice's top layer
/// less its mean over the bottom layer, in the lattice's own frame (points where it
/// gives `None` left out).
fn top_less_bottom(app: &App, lattice: Entity, measure: impl Fn(Vec3, Vec3) -> Option<f32>) -> f32 {
    let state = lattice_state(app, lattice);
    let (shown, control) = (state.lattice().unwrap(), state.control_lattice().unwrap());
    let top = shown.point_dims().y - 1;
    let (mut sum, mut count) = ([0.0f32; 2], [0u32; 2]);
    for i in 0..shown.point_count() {
        let j = shown.ijk_of(i).y;
        let layer = if j == 0 {
            0
        } else if j == top {
            1
        } else {
            continue;
        };
        if let Some(m) = measure(shown.points()[i], control.points()[i]) {
            sum[layer] += m;
            count[layer] += 1;
        }
    }
    sum[1] / count[1] as f32 - sum[0] / count[0] as f32
}

/// The shear along x: how far the top layer runs ahead of the bottom one.
fn shear_x(app: &App, lattice: Entity) -> f32 {
    top_less_bottom(app, lattice, |p, q| Some(p.x - q.x))
}

/// The twist about the up axis: how far (radians, over the points off the axis) the top
/// layer is turned ahead of the bottom one about +y.
fn twist_y(app: &App, lattice: Entity) -> f32 {
    top_less_bottom(app, lattice, |p, q| {
        let (a, b) = (Vec2::new(p.x, p.z), Vec2::new(q.x, q.z));
        // In the (x, z) plane a turn about +y is clockwise (x → −z).
        (b.length() > 1e-3).then(|| -b.angle_to(a))
    })
}

/// A body set moving on the floor (`motion` inserted on it) with friction `mu` on it and
/// on the floor, for two seconds: the largest `measure` while `moving` says it still moves
/// (never negative then: the deformation trails the way friction holds it back), and no
/// vertex below the floor. With friction it then has stopped; it sleeps, and `measure` is
/// 0 at rest.
fn deformed_by_friction(
    mu: f32,
    motion: impl Bundle,
    measure: fn(&App, Entity) -> f32,
    moving: fn(&App, Entity) -> bool,
) -> f32 {
    let mut app = app();
    let (lattice, mesh) = drop(&mut app, FfdSoftBody::default(), 1.01, 0.0);
    app.world_mut()
        .entity_mut(lattice)
        .insert((motion, Friction::new(mu)));
    let floor = app
        .world_mut()
        .query_filtered::<Entity, With<RigidBody>>()
        .iter(app.world())
        .find(|e| *e != lattice)
        .unwrap();
    app.world_mut().entity_mut(floor).insert(Friction::new(mu));
    let (mut most, mut deepest) = (0.0f32, 0.0f32);
    for _ in 0..64 * 2 {
        app.update();
        let m = measure(&app, lattice);
        if moving(&app, lattice) {
            most = most.max(m.abs());
            assert!(m > -1e-4, "μ = {mu}: deformed backwards while moving ({m})");
        }
        deepest = deepest.max(-lowest(&world_vertices(&app, mesh)));
    }
    assert!(deepest < 1e-3, "μ = {mu}: sank {deepest}");
    if mu > 0.0 {
        let still = |app: &App| {
            let w = app.world();
            w.get::<LinearVelocity>(lattice).unwrap().0.length()
                + w.get::<AngularVelocity>(lattice).unwrap().0.length()
        };
        assert!(still(&app) < 0.05, "it stopped: {}", still(&app));
        let asleep = (0..64 * 6).any(|_| {
            app.update();
            app.world().get::<Sleeping>(lattice).is_some()
        });
        assert!(asleep, "it sleeps");
        assert!(measure(&app, lattice).abs() < 1e-4, "undeformed at rest");
    }
    most
}

/// Set sliding along +x on the floor, a body with friction shears: while it slides its
/// top runs ahead of its bottom, as friction holds the bottom back (and once it stops,
/// the top swings back, as a jelly's does); without friction it slides unsheared. Either
/// way it stays on the floor, and with friction it stops, unsheared, and sleeps.
#[test]
fn friction_shears_a_sliding_body() {
    let slide = || LinearVelocity(Vec3::new(3.0, 0.0, 0.0));
    let sliding = |app: &App, e: Entity| app.world().get::<LinearVelocity>(e).unwrap().0.x > 0.5;
    let [with, without] = [0.8, 0.0].map(|mu| deformed_by_friction(mu, slide(), shear_x, sliding));
    // (Measured: 0.0105 of the lattice's height of 2 with μ = 0.8, about μg = 7.8 m/s² of
    // deceleration.)
    println!("shear: with friction {with:.4}, without {without:.4}");
    assert!(with > 0.005, "friction sheared it: {with}");
    assert!(without < 0.1 * with, "without friction: {without}");
}

/// Set spinning about the vertical on the floor, a body with friction twists: while it
/// spins its top turns ahead of its bottom, as friction holds the bottom back; without
/// friction it spins untwisted. With friction it stops, untwisted, and sleeps.
#[test]
fn friction_twists_a_spinning_body() {
    let spin = || AngularVelocity(Vec3::new(0.0, 4.0, 0.0));
    let spinning = |app: &App, e: Entity| app.world().get::<AngularVelocity>(e).unwrap().0.y > 1.0;
    let [with, without] = [0.8, 0.0].map(|mu| deformed_by_friction(mu, spin(), twist_y, spinning));
    // (Measured: 0.056 rad with μ = 0.8.)
    println!("twist: with friction {with:.4} rad, without {without:.4}");
    assert!(with > 0.002, "friction twisted it: {with}");
    assert!(without < 0.1 * with, "without friction: {without}");
}
