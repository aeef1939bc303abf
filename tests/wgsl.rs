//! The WGSL deformation (`bevy_ffd::gpu::FFD_WGSL`) against `ffd_core`: validated by naga
//! everywhere, and run point by point in a compute shader where a Vulkan adapter exists
//! (Mesa's software driver is enough; without one, the readback says so and is skipped).

use bevy::math::{Mat3, UVec3, Vec3};
use bevy_ffd::gpu::{FFD_WGSL, GpuLattice};
use ffd_core::{AxisBasis, Frame, Lattice, OutsidePolicy};

/// A compute entry point around the library: per point, the deformed position with
/// det(J), and the cofactor normal.
const ENTRY: &str = r#"
@group(0) @binding(0) var<uniform> lattice: FfdLattice;
@group(0) @binding(1) var<storage, read> ffd_control: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> result: array<vec4<f32>>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i >= arrayLength(&points) {
        return;
    }
    let p = ffd_deform(lattice, points[i].xyz);
    result[2u * i] = vec4(p.position, determinant(p.jacobian));
    result[2u * i + 1u] = vec4(ffd_normal(p.jacobian, normalize(vec3(1.0, 2.0, 3.0))), 0.0);
}
"#;

fn source() -> String {
    format!("{FFD_WGSL}\n{ENTRY}")
}

#[test]
fn the_wgsl_parses_and_validates() {
    let module = naga::front::wgsl::parse_str(&source()).unwrap_or_else(|e| {
        panic!("{}", e.emit_to_string(&source()));
    });
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{}", e.emit_to_string(&source())));
}

/// Lattices covering the bases, a rational one, and both outside policies.
fn lattices() -> Vec<Lattice> {
    let frame = Frame::new(
        Vec3::new(-1.0, 0.5, 2.0),
        Vec3::new(2.0, 0.3, 0.0),
        Vec3::new(-0.2, 1.5, 0.1),
        Vec3::new(0.0, 0.2, 1.8),
    )
    .unwrap();
    let mut out = Vec::new();
    for (d, bases, rational, outside) in [
        (
            UVec3::splat(3),
            [AxisBasis::Bernstein; 3],
            false,
            OutsidePolicy::FollowBoundary,
        ),
        (
            UVec3::new(1, 2, 7),
            [AxisBasis::Bernstein; 3],
            true,
            OutsidePolicy::Unaffected,
        ),
        (
            UVec3::new(6, 5, 7),
            [AxisBasis::CUBIC_BSPLINE; 3],
            false,
            OutsidePolicy::FollowBoundary,
        ),
        (
            UVec3::new(4, 20, 5),
            [
                AxisBasis::BSpline { degree: 2 },
                AxisBasis::Bernstein,
                AxisBasis::BSpline { degree: 5 },
            ],
            true,
            OutsidePolicy::FollowBoundary,
        ),
    ] {
        let mut l = Lattice::with_bases(frame, d, bases)
            .unwrap()
            .with_outside_policy(outside);
        for (i, p) in l.points_mut().iter_mut().enumerate() {
            let f = i as f32;
            *p += Vec3::new((f * 0.37).sin(), (f * 0.71).cos(), (f * 1.13).sin()) * 0.15;
        }
        if rational {
            let w = (0..l.point_count())
                .map(|i| 0.5 + (i % 5) as f32 * 0.4)
                .collect();
            l.set_weights(Some(w)).unwrap();
        }
        out.push(l);
    }
    out
}

/// Points inside, on the faces of, and outside the box, in (s, t, u).
fn samples() -> Vec<Vec3> {
    (0..300)
        .map(|i| {
            let f = i as f32 + 0.5;
            let mut p = Vec3::new(
                (f * 0.618).fract(),
                (f * 0.754).fract(),
                (f * 0.569).fract(),
            );
            match i % 6 {
                0 => p.x = 0.0,
                1 => p.y = 1.0,
                2 => p = p * 1.3 - Vec3::splat(0.15), // partly outside
                _ => {}
            }
            p
        })
        .collect()
}

/// Runs the compute shader on `points`; `None` without a Vulkan adapter.
fn run_on_gpu(lattice: &Lattice, points: &[Vec3]) -> Option<Vec<[f32; 4]>> {
    use wgpu::util::DeviceExt;
    let instance = wgpu::Instance::new(&wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        ..Default::default()
    });
    let adapter = bevy::tasks::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        force_fallback_adapter: false,
        ..Default::default()
    }))
    .ok()?;
    let (device, queue) =
        bevy::tasks::block_on(adapter.request_device(&wgpu::DeviceDescriptor::default())).ok()?;
    let packed = GpuLattice::new(lattice);
    let buffer = |contents: &[u8], usage| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents,
            usage,
        })
    };
    let uniform = buffer(&packed.uniform, wgpu::BufferUsages::UNIFORM);
    let control = buffer(
        bytemuck::cast_slice(&packed.control),
        wgpu::BufferUsages::STORAGE,
    );
    let pts: Vec<[f32; 4]> = points.iter().map(|p| p.extend(1.0).to_array()).collect();
    let input = buffer(bytemuck::cast_slice(&pts), wgpu::BufferUsages::STORAGE);
    let size = (points.len() * 2 * 16) as u64;
    let output = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("ffd"),
        source: wgpu::ShaderSource::Wgsl(source().into()),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: None,
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: control.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: input.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: output.as_entire_binding(),
            },
        ],
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(points.len().div_ceil(64) as u32, 1, 1);
    }
    encoder.copy_buffer_to_buffer(&output, 0, &readback, 0, size);
    queue.submit([encoder.finish()]);
    let slice = readback.slice(..);
    slice.map_async(wgpu::MapMode::Read, |r| r.unwrap());
    device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let data: Vec<[f32; 4]> = bytemuck::cast_slice(&slice.get_mapped_range()).to_vec();
    Some(data)
}

#[test]
fn the_wgsl_deforms_like_ffd_core() {
    let n = normalize(Vec3::new(1.0, 2.0, 3.0));
    let mut worst = [0.0f32; 3];
    for (case, lattice) in lattices().iter().enumerate() {
        let points: Vec<Vec3> = samples()
            .iter()
            .map(|s| lattice.frame().world(*s))
            .collect();
        let Some(gpu) = run_on_gpu(lattice, &points) else {
            println!("no Vulkan adapter: the compute readback is skipped (naga still validates)");
            return;
        };
        for (i, x) in points.iter().enumerate() {
            let (want, j): (Vec3, Mat3) = lattice.deform_point_with_jacobian(*x);
            let got = Vec3::new(gpu[2 * i][0], gpu[2 * i][1], gpu[2 * i][2]);
            assert!(
                got.distance(want) < 2e-4,
                "case {case} point {i}: {got} vs {want}"
            );
            worst[0] = worst[0].max(got.distance(want));
            let det = gpu[2 * i][3];
            assert!(
                (det - j.determinant()).abs() < 2e-3 * j.determinant().abs().max(1.0),
                "case {case} point {i}: det {det} vs {}",
                j.determinant()
            );
            let normal = Vec3::new(gpu[2 * i + 1][0], gpu[2 * i + 1][1], gpu[2 * i + 1][2]);
            let want_n = ffd_core::transform_normal(j, n).normalize();
            assert!(
                normal.distance(want_n) < 1e-3,
                "case {case} point {i}: {normal} vs {want_n}"
            );
            worst[1] = worst[1].max((det - j.determinant()).abs());
            worst[2] = worst[2].max(normal.distance(want_n));
        }
    }
    println!(
        "GPU against ffd_core, 4 lattices x 300 points: position {:.1e}, det J {:.1e}, normal {:.1e}",
        worst[0], worst[1], worst[2]
    );
}

fn normalize(v: Vec3) -> Vec3 {
    v.normalize()
}
