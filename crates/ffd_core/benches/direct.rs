//! Direct manipulation and volume preservation, per call: `drag_points` with 1, 4 and 16
//! handles on 4×4×4 and 8×8×8 lattices, and `preserve_volume` on a closed sphere of
//! about 100k triangles. `cargo bench -p ffd_core --bench direct`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use ffd_core::{AxisBasis, Lattice};
use glam::{UVec3, Vec3};
use std::time::Duration;

#[path = "../tests/support/mod.rs"]
mod support;

fn lattice(divisions: u32, basis: AxisBasis) -> Lattice {
    let frame = ffd_core::Frame::from_aabb(Vec3::splat(-1.0), Vec3::splat(1.0)).unwrap();
    Lattice::with_bases(frame, UVec3::splat(divisions), [basis; 3]).unwrap()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("drag_points");
    for (name, l) in [
        ("bernstein_4x4x4", lattice(3, AxisBasis::Bernstein)),
        (
            "bspline3_8x8x8",
            lattice(7, AxisBasis::BSpline { degree: 3 }),
        ),
    ] {
        for m in [1usize, 4, 16] {
            let handles: Vec<(Vec3, Vec3)> = (0..m)
                .map(|c| {
                    let a = c as f32 * 2.4;
                    let p = Vec3::new(a.cos() * 0.6, (c as f32 / m as f32) - 0.5, a.sin() * 0.6);
                    (p, p + Vec3::new(0.0, 0.1, 0.05))
                })
                .collect();
            g.bench_function(BenchmarkId::new(name, m), |b| {
                b.iter(|| {
                    let mut l = l.clone();
                    l.drag_points(&handles, &[]).unwrap();
                    l
                })
            });
        }
    }
    g.finish();

    let (p, t) = support::sphere(0.9, 224, 224); // 99,904 triangles
    let mut g = c.benchmark_group("preserve_volume");
    g.sample_size(10);
    let mut bent = lattice(3, AxisBasis::Bernstein);
    for (i, q) in bent.points_mut().iter_mut().enumerate() {
        *q += Vec3::new(0.0, 0.2 * ((i % 4) as f32 - 1.5) / 1.5, 0.0);
    }
    let rest = ffd_core::mesh_volume(&p, &t);
    g.bench_function(BenchmarkId::new("bernstein_4x4x4", t.len() / 3), |b| {
        b.iter(|| {
            let mut l = bent.clone();
            l.preserve_volume(&p, &t, rest, &[]).unwrap();
            l
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
