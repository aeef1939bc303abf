//! Blender's lattices in Bevy: `.ffd.json` files (written by
//! `tools/blender/bevy_ffd_export.py`) as [`FfdBlenderScene`] assets, applied to the
//! glTF export of the same Blender scene by [`FfdFromBlender`] on its scene root.
//!
//! Reads: [`FfdFromBlender`] roots, their descendants' `Name`s (glTF nodes carry the
//! Blender object names) and `Mesh3d`s, the loaded [`FfdBlenderScene`]s, `Time`.
//! Writes: one lattice entity per Blender lattice (with [`FfdBlenderLattice`]: a child of
//! the glTF node Blender exported for the lattice object, or of the root where there is
//! none), an [`FfdTarget`] or a stack of [`FfdLayer`]s (with an
//! [`FfdMask`] for a vertex group) on each mesh, and, every frame an animated lattice
//! advances, its control points' `Transform`s.
//!
//! **Spaces.** Blender is Z-up, glTF Y-up: its exporter maps (x, y, z) to (x, z, −y),
//! vertices and node transforms alike. A lattice object's matrix L is C·L·C⁻¹ in Bevy:
//! the exporter's node for the lattice object holds it (the lattice entity is its child,
//! so whatever moves that node moves the lattice), or, without such a node, the lattice
//! entity's own `Transform` under the root; its grid and points are C·p in its space, so that Bevy's mesh-from-lattice map is the C-conjugate of Blender's
//! O⁻¹·L, and the deformation is Blender's (checked in `tests/blender.rs`).
//!
//! **What carries over:** each lattice (every interpolation type, its deformed points,
//! its animation, sampled at each frame of the scene and interpolated between them),
//! each mesh's stack of Lattice modifiers in order (sequential layers) with their
//! strengths (above 1 too), and up to four vertex groups per mesh (the exporter's
//! `_FFD_WEIGHT`, `_FFD_WEIGHT_1`, … glTF attributes, read by
//! [`FfdMaskSource::Attribute`] / `WeightSlot` masks, invert included). **What does
//! not** (each logged once): a fifth vertex group, a lattice's own vertex group, and a
//! shear in a lattice's matrix (neither a glTF node nor a `Transform` holds one).

use bevy::asset::{AssetLoader, LoadContext, io::Reader};
use bevy::prelude::*;
use ffd_core::blender::{BlenderLattice, BlenderScene};

use crate::{
    FfdBasis, FfdControlPoint, FfdFrame, FfdLattice, FfdLayer, FfdLayerOf, FfdMask, FfdMaskSource,
    FfdOutside, FfdTarget,
};

/// Registers the `.ffd.json` loader and the systems that apply and play Blender scenes.
pub struct FfdBlenderPlugin;

impl Plugin for FfdBlenderPlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<FfdBlenderLattice>().add_systems(
            Update,
            (apply_blender_scenes, play_blender_lattices).chain(),
        );
    }

    /// The loader needs the asset server (absent in the most minimal apps).
    fn finish(&self, app: &mut App) {
        if app.world().contains_resource::<AssetServer>()
            && !app.world().contains_resource::<Assets<FfdBlenderScene>>()
        {
            app.init_asset::<FfdBlenderScene>()
                .init_asset_loader::<FfdBlenderLoader>();
        }
    }
}

/// A `.ffd.json` file: a Blender scene's Lattice modifiers and lattices.
#[derive(Asset, TypePath, Debug, Clone)]
pub struct FfdBlenderScene(pub BlenderScene);

/// Loads `.ffd.json` files as [`FfdBlenderScene`]s.
#[derive(Default, TypePath)]
pub struct FfdBlenderLoader;

impl AssetLoader for FfdBlenderLoader {
    type Asset = FfdBlenderScene;
    type Settings = ();
    type Error = std::io::Error;

    async fn load(
        &self,
        reader: &mut dyn Reader,
        _settings: &(),
        _context: &mut LoadContext<'_>,
    ) -> Result<FfdBlenderScene, Self::Error> {
        crate::text_asset::load_text(reader, |text| {
            BlenderScene::from_json(text).map(FfdBlenderScene)
        })
        .await
    }

    fn extensions(&self) -> &[&str] {
        &["ffd.json"]
    }
}

/// Put on the root of the glTF export of a Blender scene (a `SceneRoot`, or any entity
/// whose descendants carry the Blender object names): once `scene` is loaded and the
/// named meshes are there, its lattices and modifiers are set up under this root.
#[derive(Component, Clone, Debug)]
pub struct FfdFromBlender {
    /// The scene's `.ffd.json`.
    pub scene: Handle<FfdBlenderScene>,
}

/// Set on the root once its Blender scene is applied.
#[derive(Component, Clone, Copy, Debug)]
pub struct FfdBlenderApplied;

/// A lattice made from a Blender lattice: its deformed points (in the lattice entity's
/// space) at each exported frame, and where its animation stands.
#[derive(Component, Reflect, Clone, Debug, Default)]
#[reflect(Component, Default, Debug)]
pub struct FfdBlenderLattice {
    /// The Blender lattice object's name.
    pub name: String,
    /// Points per axis (u, v, w) = the control points' (i, j, k) ranges.
    pub points: UVec3,
    /// The deformed points, one list per frame (one list: not animated), in Blender's
    /// order (u fastest), in the lattice entity's space.
    pub frames: Vec<Vec<Vec3>>,
    /// The Blender frame of `frames[0]`.
    pub frame_start: f32,
    /// Frames per second.
    pub fps: f32,
    /// Seconds played (advanced by `Time` while `playing`).
    pub seconds: f32,
    /// Whether the animation advances.
    pub playing: bool,
    /// The frame position last written to the control points (none yet: `None`).
    #[reflect(ignore)]
    shown: Option<f32>,
}

impl FfdBlenderLattice {
    /// The deformed points at frame position `f` (frames from `frames[0]`, looped over
    /// the range), linear between the exported whole frames; frame 0 where `f` is not
    /// finite.
    pub fn points_at(&self, f: f32) -> Vec<Vec3> {
        let n = self.frames.len();
        if n <= 1 {
            return self.frames.first().cloned().unwrap_or_default();
        }
        let f = if f.is_finite() {
            f.rem_euclid(n as f32)
        } else {
            0.0
        };
        let (i, t) = (f.floor() as usize % n, f.fract());
        let j = (i + 1).min(n - 1);
        self.frames[i]
            .iter()
            .zip(&self.frames[j])
            .map(|(a, b)| a.lerp(*b, t))
            .collect()
    }

    /// The frame position (from `frames[0]`) that `seconds` have reached.
    /// A rate or time that is not finite (or a product that overflows) stands still at
    /// frame 0 rather than writing NaN into the control points.
    pub fn frame_position(&self) -> f32 {
        let f = self.seconds * self.fps;
        if f.is_finite() { f } else { 0.0 }
    }
}

/// Blender (Z-up) → glTF/Bevy (Y-up): (x, y, z) ↦ (x, z, −y).
pub const BLENDER_TO_BEVY: Mat4 = Mat4::from_cols(
    Vec4::new(1.0, 0.0, 0.0, 0.0),
    Vec4::new(0.0, 0.0, -1.0, 0.0),
    Vec4::new(0.0, 1.0, 0.0, 0.0),
    Vec4::W,
);

/// `v` of Blender's space in Bevy's: [`BLENDER_TO_BEVY`] applied (exactly: its entries
/// are 0 and ±1).
#[inline]
pub fn to_bevy(v: Vec3) -> Vec3 {
    BLENDER_TO_BEVY.transform_vector3(v)
}

/// The lattice entity for `lattice`: its transform, settings and points, in Bevy's axes.
/// Returns a warning where the matrix holds a shear that the `Transform` drops.
///
/// # Errors
/// As [`BlenderLattice::grid`].
pub fn lattice_bundle(
    lattice: &BlenderLattice,
    fps: f32,
    frame_current: i32,
) -> Result<(Transform, FfdLattice, FfdBlenderLattice, Option<String>), ffd_core::FfdError> {
    let (first, spacing) = lattice.grid()?;
    if !(fps.is_finite() && fps > 0.0) {
        return Err(ffd_core::FfdError::BlenderScene {
            problem: format!("{fps} frames per second"),
        });
    }
    let n = lattice.points;
    let m = BLENDER_TO_BEVY * lattice.matrix_world * BLENDER_TO_BEVY.inverse();
    let transform = Transform::from_matrix(m);
    let back = transform.to_matrix();
    let shear = (back - m)
        .to_cols_array()
        .iter()
        .fold(0.0f32, |a, x| a.max(x.abs()));
    let warning = (shear
        > 1e-4
            * m.to_cols_array()
                .iter()
                .fold(1e-30f32, |a, x| a.max(x.abs())))
    .then(|| {
        format!(
            "lattice '{}': its matrix has a shear that a Transform cannot hold",
            lattice.name
        )
    });
    let origin = first - spacing;
    let extent = (n + 1).as_vec3() * spacing;
    let settings = FfdLattice {
        divisions: n - 1,
        bases: lattice.interpolation.map(|i| FfdBasis::Blender(i.into())),
        outside: FfdOutside::FollowBoundary,
        strength: 1.0,
        frame: FfdFrame::Explicit {
            origin: to_bevy(origin),
            s: to_bevy(Vec3::X * extent.x),
            t: to_bevy(Vec3::Y * extent.y),
            u: to_bevy(Vec3::Z * extent.z),
        },
    };
    let convert = |pts: &[Vec3]| pts.iter().map(|p| to_bevy(*p)).collect::<Vec<_>>();
    let (frames, frame_start, seconds) = match &lattice.animation {
        Some(a) if !a.frames.is_empty() => (
            a.frames.iter().map(|f| convert(f)).collect(),
            a.frame_start as f32,
            // In i64: a file's frames may be anywhere in i32.
            (i64::from(frame_current) - i64::from(a.frame_start)) as f32 / fps,
        ),
        _ => (vec![convert(&lattice.deformed)], 0.0, 0.0),
    };
    let playing = frames.len() > 1;
    Ok((
        transform,
        settings,
        FfdBlenderLattice {
            name: lattice.name.clone(),
            points: n,
            frames,
            frame_start,
            fps,
            seconds,
            playing,
            shown: None,
        },
        warning,
    ))
}

#[allow(clippy::type_complexity)]
fn apply_blender_scenes(
    mut commands: Commands,
    roots: Query<(Entity, &FfdFromBlender), Without<FfdBlenderApplied>>,
    scenes: Option<Res<Assets<FfdBlenderScene>>>,
    children: Query<&Children>,
    names: Query<(&Name, Option<&Mesh3d>)>,
) {
    let Some(scenes) = scenes else { return };
    for (root, from) in &roots {
        let Some(FfdBlenderScene(scene)) = scenes.get(&from.scene) else {
            continue;
        };
        // The glTF nodes under the root by name (their meshes are the node's own
        // `Mesh3d` or its primitives' children).
        let mut meshes_of = std::collections::HashMap::<&str, Vec<Entity>>::new();
        // glTF nodes without a mesh by name: Blender exports a lattice object as one.
        let mut nodes = std::collections::HashMap::<&str, Entity>::new();
        for e in children.iter_descendants(root) {
            let Ok((name, mesh)) = names.get(e) else {
                continue;
            };
            if mesh.is_none() {
                nodes.entry(name.as_str()).or_insert(e);
            }
            let mut meshes: Vec<Entity> = std::iter::once(e)
                .chain(children.get(e).into_iter().flatten().copied())
                .filter(|m| names.get(*m).is_ok_and(|(_, mesh)| mesh.is_some()))
                .collect();
            if !meshes.is_empty() {
                // A primitive without a material is named after its mesh, which Blender
                // names after the object: the node's name. It is then met twice (as the
                // node's child and as itself): keep each entity once.
                let of = meshes_of.entry(name.as_str()).or_default();
                meshes.retain(|m| !of.contains(m));
                of.append(&mut meshes);
            }
        }
        if meshes_of.is_empty() {
            continue; // the scene is not spawned yet
        }
        commands.entity(root).insert(FfdBlenderApplied);
        let mut lattices = std::collections::HashMap::<&str, Entity>::new();
        for object in &scene.objects {
            let Some(meshes) = meshes_of.get(object.name.as_str()) else {
                warn!(
                    "bevy_ffd: Blender object '{}' has no mesh under {root}; skipped",
                    object.name
                );
                continue;
            };
            let mut layers = Vec::new();
            for m in &object.modifiers {
                let lattice = match lattices.get(m.lattice.name.as_str()) {
                    Some(e) => *e,
                    None => match lattice_bundle(&m.lattice, scene.fps, scene.frame_current) {
                        Ok((transform, settings, player, warning)) => {
                            // A child of the lattice object's own glTF node where the scene
                            // has it (which then carries the transform, and moves with its
                            // animation); else of the root, at the exported place.
                            let (parent, transform) = match nodes.get(m.lattice.name.as_str()) {
                                Some(node) => (*node, Transform::IDENTITY),
                                None => {
                                    if let Some(w) = warning {
                                        warn!("bevy_ffd: {w}");
                                    }
                                    (root, transform)
                                }
                            };
                            let e = commands
                                .spawn((
                                    Name::new(format!("{} (FFD)", m.lattice.name)),
                                    settings,
                                    player,
                                    transform,
                                    ChildOf(parent),
                                ))
                                .id();
                            if m.lattice.point_weights.is_some() {
                                warn!(
                                    "bevy_ffd: lattice '{}': its own vertex group is not carried over",
                                    m.lattice.name
                                );
                            }
                            lattices.insert(m.lattice.name.as_str(), e);
                            e
                        }
                        Err(e) => {
                            warn!("bevy_ffd: {e}; lattice skipped");
                            continue;
                        }
                    },
                };
                let mask = match (&m.weights, weight_slot(m.weight_attribute.as_deref())) {
                    (Some(_), Some(source)) => Some(FfdMask {
                        source,
                        invert: m.invert,
                    }),
                    (Some(_), None) => {
                        warn!(
                            "bevy_ffd: object '{}', modifier '{}': its vertex group travels in \
                             no weight attribute (more than four groups); not carried over",
                            object.name, m.name
                        );
                        None
                    }
                    (None, _) => None,
                };
                layers.push((lattice, m.strength, mask));
            }
            for &mesh in meshes {
                match layers.as_slice() {
                    [(lattice, s, None)] if *s == 1.0 => {
                        commands.entity(mesh).insert(FfdTarget(*lattice));
                    }
                    _ => {
                        for (lattice, strength, mask) in &layers {
                            let mut layer = commands.spawn((
                                FfdLayer {
                                    lattice: *lattice,
                                    strength: *strength,
                                },
                                FfdLayerOf(mesh),
                            ));
                            if let Some(mask) = mask {
                                layer.insert(*mask);
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The mask source for the glTF attribute a modifier's group travels in: `_FFD_WEIGHT` is
/// slot 0 ([`FfdMaskSource::Attribute`]), `_FFD_WEIGHT_k` slot k
/// ([`crate::ATTRIBUTE_FFD_WEIGHTS`]).
fn weight_slot(attribute: Option<&str>) -> Option<FfdMaskSource> {
    match attribute? {
        "_FFD_WEIGHT" => Some(FfdMaskSource::Attribute),
        other => {
            let slot: u8 = other.strip_prefix("_FFD_WEIGHT_")?.parse().ok()?;
            (1..crate::ATTRIBUTE_FFD_WEIGHTS.len() as u8)
                .contains(&slot)
                .then_some(FfdMaskSource::WeightSlot(slot))
        }
    }
}

fn play_blender_lattices(
    time: Res<Time>,
    mut lattices: Query<(&mut FfdBlenderLattice, &Children)>,
    mut points: Query<(&FfdControlPoint, &mut Transform)>,
) {
    for (mut player, children) in &mut lattices {
        if player.playing {
            player.seconds += time.delta_secs();
        }
        let f = player.frame_position();
        if player.shown == Some(f) {
            continue; // nothing new to show: no per-point work
        }
        // The control points appear in the lattice's first layout: wait for all of them.
        let n = player.points;
        let ready = children.iter().filter(|c| points.contains(*c)).count();
        // In u64: the point counts are public and may be anything.
        if ready as u64 != u64::from(n.x) * u64::from(n.y) * u64::from(n.z) {
            continue;
        }
        let at = player.points_at(f);
        for &c in children {
            if let Ok((point, mut t)) = points.get_mut(c) {
                let i = point.index;
                let b = ((u64::from(i.z) * u64::from(n.y) + u64::from(i.y)) * u64::from(n.x)
                    + u64::from(i.x)) as usize;
                if let Some(p) = at.get(b)
                    && t.translation != *p
                {
                    t.translation = *p;
                }
            }
        }
        player.shown = Some(f);
    }
}
