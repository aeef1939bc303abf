//! The CPU cost of the GPU path beside the CPU path's, in one run: whole frames of a
//! headless app (`app.update()`, no renderer: what the plugin does on the CPU, without
//! the drawing), when one control point moves.
//!
//! - one 1M-vertex mesh in a Bernstein 4×4×4 lattice: the CPU path re-deforms it
//!   (incrementally: 1M is over the exact budget), the GPU path packs 64 control points;
//! - 1,000 lattices (Bernstein 4×4×4) each with a 325-vertex sphere, one point of each
//!   moving;
//! - the idle frame of each scene, the floor every frame pays;
//! - on the GPU path, 1,000 and 10,000 lattices of 27 control points (3×3×3, the crowd
//!   example's props) with a sphere each, one point of each moving, and idle: whether
//!   the cost per lattice stays the same as the crowd grows.
//!
//! Each case is timed twice: the whole frame (`frame`), and the plugin's own systems
//! (`plugin_systems`: `FfdCpuTime`, the sum of what each of its systems measured around
//! its own work).
//!
//! `cargo bench --bench gpu`

use std::time::Duration;

use bevy::ecs::schedule::{ExecutorKind, ScheduleLabel};
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::{
    add_mesh, control_point, headless_app_with, plugin_time, point_cloud, sphere,
};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

/// A headless app with both plugins, `lattices` lattices of `divisions` of `mesh`, each
/// deformed on `on`; the control point `moving` of each lattice, the one that moves.
fn scene(
    on: FfdDeformOn,
    lattices: usize,
    divisions: UVec3,
    moving: UVec3,
    mesh: Mesh,
) -> (App, Vec<Entity>) {
    let mut app = headless_app_with(FfdGpuPlugin);
    // One thread: on two cores the multi-threaded executor's own overhead (≈0.5 ms a
    // frame here) would hide what the frames differ by.
    for label in [PreUpdate.intern(), Update.intern(), PostUpdate.intern()] {
        app.edit_schedule(label, |s| {
            s.set_executor_kind(ExecutorKind::SingleThreaded);
        });
    }
    let handle = add_mesh(&mut app, mesh);
    let material = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    let mut roots = Vec::new();
    for i in 0..lattices {
        let at = Vec3::new((i % 32) as f32 * 3.0, 0.0, (i / 32) as f32 * 3.0);
        let lattice = app
            .world_mut()
            .spawn((
                FfdLattice::new(divisions),
                on,
                Transform::from_translation(at),
            ))
            .id();
        app.world_mut().spawn((
            Mesh3d(handle.clone()),
            MeshMaterial3d(material.clone()),
            FfdTarget(lattice),
            ChildOf(lattice),
        ));
        roots.push(lattice);
    }
    for _ in 0..3 {
        app.update();
    }
    let points = roots
        .into_iter()
        .map(|l| control_point(&mut app, l, moving))
        .collect();
    (app, points)
}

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

/// The four timings of one scene (`lattices` copies of `mesh`), on both paths.
fn frames(c: &mut Criterion, group: &str, moves: &str, lattices: usize, mesh: impl Fn() -> Mesh) {
    let mut g = c.benchmark_group(group);
    if lattices == 1 {
        g.throughput(Throughput::Elements(mesh().count_vertices() as u64));
    }
    for (name, on) in [("cpu", FfdDeformOn::Cpu), ("gpu", FfdDeformOn::Gpu)] {
        let (divisions, moving) = (UVec3::splat(3), UVec3::new(3, 2, 1));
        let (mut app, points) = scene(on, lattices, divisions, moving, mesh());
        g.bench_function(BenchmarkId::new(format!("{moves}/frame"), name), |b| {
            b.iter(|| nudge(&mut app, &points))
        });
        g.bench_function(
            BenchmarkId::new(format!("{moves}/plugin_systems"), name),
            |b| b.iter_custom(|iters| plugin_time(&mut app, iters, |app| nudge(app, &points))),
        );
        g.bench_function(BenchmarkId::new("idle/frame", name), |b| {
            b.iter(|| app.update())
        });
        g.bench_function(BenchmarkId::new("idle/plugin_systems", name), |b| {
            b.iter_custom(|iters| plugin_time(&mut app, iters, App::update))
        });
    }
    g.finish();
}

fn one_big_mesh(c: &mut Criterion) {
    frames(c, "frame/1M_vertices", "one_point_moves", 1, || {
        point_cloud(1_000_000)
    });
}

fn many_lattices(c: &mut Criterion) {
    frames(
        c,
        "frame/1000_lattices",
        "one_point_each_moves",
        1000,
        sphere,
    );
}

fn crowds_on_gpu(c: &mut Criterion) {
    let mut g = c.benchmark_group("frame/crowd_27_points");
    for lattices in [1_000usize, 10_000] {
        let (mut app, points) = scene(
            FfdDeformOn::Gpu,
            lattices,
            UVec3::splat(2),
            UVec3::new(2, 1, 1),
            sphere(),
        );
        g.throughput(Throughput::Elements(lattices as u64));
        g.bench_function(
            BenchmarkId::new("one_point_each_moves/plugin_systems/gpu", lattices),
            |b| b.iter_custom(|iters| plugin_time(&mut app, iters, |app| nudge(app, &points))),
        );
        g.bench_function(BenchmarkId::new("idle/plugin_systems/gpu", lattices), |b| {
            b.iter_custom(|iters| plugin_time(&mut app, iters, App::update))
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    targets = one_big_mesh, many_lattices, crowds_on_gpu
}
criterion_main!(benches);
