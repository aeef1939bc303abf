//! The full plugin path per frame (one control point moved, then `app.update()`),
//! beside the `ffd_core` batch cost of the same work, in one run.
//!
//! `cargo bench -p bevy_ffd`

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Mesh3d, MeshPlugin, PrimitiveTopology};
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use std::time::Duration;

/// `n` points on the unit sphere (a Fibonacci lattice), with their normals.
fn cloud(n: usize) -> (Vec<Vec3>, Vec<Vec3>) {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    let pts: Vec<Vec3> = (0..n)
        .map(|i| {
            let y = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let r = (1.0 - y * y).sqrt();
            let a = golden * i as f32;
            Vec3::new(r * a.cos(), y, r * a.sin())
        })
        .collect();
    let normals = pts.clone();
    (pts, normals)
}

fn app_with_mesh(n: usize) -> (App, Entity) {
    let mut app = App::new();
    app.add_plugins((
        MinimalPlugins,
        AssetPlugin::default(),
        MeshPlugin,
        TransformPlugin,
        FfdPlugin::default(),
    ));
    app.finish();
    let (p, nrm) = cloud(n);
    let mut mesh = Mesh::new(PrimitiveTopology::PointList, RenderAssetUsages::default());
    mesh.insert_attribute(
        Mesh::ATTRIBUTE_POSITION,
        p.iter().map(|v| v.to_array()).collect::<Vec<_>>(),
    );
    mesh.insert_attribute(
        Mesh::ATTRIBUTE_NORMAL,
        nrm.iter().map(|v| v.to_array()).collect::<Vec<_>>(),
    );
    let handle = app.world_mut().resource_mut::<Assets<Mesh>>().add(mesh);
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::splat(3))).id();
    app.world_mut().spawn((Mesh3d(handle), FfdTarget(lattice)));
    app.update();
    app.update();
    let mut q = app.world_mut().query::<(Entity, &FfdControlPoint)>();
    let cp = q
        .iter(app.world())
        .find(|(_, p)| p.index == UVec3::new(3, 2, 1))
        .unwrap()
        .0;
    (app, cp)
}

fn bench(c: &mut Criterion) {
    for n in [10_000usize, 100_000, 1_000_000] {
        let mut g = c.benchmark_group("frame/bernstein_4x4x4");
        g.throughput(Throughput::Elements(n as u64));

        // A drag: one point moves a little every frame and never returns to rest (where
        // the plugin re-sums exactly instead): the incremental path.
        let (mut app, cp) = app_with_mesh(n);
        g.bench_function(BenchmarkId::new("plugin_drag_one_point", n), |b| {
            b.iter(|| {
                let mut t = app.world_mut().get_mut::<Transform>(cp).unwrap();
                t.translation += Vec3::Y * 1e-4;
                app.update();
            })
        });
        g.bench_function(BenchmarkId::new("plugin_idle", n), |b| {
            b.iter(|| app.update())
        });

        // Two points move per frame: the full re-sum of positions and normals.
        let (mut app, _) = app_with_mesh(n);
        let mut sign = 1.0;
        g.bench_function(BenchmarkId::new("plugin_full_resum", n), |b| {
            b.iter(|| {
                sign = -sign;
                let mut q = app
                    .world_mut()
                    .query::<(&FfdControlPoint, &mut Transform)>();
                for (p, mut t) in q.iter_mut(app.world_mut()) {
                    if p.index == UVec3::new(3, 2, 1) || p.index == UVec3::ZERO {
                        t.translation += Vec3::Y * 0.01 * sign;
                    }
                }
                app.update();
            })
        });

        // The same full work through ffd_core alone: positions and normals of n points.
        let (p, nrm) = cloud(n);
        let mut lat =
            ffd_core::Lattice::from_aabb(Vec3::splat(-1.1), Vec3::splat(1.1), UVec3::splat(3))
                .unwrap();
        let binding = ffd_core::Binding::new(&lat, &p).unwrap();
        let (mut out_p, mut out_n) = (vec![Vec3::ZERO; n], vec![Vec3::ZERO; n]);
        g.bench_function(BenchmarkId::new("ffd_core_full_batch", n), |b| {
            b.iter(|| {
                sign = -sign;
                let ijk = UVec3::new(3, 2, 1);
                lat.set_point(ijk, lat.point(ijk) + Vec3::Y * 0.01 * sign);
                let t = ffd_core::DeformTargets::with_normals(&mut out_p, &nrm, &mut out_n);
                binding.deform(&lat, t).unwrap();
            })
        });
        // And the incremental update alone.
        g.bench_function(BenchmarkId::new("ffd_core_add_point_influence", n), |b| {
            b.iter(|| {
                let ijk = UVec3::new(3, 2, 1);
                let d = Vec3::Y * 1e-4;
                lat.set_point(ijk, lat.point(ijk) + d);
                binding
                    .add_point_influence(&lat, ijk, d, &mut out_p)
                    .unwrap();
            })
        });
        g.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
