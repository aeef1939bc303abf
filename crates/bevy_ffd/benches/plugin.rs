//! Whole frames of a headless app (`app.update()`), beside the `ffd_core` batch cost of
//! the same work, in one run:
//!
//! - a drag of one control point with exact normals, at 2.6k (the demo's ball), 100k and
//!   1M vertices (1M is over the default budget: positions go incrementally), and a
//!   full update (two points move: positions and normals summed) beside `ffd_core`'s
//!   batch of the same work;
//! - a 1M-vertex deformed mesh carried by a moving parent together with its lattice;
//! - an idle frame with 1,000 lattices each bound to one mesh, and the same scene with
//!   one point of every lattice moving;
//! - a 1M-vertex mesh under two sequential layers beside the same mesh under one
//!   lattice: a full update (two points move), one point of the last layer dragged, one
//!   point of the first layer dragged (the second layer is bound anew to its new input),
//!   and one point of the first of two additive layers dragged;
//! - 200 small props (312-vertex spheres) each under one lattice, or under two
//!   sequential layers: the plugin's own time (`FfdCpuTime`) in an idle frame and with
//!   one point of every lattice moving.
//!
//! `cargo bench -p bevy_ffd`

use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::{add_mesh, control_point, headless_app, plugin_time, point_cloud, sphere};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::time::Duration;

/// A lattice and an `n`-vertex mesh under one parent; the control point that moves and
/// a second one (two points moving need a full update: positions and normals summed).
fn app_with_mesh(n: usize) -> (App, Entity, Entity, Entity) {
    let mut app = headless_app();
    let handle = add_mesh(&mut app, point_cloud(n));
    let parent = app.world_mut().spawn(Transform::default()).id();
    let lattice = app
        .world_mut()
        .spawn((FfdLattice::new(UVec3::splat(3)), ChildOf(parent)))
        .id();
    app.world_mut()
        .spawn((Mesh3d(handle), FfdTarget(lattice), ChildOf(parent)));
    app.update();
    app.update();
    let cp = control_point(&mut app, lattice, UVec3::new(3, 2, 1));
    let second = control_point(&mut app, lattice, UVec3::new(1, 2, 3));
    (app, parent, cp, second)
}

fn drags(c: &mut Criterion) {
    let mut g = c.benchmark_group("frame/bernstein_4x4x4");
    for n in [2_665usize, 100_000, 1_000_000] {
        g.throughput(Throughput::Elements(n as u64));
        let (mut app, parent, cp, second) = app_with_mesh(n);
        g.bench_function(BenchmarkId::new("plugin_drag_one_point", n), |b| {
            b.iter(|| {
                let mut t = app.world_mut().get_mut::<Transform>(cp).unwrap();
                t.translation += Vec3::Y * 1e-4;
                app.update();
            })
        });
        // Beside `ffd_core_full_batch`: the same positions and normals, through the
        // plugin (its own time, `FfdCpuTime`: not Bevy's bounds and propagation).
        g.bench_function(BenchmarkId::new("plugin_full_update", n), |b| {
            b.iter_custom(|iters| {
                plugin_time(&mut app, iters, |app| {
                    for p in [cp, second] {
                        let mut t = app.world_mut().get_mut::<Transform>(p).unwrap();
                        t.translation += Vec3::Y * 1e-4;
                    }
                    app.update();
                })
            })
        });
        g.bench_function(BenchmarkId::new("plugin_idle", n), |b| {
            b.iter(|| app.update())
        });
        g.bench_function(
            BenchmarkId::new("plugin_carried_by_moving_parent", n),
            |b| {
                b.iter(|| {
                    let mut t = app.world_mut().get_mut::<Transform>(parent).unwrap();
                    t.translation.x += 1e-3;
                    t.rotate_y(1e-3);
                    app.update();
                })
            },
        );
        // The same full work through ffd_core alone: positions and normals of n points.
        let mesh = point_cloud(n);
        let p = bevy_ffd::testing::read_vec3(&mesh, Mesh::ATTRIBUTE_POSITION);
        let mut lat =
            ffd_core::Lattice::from_aabb(Vec3::splat(-1.05), Vec3::splat(1.05), UVec3::splat(3))
                .unwrap();
        let binding = ffd_core::Binding::new(&lat, &p).unwrap();
        let (mut out_p, mut out_n) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n]);
        g.bench_function(BenchmarkId::new("ffd_core_full_batch", n), |b| {
            b.iter(|| {
                let ijk = UVec3::new(3, 2, 1);
                lat.set_point(ijk, lat.point(ijk) + Vec3::Y * 1e-4);
                let t = ffd_core::DeformTargets::with_normals(&mut out_p, &p, &mut out_n);
                binding.deform(&lat, t).unwrap();
            })
        });
    }
    g.finish();
}

/// 1,000 lattices, each with one bound 312-vertex sphere.
fn many(c: &mut Criterion) {
    let mut app = headless_app();
    let handle = add_mesh(&mut app, sphere());
    let mut points = Vec::new();
    for i in 0..1000 {
        let at = Vec3::new((i % 32) as f32 * 3.0, 0.0, (i / 32) as f32 * 3.0);
        let lattice = app
            .world_mut()
            .spawn((
                FfdLattice::new(UVec3::splat(2)),
                Transform::from_translation(at),
            ))
            .id();
        app.world_mut().spawn((
            Mesh3d(handle.clone()),
            FfdTarget(lattice),
            Transform::from_translation(at),
        ));
        points.push(lattice);
    }
    app.update();
    app.update();
    let points: Vec<Entity> = points
        .into_iter()
        .map(|l| control_point(&mut app, l, UVec3::splat(2)))
        .collect();
    let mut g = c.benchmark_group("frame/1000_lattices");
    g.bench_function("idle", |b| b.iter(|| app.update()));
    g.bench_function("one_point_each_moves", |b| {
        b.iter(|| nudge(&mut app, &points))
    });
    g.finish();
}

/// A 1M-vertex mesh with one lattice (`FfdTarget`) or two sequential layers; the two
/// lattices' control points that move.
fn layered(layers: usize, compose: FfdCompose) -> (App, [Entity; 2], [Entity; 2]) {
    let mut app = headless_app();
    let handle = add_mesh(&mut app, point_cloud(1_000_000));
    let first = app.world_mut().spawn(FfdLattice::new(UVec3::splat(3))).id();
    let second = app.world_mut().spawn(FfdLattice::new(UVec3::splat(3))).id();
    let mesh = app.world_mut().spawn((Mesh3d(handle), compose)).id();
    if layers == 1 {
        app.world_mut().entity_mut(mesh).insert(FfdTarget(second));
    } else {
        app.world_mut()
            .spawn((FfdLayer::new(first), FfdLayerOf(mesh)));
        app.world_mut()
            .spawn((FfdLayer::new(second), FfdLayerOf(mesh)));
    }
    app.update();
    app.update();
    let a = [UVec3::new(3, 2, 1), UVec3::new(1, 2, 3)];
    let firsts = a.map(|ijk| control_point(&mut app, first, ijk));
    let seconds = a.map(|ijk| control_point(&mut app, second, ijk));
    (app, firsts, seconds)
}

/// Moves `points` a little (in their lattices' space) and runs a frame.
fn nudge(app: &mut App, points: &[Entity]) {
    for &p in points {
        app.world_mut()
            .get_mut::<Transform>(p)
            .unwrap()
            .translation
            .y += 1e-4;
    }
    app.update();
}

fn layers(c: &mut Criterion) {
    let mut g = c.benchmark_group("frame/layers_1M");
    g.throughput(Throughput::Elements(1_000_000));
    let (mut one, _, last) = layered(1, FfdCompose::Sequential);
    g.bench_function("one_layer_full_update", |b| {
        b.iter(|| nudge(&mut one, &last))
    });
    drop(one);
    let (mut two, first, last) = layered(2, FfdCompose::Sequential);
    g.bench_function("two_layers_full_update_of_last", |b| {
        b.iter(|| nudge(&mut two, &last))
    });
    g.bench_function("two_layers_drag_last", |b| {
        b.iter(|| nudge(&mut two, &last[..1]))
    });
    g.bench_function("two_layers_drag_first", |b| {
        b.iter(|| nudge(&mut two, &first[..1]))
    });
    drop(two);
    let (mut added, first, _) = layered(2, FfdCompose::Additive);
    g.bench_function("two_additive_layers_drag_first", |b| {
        b.iter(|| nudge(&mut added, &first[..1]))
    });
    g.finish();
}

/// 200 spheres, each under its own lattice (`layers` = 1, an `FfdTarget`) or its own two
/// sequential layers; one control point of each lattice, prop by prop.
fn props(layers: usize) -> (App, Vec<Vec<Entity>>) {
    let mut app = headless_app();
    let handle = add_mesh(&mut app, sphere());
    let mut lattices = Vec::new();
    for i in 0..200 {
        let at = Vec3::new((i % 16) as f32 * 3.0, 0.0, (i / 16) as f32 * 3.0);
        let mut lattice = || {
            app.world_mut()
                .spawn((
                    FfdLattice::new(UVec3::splat(2)),
                    Transform::from_translation(at),
                ))
                .id()
        };
        let of_prop: Vec<Entity> = (0..layers).map(|_| lattice()).collect();
        let mesh = app
            .world_mut()
            .spawn((Mesh3d(handle.clone()), Transform::from_translation(at)))
            .id();
        if layers == 1 {
            app.world_mut()
                .entity_mut(mesh)
                .insert(FfdTarget(of_prop[0]));
        } else {
            for l in &of_prop {
                app.world_mut().spawn((FfdLayer::new(*l), FfdLayerOf(mesh)));
            }
        }
        lattices.push(of_prop);
    }
    app.update();
    app.update();
    let points = lattices
        .into_iter()
        .map(|of_prop| {
            of_prop
                .into_iter()
                .map(|l| control_point(&mut app, l, UVec3::splat(2)))
                .collect()
        })
        .collect();
    (app, points)
}

/// The plugin's time for 200 props under one lattice or two layers: idle, one point of
/// each prop's last lattice moving (the one lattice, or the second layer: one layer to
/// evaluate again), and one point of each of the two lattices moving (both layers, and
/// the second bound anew to the first one's new output).
fn small_props(c: &mut Criterion) {
    let mut g = c.benchmark_group("plugin_systems/200_props");
    for (layers, name) in [(1, "one_lattice"), (2, "two_layers")] {
        let (mut app, points) = props(layers);
        let last: Vec<Entity> = points.iter().map(|p| *p.last().unwrap()).collect();
        let all: Vec<Entity> = points.iter().flatten().copied().collect();
        g.bench_function(format!("{name}/idle"), |b| {
            b.iter_custom(|iters| plugin_time(&mut app, iters, |app| app.update()))
        });
        g.bench_function(format!("{name}/one_point_of_last_lattice_moves"), |b| {
            b.iter_custom(|iters| plugin_time(&mut app, iters, |app| nudge(app, &last)))
        });
        if layers == 2 {
            g.bench_function(format!("{name}/one_point_of_each_lattice_moves"), |b| {
                b.iter_custom(|iters| plugin_time(&mut app, iters, |app| nudge(app, &all)))
            });
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = drags, many, layers, small_props
}
criterion_main!(benches);
