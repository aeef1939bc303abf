//! Soft lattices without a physics engine (`FfdSoftBody` hit by the game): a hit squashes
//! the side it lands on and only deforms, the body settles back and sleeps (then costs
//! nothing), plasticity keeps a dent above the yield and none below, refused settings are
//! a problem raised once and cleared, two runs are identical, and the mesh is always the
//! FFD of what the body shows. Headless, one fixed step per frame.

use std::time::Duration;

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_ffd::ffd_core::soft::Plasticity;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{FfdSoftBody, ProblemKind};

/// One frame is one fixed step (Bevy's default 64 Hz).
fn app() -> App {
    let mut app = headless_app();
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_nanos(
        15_625_000,
    )));
    app
}

/// A sphere in a 4×4×4-point lattice made soft with `body` (the lattice box is the
/// sphere's, from −1 to 1).
fn soft_sphere(app: &mut App, body: FfdSoftBody) -> (Entity, Entity, Vec<Vec3>) {
    let (lattice, mesh, source) = bound_sphere(app, FfdLattice::new(UVec3::splat(3)));
    app.world_mut().entity_mut(lattice).insert(body);
    app.update();
    (lattice, mesh, positions(app, &source))
}

fn body(app: &App, lattice: Entity) -> &FfdSoftBody {
    app.world().get::<FfdSoftBody>(lattice).unwrap()
}

fn hit(app: &mut App, lattice: Entity, point: Vec3, impulse: Vec3) {
    app.world_mut()
        .get_mut::<FfdSoftBody>(lattice)
        .unwrap()
        .hit(point, impulse);
}

/// The mesh's height (its vertices' extent along y).
fn height(app: &App, mesh: Entity) -> f32 {
    let p = positions(app, &mesh_handle(app, mesh));
    let (lo, hi) = p.iter().fold((f32::MAX, f32::MIN), |(lo, hi), v| {
        (lo.min(v.y), hi.max(v.y))
    });
    hi - lo
}

/// Runs frames until the body sleeps (at most `limit`): how many it took.
fn until_asleep(app: &mut App, lattice: Entity, limit: usize) -> usize {
    for n in 0..limit {
        if body(app, lattice).is_asleep() {
            return n;
        }
        app.update();
    }
    panic!("still awake after {limit} frames");
}

#[test]
fn a_hit_squashes_only_deforms_then_settles_and_sleeps() {
    let mut app = app();
    let (lattice, mesh, rest) = soft_sphere(&mut app, FfdSoftBody::default());
    assert!(body(&app, lattice).is_asleep(), "no step before a hit");
    let rest_height = height(&app, mesh);
    // Straight down on the top.
    hit(&mut app, lattice, Vec3::Y, Vec3::new(0.0, -0.5, 0.0));
    let mut lowest = rest_height;
    for _ in 0..20 {
        app.update();
        let sim = body(&app, lattice).simulation().unwrap();
        // Only deforms: no momentum, linear or angular, is left in the lattice's frame.
        let c = sim.centre_of_mass();
        let l = sim
            .positions()
            .iter()
            .zip(sim.velocities())
            .zip(sim.masses())
            .fold(Vec3::ZERO, |s, ((x, v), m)| s + (*x - c).cross(*v) * *m);
        assert!(sim.linear_momentum().length() < 1e-5 && l.length() < 1e-5);
        assert!(
            c.length() < 1e-5,
            "the body stays where its lattice is: {c}"
        );
        // The mesh is the FFD of what the lattice shows.
        let shown = predicted(&app, lattice, mesh, &rest);
        assert!(max_distance(&positions(&app, &mesh_handle(&app, mesh)), &shown) < 1e-5);
        lowest = lowest.min(height(&app, mesh));
    }
    assert!(
        lowest < rest_height - 0.05,
        "squashed: {lowest} vs {rest_height}"
    );
    let frames = until_asleep(&mut app, lattice, 64 * 10);
    assert!(frames < 64 * 6, "asleep after {frames} frames");
    // Back to its shape (elastic), and asleep it publishes nothing.
    let settled = height(&app, mesh);
    assert!(
        (settled - rest_height).abs() < 1e-5,
        "{settled} vs {rest_height}"
    );
    let version = lattice_state(&app, lattice).version();
    for _ in 0..10 {
        app.update();
    }
    assert_eq!(lattice_state(&app, lattice).version(), version);
    assert_eq!(body(&app, lattice).dent(), 0.0);
}

/// The squash grows with the hit, and plasticity keeps a dent above its yield only: below
/// it the rest shape stays exactly, above it the dent stays after the body sleeps.
#[test]
fn dents_stay_above_the_yield_only() {
    let plastic = Plasticity {
        yield_strain: 0.15,
        creep: 40.0,
        max: 0.5,
    };
    let mut squash = Vec::new();
    for j in [0.05, 0.2, 0.8, 2.0, 4.0] {
        let mut app = app();
        let (lattice, mesh, rest) = soft_sphere(
            &mut app,
            FfdSoftBody::new(0.3, 3.0).with_plasticity(plastic),
        );
        let rest_height = height(&app, mesh);
        hit(&mut app, lattice, Vec3::Y, Vec3::new(0.0, -j, 0.0));
        let mut lowest = rest_height;
        for _ in 0..30 {
            app.update();
            lowest = lowest.min(height(&app, mesh));
        }
        squash.push(rest_height - lowest);
        until_asleep(&mut app, lattice, 64 * 20);
        let (dent, settled) = (body(&app, lattice).dent(), rest_height - height(&app, mesh));
        // (Measured: squash 0.009, 0.034, 0.14, 0.36, 0.71 of a height of 2; dents 0, 0,
        // 0.004, 0.20, 0.32.)
        if j <= 0.2 {
            assert_eq!(dent, 0.0, "below the yield: no dent");
            assert!(settled.abs() < 1e-4, "{settled}");
        } else if j >= 2.0 {
            assert!(
                dent > 0.1 && settled > 0.05,
                "dent {dent}, height lost {settled}"
            );
            // At most `max` spacings (the spacing is 2/3).
            assert!(dent <= 0.5 * (2.0 / 3.0) + 1e-4, "{dent}");
        }
        // The dent stays: asleep, and the mesh is the FFD of the dented rest shape.
        for _ in 0..64 {
            app.update();
        }
        assert_eq!(body(&app, lattice).dent(), dent);
        assert!(body(&app, lattice).is_asleep());
        let sim = body(&app, lattice).simulation().unwrap();
        let moved: Vec<Vec3> = sim.rest().to_vec();
        let mut dented = lattice_state(&app, lattice)
            .control_lattice()
            .unwrap()
            .clone();
        dented.points_mut().copy_from_slice(&moved);
        let want: Vec<Vec3> = rest.iter().map(|p| dented.deform_point(*p)).collect();
        assert!(max_distance(&positions(&app, &mesh_handle(&app, mesh)), &want) < 1e-5);
    }
    assert!(squash.windows(2).all(|w| w[1] > w[0]), "{squash:?}");
}

#[test]
fn refused_settings_are_a_problem_until_fixed() {
    let mut app = app();
    let (lattice, mesh, rest) = soft_sphere(&mut app, FfdSoftBody::default());
    hit(&mut app, lattice, Vec3::Y, Vec3::new(0.0, -0.5, 0.0));
    app.update();
    app.update();
    for bad in [
        FfdSoftBody::new(f32::NAN, 2.0),
        FfdSoftBody::new(0.5, -1.0),
        FfdSoftBody::default().with_mass(0.0),
        FfdSoftBody::new(7.0, 2.0),
    ] {
        app.world_mut().entity_mut(lattice).insert(bad);
        app.update();
        app.update();
        let problems = app.world().resource::<FfdProblems>();
        assert!(problems.get(lattice, ProblemKind::BadSoftBody).is_some());
        // Shown as its control points: the mesh at rest.
        assert!(max_distance(&positions(&app, &mesh_handle(&app, mesh)), &rest) < 1e-5);
    }
    app.world_mut()
        .entity_mut(lattice)
        .insert(FfdSoftBody::default());
    app.update();
    let problems = app.world().resource::<FfdProblems>();
    assert!(problems.get(lattice, ProblemKind::BadSoftBody).is_none());
    hit(&mut app, lattice, Vec3::Y, Vec3::new(0.0, -0.5, 0.0));
    app.update();
    app.update();
    assert!(!body(&app, lattice).is_asleep());
    assert!(max_distance(&positions(&app, &mesh_handle(&app, mesh)), &rest) > 1e-3);
}

/// Two runs of 1,000 steps with the same hits end bit for bit alike; `FfdReset` takes the
/// dents away.
#[test]
fn runs_repeat_exactly_and_reset_takes_the_dents() {
    let run = || {
        let mut app = app();
        let body = FfdSoftBody::new(0.4, 1.0).with_plasticity(Plasticity {
            yield_strain: 0.1,
            creep: 20.0,
            max: 0.4,
        });
        let (lattice, mesh, rest) = soft_sphere(&mut app, body);
        for i in 0..1000 {
            if i % 97 == 0 {
                let at = Vec3::new((i % 5) as f32 * 0.3 - 0.6, 1.0, 0.2);
                hit(&mut app, lattice, at, Vec3::new(0.1, -1.0, 0.05));
            }
            app.update();
        }
        let sim = app
            .world()
            .get::<FfdSoftBody>(lattice)
            .unwrap()
            .simulation()
            .unwrap()
            .clone();
        (app, lattice, mesh, rest, sim)
    };
    let (mut app, lattice, mesh, rest, a) = run();
    let (_, _, _, _, b) = run();
    assert_eq!(a.positions(), b.positions());
    assert_eq!(a.velocities(), b.velocities());
    assert_eq!(a.rest(), b.rest());
    assert!(body(&app, lattice).dent() > 0.01);
    app.world_mut().trigger(FfdReset { entity: lattice });
    app.update();
    app.update();
    assert_eq!(body(&app, lattice).dent(), 0.0);
    assert!(max_distance(&positions(&app, &mesh_handle(&app, mesh)), &rest) < 1e-5);
}

/// A soft lattice deforms a mesh it is a layer of (over an `FfdTarget` lattice at rest)
/// exactly as it deforms a mesh bound to it alone: the body only changes the shape its
/// lattice shows, which every configuration reads.
#[test]
fn a_soft_layer_deforms_as_a_soft_lattice_does() {
    let mut app = app();
    let (lattice, alone, rest) = soft_sphere(&mut app, FfdSoftBody::new(0.3, 1.0));
    let source = add_mesh(&mut app, sphere());
    let under = app.world_mut().spawn(FfdLattice::new(UVec3::splat(2))).id();
    let layered = app
        .world_mut()
        .spawn((Mesh3d(source), FfdTarget(under)))
        .id();
    app.world_mut().spawn((
        bevy_ffd::FfdLayer::new(lattice),
        bevy_ffd::FfdLayerOf(layered),
    ));
    app.update();
    app.update();
    hit(
        &mut app,
        lattice,
        Vec3::new(0.3, 1.0, 0.0),
        Vec3::new(0.0, -0.6, 0.2),
    );
    let mut moved = 0.0f32;
    for _ in 0..12 {
        app.update();
        let (a, b) = (
            positions(&app, &mesh_handle(&app, alone)),
            positions(&app, &mesh_handle(&app, layered)),
        );
        assert!(max_distance(&a, &b) < 1e-5, "{}", max_distance(&a, &b));
        moved = moved.max(max_distance(&a, &rest));
    }
    assert!(moved > 0.05, "the hit deformed both: {moved}");
}

/// A soft lattice on a skinned mesh (the two-joint bar of `testing::rig`, one joint
/// turned): before skinning (the lattice in bind space) the copy is F(X) with F the lattice
/// the body shows, rebuilt by hand; after skinning (a world lattice, the CPU path) the
/// drawn vertex is F of the literally skinned vertex. Every frame while it wobbles.
#[test]
fn a_soft_lattice_deforms_skinned_meshes_before_and_after_skinning() {
    use bevy::math::Affine3A;
    for after in [false, true] {
        let mut app = app();
        let rig = if after {
            rig(
                &mut app,
                Transform::from_xyz(-1.0, 0.5, 2.0).with_rotation(Quat::from_rotation_y(0.6)),
                Transform::from_xyz(0.5, 0.0, 0.0),
            )
        } else {
            rig(
                &mut app,
                Transform::from_xyz(4.0, 0.0, 0.0),
                Transform::from_xyz(4.0, 0.0, 0.0),
            )
        };
        let lattice = if after {
            world_lattice(&mut app)
        } else {
            bind_space_lattice(&mut app, &rig)
        };
        let mut target = app.world_mut().entity_mut(rig.mesh);
        target.insert(FfdTarget(lattice));
        if after {
            target.insert((FfdSkinning::AfterSkinning, FfdDeformOn::Cpu));
        }
        app.world_mut()
            .entity_mut(lattice)
            .insert(FfdSoftBody::new(0.3, 1.0));
        app.update();
        move_point(
            &mut app,
            lattice,
            UVec3::new(2, 2, 1),
            Vec3::new(0.2, 0.1, -0.1),
        );
        app.world_mut()
            .get_mut::<Transform>(rig.joints[1])
            .unwrap()
            .rotation = Quat::from_rotation_z(0.5);
        app.update();
        let to_world =
            |app: &App, e: Entity| app.world().get::<GlobalTransform>(e).unwrap().affine();
        let top = to_world(&app, lattice).transform_point3(Vec3::new(0.2, 0.5, 0.0));
        hit(&mut app, lattice, top, Vec3::new(0.1, -0.5, 0.2));
        let mut wobble = 0.0f32;
        for _ in 0..8 {
            app.update();
            let control = lattice_state(&app, lattice)
                .control_lattice()
                .unwrap()
                .clone();
            let (f, w) = with_soft_displacements(&app, lattice, control);
            wobble = wobble.max(w);
            let copy = positions(&app, &mesh_handle(&app, rig.mesh));
            let (expected, drawn): (Vec<Vec3>, Vec<Vec3>) = if after {
                // Drawn where the mesh entity is: F(Σ wₖ Mₖ X) in the world.
                let l: Affine3A = to_world(&app, lattice);
                let m = to_world(&app, rig.mesh);
                let expected = posed(&app, &rig)
                    .iter()
                    .map(|x| l.transform_point3(f.deform_point(l.inverse().transform_point3(*x))))
                    .collect();
                (
                    expected,
                    copy.iter().map(|p| m.transform_point3(*p)).collect(),
                )
            } else {
                // The copy in bind space: F(X), for Bevy's skinning to pose.
                let to_lattice = mesh_to_lattice(&app, lattice, rig.mesh);
                let expected = positions(&app, &rig.source)
                    .iter()
                    .map(|x| {
                        let y = f.deform_point(to_lattice.transform_point3(*x));
                        to_lattice.inverse().transform_point3(y)
                    })
                    .collect();
                (expected, copy)
            };
            let d = max_distance(&drawn, &expected);
            assert!(d < 2e-5, "after skinning: {after}: off by {d}");
        }
        assert!(
            wobble > 1e-2,
            "after skinning: {after}: the hit deformed it ({wobble})"
        );
    }
}
