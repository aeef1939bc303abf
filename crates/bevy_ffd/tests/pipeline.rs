//! One pipeline: every feature of a deformed copy in every configuration of a CPU mesh,
//! as a matrix (feature × configuration). A feature added later gets one test here, run
//! over [`CONFIGS`].
//!
//! Predictions are independent of the plugin: each lattice is rebuilt by hand in
//! `ffd_core` from its frame and the points the test moved, the entities' places are
//! composed from the `Transform`s the test set, and the composition of the layers (and
//! the mask weighting) is written out here, formula by formula:
//! - one lattice: X' = F(X), J = dF/dX;
//! - a sphere mask m on the mesh: X' = X + m·(F − X), J = I + m·(J_F − I) + (F − X) ⊗ ∇m;
//! - sequential layers A then B: X' = F_B(F_A(X)), J = J_B(F_A(X))·J_A(X);
//! - additive layers: X' = X + (F_A − X) + (F_B − X), J = J_A + J_B − I;
//! - an `FfdTarget` (A) and one masked `FfdLayer` (B): Y = F_A(X), X' = Y + m·(F_B(Y) −
//!   Y), J = (I + m·(J_B − I))·J_A + (F_B(Y) − Y) ⊗ ∇m.

use bevy::math::Affine3A;
use bevy::mesh::{Mesh3d, VertexAttributeValues};
use bevy::prelude::*;
use bevy::time::TimeUpdateStrategy;
use bevy_ffd::testing::*;
use bevy_ffd::{
    ATTRIBUTE_FFD_VOLUME_RATIO, FfdColorChannel, FfdCompose, FfdDragSurface, FfdFrame, FfdHandle,
    FfdKeepVolume, FfdLattice, FfdLayer, FfdLayerOf, FfdMask, FfdMaskSource, FfdMeshState,
    FfdProblems, FfdStack, FfdStats, FfdTarget, FfdVertexSocket, FfdVolumeRatio, ProblemKind,
};
use bevy_ffd::{FfdApplyPose, FfdPose, FfdSoftBody, FfdSpring};
use ffd_core::{Frame, Lattice};
use std::time::Duration;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Config {
    One,
    Masked,
    Sequential,
    Additive,
    TargetAndLayer,
}

const CONFIGS: [Config; 5] = [
    Config::One,
    Config::Masked,
    Config::Sequential,
    Config::Additive,
    Config::TargetAndLayer,
];

/// Lattice A: 2×2×2 around the sphere, its entity moved and turned.
const A_DIVISIONS: UVec3 = UVec3::splat(2);
const A_ORIGIN: Vec3 = Vec3::splat(-1.2);
const A_SIZE: f32 = 2.4;
/// Lattice B: 1×2×1, a bigger box (its input, A's output, stays inside).
const B_DIVISIONS: UVec3 = UVec3::new(1, 2, 1);
const B_ORIGIN: Vec3 = Vec3::splat(-2.0);
const B_SIZE: f32 = 4.0;
/// The sphere mask (on the mesh, or on B's layer entity at the origin).
const MASK_CENTER: Vec3 = Vec3::new(0.3, 0.5, 0.2);
const MASK_RADIUS: f32 = 0.5;
const MASK_FALLOFF: f32 = 0.6;

fn a_transform() -> Transform {
    Transform::from_xyz(0.1, 0.0, -0.1).with_rotation(Quat::from_rotation_y(0.3))
}
fn b_transform() -> Transform {
    Transform::from_xyz(0.0, 0.05, 0.0).with_rotation(Quat::from_rotation_x(-0.2))
}
fn mesh_transform() -> Transform {
    Transform::from_xyz(0.0, 0.1, 0.0)
}

fn explicit(origin: Vec3, size: f32) -> FfdFrame {
    FfdFrame::Explicit {
        origin,
        s: Vec3::X * size,
        t: Vec3::Y * size,
        u: Vec3::Z * size,
    }
}

/// The points the tests move, per lattice (index, lattice-space offset).
type Moves = Vec<(UVec3, Vec3)>;

struct Scene {
    app: App,
    config: Config,
    a: Entity,
    b: Entity,
    mesh: Entity,
    moves_a: Moves,
    moves_b: Moves,
    colour_mask: bool,
}

/// A sphere (with red vertex colours) in configuration `config`, laid out; with
/// `colour_mask` the mask reads the vertex colour instead of being a sphere (on the mesh
/// for one lattice, on B's layer for stacks).
fn scene(config: Config, colour_mask: bool) -> Scene {
    let mut app = headless_app();
    let mut sphere = sphere();
    let n = sphere.count_vertices();
    let colours: Vec<[f32; 4]> = (0..n)
        .map(|i| [(i % 7) as f32 / 6.0, 0.0, 0.0, 1.0])
        .collect();
    sphere.insert_attribute(Mesh::ATTRIBUTE_COLOR, colours);
    let source = add_mesh(&mut app, sphere);
    let a = app
        .world_mut()
        .spawn((
            FfdLattice::new(A_DIVISIONS).with_frame(explicit(A_ORIGIN, A_SIZE)),
            a_transform(),
        ))
        .id();
    let b = app
        .world_mut()
        .spawn((
            FfdLattice::new(B_DIVISIONS).with_frame(explicit(B_ORIGIN, B_SIZE)),
            b_transform(),
        ))
        .id();
    let mask = FfdMask::new(if colour_mask {
        FfdMaskSource::VertexColor(FfdColorChannel::Red)
    } else {
        FfdMaskSource::Sphere {
            center: MASK_CENTER,
            radius: MASK_RADIUS,
            falloff: MASK_FALLOFF,
        }
    });
    let mesh = app
        .world_mut()
        .spawn((Mesh3d(source), mesh_transform()))
        .id();
    let layer = |app: &mut App, lattice: Entity| {
        app.world_mut()
            .spawn((
                FfdLayer::new(lattice),
                FfdLayerOf(mesh),
                Transform::IDENTITY,
            ))
            .id()
    };
    match config {
        Config::One => {
            app.world_mut().entity_mut(mesh).insert(FfdTarget(a));
        }
        Config::Masked => {
            app.world_mut()
                .entity_mut(mesh)
                .insert((FfdTarget(a), mask));
        }
        Config::Sequential | Config::Additive => {
            layer(&mut app, a);
            layer(&mut app, b);
            if config == Config::Additive {
                app.world_mut()
                    .entity_mut(mesh)
                    .insert(FfdCompose::Additive);
            }
        }
        Config::TargetAndLayer => {
            app.world_mut().entity_mut(mesh).insert(FfdTarget(a));
            let l = layer(&mut app, b);
            app.world_mut().entity_mut(l).insert(mask);
        }
    }
    app.update();
    app.update();
    Scene {
        app,
        config,
        a,
        b,
        mesh,
        moves_a: Vec::new(),
        moves_b: Vec::new(),
        colour_mask,
    }
}

impl Scene {
    fn uses_b(&self) -> bool {
        !matches!(self.config, Config::One | Config::Masked)
    }

    /// Moves point `ijk` of A (`on_a`) or B by `delta`, and runs a frame.
    fn pull(&mut self, on_a: bool, ijk: UVec3, delta: Vec3) {
        let lattice = if on_a { self.a } else { self.b };
        move_point(&mut self.app, lattice, ijk, delta);
        if on_a {
            self.moves_a.push((ijk, delta));
        } else {
            self.moves_b.push((ijk, delta));
        }
        self.app.update();
    }

    /// A moderate bend of both lattices.
    fn bend(&mut self) {
        self.pull(true, UVec3::new(2, 2, 2), Vec3::new(0.3, -0.4, 0.1));
        self.pull(true, UVec3::new(1, 2, 1), Vec3::new(0.0, -0.5, 0.0));
        self.pull(false, UVec3::new(1, 2, 1), Vec3::new(0.2, 0.4, -0.1));
        self.pull(false, UVec3::new(1, 1, 0), Vec3::new(-0.1, 0.2, 0.3));
    }

    fn state(&self) -> &FfdMeshState {
        self.app.world().get::<FfdMeshState>(self.mesh).unwrap()
    }

    fn copy(&self) -> &Mesh {
        let handle = mesh_handle(&self.app, self.mesh);
        self.app
            .world()
            .resource::<Assets<Mesh>>()
            .get(&handle)
            .unwrap()
    }

    fn ratios(&self) -> Vec<f32> {
        match self.copy().attribute(ATTRIBUTE_FFD_VOLUME_RATIO) {
            Some(VertexAttributeValues::Float32(v)) => v.clone(),
            None => Vec::new(),
            other => panic!("{other:?}"),
        }
    }

    fn listed(&self, entity: Entity, kind: ProblemKind) -> bool {
        self.app
            .world()
            .resource::<FfdProblems>()
            .get(entity, kind)
            .is_some()
    }

    /// Each rest vertex's predicted position and Jacobian (mesh space).
    fn predict(&self) -> Vec<(Vec3, Mat3)> {
        let a = Layer::new(A_ORIGIN, A_SIZE, A_DIVISIONS, &self.moves_a, a_transform());
        self.predict_with(a)
    }

    /// [`Scene::predict`] with lattice A given (B rebuilt from its moves).
    fn predict_with(&self, a: Layer) -> Vec<(Vec3, Mat3)> {
        let b = Layer::new(B_ORIGIN, B_SIZE, B_DIVISIONS, &self.moves_b, b_transform());
        let rest = self.state().rest_positions().to_vec();
        rest.iter()
            .enumerate()
            .map(|(i, x)| {
                let x = *x;
                let (fa, ja) = a.map(x);
                match self.config {
                    Config::One => (fa, ja),
                    Config::Masked => {
                        let (m, grad) = sphere_mask(x);
                        let d = fa - x;
                        (
                            x + d * m,
                            Mat3::IDENTITY + (ja - Mat3::IDENTITY) * m + outer(d, grad),
                        )
                    }
                    Config::Sequential => {
                        let (fb, jb) = b.map(fa);
                        (fb, jb * ja)
                    }
                    Config::Additive => {
                        let (fb, jb) = b.map(x);
                        (x + (fa - x) + (fb - x), ja + jb - Mat3::IDENTITY)
                    }
                    Config::TargetAndLayer => {
                        let (fb, jb) = b.map(fa);
                        let (m, grad) = if self.colour_masked() {
                            ((i % 7) as f32 / 6.0, Vec3::ZERO)
                        } else {
                            // B's layer entity is at the origin: mask space is world
                            // space, which the mesh's translation reaches.
                            sphere_mask(mesh_transform().transform_point(x))
                        };
                        let d = fb - fa;
                        (
                            fa + d * m,
                            (Mat3::IDENTITY + (jb - Mat3::IDENTITY) * m) * ja + outer(d, grad),
                        )
                    }
                }
            })
            .collect()
    }

    fn colour_masked(&self) -> bool {
        self.colour_mask
    }
}

/// a ⊗ b (column k is a·b_k).
fn outer(a: Vec3, b: Vec3) -> Mat3 {
    Mat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// The sphere mask's weight and gradient at `q`: 1 inside, 1 − smoothstep beyond.
fn sphere_mask(q: Vec3) -> (f32, Vec3) {
    let r = q - MASK_CENTER;
    let len = r.length();
    let x = ((len - MASK_RADIUS) / MASK_FALLOFF).clamp(0.0, 1.0);
    let w = 1.0 - x * x * (3.0 - 2.0 * x);
    let dw = if x > 0.0 && x < 1.0 {
        -6.0 * x * (1.0 - x) / MASK_FALLOFF
    } else {
        0.0
    };
    (
        w,
        if len > MASK_RADIUS {
            r / len * dw
        } else {
            Vec3::ZERO
        },
    )
}

/// One lattice rebuilt by hand, and mesh space → its space.
struct Layer {
    lattice: Lattice,
    to_lattice: Affine3A,
}

impl Layer {
    fn new(origin: Vec3, size: f32, divisions: UVec3, moves: &Moves, at: Transform) -> Self {
        let frame = Frame::new(origin, Vec3::X * size, Vec3::Y * size, Vec3::Z * size).unwrap();
        let mut lattice = Lattice::new(frame, divisions).unwrap();
        for (ijk, delta) in moves {
            let p = lattice.point(*ijk) + *delta;
            lattice.set_point(*ijk, p);
        }
        Self::of(lattice, at)
    }

    /// `lattice` (in the space of its entity, placed at `at`).
    fn of(lattice: Lattice, at: Transform) -> Self {
        let to_lattice = at.compute_affine().inverse() * mesh_transform().compute_affine();
        Self {
            lattice,
            to_lattice,
        }
    }

    /// (F(y), J(y)) in mesh space.
    fn map(&self, y: Vec3) -> (Vec3, Mat3) {
        let a = Mat3::from(self.to_lattice.matrix3);
        let (f, j) = self
            .lattice
            .deform_point_with_jacobian(self.to_lattice.transform_point3(y));
        (
            self.to_lattice.inverse().transform_point3(f),
            a.inverse() * j * a,
        )
    }
}

/// The copy shows the prediction: positions, and normals by the cofactor of J.
fn assert_shows_prediction(s: &Scene) {
    assert_shows(s, &s.predict());
}

/// The copy shows `want` (each rest vertex's position and Jacobian, mesh space).
fn assert_shows(s: &Scene, want: &[(Vec3, Mat3)]) {
    let copy = s.copy();
    let got = read_vec3(copy, Mesh::ATTRIBUTE_POSITION);
    let rest_normals = read_vec3(
        s.app
            .world()
            .resource::<Assets<Mesh>>()
            .get(s.state().source())
            .unwrap(),
        Mesh::ATTRIBUTE_NORMAL,
    );
    let normals = read_vec3(copy, Mesh::ATTRIBUTE_NORMAL);
    let tangent = |mesh: &Mesh, i: usize| match mesh.attribute(Mesh::ATTRIBUTE_TANGENT) {
        Some(VertexAttributeValues::Float32x4(t)) => Vec4::from_array(t[i]),
        other => panic!("tangents: {other:?}"),
    };
    let source = s
        .app
        .world()
        .resource::<Assets<Mesh>>()
        .get(s.state().source())
        .unwrap();
    for (i, (p, j)) in want.iter().enumerate() {
        // Tangents go by J (normalised, w kept).
        let (t0, t) = (tangent(source, i), tangent(copy, i));
        let want_t = (*j * t0.truncate()).normalize();
        assert!(
            t.truncate().distance(want_t) < 2e-4 && t.w == t0.w,
            "{:?} tangent {i}",
            s.config
        );
        assert!(
            got[i].distance(*p) < 2e-5,
            "{:?} vertex {i}: {} vs {p}",
            s.config,
            got[i]
        );
        // cof(J)·n = det(J)·J⁻ᵀ·n.
        let n = (j.inverse().transpose() * rest_normals[i] * j.determinant()).normalize();
        assert!(normals[i].distance(n) < 2e-4, "{:?} normal {i}", s.config);
    }
}

/// A pose applied to A (`FfdApplyPose`, made by hand with `FfdPose::capture` of A's rest
/// lattice with two points moved) replaces A's moves, in every configuration.
#[test]
fn a_pose_drives_every_configuration() {
    for config in CONFIGS {
        let mut s = scene(config, false);
        s.bend();
        let moves: Moves = vec![
            (UVec3::new(0, 2, 1), Vec3::new(0.2, 0.1, 0.0)),
            (UVec3::new(2, 0, 0), Vec3::new(-0.1, 0.3, 0.2)),
        ];
        let by_hand = Layer::new(A_ORIGIN, A_SIZE, A_DIVISIONS, &moves, a_transform());
        let pose = FfdPose::capture(&by_hand.lattice);
        s.app
            .world_mut()
            .trigger(FfdApplyPose { entity: s.a, pose });
        s.moves_a = moves;
        s.app.update();
        assert_shows_prediction(&s);
    }
}

/// Springs on A (`FfdSpring`): while they swing, every configuration shows the lattice
/// the springs give (`FfdLatticeState::lattice`, not the control points); once settled,
/// the control points.
#[test]
fn springs_drive_every_configuration() {
    for config in CONFIGS {
        let mut s = scene(config, false);
        s.app
            .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_millis(
                16,
            )));
        s.app
            .world_mut()
            .entity_mut(s.a)
            .insert(FfdSpring::default());
        s.app.update();
        s.bend();
        let swinging = lattice_state(&s.app, s.a).lattice().unwrap().clone();
        let control = Layer::new(A_ORIGIN, A_SIZE, A_DIVISIONS, &s.moves_a, a_transform());
        let lag = (0..swinging.points().len())
            .map(|i| swinging.points()[i].distance(control.lattice.points()[i]))
            .fold(0.0, f32::max);
        assert!(lag > 1e-2, "{config:?}: the springs lag ({lag})");
        assert_shows(&s, &s.predict_with(Layer::of(swinging, a_transform())));
        for _ in 0..900 {
            s.app.update();
        }
        assert_shows_prediction(&s);
    }
}

/// A soft body on A (`FfdSoftBody`, hit on its top): while it wobbles, every
/// configuration shows A's control points plus the body's displacements xᵢ − x̄ᵢ⁰ (read
/// from `FfdSoftBody::simulation`, added here to A rebuilt by hand); once it sleeps, the
/// control points alone.
#[test]
fn soft_bodies_drive_every_configuration() {
    for config in CONFIGS {
        let mut s = scene(config, false);
        // One fixed step a frame.
        s.app
            .insert_resource(TimeUpdateStrategy::ManualDuration(Duration::from_nanos(
                15_625_000,
            )));
        s.app
            .world_mut()
            .entity_mut(s.a)
            .insert(FfdSoftBody::new(0.3, 1.0));
        s.app.update();
        s.bend();
        let top = a_transform().transform_point(Vec3::new(0.5, 1.0, 0.0));
        let push = a_transform().rotation * Vec3::new(0.0, -0.6, 0.2);
        s.app
            .world_mut()
            .get_mut::<FfdSoftBody>(s.a)
            .unwrap()
            .hit(top, push);
        let mut wobble = 0.0f32;
        for _ in 0..6 {
            s.app.update();
            let by_hand = Layer::new(A_ORIGIN, A_SIZE, A_DIVISIONS, &s.moves_a, a_transform());
            let (shown, w) = with_soft_displacements(&s.app, s.a, by_hand.lattice);
            wobble = wobble.max(w);
            assert_shows(&s, &s.predict_with(Layer::of(shown, a_transform())));
        }
        assert!(wobble > 1e-2, "{config:?}: the hit deformed A ({wobble})");
        let asleep = (0..2000).any(|_| {
            s.app.update();
            s.app.world().get::<FfdSoftBody>(s.a).unwrap().is_asleep()
        });
        assert!(asleep, "{config:?}: the body settles and sleeps");
        s.app.update();
        assert_shows_prediction(&s);
    }
}

#[test]
fn every_configuration_shows_its_prediction() {
    for config in CONFIGS {
        let mut s = scene(config, false);
        s.bend();
        assert_shows_prediction(&s);
        assert!(s.state().is_exact(), "{config:?}");
    }
}

/// `FfdVolumeRatio`: det of the composed Jacobian at every vertex.
#[test]
fn volume_ratio_is_the_det_of_the_composed_jacobian() {
    for config in CONFIGS {
        let mut s = scene(config, false);
        s.app.world_mut().entity_mut(s.mesh).insert(FfdVolumeRatio);
        s.bend();
        assert_ratios_are_dets(&s);
        assert!(!s.state().is_folded(), "{config:?}");
    }
}

/// `FfdVolumeRatio` put on a mesh whose stack was evaluated without it, then a frame in
/// which only B moves (a sequential stack's last layer, written onto what the first shows,
/// which had left det J out): the ratios are still det of the composed Jacobian.
#[test]
fn volume_ratio_added_later_is_the_det_of_the_composed_jacobian() {
    for config in CONFIGS {
        let mut s = scene(config, false);
        s.bend();
        assert!(s.ratios().is_empty(), "{config:?}");
        s.app.world_mut().entity_mut(s.mesh).insert(FfdVolumeRatio);
        s.app.update();
        s.pull(false, UVec3::new(1, 2, 0), Vec3::new(0.2, 0.1, 0.0));
        assert_ratios_are_dets(&s);
        // And again, the first layer now evaluated with them.
        s.pull(true, UVec3::new(0, 1, 2), Vec3::new(0.0, 0.2, -0.1));
        s.pull(false, UVec3::new(0, 1, 1), Vec3::new(-0.1, 0.0, 0.2));
        assert_ratios_are_dets(&s);
        assert_shows_prediction(&s);
    }
}

/// The copy's det(J) attribute is det of the predicted composed Jacobian, which the bend
/// spreads.
fn assert_ratios_are_dets(s: &Scene) {
    let config = s.config;
    let got = s.ratios();
    let want = s.predict();
    assert_eq!(got.len(), want.len(), "{config:?}: no det(J) attribute");
    let mut spread = (f32::MAX, f32::MIN);
    for (r, (_, j)) in got.iter().zip(&want) {
        let det = j.determinant();
        assert!(
            (det - r).abs() < 2e-4 * det.abs().max(1.0),
            "{config:?}: {det} vs {r}"
        );
        spread = (spread.0.min(det), spread.1.max(det));
    }
    assert!(
        spread.1 - spread.0 > 0.05,
        "{config:?}: the bend changes volume"
    );
}

/// A fold (det J ≤ 0) sets `is_folded` and raises `Folded` on the lattice that folds;
/// unfolding clears both.
#[test]
fn folds_are_raised_and_cleared() {
    for config in CONFIGS {
        let mut s = scene(config, false);
        s.app.world_mut().entity_mut(s.mesh).insert(FfdVolumeRatio);
        s.bend();
        s.pull(true, UVec3::splat(2), Vec3::splat(-4.0));
        s.app.update();
        let predicted = s.predict().iter().any(|(_, j)| j.determinant() <= 0.0);
        assert!(predicted, "{config:?}: the pose folds");
        assert!(s.state().is_folded(), "{config:?}");
        assert!(s.listed(s.a, ProblemKind::Folded), "{config:?}");
        s.pull(true, UVec3::splat(2), Vec3::splat(4.0));
        s.app.update();
        assert!(!s.state().is_folded(), "{config:?}");
        assert!(!s.listed(s.a, ProblemKind::Folded), "{config:?}");
        assert_shows_prediction(&s);
    }
}

/// A deleted copy is made anew from the source and shows the deformation, also when
/// nothing moves.
#[test]
fn a_deleted_copy_is_made_again() {
    for config in CONFIGS {
        let mut s = scene(config, false);
        s.bend();
        let copy = mesh_handle(&s.app, s.mesh);
        s.app
            .world_mut()
            .resource_mut::<Assets<Mesh>>()
            .remove(&copy);
        for _ in 0..3 {
            s.app.update();
        }
        let now = mesh_handle(&s.app, s.mesh);
        assert_ne!(now, copy, "{config:?}");
        assert_eq!(s.state().deformed(), &now, "{config:?}");
        assert_shows_prediction(&s);
        assert!(!s.listed(s.mesh, ProblemKind::CopyLost), "{config:?}");
    }
}

/// A painted mask's attribute (here the vertex colour) leaves the copy: the mesh is not
/// tinted by it; its weights still deform (stacks read it on their last layer).
#[test]
fn a_consumed_mask_attribute_leaves_the_copy() {
    for config in [Config::Masked, Config::TargetAndLayer] {
        let mut s = scene(config, true);
        s.bend();
        assert!(
            s.copy().attribute(Mesh::ATTRIBUTE_COLOR).is_none(),
            "{config:?}: the copy keeps the consumed colour"
        );
        if config == Config::TargetAndLayer {
            assert_shows_prediction(&s);
        }
    }
    // Without masks the colours stay.
    for config in [Config::One, Config::Sequential, Config::Additive] {
        let mut s = scene(config, false);
        s.bend();
        assert!(
            s.copy().attribute(Mesh::ATTRIBUTE_COLOR).is_some(),
            "{config:?}"
        );
    }
}

/// `FfdStats` counts every mesh, and frames where nothing moves write nothing.
#[test]
fn stats_count_and_idle_frames_write_nothing() {
    for config in CONFIGS {
        let mut s = scene(config, false);
        s.bend();
        let n = s.state().vertex_count();
        let moved_a = UVec3::new(1, 1, 1);
        s.pull(true, moved_a, Vec3::new(0.05, 0.0, 0.0));
        let stats = s.app.world().resource::<FfdStats>().clone();
        assert_eq!(stats.meshes_bound, 1, "{config:?}");
        assert_eq!(stats.meshes_deformed, 1, "{config:?}");
        // A sphere mask on one lattice binds and rewrites only the vertices it reaches
        // (m or ∇m not 0) when they are fewer than half the mesh (`mask::reached`);
        // every other configuration rewrites the whole copy.
        let reached = s
            .state()
            .rest_positions()
            .iter()
            .filter(|x| sphere_mask(**x) != (0.0, Vec3::ZERO))
            .count();
        let rewritten = match config {
            Config::Masked if reached * 2 < n => reached,
            _ => n,
        };
        assert!(
            config != Config::Masked || rewritten < n,
            "the mask leaves most out"
        );
        assert_eq!(stats.vertices_deformed, rewritten, "{config:?}");
        for _ in 0..3 {
            s.app.update();
        }
        let before = s.app.world().resource::<ModifiedMeshes>().0;
        for _ in 0..5 {
            s.app.update();
        }
        assert_eq!(
            s.app.world().resource::<ModifiedMeshes>().0,
            before,
            "{config:?}: an idle frame wrote the copy"
        );
        assert_shows_prediction(&s);
    }
}

/// A layer's strength change, and a stack's layer removed, are followed.
#[test]
fn stacks_follow_their_layers() {
    for config in [Config::Sequential, Config::Additive] {
        let mut s = scene(config, false);
        s.bend();
        let layers: Vec<Entity> = s
            .app
            .world()
            .get::<FfdStack>(s.mesh)
            .unwrap()
            .layers()
            .to_vec();
        // Half of B: X' = Y + ½(F_B(Y) − Y) is not the prediction at full strength.
        s.app
            .world_mut()
            .get_mut::<FfdLayer>(layers[1])
            .unwrap()
            .strength = 0.5;
        s.app.update();
        let got = read_vec3(s.copy(), Mesh::ATTRIBUTE_POSITION);
        let full = s.predict();
        let off = got
            .iter()
            .zip(&full)
            .map(|(g, (p, _))| g.distance(*p))
            .fold(0.0, f32::max);
        assert!(off > 1e-2, "{config:?}: strength ignored ({off})");
        s.app
            .world_mut()
            .get_mut::<FfdLayer>(layers[1])
            .unwrap()
            .strength = 1.0;
        s.app.update();
        assert_shows_prediction(&s);
        assert!(s.uses_b());
    }
}

/// ⅙ Σ a·(b × c) over the triangles, in f64.
fn volume(positions: &[Vec3], mesh: &Mesh) -> f64 {
    let indices: Vec<usize> = mesh.indices().unwrap().iter().collect();
    indices
        .chunks_exact(3)
        .map(|t| {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| positions[i].as_dvec3());
            a.dot(b.cross(c))
        })
        .sum::<f64>()
        / 6.0
}

/// `FfdKeepVolume` on a lattice keeps the volume each mesh shows through it: under a mask,
/// as a sequential stack's last layer, as any layer of an additive stack. Without it the
/// same pull changes the volume by more than 1 %.
#[test]
fn keep_volume_keeps_the_volume_the_mesh_shows() {
    let cases = [
        (Config::One, true),
        (Config::Masked, true),
        (Config::Sequential, false),
        (Config::Additive, true),
        (Config::Additive, false),
        (Config::TargetAndLayer, false),
    ];
    for (config, on_a) in cases {
        for keep in [true, false] {
            let mut s = scene(config, false);
            let kept = if on_a { s.a } else { s.b };
            if keep {
                s.app.world_mut().entity_mut(kept).insert(FfdKeepVolume);
            }
            s.app.update();
            let source = s
                .app
                .world()
                .resource::<Assets<Mesh>>()
                .get(s.state().source())
                .unwrap()
                .clone();
            let rest = volume(&read_vec3(&source, Mesh::ATTRIBUTE_POSITION), &source);
            // A top point of either lattice (A is 2×2×2, B 1×2×1).
            s.pull(on_a, UVec3::new(1, 2, 1), Vec3::new(0.1, 0.5, 0.0));
            for _ in 0..3 {
                s.app.update();
            }
            let shown = volume(&read_vec3(s.copy(), Mesh::ATTRIBUTE_POSITION), &source);
            let off = (shown - rest).abs() / rest;
            if keep {
                assert!(
                    off < 1e-4,
                    "{config:?} (on {}): {shown} vs {rest}",
                    if on_a { "A" } else { "B" }
                );
                assert!(
                    !s.listed(kept, ProblemKind::VolumeUnreachable),
                    "{config:?}"
                );
            } else {
                assert!(
                    off > 1e-2,
                    "{config:?}: the pull keeps the volume by itself ({off})"
                );
            }
        }
    }
}

/// A sequential layer with layers after it cannot keep the mesh's volume alone: a typed
/// problem on the mesh, and the lattice is left as the user put it.
#[test]
fn keep_volume_on_an_inner_sequential_layer_is_refused_on_the_mesh() {
    let mut s = scene(Config::Sequential, false);
    s.app.world_mut().entity_mut(s.a).insert(FfdKeepVolume);
    s.app.update();
    s.pull(true, UVec3::new(1, 2, 1), Vec3::new(0.0, 0.5, 0.0));
    s.app.update();
    assert!(s.listed(s.mesh, ProblemKind::VolumeNotLastLayer));
    // The user's move stays, and the mesh shows it.
    assert_shows_prediction(&s);
    // The last layer keeping its volume too does not clear it: the inner one still
    // cannot (the problem is the mesh's, whichever lattice steps).
    s.app.world_mut().entity_mut(s.b).insert(FfdKeepVolume);
    s.pull(false, UVec3::new(1, 2, 1), Vec3::new(0.0, 0.2, 0.0));
    s.app.update();
    assert!(s.listed(s.mesh, ProblemKind::VolumeNotLastLayer));
    s.app.world_mut().entity_mut(s.b).remove::<FfdKeepVolume>();
    // Composed additively, the same lattice keeps the volume: the problem is cleared.
    s.app
        .world_mut()
        .entity_mut(s.mesh)
        .insert(FfdCompose::Additive);
    s.app.update();
    s.pull(true, UVec3::new(1, 2, 1), Vec3::new(0.0, 0.1, 0.0));
    s.app.update();
    assert!(!s.listed(s.mesh, ProblemKind::VolumeNotLastLayer));
}

/// Removing `FfdKeepVolume` from the inner lattice clears `VolumeNotLastLayer` at once
/// (it stayed listed until a kept lattice of the mesh stepped again).
#[test]
fn volume_not_last_layer_clears_when_the_inner_lattice_stops_keeping_volume() {
    let mut s = scene(Config::Sequential, false);
    s.app.world_mut().entity_mut(s.a).insert(FfdKeepVolume);
    s.app.update();
    s.pull(true, UVec3::new(1, 2, 1), Vec3::new(0.0, 0.5, 0.0));
    s.app.update();
    assert!(s.listed(s.mesh, ProblemKind::VolumeNotLastLayer));
    s.app.world_mut().entity_mut(s.a).remove::<FfdKeepVolume>();
    s.app.update();
    assert!(!s.listed(s.mesh, ProblemKind::VolumeNotLastLayer));
}

/// An `FfdVertexSocket` rides what the mesh shows at its vertex: the copy's position there
/// and the rotation of the composed Jacobian (through mask, layers and strengths), with
/// what it carries drawn there in the same frame; a vertex the mesh lacks is a problem on
/// the socket, cleared when fixed.
#[test]
fn a_vertex_socket_rides_what_the_mesh_shows() {
    for config in CONFIGS {
        let mut s = scene(config, false);
        // A vertex in the mask's fade, where its gradient turns the frame too.
        let rest = s.state().rest_positions().to_vec();
        let v = (0..rest.len())
            .min_by(|a, b| {
                let d = |i: usize| (sphere_mask(rest[i]).0 - 0.5).abs();
                d(*a).total_cmp(&d(*b))
            })
            .unwrap();
        let turned = Quat::from_rotation_z(0.4);
        let socket = s
            .app
            .world_mut()
            .spawn((
                FfdVertexSocket { vertex: v as u32 },
                Transform::from_translation(rest[v]).with_rotation(turned),
                ChildOf(s.mesh),
            ))
            .id();
        let carried = s
            .app
            .world_mut()
            .spawn((Transform::from_xyz(0.0, 0.1, 0.0), ChildOf(socket)))
            .id();
        s.app.update();
        s.bend();
        let (p, j) = s.predict()[v];
        let t = *s.app.world().get::<Transform>(socket).unwrap();
        let copy = read_vec3(s.copy(), Mesh::ATTRIBUTE_POSITION)[v];
        assert!(
            t.translation.distance(copy) < 1e-5,
            "{config:?}: {} vs the copy {copy}",
            t.translation
        );
        assert!(
            t.translation.distance(p) < 2e-5,
            "{config:?}: {} vs {p}",
            t.translation
        );
        let r = ffd_core::polar_rotation(j).unwrap() * turned;
        assert!(
            t.rotation.angle_between(r) < 1e-3,
            "{config:?}: rotation off by {}",
            t.rotation.angle_between(r)
        );
        // The carried child is drawn where the socket went, in this frame.
        let mesh_global = *s.app.world().get::<GlobalTransform>(s.mesh).unwrap();
        let want = mesh_global
            .mul_transform(t)
            .transform_point(Vec3::new(0.0, 0.1, 0.0));
        let got = s
            .app
            .world()
            .get::<GlobalTransform>(carried)
            .unwrap()
            .translation();
        assert!(
            got.distance(want) < 1e-5,
            "{config:?}: carried {got} vs {want}"
        );
        // A vertex the mesh lacks: raised, the socket stays; fixed: cleared, and it rides.
        let n = rest.len() as u32;
        s.app
            .world_mut()
            .get_mut::<FfdVertexSocket>(socket)
            .unwrap()
            .vertex = n;
        s.app.update();
        assert!(
            s.listed(socket, ProblemKind::SocketVertexMissing),
            "{config:?}"
        );
        assert_eq!(*s.app.world().get::<Transform>(socket).unwrap(), t);
        s.app
            .world_mut()
            .get_mut::<FfdVertexSocket>(socket)
            .unwrap()
            .vertex = v as u32;
        s.app.update();
        assert!(
            !s.listed(socket, ProblemKind::SocketVertexMissing),
            "{config:?}"
        );
    }
}

/// `FfdDragSurface` with the mesh named puts the grabbed vertex where the mesh *shows* it
/// on its target, through the mask, strengths and the other layers, whichever layer's
/// lattice is dragged (the inner layer of a sequential stack is solved through the later
/// layer, inverted by Newton's method); dragging the lattice alone (no mesh) misses by
/// the mask and layers' share (3.7e-2 and 1.8e-2 before).
#[test]
fn a_surface_drag_lands_where_the_mesh_shows() {
    for config in CONFIGS {
        for drag_b in [false, true] {
            let mut s = scene(config, false);
            if drag_b && !s.uses_b() {
                continue;
            }
            s.bend();
            let rest = s.state().rest_positions().to_vec();
            // A vertex the mask moves about half (in the fade: its weight matters).
            let v = (0..rest.len())
                .min_by(|a, b| {
                    let d = |i: usize| (sphere_mask(rest[i]).0 - 0.6).abs();
                    d(*a).total_cmp(&d(*b))
                })
                .unwrap();
            let to_world = mesh_transform().compute_affine();
            let shown = to_world.transform_point3(read_vec3(s.copy(), Mesh::ATTRIBUTE_POSITION)[v]);
            let target = shown + Vec3::new(0.06, 0.1, -0.04);
            let lattice = if drag_b { s.b } else { s.a };
            let handle = FfdHandle {
                rest: to_world.transform_point3(rest[v]),
                target,
            };
            s.app.world_mut().trigger(FfdDragSurface {
                entity: lattice,
                handles: vec![handle],
                pinned: vec![],
                mesh: Some(s.mesh),
            });
            s.app.update();
            assert!(!s.listed(lattice, ProblemKind::DragOnMesh), "{config:?}");
            let now = to_world.transform_point3(read_vec3(s.copy(), Mesh::ATTRIBUTE_POSITION)[v]);
            assert!(
                now.distance(target) < 1e-4,
                "{config:?}, drag B {drag_b}: {} from the target",
                now.distance(target)
            );
        }
    }
}

/// A drag through a mesh the lattice does not deform, or at a point its mask leaves
/// alone, is `DragOnMesh` on the lattice and moves nothing; a good drag clears it.
#[test]
fn a_surface_drag_the_mesh_cannot_show_is_refused() {
    let mut s = scene(Config::Masked, false);
    s.bend();
    let rest = s.state().rest_positions().to_vec();
    let to_world = mesh_transform().compute_affine();
    let untouched = (0..rest.len())
        .find(|i| sphere_mask(rest[*i]).0 == 0.0)
        .unwrap();
    let before = lattice_state(&s.app, s.a)
        .control_lattice()
        .unwrap()
        .clone();
    for (lattice, v, error) in [
        (s.b, 0, bevy_ffd::DragError::NotALayer),
        (s.a, untouched, bevy_ffd::DragError::Untouched),
    ] {
        let at = to_world.transform_point3(rest[v]);
        s.app.world_mut().trigger(FfdDragSurface {
            entity: lattice,
            handles: vec![FfdHandle {
                rest: at,
                target: at + Vec3::Y * 0.1,
            }],
            pinned: vec![],
            mesh: Some(s.mesh),
        });
        s.app.update();
        let problem = s
            .app
            .world()
            .resource::<FfdProblems>()
            .get(lattice, ProblemKind::DragOnMesh)
            .cloned();
        assert_eq!(
            problem,
            Some(bevy_ffd::Problem::DragOnMesh {
                mesh: s.mesh,
                error
            })
        );
    }
    assert_eq!(
        lattice_state(&s.app, s.a)
            .control_lattice()
            .unwrap()
            .points(),
        before.points()
    );
}
