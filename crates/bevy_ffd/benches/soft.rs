//! Soft lattices in avian3d (`FfdPhysicsPlugin`): the plugin's own time (`FfdCpuTime`,
//! avian's own steps not counted) per frame of one fixed step, beside baselines in the
//! same run:
//!
//! - `soft_bodies/200_awake`: 200 soft props (4×4×4 points, a 325-vertex sphere each) in
//!   flight without gravity, each hit every frame so that all wobble: one step each, the
//!   contacts pass, the colliders' check, and every mesh deformed anew;
//! - `soft_bodies/200_springs`: the same props with `FfdSpring` instead, their lattices
//!   moved every frame (the secondary motion the crate had before);
//! - `soft_bodies/1000_asleep`: 1,000 soft props that avian has asleep;
//! - `soft_bodies/1000_idle_lattices`: 1,000 plain lattices, nothing moving.
//!
//! `cargo bench -p bevy_ffd --bench soft`

use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_ffd::avian3d::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::{add_mesh, headless_app_with, plugin_time, sphere};
use bevy_ffd::{FfdPhysicsPlugin, FfdSoftBody};
use criterion::{Criterion, criterion_group, criterion_main};
use std::time::Duration;

/// What each prop's lattice carries.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Soft,
    Spring,
    Plain,
}

/// `n` props in a grid 3 m apart, no gravity, one fixed step per frame.
fn scene(n: usize, kind: Kind) -> (App, Vec<Entity>) {
    let mut app = headless_app_with((PhysicsPlugins::default(), FfdPhysicsPlugin));
    app.insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_nanos(
        15_625_000,
    )))
    .insert_resource(Gravity(Vec3::ZERO));
    let mesh = add_mesh(&mut app, sphere());
    let side = (n as f32).sqrt().ceil() as usize;
    let lattices = (0..n)
        .map(|i| {
            let at = Vec3::new((i % side) as f32, 0.0, (i / side) as f32) * 3.0;
            let mut e = app.world_mut().spawn((
                FfdLattice::new(UVec3::splat(3)),
                Transform::from_translation(at),
            ));
            match kind {
                Kind::Soft => e.insert(FfdSoftBody::default()),
                Kind::Spring => e.insert(FfdSpring::default()),
                Kind::Plain => &mut e,
            };
            let lattice = e.id();
            app.world_mut()
                .spawn((Mesh3d(mesh.clone()), FfdTarget(lattice), ChildOf(lattice)));
            lattice
        })
        .collect();
    for _ in 0..3 {
        app.update();
    }
    (app, lattices)
}

/// Hits every body on its top, a little differently each frame.
fn hit_all(app: &mut App, lattices: &[Entity], frame: &mut u32) {
    *frame += 1;
    let push = Vec3::new(0.0, -0.02, 0.01 * ((*frame % 7) as f32 - 3.0));
    for &l in lattices {
        let at = app.world().get::<Transform>(l).unwrap().translation + Vec3::Y;
        app.world_mut()
            .get_mut::<FfdSoftBody>(l)
            .unwrap()
            .hit(at, push);
    }
    app.update();
}

/// Moves every lattice a little (its springs then lag and wobble).
fn move_all(app: &mut App, lattices: &[Entity], frame: &mut u32) {
    *frame += 1;
    let dy = 0.01 * ((*frame % 20) as f32 - 10.0).signum();
    for &l in lattices {
        app.world_mut()
            .get_mut::<Transform>(l)
            .unwrap()
            .translation
            .y += dy;
    }
    app.update();
}

fn soft_bodies(c: &mut Criterion) {
    let mut g = c.benchmark_group("soft_bodies");
    let (mut app, lattices) = scene(200, Kind::Soft);
    let mut frame = 0;
    for _ in 0..10 {
        hit_all(&mut app, &lattices, &mut frame);
    }
    g.bench_function("200_awake", |b| {
        b.iter_custom(|iters| {
            plugin_time(&mut app, iters, |app| hit_all(app, &lattices, &mut frame))
        })
    });
    drop(app);
    let (mut app, lattices) = scene(200, Kind::Spring);
    g.bench_function("200_springs", |b| {
        b.iter_custom(|iters| {
            plugin_time(&mut app, iters, |app| move_all(app, &lattices, &mut frame))
        })
    });
    drop(app);
    // At rest without gravity: avian puts them to sleep once calm for half a second.
    let (mut app, lattices) = scene(1000, Kind::Soft);
    for _ in 0..100 {
        app.update();
    }
    assert!(
        lattices
            .iter()
            .all(|l| app.world().get::<FfdSoftBody>(*l).unwrap().is_asleep())
    );
    g.bench_function("1000_asleep", |b| {
        b.iter_custom(|iters| plugin_time(&mut app, iters, |app| app.update()))
    });
    drop(app);
    let (mut app, _) = scene(1000, Kind::Plain);
    g.bench_function("1000_idle_lattices", |b| {
        b.iter_custom(|iters| plugin_time(&mut app, iters, |app| app.update()))
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    targets = soft_bodies
}
criterion_main!(benches);
