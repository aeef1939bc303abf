//! Batch deformation throughput against the literal eq. (3), side by side in one run.
//!
//! Two point orders: a low-discrepancy cloud (`positions/…`, random order as far as
//! B-spline cells go) and, at 1M points, the vertices of a UV sphere in their natural
//! mesh order (`positions_mesh/…`).
//!
//! `small_batch/…`: a 325-point batch (a crowd prop's mesh) with normals, Bernstein
//! 4×4×4, deformed again after one control point moved (a drag: the plan of the last
//! deformation updated in place), after nothing moved, and after every point moved
//! (the plan made anew): what a frame costs per mesh beyond the sums; and the same points
//! moved a little, bound again in place (`Binding::rebind`) beside bound anew.
//!
//! `cargo bench -p ffd_core`; filter with e.g. `cargo bench -p ffd_core -- 1000000`.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use ffd_core::blender::Interpolation;
use ffd_core::{AxisBasis, Binding, DeformTargets, Frame, Lattice, SimdLevel, reference};
use glam::{UVec3, Vec3};
use std::hint::black_box;
use std::time::Duration;

/// Points scattered through the unit cube (a low-discrepancy sequence, so that every
/// run sees the same set) with unit normals.
fn cloud(n: usize) -> (Vec<Vec3>, Vec<Vec3>) {
    let pts: Vec<Vec3> = (0..n)
        .map(|i| {
            let f = i as f32 + 0.5;
            Vec3::new(
                (f * 0.618_034).fract(),
                (f * 0.754_877_7).fract(),
                (f * 0.569_840_3).fract(),
            )
        })
        .collect();
    let normals = pts
        .iter()
        .map(|p| (*p - Vec3::splat(0.5)).normalize_or(Vec3::Y))
        .collect();
    (pts, normals)
}

/// The vertices of a UV sphere of 1000 rings × 1000 segments (1M points), ring by ring as
/// a mesh stores them, inside the unit cube, with their normals.
fn sphere_mesh() -> (Vec<Vec3>, Vec<Vec3>) {
    let (rings, segments) = (1000, 1000);
    let mut pts = Vec::with_capacity(rings * segments);
    let mut normals = Vec::with_capacity(rings * segments);
    for r in 0..rings {
        let theta = std::f32::consts::PI * (r as f32 + 0.5) / rings as f32;
        for s in 0..segments {
            let phi = std::f32::consts::TAU * s as f32 / segments as f32;
            let n = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            );
            pts.push(Vec3::splat(0.5) + n * 0.45);
            normals.push(n);
        }
    }
    (pts, normals)
}

fn lattice(points: u32, bases: [AxisBasis; 3]) -> Lattice {
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    let d = UVec3::splat(points - 1);
    let mut l = Lattice::with_bases(f, d, bases).unwrap();
    for (i, p) in l.points_mut().iter_mut().enumerate() {
        let f = i as f32;
        *p += Vec3::new((f * 0.37).sin(), (f * 0.71).cos(), (f * 1.13).sin()) * 0.1;
    }
    l
}

fn lattice_234() -> Lattice {
    let f = Frame::from_aabb(Vec3::ZERO, Vec3::ONE).unwrap();
    let mut l = Lattice::new(f, UVec3::new(1, 2, 3)).unwrap();
    l.set_point(UVec3::new(1, 2, 3), Vec3::splat(1.3));
    l
}

/// At 1M points, the SIMD levels below the best this CPU has (AVX2 beside AVX-512).
fn narrower_levels(n: usize) -> Vec<SimdLevel> {
    let best = ffd_core::simd_level();
    [SimdLevel::Avx2]
        .into_iter()
        .filter(|l| n == 1_000_000 && *l < best)
        .collect()
}

/// One point at a time through `Lattice::deform_point` (what a user's loop pays per
/// call), beside the literal eq. (3) on the same points, one thread each.
fn single_points(c: &mut Criterion) {
    let bern = [AxisBasis::Bernstein; 3];
    let cubic = [AxisBasis::CUBIC_BSPLINE; 3];
    let n = 10_000;
    let (pts, _) = cloud(n);
    let mut out = vec![Vec3::ZERO; n];
    for (name, lat) in [
        ("bernstein_4x4x4", lattice(4, bern)),
        ("bspline3_4x4x4", lattice(4, cubic)),
        ("bspline3_8x8x8", lattice(8, cubic)),
        ("bspline3_16x16x16", lattice(16, cubic)),
    ] {
        let mut g = c.benchmark_group(format!("single_point/{name}"));
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function("deform_point", |b| {
            b.iter(|| {
                for (o, p) in out.iter_mut().zip(&pts) {
                    *o = lat.deform_point(black_box(*p));
                }
                black_box(&out);
            })
        });
        g.bench_function("jacobian", |b| {
            b.iter(|| {
                for p in &pts {
                    black_box(lat.deform_point_with_jacobian(black_box(*p)));
                }
            })
        });
        g.bench_function("baseline", |b| {
            b.iter(|| {
                for (o, p) in out.iter_mut().zip(&pts) {
                    *o = if lat.bases() == bern {
                        reference::deform_point_eq3(&lat, black_box(*p))
                    } else {
                        reference::deform_point_direct(&lat, black_box(*p))
                    };
                }
                black_box(&out);
            })
        });
        g.finish();
    }
}

fn bench(c: &mut Criterion) {
    let bern = [AxisBasis::Bernstein; 3];
    let cubic = [AxisBasis::CUBIC_BSPLINE; 3];
    let cases = [
        ("bernstein_2x3x4", lattice_234()),
        ("bernstein_4x4x4", lattice(4, bern)),
        ("bspline3_4x4x4", lattice(4, cubic)),
        ("bspline3_8x8x8", lattice(8, cubic)),
        ("bspline3_16x16x16", lattice(16, cubic)),
        // Blender's interpolations (tools/blender), beside the cubic B-spline at 8³.
        (
            "blender_linear_8x8x8",
            lattice(8, [AxisBasis::Blender(Interpolation::Linear); 3]),
        ),
        (
            "blender_cardinal_8x8x8",
            lattice(8, [AxisBasis::Blender(Interpolation::Cardinal); 3]),
        ),
        (
            "blender_catmull_rom_8x8x8",
            lattice(8, [AxisBasis::Blender(Interpolation::CatmullRom); 3]),
        ),
        (
            "blender_bspline_8x8x8",
            lattice(8, [AxisBasis::Blender(Interpolation::BSpline); 3]),
        ),
    ];
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let mesh = sphere_mesh();
    for (order, n) in [
        ("", 10_000usize),
        ("", 100_000),
        ("", 1_000_000),
        ("_mesh", 1_000_000),
    ] {
        let (pts, rest_n) = if order.is_empty() {
            cloud(n)
        } else {
            mesh.clone()
        };
        let mut out = vec![Vec3::ZERO; n];
        let mut normals = vec![Vec3::ZERO; n];
        for (name, lat) in &cases {
            let binding = Binding::new(lat, &pts).unwrap();
            let bernstein = lat.bases() == bern;

            let mut g = c.benchmark_group(format!("positions{order}/{name}"));
            g.throughput(Throughput::Elements(n as u64));
            g.bench_function(BenchmarkId::new("binding", n), |b| {
                b.iter(|| binding.deform_positions(lat, black_box(&mut out)).unwrap())
            });
            g.bench_function(BenchmarkId::new("binding_1_thread", n), |b| {
                one_thread.install(|| {
                    b.iter(|| binding.deform_positions(lat, black_box(&mut out)).unwrap())
                })
            });
            // The narrower paths on the same input, where this CPU has wider ones, each
            // with a binding made under it (whose layout suits it, as on a CPU without
            // the wider path).
            for level in narrower_levels(n) {
                ffd_core::set_simd_limit(level);
                let binding = Binding::new(lat, &pts).unwrap();
                g.bench_function(BenchmarkId::new(format!("binding_{level:?}"), n), |b| {
                    b.iter(|| binding.deform_positions(lat, black_box(&mut out)).unwrap())
                });
                ffd_core::set_simd_limit(SimdLevel::Avx512);
            }
            // The literal baseline does not depend on the order: measured once.
            if order.is_empty() {
                g.bench_function(BenchmarkId::new("baseline_1_thread", n), |b| {
                    b.iter(|| {
                        for (o, p) in out.iter_mut().zip(&pts) {
                            *o = if bernstein {
                                reference::deform_point_eq3(lat, *p)
                            } else {
                                reference::deform_point_direct(lat, *p)
                            };
                        }
                        black_box(&out);
                    })
                });
            }
            g.finish();

            let mut g = c.benchmark_group(format!("positions_normals{order}/{name}"));
            g.throughput(Throughput::Elements(n as u64));
            g.bench_function(BenchmarkId::new("binding", n), |b| {
                b.iter(|| {
                    let t = DeformTargets::with_normals(&mut out, &rest_n, &mut normals);
                    binding.deform(lat, t).unwrap()
                })
            });
            g.bench_function(BenchmarkId::new("binding_1_thread", n), |b| {
                one_thread.install(|| {
                    b.iter(|| {
                        let t = DeformTargets::with_normals(&mut out, &rest_n, &mut normals);
                        binding.deform(lat, t).unwrap()
                    })
                })
            });
            for level in narrower_levels(n) {
                ffd_core::set_simd_limit(level);
                let binding = Binding::new(lat, &pts).unwrap();
                g.bench_function(BenchmarkId::new(format!("binding_{level:?}"), n), |b| {
                    b.iter(|| {
                        let t = DeformTargets::with_normals(&mut out, &rest_n, &mut normals);
                        binding.deform(lat, t).unwrap()
                    })
                });
                ffd_core::set_simd_limit(SimdLevel::Avx512);
            }
            if order.is_empty() {
                g.bench_function(BenchmarkId::new("baseline_1_thread", n), |b| {
                    b.iter(|| {
                        for i in 0..n {
                            (out[i], normals[i]) =
                                reference::deform_with_normal_direct(lat, pts[i], rest_n[i]);
                        }
                        black_box(&out);
                    })
                });
            }
            g.finish();
        }
    }
}

fn small_batch(c: &mut Criterion) {
    let (pts, rest_n) = cloud(325);
    let mut lat = lattice(4, [AxisBasis::Bernstein; 3]);
    let binding = Binding::new(&lat, &pts).unwrap();
    let (mut out, mut normals) = (vec![Vec3::ZERO; pts.len()], vec![Vec3::ZERO; pts.len()]);
    let mut g = c.benchmark_group("small_batch/bernstein_4x4x4/325");
    g.throughput(Throughput::Elements(pts.len() as u64));
    let mut step = 0u32;
    // Back and forth between two places (never back at rest, which makes the plan anew).
    let mut wiggle = |lat: &mut Lattice, all: bool| {
        step += 1;
        let d = Vec3::Y * if step.is_multiple_of(2) { -1e-3 } else { 1e-3 };
        let points = lat.points_mut();
        let moved = if all {
            &mut points[..]
        } else {
            &mut points[21..22]
        };
        for p in moved {
            *p += d;
        }
    };
    lat.points_mut()[21] += Vec3::Y * 2e-3;
    for (name, all) in [
        ("one_point_moved", Some(false)),
        ("unchanged", None),
        ("every_point_moved", Some(true)),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                if let Some(all) = all {
                    wiggle(&mut lat, all);
                }
                let mut t = DeformTargets::positions(&mut out);
                t.normals = Some((&rest_n, &mut normals));
                binding.deform(&lat, t).unwrap();
                black_box(&out);
            })
        });
    }
    // The points moved a little (a sequential layer's input after the layer before it
    // moved): bound again in place, beside bound anew.
    let mut moved = pts.clone();
    let mut bound = binding.clone();
    let mut nudge = |moved: &mut Vec<Vec3>| {
        step += 1;
        let d = Vec3::Y * if step.is_multiple_of(2) { -1e-6 } else { 1e-6 };
        moved.iter_mut().for_each(|p| *p += d);
    };
    g.bench_function("points_moved/rebind", |b| {
        b.iter(|| {
            nudge(&mut moved);
            bound.rebind(&lat, &moved).unwrap();
            black_box(&bound);
        })
    });
    g.bench_function("points_moved/bind_anew", |b| {
        b.iter(|| {
            nudge(&mut moved);
            black_box(Binding::new(&lat, &moved).unwrap());
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    targets = single_points, bench, small_batch
}
criterion_main!(benches);
