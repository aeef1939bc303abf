//! One step of a soft lattice (`ffd_core::soft`), one thread: the budget is
//! ≤ 20 µs for a 4×4×4 body. Elastic, and with plasticity (its extra sums), on a body
//! that is moving and deformed (a drop onto a floor, stepped to mid-squash first).

use criterion::{Criterion, criterion_group, criterion_main};
use ffd_core::soft::{Plasticity, SoftLattice, SoftSettings};
use glam::{UVec3, Vec3};
use std::hint::black_box;

const H: f32 = 1.0 / 60.0;

fn floor(_: usize, x: &mut Vec3, v: &mut Vec3) {
    if x.y < 0.0 {
        x.y = 0.0;
        v.y = v.y.max(0.0);
    }
}

fn squashed(n: u32, plasticity: Option<Plasticity>) -> SoftLattice {
    let rest: Vec<Vec3> = (0..n * n * n)
        .map(|i| Vec3::new((i % n) as f32, (i / n % n) as f32, (i / (n * n)) as f32) * 0.5)
        .collect();
    let settings = SoftSettings {
        plasticity,
        ..SoftSettings::default()
    };
    let count = rest.len();
    let mut b = SoftLattice::new(UVec3::splat(n), rest, vec![1.0; count], settings).unwrap();
    b.velocities_mut().fill(Vec3::new(0.3, -6.0, 0.0));
    for _ in 0..6 {
        b.step(H, Vec3::new(0.0, -9.81, 0.0), floor).unwrap();
    }
    b
}

fn steps(c: &mut Criterion) {
    let mut g = c.benchmark_group("soft");
    let plastic = Plasticity {
        yield_strain: 0.05,
        creep: 10.0,
        max: 0.5,
    };
    for (name, n, p) in [
        ("step_4x4x4", 4, None),
        ("step_4x4x4_plastic", 4, Some(plastic)),
        ("step_6x6x6", 6, None),
    ] {
        let body = squashed(n, p);
        g.bench_function(name, |b| {
            b.iter_batched_ref(
                || body.clone(),
                |body| body.step(black_box(H), Vec3::new(0.0, -9.81, 0.0), floor),
                criterion::BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = steps
}
criterion_main!(benches);
