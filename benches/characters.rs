//! Skinned characters: what the plugin costs on the CPU per frame while they run, in one
//! run, headless (`app.update()`, no renderer).
//!
//! - `characters/fox/after_skinning/{gpu/100, cpu/1}`: Bevy's fox (`assets/fox/Fox.glb`,
//!   loaded by Bevy's glTF loader: 1,728 vertices, 24 joints) playing its run clip at
//!   1/60 s a frame, with a lattice of 27 points on its head joint (a big head),
//!   deformed after skinning: 100 of them in the vertex shaders (the plugin packs and
//!   uploads each lattice, in world space, as its joint moves), one on the CPU path
//!   (skin on the CPU, bind, deform, write the copy). Run from the repository (cargo
//!   does) or with `BEVY_ASSET_ROOT` set to it.
//! - `characters/rig/...`: a rig built here, a chain of 24 joints through a point cloud,
//!   each vertex blended between its two nearest joints, every joint turning a little
//!   every frame: 100 fox-sized (1,728-vertex) rigs after skinning on the GPU path, one
//!   after skinning on the CPU path at 1,728 and at 100k vertices, and 100k before
//!   skinning (the lattice in bind space: joints only move, no vertex work), the floor.
//!
//! Each is timed as whole frames (`frame`) and as the plugin's own systems
//! (`plugin_systems`, `FfdCpuTime`).
//!
//! `cargo bench --bench characters`

use std::time::Duration;

use bevy::ecs::schedule::{ExecutorKind, ScheduleLabel};
use bevy::mesh::VertexAttributeValues;
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::testing::{add_mesh, headless_app_with, plugin_time, point_cloud};
use bevy_ffd::{FfdSkinning, FfdStats};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

const JOINTS: usize = 24;

/// A rig of `n` vertices: a point cloud stretched along y over [0, 2], joint k at
/// y = 2k/JOINTS, each vertex on its two nearest joints.
fn rig_mesh(n: usize) -> Mesh {
    let mut mesh = point_cloud(n);
    let Some(VertexAttributeValues::Float32x3(p)) = mesh.attribute_mut(Mesh::ATTRIBUTE_POSITION)
    else {
        unreachable!()
    };
    let mut joints = Vec::with_capacity(n);
    let mut weights = Vec::with_capacity(n);
    for q in p.iter_mut() {
        q[1] += 1.0; // [0, 2]
        let at = (q[1] / 2.0 * (JOINTS - 1) as f32).clamp(0.0, (JOINTS - 1) as f32 - 1e-3);
        let k = at.floor();
        let w = at - k;
        joints.push([k as u16, k as u16 + 1, 0, 0]);
        weights.push([1.0 - w, w, 0.0, 0.0]);
    }
    mesh.insert_attribute(
        Mesh::ATTRIBUTE_JOINT_INDEX,
        VertexAttributeValues::Uint16x4(joints),
    );
    mesh.insert_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT, weights);
    mesh
}

/// A headless app with `count` rigs of `n` vertices, each with a 3×3×3 lattice (on its
/// top joint after skinning, beside the mesh before), deformed `on` `skinning`; the
/// joints of all, which turn every frame.
fn scene(count: usize, n: usize, on: FfdDeformOn, skinning: FfdSkinning) -> (App, Vec<Entity>) {
    let mut app = headless_app_with(FfdGpuPlugin);
    for label in [PreUpdate.intern(), Update.intern(), PostUpdate.intern()] {
        app.edit_schedule(label, |s| {
            s.set_executor_kind(ExecutorKind::SingleThreaded);
        });
    }
    let handle = add_mesh(&mut app, rig_mesh(n));
    let material = app
        .world_mut()
        .resource_mut::<Assets<StandardMaterial>>()
        .add(StandardMaterial::default());
    let step = 2.0 / JOINTS as f32;
    let inverse: Vec<Mat4> = (0..JOINTS)
        .map(|k| Mat4::from_translation(Vec3::new(0.0, -(k as f32) * step, 0.0)))
        .collect();
    let inverse = app
        .world_mut()
        .resource_mut::<Assets<SkinnedMeshInverseBindposes>>()
        .add(SkinnedMeshInverseBindposes::from(inverse));
    let mut all_joints = Vec::new();
    for i in 0..count {
        let at = Vec3::new((i % 10) as f32 * 3.0, 0.0, (i / 10) as f32 * 3.0);
        let root = app.world_mut().spawn(Transform::from_translation(at)).id();
        let mut joints = Vec::with_capacity(JOINTS);
        let mut parent = root;
        for k in 0..JOINTS {
            let y = if k == 0 { 0.0 } else { step };
            let joint = app
                .world_mut()
                .spawn((Transform::from_xyz(0.0, y, 0.0), ChildOf(parent)))
                .id();
            joints.push(joint);
            parent = joint;
        }
        let head = app
            .world_mut()
            .spawn((
                FfdLattice::new(UVec3::splat(2)).with_frame(FfdFrame::EntityTransform),
                Transform::from_xyz(0.0, 0.0, 0.0).with_scale(Vec3::splat(0.6)),
                // After skinning on the top joint (it rides the run); before skinning in
                // bind space, beside the mesh, where the top of the bind pose is.
                match skinning {
                    FfdSkinning::AfterSkinning => ChildOf(*joints.last().unwrap()),
                    FfdSkinning::BeforeSkinning => ChildOf(root),
                },
            ))
            .id();
        app.world_mut().spawn((
            Mesh3d(handle.clone()),
            MeshMaterial3d(material.clone()),
            SkinnedMesh {
                inverse_bindposes: inverse.clone(),
                joints: joints.clone(),
            },
            FfdTarget(head),
            skinning,
            on,
            ChildOf(root),
        ));
        all_joints.extend(joints);
    }
    for _ in 0..3 {
        app.update();
    }
    (app, all_joints)
}

/// One frame of running: every joint turns a little.
fn run(app: &mut App, joints: &[Entity], frame: &mut f32) {
    *frame += 1.0;
    let q = Quat::from_rotation_z(0.02 * (*frame * 0.2).sin());
    for &j in joints {
        app.world_mut().get_mut::<Transform>(j).unwrap().rotation = q;
    }
    app.update();
}

/// A headless app that loads glTF scenes and plays clips, with `count` foxes running,
/// each with a 3×3×3 lattice on its head joint, deformed after skinning `on`; with
/// `masked`, under a painted vertex group (`FfdMaskSource::Attribute`: the head joint's
/// skin weights, written into the fox's mesh as Blender would export them).
fn foxes(count: usize, on: FfdDeformOn, masked: bool) -> App {
    let mut app = headless_app_with((
        FfdGpuPlugin,
        bevy::image::ImagePlugin::default(),
        bevy::gltf::GltfPlugin::default(),
        bevy::scene::ScenePlugin,
        bevy::animation::AnimationPlugin,
    ));
    // (What the renderer's plugins register, which glTF scenes hold.)
    app.register_type::<MeshMaterial3d<StandardMaterial>>();
    // Every frame is a 60 Hz frame of the run, however fast the bench turns them.
    app.insert_resource(bevy::time::TimeUpdateStrategy::ManualDuration(
        Duration::from_secs_f64(1.0 / 60.0),
    ));
    for label in [PreUpdate.intern(), Update.intern(), PostUpdate.intern()] {
        app.edit_schedule(label, |s| {
            s.set_executor_kind(ExecutorKind::SingleThreaded);
        });
    }
    let assets = app.world().resource::<AssetServer>().clone();
    let scene = assets.load(GltfAssetLabel::Scene(0).from_asset("fox/Fox.glb"));
    let clip = assets.load(GltfAssetLabel::Animation(2).from_asset("fox/Fox.glb"));
    for _ in 0..2000 {
        app.update();
        if assets.is_loaded_with_dependencies(&scene) && assets.is_loaded_with_dependencies(&clip) {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let (graph, run) = AnimationGraph::from_clip(clip);
    let graph = app
        .world_mut()
        .resource_mut::<Assets<AnimationGraph>>()
        .add(graph);
    for i in 0..count {
        let at = Vec3::new((i % 10) as f32 * 2.0, 0.0, (i / 10) as f32 * 2.0);
        app.world_mut().spawn((
            SceneRoot(scene.clone()),
            Transform::from_translation(at).with_scale(Vec3::splat(0.01)),
        ));
    }
    let mut skinned = app.world_mut().query::<(Entity, &SkinnedMesh)>();
    for _ in 0..2000 {
        app.update();
        if skinned.iter(app.world()).count() == count {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    // Bevy respawns a scene instance once shortly after spawning it (an asset event of
    // the scene's own; seen in this headless app): wait until the instances have held
    // for 60 frames, so that the lattices go on the entities that stay.
    let mut held = 0;
    let mut last: Vec<Entity> = Vec::new();
    for _ in 0..2000 {
        app.update();
        std::thread::sleep(Duration::from_millis(1));
        let now: Vec<Entity> = skinned.iter(app.world()).map(|(e, _)| e).collect();
        held = if now == last && now.len() == count {
            held + 1
        } else {
            0
        };
        last = now;
        if held == 60 {
            break;
        }
    }
    let meshes: Vec<(Entity, Vec<Entity>)> = skinned
        .iter(app.world())
        .map(|(e, s)| (e, s.joints.clone()))
        .collect();
    assert_eq!(
        meshes.len(),
        count,
        "the foxes did not load (BEVY_ASSET_ROOT?)"
    );
    for (mesh, joints) in meshes {
        let head = joints
            .iter()
            .copied()
            .find(|j| {
                app.world()
                    .get::<Name>(*j)
                    .is_some_and(|n| n.as_str() == "b_Head_05")
            })
            .expect("the fox's head joint");
        let lattice = app
            .world_mut()
            .spawn((
                FfdLattice::new(UVec3::splat(2)).with_frame(FfdFrame::EntityTransform),
                Transform::from_xyz(15.0, 5.0, 0.0).with_scale(Vec3::splat(35.0)),
                ChildOf(head),
            ))
            .id();
        app.world_mut().entity_mut(mesh).insert((
            FfdTarget(lattice),
            FfdSkinning::AfterSkinning,
            on,
        ));
        if masked {
            let k = joints
                .iter()
                .position(|j| {
                    app.world()
                        .get::<Name>(*j)
                        .is_some_and(|n| n.as_str() == "b_Head_05")
                })
                .unwrap();
            let handle = app.world().get::<Mesh3d>(mesh).unwrap().0.clone();
            let mut meshes = app.world_mut().resource_mut::<Assets<Mesh>>();
            let source = meshes.get_mut(&handle).unwrap();
            if !source.contains_attribute(bevy_ffd::ATTRIBUTE_FFD_WEIGHT) {
                let group = head_group(source, k);
                source.insert_attribute(bevy_ffd::ATTRIBUTE_FFD_WEIGHT, group);
            }
            app.world_mut()
                .entity_mut(mesh)
                .insert(FfdMask::new(FfdMaskSource::Attribute));
        }
    }
    let mut players = app.world_mut().query::<(Entity, &mut AnimationPlayer)>();
    let players: Vec<Entity> = players
        .iter_mut(app.world_mut())
        .map(|(e, mut p)| {
            p.play(run).repeat();
            e
        })
        .collect();
    for p in players {
        app.world_mut()
            .entity_mut(p)
            .insert(AnimationGraphHandle(graph.clone()));
    }
    for _ in 0..3 {
        app.update();
    }
    app
}

/// Each vertex's skin weight on joint `joint` (a vertex group).
fn head_group(mesh: &Mesh, joint: usize) -> Vec<f32> {
    use bevy::mesh::VertexAttributeValues as V;
    let (Some(V::Float32x4(w)), Some(V::Uint16x4(i))) = (
        mesh.attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT),
        mesh.attribute(Mesh::ATTRIBUTE_JOINT_INDEX),
    ) else {
        panic!("the fox is skinned");
    };
    w.iter()
        .zip(i)
        .map(|(w, i)| {
            (0..4)
                .filter(|c| i[*c] as usize == joint)
                .map(|c| w[c])
                .sum()
        })
        .collect()
}

fn fox(c: &mut Criterion) {
    let mut g = c.benchmark_group("characters/fox");
    for (name, count, on, masked) in [
        ("after_skinning/gpu", 100, FfdDeformOn::Gpu, false),
        ("after_skinning_masked/gpu", 100, FfdDeformOn::Gpu, true),
        ("after_skinning/cpu", 1, FfdDeformOn::Cpu, false),
    ] {
        let mut app = foxes(count, on, masked);
        g.throughput(Throughput::Elements((count * 1728) as u64));
        g.bench_function(BenchmarkId::new(format!("{name}/frame"), count), |b| {
            b.iter(|| app.update())
        });
        g.bench_function(
            BenchmarkId::new(format!("{name}/plugin_systems"), count),
            |b| b.iter_custom(|iters| plugin_time(&mut app, iters, App::update)),
        );
        // Proof: on the GPU path no vertex is written on the CPU; on the CPU path the
        // fox is skinned and deformed every frame.
        app.world_mut().resource_mut::<FfdStats>().vertices_deformed = 0;
        app.update();
        let stats = app.world().resource::<FfdStats>();
        eprintln!(
            "fox/{name}/{count}: one more frame deformed {} vertices on the CPU",
            stats.vertices_deformed
        );
    }
    g.finish();
}

fn characters(c: &mut Criterion) {
    let mut g = c.benchmark_group("characters/rig");
    let cases = [
        (
            "after_skinning/gpu",
            100,
            1728,
            FfdDeformOn::Gpu,
            FfdSkinning::AfterSkinning,
        ),
        (
            "after_skinning/cpu",
            1,
            1728,
            FfdDeformOn::Cpu,
            FfdSkinning::AfterSkinning,
        ),
        (
            "after_skinning/cpu",
            1,
            100_000,
            FfdDeformOn::Cpu,
            FfdSkinning::AfterSkinning,
        ),
        (
            "before_skinning/cpu",
            1,
            100_000,
            FfdDeformOn::Cpu,
            FfdSkinning::BeforeSkinning,
        ),
    ];
    for (name, count, n, on, skinning) in cases {
        let (mut app, joints) = scene(count, n, on, skinning);
        let id = if count > 1 {
            format!("{count}_foxes")
        } else {
            n.to_string()
        };
        let mut frame = 0.0;
        g.throughput(Throughput::Elements((count * n) as u64));
        g.bench_function(BenchmarkId::new(format!("{name}/frame"), &id), |b| {
            b.iter(|| run(&mut app, &joints, &mut frame))
        });
        g.bench_function(
            BenchmarkId::new(format!("{name}/plugin_systems"), &id),
            |b| {
                b.iter_custom(|iters| {
                    plugin_time(&mut app, iters, |app| run(app, &joints, &mut frame))
                })
            },
        );
        // Proof the case does what it says: the CPU cases after skinning deform every
        // frame, the others write no vertex while the joints move.
        app.world_mut().resource_mut::<FfdStats>().vertices_deformed = 0;
        run(&mut app, &joints, &mut frame);
        let stats = app.world().resource::<FfdStats>();
        eprintln!(
            "{name}/{id}: one more frame deformed {} vertices on the CPU",
            stats.vertices_deformed
        );
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    targets = fox, characters
}
criterion_main!(benches);
