//! How `FfdSystems::Sync` finds the control points that moved: from the trees Bevy's
//! transform pass marked (`StaticTransformOptimizations` on), from a scan of every
//! changed point (off), or either as Bevy decides frame by frame (its default threshold).
//! In every mode a move, a weight, a refused point and its fix, and a move made late in
//! the frame all reach the mesh, as `ffd_core` predicts it.

use bevy::prelude::*;
use bevy::transform::{StaticTransformOptimizations, TransformSystems};
use bevy_ffd::prelude::*;
use bevy_ffd::testing::*;
use bevy_ffd::{FfdMeshState, FfdSystems, ProblemKind};

/// The three ways Bevy can mark.
fn modes() -> [(&'static str, StaticTransformOptimizations); 3] {
    [
        ("marks on", StaticTransformOptimizations::enabled()),
        ("marks off", StaticTransformOptimizations::disabled()),
        ("Bevy's default", StaticTransformOptimizations::default()),
    ]
}

/// A sphere bound to a 4×4×4-point lattice, with `mode`.
fn scene(mode: StaticTransformOptimizations) -> (App, Entity, Entity) {
    let mut app = headless_app();
    app.insert_resource(mode);
    let (lattice, mesh, _) = bound_sphere(&mut app, FfdLattice::new(UVec3::splat(3)));
    app.update();
    (app, lattice, mesh)
}

/// How far the copy is from what `ffd_core` predicts for the lattice's control points.
fn off(app: &App, lattice: Entity, mesh: Entity) -> f32 {
    let state = app.world().get::<FfdMeshState>(mesh).unwrap();
    let want = predicted(app, lattice, mesh, state.rest_positions());
    max_distance(&positions(app, state.deformed()), &want)
}

/// The lattice's control point `ijk` where the plugin holds it.
fn held(app: &App, lattice: Entity, ijk: UVec3) -> Vec3 {
    lattice_state(app, lattice)
        .control_lattice()
        .unwrap()
        .point(ijk)
}

#[test]
fn moves_weights_and_fixes_reach_the_mesh_in_the_same_frame_in_every_mode() {
    for (name, mode) in modes() {
        let (mut app, lattice, mesh) = scene(mode);
        // One point.
        let cp = control_point(&mut app, lattice, UVec3::new(3, 2, 1));
        let to = app.world().get::<Transform>(cp).unwrap().translation + Vec3::new(0.3, -0.2, 0.1);
        app.world_mut()
            .get_mut::<Transform>(cp)
            .unwrap()
            .translation = to;
        app.update();
        assert_eq!(held(&app, lattice, UVec3::new(3, 2, 1)), to, "{name}");
        assert!(off(&app, lattice, mesh) < 1e-5, "{name}: a move");
        // Most points at once (Bevy's default turns its marks off for such a frame).
        let mut moved = 0;
        for i in 0..4 {
            for j in 0..4 {
                for k in 0..3 {
                    let p = control_point(&mut app, lattice, UVec3::new(i, j, k));
                    app.world_mut()
                        .get_mut::<Transform>(p)
                        .unwrap()
                        .translation
                        .y += 0.05;
                    moved += 1;
                }
            }
        }
        app.update();
        assert_eq!(moved, 48);
        assert!(off(&app, lattice, mesh) < 1e-5, "{name}: most points");
        // A weight.
        let w = control_point(&mut app, lattice, UVec3::new(1, 1, 1));
        app.world_mut().entity_mut(w).insert(FfdWeight(3.0));
        app.update();
        let weights = lattice_state(&app, lattice)
            .control_lattice()
            .unwrap()
            .weights()
            .map(<[f32]>::to_vec);
        assert!(
            weights.is_some_and(|w| w.contains(&3.0)),
            "{name}: the weight"
        );
        assert!(off(&app, lattice, mesh) < 1e-5, "{name}: a weight");
        // A refused point, then its fix back to the value the lattice held.
        let before = app.world().get::<Transform>(cp).unwrap().translation;
        app.world_mut()
            .get_mut::<Transform>(cp)
            .unwrap()
            .translation
            .x = f32::NAN;
        app.update();
        let problems = app.world().resource::<bevy_ffd::FfdProblems>();
        assert!(
            problems
                .get(lattice, ProblemKind::BadControlPoint)
                .is_some(),
            "{name}"
        );
        app.world_mut()
            .get_mut::<Transform>(cp)
            .unwrap()
            .translation = before;
        app.update();
        let problems = app.world().resource::<bevy_ffd::FfdProblems>();
        assert!(
            problems
                .get(lattice, ProblemKind::BadControlPoint)
                .is_none(),
            "{name}: fixed"
        );
        assert!(off(&app, lattice, mesh) < 1e-5, "{name}: after the fix");
    }
}

/// Moves control point `point` to `to` once, in `PostUpdate` after Bevy's transform pass
/// and before `FfdSystems::Sync` (as a system of a game's could).
fn move_late(app: &mut App, point: Entity, to: Vec3) {
    app.add_systems(
        PostUpdate,
        (move |mut q: Query<&mut Transform>, mut done: Local<bool>| {
            if !std::mem::replace(&mut *done, true) {
                q.get_mut(point).unwrap().translation = to;
            }
        })
        .after(TransformSystems::Propagate)
        .before(FfdSystems::Sync),
    );
}

/// A point moved after Bevy's transform pass and before `FfdSystems::Sync` (a system of
/// the game's in `PostUpdate`): with Bevy's marks, its tree is marked in the next frame's
/// pass and the move is read then; without, in the same frame. Never lost.
#[test]
fn a_move_after_bevys_transform_pass_is_read_at_most_a_frame_late() {
    for (name, mode) in modes() {
        // (Bevy's default marks in a world this still.)
        let marks = name != "marks off";
        let (mut app, lattice, mesh) = scene(mode);
        let cp = control_point(&mut app, lattice, UVec3::new(0, 3, 2));
        let to = app.world().get::<Transform>(cp).unwrap().translation + Vec3::new(-0.2, 0.3, 0.0);
        move_late(&mut app, cp, to);
        app.update();
        let first = held(&app, lattice, UVec3::new(0, 3, 2));
        app.update();
        assert_eq!(held(&app, lattice, UVec3::new(0, 3, 2)), to, "{name}: read");
        assert!(off(&app, lattice, mesh) < 1e-5, "{name}");
        if !marks {
            assert_eq!(first, to, "{name}: without marks, in the same frame");
        }
    }
}

/// A move made after Bevy's pass in a frame with marks, and Bevy stops marking the next
/// frame (as its default does when most of a world starts moving): the move is not lost.
#[test]
fn a_late_move_survives_bevy_turning_its_marks_off() {
    let (mut app, lattice, mesh) = scene(StaticTransformOptimizations::enabled());
    let cp = control_point(&mut app, lattice, UVec3::new(2, 1, 3));
    let to = app.world().get::<Transform>(cp).unwrap().translation + Vec3::new(0.1, 0.2, -0.3);
    move_late(&mut app, cp, to);
    app.update();
    app.insert_resource(StaticTransformOptimizations::disabled());
    app.update();
    assert_eq!(
        held(&app, lattice, UVec3::new(2, 1, 3)),
        to,
        "read after the switch"
    );
    assert!(off(&app, lattice, mesh) < 1e-5);
}

/// Inserts `FfdWeight(w)` on `point` once, in `Last` (after the plugin's systems, as a
/// game's late system could).
fn weigh_late(app: &mut App, point: Entity, w: f32) {
    app.add_systems(
        Last,
        move |mut commands: Commands, mut done: Local<bool>| {
            if !std::mem::replace(&mut *done, true) {
                commands.entity(point).insert(FfdWeight(w));
            }
        },
    );
}

/// The lattice's NURBS weights where the plugin holds them (`None`: polynomial).
fn held_weights(app: &App, lattice: Entity) -> Option<Vec<f32>> {
    lattice_state(app, lattice)
        .control_lattice()
        .unwrap()
        .weights()
        .map(<[f32]>::to_vec)
}

/// `FfdWeight` is immutable: a new weight is an insert, which the plugin is told of. In
/// every mode: a weight inserted after the plugin's systems is read in the next frame; a
/// weight inserted again with the value it has rewrites nothing; a weight put back to 1
/// makes the lattice polynomial again; a point whose weight changed and which is then
/// despawned in the same frame is passed over; each time the mesh is what `ffd_core`
/// predicts.
#[test]
fn a_new_weight_is_read_once_wherever_in_the_frame_it_is_inserted() {
    for (name, mode) in modes() {
        let (mut app, lattice, mesh) = scene(mode);
        let ijk = UVec3::new(1, 2, 1);
        let p = control_point(&mut app, lattice, ijk);
        let index = lattice_state(&app, lattice)
            .control_lattice()
            .unwrap()
            .index_of(ijk)
            .unwrap();
        weigh_late(&mut app, p, 2.5);
        app.update();
        assert_eq!(held_weights(&app, lattice), None, "{name}: not yet read");
        app.update();
        let w = held_weights(&app, lattice).expect("rational now");
        assert_eq!(w[index], 2.5, "{name}");
        assert_eq!(w.iter().filter(|w| **w != 1.0).count(), 1, "{name}");
        assert!(off(&app, lattice, mesh) < 1e-5, "{name}: the weight");
        // The same value again: nothing to rewrite.
        for _ in 0..2 {
            app.update();
        }
        let uploads = app.world().resource::<ModifiedMeshes>().0;
        app.world_mut().entity_mut(p).insert(FfdWeight(2.5));
        app.update();
        assert_eq!(
            app.world().resource::<ModifiedMeshes>().0,
            uploads,
            "{name}: the same weight"
        );
        // Back to 1: polynomial again, and the mesh at rest.
        app.world_mut().entity_mut(p).insert(FfdWeight(1.0));
        app.update();
        assert_eq!(held_weights(&app, lattice), None, "{name}: back to 1");
        assert!(off(&app, lattice, mesh) < 1e-5, "{name}: back to 1");
        // Weighed and despawned in one frame: passed over (and counted as missing).
        app.world_mut().entity_mut(p).insert(FfdWeight(4.0));
        app.world_mut().entity_mut(p).despawn();
        app.update();
        let problems = app.world().resource::<bevy_ffd::FfdProblems>();
        assert!(
            problems
                .get(lattice, ProblemKind::MissingControlPoints)
                .is_some(),
            "{name}: despawned"
        );
        assert!(off(&app, lattice, mesh) < 1e-5, "{name}: despawned");
    }
}
