//! Problems a game can see: each kind is raised once (one `FfdProblem` event, however
//! many frames it lasts), listed in `FfdProblems` while it lasts, and cleared (one
//! `FfdProblemCleared`) when the user fixes it.

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Mesh3d, MeshVertexAttribute, VertexAttributeValues, VertexFormat};
use bevy::prelude::*;
use bevy_ffd::prelude::*;
use bevy_ffd::problem::GpuRefusal;
use bevy_ffd::testing::*;
use bevy_ffd::{Problem, ProblemKind};

/// Every event, in order: the problem raised, or the kind cleared.
#[derive(Resource, Default)]
struct Log(Vec<(Entity, Result<Problem, ProblemKind>)>);

fn app() -> App {
    let mut app = headless_app();
    app.init_resource::<Log>()
        .add_observer(|e: On<FfdProblem>, mut log: ResMut<Log>| {
            log.0.push((e.entity, Ok(e.problem.clone())));
        })
        .add_observer(|e: On<FfdProblemCleared>, mut log: ResMut<Log>| {
            log.0.push((e.entity, Err(e.kind)));
        });
    app
}

/// (raised, cleared) events of `kind` on `entity` so far.
fn count(app: &App, entity: Entity, kind: ProblemKind) -> (usize, usize) {
    let log = &app.world().resource::<Log>().0;
    let of = |raised: bool| {
        log.iter()
            .filter(|(e, x)| {
                *e == entity
                    && match x {
                        Ok(p) => raised && p.kind() == kind,
                        Err(k) => !raised && *k == kind,
                    }
            })
            .count()
    };
    (of(true), of(false))
}

/// The problem of `kind` listed on `entity` now.
fn listed(app: &App, entity: Entity, kind: ProblemKind) -> Option<Problem> {
    app.world()
        .resource::<FfdProblems>()
        .get(entity, kind)
        .cloned()
}

fn frames(app: &mut App, n: usize) {
    for _ in 0..n {
        app.update();
    }
}

#[test]
fn a_target_naming_no_lattice_is_raised_once_and_cleared_when_it_becomes_one() {
    let mut app = app();
    let source = add_mesh(&mut app, sphere());
    let later = app.world_mut().spawn_empty().id();
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source), FfdTarget(later)))
        .id();
    frames(&mut app, 4);
    let kind = ProblemKind::NotALattice;
    assert_eq!(count(&app, mesh, kind), (1, 0));
    assert_eq!(
        listed(&app, mesh, kind),
        Some(Problem::NotALattice { lattice: later })
    );
    app.world_mut()
        .entity_mut(later)
        .insert(FfdLattice::new(UVec3::ONE));
    frames(&mut app, 3);
    assert_eq!(count(&app, mesh, kind), (1, 1));
    assert_eq!(listed(&app, mesh, kind), None);
}

#[test]
fn bad_positions_and_a_nan_vertex_are_raised_once_and_cleared_when_the_asset_is_fixed() {
    let mut app = app();
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::ONE)).id();
    let mut flat = Mesh::new(
        bevy::mesh::PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    );
    let flat_positions = MeshVertexAttribute::new("Vertex_Position", 0, VertexFormat::Float32x2);
    flat.insert_attribute(flat_positions, vec![[0.0f32, 0.0], [1.0, 0.0], [0.0, 1.0]]);
    let mut nan = sphere();
    if let Some(VertexAttributeValues::Float32x3(p)) = nan.attribute_mut(Mesh::ATTRIBUTE_POSITION) {
        p[3] = [f32::NAN, 0.0, 0.0];
    }
    let cases = [
        (
            flat,
            ProblemKind::BadPositions,
            Problem::BadPositions {
                found: Some("Float32x2"),
            },
        ),
        (
            nan,
            ProblemKind::NonFiniteVertex,
            Problem::NonFiniteVertex { index: 3 },
        ),
    ];
    for (bad, kind, problem) in cases {
        let source = add_mesh(&mut app, bad);
        let mesh = app
            .world_mut()
            .spawn((Mesh3d(source.clone()), FfdTarget(lattice)))
            .id();
        frames(&mut app, 4);
        assert_eq!(count(&app, mesh, kind), (1, 0), "{kind:?}");
        assert_eq!(listed(&app, mesh, kind), Some(problem));
        *app.world_mut()
            .resource_mut::<Assets<Mesh>>()
            .get_mut(&source)
            .unwrap() = sphere();
        frames(&mut app, 3);
        assert_eq!(count(&app, mesh, kind), (1, 1), "{kind:?}");
        assert!(app.world().get::<bevy_ffd::FfdMeshState>(mesh).is_some());
    }
}

#[test]
fn skipped_normals_are_raised_once_with_their_format() {
    let mut app = app();
    let mut mesh = sphere();
    let n = mesh.count_vertices();
    mesh.remove_attribute(Mesh::ATTRIBUTE_NORMAL);
    let odd = MeshVertexAttribute::new("Vertex_Normal", 1, VertexFormat::Float32x2);
    mesh.insert_attribute(odd, vec![[0.5f32, 0.25]; n]);
    let source = add_mesh(&mut app, mesh);
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::ONE)).id();
    let e = app
        .world_mut()
        .spawn((Mesh3d(source.clone()), FfdTarget(lattice)))
        .id();
    frames(&mut app, 3);
    let kind = ProblemKind::SkippedAttributes;
    assert_eq!(count(&app, e, kind), (1, 0));
    assert_eq!(
        listed(&app, e, kind),
        Some(Problem::SkippedAttributes {
            normals: Some("Float32x2"),
            tangents: None
        })
    );
    *app.world_mut()
        .resource_mut::<Assets<Mesh>>()
        .get_mut(&source)
        .unwrap() = sphere();
    frames(&mut app, 3);
    assert_eq!(count(&app, e, kind), (1, 1));
}

#[test]
fn lattice_settings_and_control_points_raise_once_and_clear_when_fixed() {
    let mut app = app();
    let (lattice, _, _) = bound_sphere(&mut app, FfdLattice::new(UVec3::splat(2)));
    let set = |app: &mut App, f: &dyn Fn(&mut FfdLattice)| {
        f(&mut app.world_mut().get_mut::<FfdLattice>(lattice).unwrap());
    };
    // NaN strength.
    set(&mut app, &|l| l.strength = f32::NAN);
    frames(&mut app, 3);
    set(&mut app, &|l| l.strength = f32::NAN); // changed again, still bad
    frames(&mut app, 2);
    assert_eq!(count(&app, lattice, ProblemKind::NanStrength), (1, 0));
    set(&mut app, &|l| l.strength = 0.5);
    frames(&mut app, 2);
    assert_eq!(count(&app, lattice, ProblemKind::NanStrength), (1, 1));
    // Divisions the core refuses.
    set(&mut app, &|l| l.divisions = UVec3::new(2, 0, 2));
    frames(&mut app, 3);
    assert_eq!(
        listed(&app, lattice, ProblemKind::BadLattice),
        Some(Problem::BadLattice(ffd_core::FfdError::InvalidDivisions {
            divisions: [2, 0, 2]
        }))
    );
    set(&mut app, &|l| l.divisions = UVec3::splat(2));
    frames(&mut app, 2);
    assert_eq!(count(&app, lattice, ProblemKind::BadLattice), (1, 1));
    // A NaN control point, moved again while bad.
    let cp = control_point(&mut app, lattice, UVec3::new(2, 0, 1));
    let at = app.world().get::<Transform>(cp).unwrap().translation;
    app.world_mut()
        .get_mut::<Transform>(cp)
        .unwrap()
        .translation
        .x = f32::NAN;
    frames(&mut app, 2);
    app.world_mut()
        .get_mut::<Transform>(cp)
        .unwrap()
        .translation
        .y = f32::NAN;
    frames(&mut app, 2);
    let kind = ProblemKind::BadControlPoint;
    assert_eq!(count(&app, lattice, kind), (1, 0));
    assert_eq!(
        listed(&app, lattice, kind),
        Some(Problem::BadControlPoint { point: cp })
    );
    app.world_mut()
        .get_mut::<Transform>(cp)
        .unwrap()
        .translation = at;
    frames(&mut app, 2);
    assert_eq!(count(&app, lattice, kind), (1, 1));
    // A despawned point, until FfdReset respawns it.
    app.world_mut().entity_mut(cp).despawn();
    frames(&mut app, 2);
    let kind = ProblemKind::MissingControlPoints;
    assert_eq!(
        listed(&app, lattice, kind),
        Some(Problem::MissingControlPoints { missing: 1, of: 27 })
    );
    app.world_mut().trigger(FfdReset { entity: lattice });
    frames(&mut app, 2);
    assert_eq!(count(&app, lattice, kind), (1, 1));
    assert!(app.world().resource::<FfdProblems>().is_empty());
}

#[test]
fn a_bad_lattice_transform_is_raised_again_after_a_good_one_between() {
    let mut app = app();
    let (lattice, mesh, _) = bound_sphere(&mut app, FfdLattice::new(UVec3::splat(2)));
    let kind = ProblemKind::BadPlacement;
    let set = |app: &mut App, t: Transform| {
        *app.world_mut().get_mut::<Transform>(lattice).unwrap() = t;
    };
    set(&mut app, Transform::from_scale(Vec3::new(1.0, 0.0, 1.0)));
    frames(&mut app, 3);
    assert_eq!(count(&app, mesh, kind), (1, 0));
    set(&mut app, Transform::default());
    frames(&mut app, 2);
    assert_eq!(
        count(&app, mesh, kind),
        (1, 1),
        "a good transform clears it"
    );
    set(&mut app, Transform::from_xyz(f32::NAN, 0.0, 0.0));
    frames(&mut app, 2);
    assert_eq!(
        count(&app, mesh, kind),
        (2, 1),
        "the second bad transform was silent"
    );
}

#[test]
fn a_fold_is_raised_on_the_lattice_and_cleared_when_it_unfolds() {
    let mut app = app();
    let (lattice, mesh, _) = bound_sphere(&mut app, FfdLattice::new(UVec3::ONE));
    app.world_mut().entity_mut(mesh).insert(FfdVolumeRatio);
    frames(&mut app, 2);
    move_point(&mut app, lattice, UVec3::ONE, Vec3::splat(-4.0));
    frames(&mut app, 2);
    assert_eq!(count(&app, lattice, ProblemKind::Folded), (1, 0));
    move_point(&mut app, lattice, UVec3::ONE, Vec3::splat(4.0));
    frames(&mut app, 2);
    assert_eq!(count(&app, lattice, ProblemKind::Folded), (1, 1));
}

#[test]
fn the_gpu_path_without_its_plugin_is_raised_once_per_mesh() {
    let mut app = app();
    let (_, mesh, _) = bound_sphere(&mut app, FfdLattice::new(UVec3::ONE));
    app.world_mut().entity_mut(mesh).insert(FfdDeformOn::Gpu);
    frames(&mut app, 3);
    let kind = ProblemKind::NotOnGpu;
    assert_eq!(
        listed(&app, mesh, kind),
        Some(Problem::NotOnGpu(GpuRefusal::NoGpuPlugin))
    );
    assert_eq!(count(&app, mesh, kind), (1, 0));
    app.world_mut().entity_mut(mesh).insert(FfdDeformOn::Cpu);
    frames(&mut app, 2);
    assert_eq!(count(&app, mesh, kind), (1, 1));
}

#[test]
fn a_copy_the_renderer_took_is_raised_and_cleared_when_it_has_data_again() {
    let mut app = app();
    let (lattice, mesh, _) = bound_sphere(&mut app, FfdLattice::new(UVec3::splat(2)));
    let copy = mesh_handle(&app, mesh);
    {
        let mut meshes = app.world_mut().resource_mut::<Assets<Mesh>>();
        let _ = meshes.get_mut(&copy).unwrap().take_gpu_data();
    }
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.4));
    frames(&mut app, 3);
    let kind = ProblemKind::CopyUnwritable;
    assert_eq!(count(&app, mesh, kind), (1, 0));
    let _ = app
        .world_mut()
        .resource_mut::<Assets<Mesh>>()
        .insert(&copy, sphere());
    move_point(&mut app, lattice, UVec3::splat(2), Vec3::splat(0.1));
    frames(&mut app, 2);
    assert_eq!(count(&app, mesh, kind), (1, 1));
}

#[test]
fn bad_poses_are_raised_once_and_cleared_by_a_good_pose() {
    let mut app = app();
    let (lattice, _, _) = bound_sphere(&mut app, FfdLattice::new(UVec3::splat(2)));
    let mut bad = FfdPose::rest(UVec3::splat(2));
    bad.weights = Some(vec![1.0, 2.0]);
    for _ in 0..3 {
        app.world_mut().trigger(FfdApplyPose {
            entity: lattice,
            pose: bad.clone(),
        });
        frames(&mut app, 1);
    }
    let kind = ProblemKind::BadPose;
    assert_eq!(count(&app, lattice, kind), (1, 0));
    assert_eq!(
        listed(&app, lattice, kind),
        Some(Problem::BadPose(bevy_ffd::PoseError::WeightCount {
            found: 2,
            expected: 27
        }))
    );
    app.world_mut().trigger(FfdApplyPose {
        entity: lattice,
        pose: FfdPose::rest(UVec3::splat(2)),
    });
    frames(&mut app, 1);
    assert_eq!(count(&app, lattice, kind), (1, 1));
}

#[test]
fn bad_and_too_stiff_springs_are_raised_once_and_cleared_when_fixed() {
    let mut app = app();
    let (lattice, _, _) = bound_sphere(&mut app, FfdLattice::new(UVec3::splat(2)));
    app.world_mut()
        .entity_mut(lattice)
        .insert(FfdSpring::new(f32::NAN, 6.0));
    frames(&mut app, 3);
    assert_eq!(count(&app, lattice, ProblemKind::BadSpring), (1, 0));
    app.world_mut()
        .entity_mut(lattice)
        .insert(FfdSpring::new(1.0e9, 6.0));
    frames(&mut app, 3);
    assert_eq!(count(&app, lattice, ProblemKind::BadSpring), (1, 1));
    // 64 substeps of 1/240 s: stiffness at most (240·64)² = 235 929 600.
    assert_eq!(
        listed(&app, lattice, ProblemKind::SpringClamped),
        Some(Problem::SpringClamped {
            stiffness: 1.0 / (1.0f32 / 240.0 / 64.0).powi(2),
            damping: 6.0
        })
    );
    app.world_mut()
        .entity_mut(lattice)
        .insert(FfdSpring::default());
    frames(&mut app, 2);
    assert_eq!(count(&app, lattice, ProblemKind::SpringClamped), (1, 1));
}

#[test]
fn a_repaired_scene_lattice_is_reported_once_with_what_was_done() {
    let mut app = app();
    let lattice = app.world_mut().spawn(FfdLattice::new(UVec3::ONE)).id();
    for i in [0, 1, 2, 3, 4, 5, 6] {
        // (1,1,1) missing, (0,0,0) twice.
        let index = UVec3::new(i & 1, (i >> 1) & 1, (i >> 2) & 1);
        app.world_mut()
            .spawn((FfdControlPoint { index }, ChildOf(lattice)));
    }
    app.world_mut()
        .spawn((FfdControlPoint { index: UVec3::ZERO }, ChildOf(lattice)));
    frames(&mut app, 3);
    assert_eq!(
        count(&app, lattice, ProblemKind::RepairedControlPoints),
        (1, 0)
    );
    assert_eq!(
        listed(&app, lattice, ProblemKind::RepairedControlPoints),
        Some(Problem::RepairedControlPoints {
            respawned: 1,
            duplicates: 1,
            strays: 0
        })
    );
}

#[test]
fn every_problem_says_what_is_wrong_in_its_message() {
    let problem = Problem::MissingControlPoints { missing: 2, of: 27 };
    assert_eq!(
        problem.to_string(),
        "2 of 27 control points were despawned; they keep their last positions (trigger \
         FfdReset to respawn them at rest)"
    );
    let problem = Problem::NotOnGpu(GpuRefusal::NoGpuPlugin);
    assert!(
        problem
            .to_string()
            .starts_with("FfdDeformOn::Gpu needs FfdGpuPlugin")
    );
}
