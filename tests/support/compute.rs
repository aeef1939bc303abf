//! `FFD_WGSL` run point by point in a compute shader, with the lattices bound exactly as
//! `FfdMaterial` binds them (`MATERIAL_BINDINGS_WGSL`: the arena's three storage
//! buffers), at a given stack row. Needs a Vulkan
//! adapter (Mesa's software driver is enough); without one, `run` says so with `None`
//! and the test calls [`skipped`].

use bevy::math::Vec3;
use bevy_ffd::gpu::{FFD_WGSL, MATERIAL_BINDINGS_WGSL};

/// Per point: the deformed position with det(J), the cofactor normal of `NORMAL`, and
/// J·TANGENT normalised (`ffd_tangent`).
const ENTRY: &str = r#"
@group(0) @binding(0) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(1) var<storage, read_write> result: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> painted: array<vec4<f32>>;
// The stack row evaluated (a mesh's MeshTag).
@group(0) @binding(3) var<storage, read> stack_row: array<u32>;

// Point i's three results: the deformed position with det(J), the normal, the tangent.
fn put(i: u32, p: FfdPoint) {
    result[3u * i] = vec4(p.position, determinant(p.jacobian));
    result[3u * i + 1u] = vec4(ffd_normal(p.jacobian, normalize(vec3(1.0, 2.0, 3.0))), 0.0);
    result[3u * i + 2u] = ffd_tangent(p.jacobian, vec4(normalize(vec3(-2.0, 1.0, 0.5)), -1.0));
}

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i < arrayLength(&points) {
        let weights = array(painted[2u * i], painted[2u * i + 1u]);
        put(i, ffd_deform_stack(stack_row[0], points[i].xyz, weights));
    }
}

// The same with the previous frame's lattices (`ffd_deform_stack_previous`).
@compute @workgroup_size(64)
fn previous(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    if i < arrayLength(&points) {
        let weights = array(painted[2u * i], painted[2u * i + 1u]);
        put(i, ffd_deform_stack_previous(stack_row[0], points[i].xyz, weights));
    }
}
"#;

/// The rest normal the entry point transforms.
pub fn normal() -> Vec3 {
    Vec3::new(1.0, 2.0, 3.0).normalize()
}

/// The rest tangent (w = −1) the entry point transforms.
#[allow(dead_code)] // tests/wgsl.rs checks tangents, tests/gpu.rs does not
pub fn tangent() -> Vec3 {
    Vec3::new(-2.0, 1.0, 0.5).normalize()
}

/// The whole module for arrays of `terms` entries (`GpuLattice::terms`, or 65 for any
/// lattice): the material's bindings in group 0, the library, the entry point.
pub fn source(terms: u32) -> String {
    let bindings = MATERIAL_BINDINGS_WGSL
        .lines()
        .filter(|l| !l.starts_with("#define_import_path"))
        .collect::<Vec<_>>()
        .join("\n")
        .replace("#{MATERIAL_BIND_GROUP}", "0")
        .replace("#{FFD_MAX_TERMS}", &terms.to_string());
    // The entry point's own buffers go in group 0 beside the material's 100 to 102.
    format!("{bindings}\n{FFD_WGSL}\n{ENTRY}")
}

/// The arena's three buffers (`FfdExtension::{stacks, layers, control}`) and the stack
/// row evaluated.
pub struct Arena {
    pub stacks: Vec<u8>,
    pub layers: Vec<u8>,
    pub control: Vec<u8>,
    pub row: u32,
}

impl Arena {
    /// One stack alone in an arena: `lattice` as `GpuStack::uniform` (its header's z
    /// kept), its layers in rows 0, 1, ..., its control points from 0 on.
    pub fn of(lattice: &[u8], control: &[u8]) -> Self {
        let count = u32::from_le_bytes(lattice[..4].try_into().unwrap());
        let mut stacks = lattice[..16].to_vec();
        for k in 0..8u32 {
            stacks.extend_from_slice(&k.min(count.saturating_sub(1)).to_le_bytes());
        }
        Self {
            stacks,
            layers: lattice[16..].to_vec(),
            control: control.to_vec(),
            row: 0,
        }
    }
}

/// Deforms `points` with the stack in `lattice` (`GpuStack::uniform`) and `control` (one
/// vec4 per control point), with arrays of `terms` entries: three vec4s per point (see
/// `ENTRY`). `None` without a Vulkan adapter.
pub fn run(terms: u32, lattice: &[u8], control: &[u8], points: &[Vec3]) -> Option<Vec<[f32; 4]>> {
    run_painted(terms, lattice, control, points, &unpainted(points.len()))
}

/// [`run`] on a whole arena, at its `row`.
#[allow(dead_code)] // tests/gpu.rs uses it, tests/wgsl.rs does not
pub fn run_arena(terms: u32, arena: &Arena, points: &[Vec3]) -> Option<Vec<[f32; 4]>> {
    run_entry("main", terms, arena, points, &unpainted(points.len()))
}

/// Painted weights of 1 for `n` points (what a mesh without painted masks reads).
fn unpainted(n: usize) -> Vec<[f32; 4]> {
    vec![[1.0; 4]; 2 * n]
}

/// [`run`] with each point's painted mask weights, two vec4 a point
/// (the arena's weights slab: layer k's in channel k % 4 of the point's entry k / 4), as
/// the vertex shaders read them.
pub fn run_painted(
    terms: u32,
    lattice: &[u8],
    control: &[u8],
    points: &[Vec3],
    weights: &[[f32; 4]],
) -> Option<Vec<[f32; 4]>> {
    run_entry("main", terms, &Arena::of(lattice, control), points, weights)
}

/// [`run`] with the previous frame's lattices (the control buffer's second half), as
/// the motion-vector prepass deforms.
#[allow(dead_code)] // tests/gpu.rs uses it, tests/wgsl.rs does not
pub fn run_previous(
    terms: u32,
    lattice: &[u8],
    control: &[u8],
    points: &[Vec3],
) -> Option<Vec<[f32; 4]>> {
    run_entry(
        "previous",
        terms,
        &Arena::of(lattice, control),
        points,
        &unpainted(points.len()),
    )
}

fn run_entry(
    entry_point: &str,
    terms: u32,
    arena: &Arena,
    points: &[Vec3],
    weights: &[[f32; 4]],
) -> Option<Vec<[f32; 4]>> {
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
    let buffer = |contents: &[u8], usage| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: None,
            contents,
            usage,
        })
    };
    let stacks = buffer(&arena.stacks, wgpu::BufferUsages::STORAGE);
    let layers = buffer(&arena.layers, wgpu::BufferUsages::STORAGE);
    let control = buffer(&arena.control, wgpu::BufferUsages::STORAGE);
    let row = buffer(&arena.row.to_le_bytes(), wgpu::BufferUsages::STORAGE);
    let pts: Vec<[f32; 4]> = points.iter().map(|p| p.extend(1.0).to_array()).collect();
    let input = buffer(bytemuck::cast_slice(&pts), wgpu::BufferUsages::STORAGE);
    let painted = buffer(bytemuck::cast_slice(weights), wgpu::BufferUsages::STORAGE);
    let size = (points.len() * 3 * 16) as u64;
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
        source: wgpu::ShaderSource::Wgsl(source(terms).into()),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: None,
        layout: None,
        module: &module,
        entry_point: Some(entry_point),
        compilation_options: Default::default(),
        cache: None,
    });
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            entry(0, &input),
            entry(1, &output),
            entry(2, &painted),
            entry(3, &row),
            entry(100, &stacks),
            entry(101, &control),
            entry(102, &layers),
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

fn entry(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buffer.as_entire_binding(),
    }
}

/// Where skipped readbacks are listed, one line each (`.ci/run` prints the count).
pub fn skip_log() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("gpu_skips.txt")
}

/// A readback that found no Vulkan adapter: visible, not a silent pass. With
/// `FFD_REQUIRE_GPU` set (as `.ci/run` does where lavapipe is installed) it is a failure;
/// otherwise it says so and is listed in [`skip_log`].
pub fn skipped(test: &str) {
    let why = "no Vulkan adapter: the compute readback is skipped";
    if std::env::var_os("FFD_REQUIRE_GPU").is_some_and(|v| !v.is_empty()) {
        panic!("{test}: {why}, but FFD_REQUIRE_GPU is set (a Vulkan driver is installed)");
    }
    println!("SKIPPED {test}: {why}");
    use std::io::Write;
    if let Ok(mut f) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(skip_log())
    {
        let _ = writeln!(f, "{test}");
    }
}
